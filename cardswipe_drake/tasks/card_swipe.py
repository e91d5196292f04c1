"""The card-swipe task: the paper's flexible magnetic card slid through a swipe reader (the framework's first task).

Its pieces live in the concept subpackages and are referenced from here:
  object and grasp: world/card.py (the segmented card, welded in the hand's card_grip frame)
  target: world/workcell.py (the reader and its fixture board; target frame T = the reader frame R)
  success oracle: reader/oracle.py (CardReaderOracle: a full, steady pass of the stripe over the head)
  damage: station/monitors.py (DamageMonitor: bent too far, or forced out of the gap)
  anchors and phases: sequencing/anchors.py (Fig. 5's twelve anchors; phases start, insert, slide)
  conditions: tasks/conditions.py (Exp. 1 and Exp. 2 with the paper's rates beside them)
Its scenario sections are `card`, `reader`, `anchors` and `damage`.
"""

from __future__ import annotations

import dataclasses as dc
from typing import Dict, FrozenSet

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import SpatialInertia, UnitInertia

from cardswipe_drake.tasks.conditions import CONDITIONS, Condition
from cardswipe_drake.reader.oracle import CardReaderOracle
from cardswipe_drake.reader.stripe import ReaderSpec, StripeSpec
from cardswipe_drake.tasks.card_swipe_paths import SwipeRequest, slot_path
from cardswipe_drake.scenario import Scenario, apply_override
from cardswipe_drake.sequencing.anchors import PHASES, Anchors, compute_anchors
from cardswipe_drake.station.monitors import DamageMonitor
from cardswipe_drake.tasks.base import DAMAGE_PERIOD, DamageHandles, OracleHandles, StationParts, Task, TaskModels
from cardswipe_drake.station.inspection import TrialInspector
from cardswipe_drake.world.card import CardModel, X_GripCard, add_card, card_mass
from cardswipe_drake.world.poses import card_pose_in_world, solve_card_pose, straight_edge_path
from cardswipe_drake.world.robot import CARD_GRIP_FRAME, make_arm_model
from cardswipe_drake.world.workcell import Workcell, add_workcell

# Phases whose moves (and returns) carry the card's edge along a straight line: a card enters and runs along a
# slot in a line, and a joint-space move from the start point arcs the edge 2-3 mm across the gap at the top
# face (measured on the insert's stops), one from the insert point arcs it 1-3 mm into the slot floor.
STRAIGHT_PHASES = frozenset({"insert", "slide"})
EXP2_START_HEIGHT = 0.20  # m: Exp. 2 starts with the card 20 cm out from the slot, in front of it


@dc.dataclass(frozen=True)
class CardSwipeModels(TaskModels):
    """The card task's models: the card (object) and the workcell (reader and fixture board; T = R)."""

    card: CardModel = None
    workcell: Workcell = None


def oracle_capacity(max_moves: int) -> int:
    """The passes one trial's oracle must hold for a sequence of at most `max_moves` phase moves: each phase move
    brings at most two returns, and a move commits at most one pass unless the card reverses on the head, so four
    per phase move leaves room; never fewer than the oracle's own 64 (a short sequence's scripted swipes)."""
    return max(64, 4 * int(max_moves))


def card_reader_oracle(scenario: Scenario, models: CardSwipeModels) -> CardReaderOracle:
    """The card task's success oracle, not yet in a diagram (add_oracle adds and wires it; the benchmarks also time
    it alone): the card's track, the scenario's reader at the plant's step, the card's segments, the head's body,
    and room for the passes of the longest sequence the scenario allows (sequencer.max_moves)."""
    return CardReaderOracle(StripeSpec.from_config(scenario.card),
                            ReaderSpec.from_config(scenario.reader, period=scenario.time_step),
                            models.workcell.X_WR, models.card.segments, head_body=models.workcell.head_body,
                            max_attempts=oracle_capacity(scenario.sequencer.max_moves))


def make_card_control_plant(scenario: Scenario, joint_damping=None) -> MultibodyPlant:
    """The controller's model: the arm and hand, with the card as one rigid body welded in the grasp (its
    4.7 g matters little, but a controller model should carry what the arm carries). `joint_damping` (N m s/rad,
    J1..J7; None: none, the controller's own model): the joints' viscous friction, for the expected-torque model
    of sensing (scenario sensing.expected_model_friction)."""
    c = scenario.card

    def rigid_card(plant, hand):
        card = plant.AddRigidBody("card_rigid", hand, SpatialInertia(
            card_mass(c), [0.0, 0.0, c.height / 2], UnitInertia.SolidBox(c.length, c.thickness, c.height)
            .ShiftFromCenterOfMass([0.0, 0.0, -c.height / 2])))
        plant.WeldFrames(plant.GetFrameByName(CARD_GRIP_FRAME, hand), card.body_frame(), X_GripCard(c))

    return make_arm_model(joint_damping, rigid_card)


class CardSwipeTask(Task):
    name = "card-swipe"
    phases = PHASES
    damage_export = "damage"  # the bends, the gap, the penetrations: what the runs read as such
    oracle_exports = {"read": "read", "message": "message", "status": "reader_status"}

    def add_models(self, plant, parser, scenario: Scenario) -> CardSwipeModels:
        card = add_card(plant, scenario.card, plant.GetFrameByName(CARD_GRIP_FRAME))
        workcell = add_workcell(plant, scenario.reader)
        return CardSwipeModels(object=card.instance, targets=(workcell.reader, workcell.fixture),
                               X_WT=workcell.X_WR, card=card, workcell=workcell)

    def make_control_plant(self, scenario: Scenario, joint_damping=None) -> MultibodyPlant:
        return make_card_control_plant(scenario, joint_damping)

    def mid_air(self, scenario: Scenario) -> Scenario:
        """The paper's calibration world (Fig. 3a): the reader moved away (its collision geometry removed)."""
        return apply_override(scenario, "reader.present=false")

    def anchors(self, station, variant: str) -> Anchors:
        return compute_anchors(station, variant)

    def straight_phases(self) -> FrozenSet[str]:
        return STRAIGHT_PHASES

    def straight_path(self, station, q_from, q_to, duration: float):
        return straight_edge_path(station, q_from, q_to, duration)

    def start_configuration(self, station, phases, variant: str, anchors: Anchors) -> np.ndarray:
        """Exp. 1 (slide only): the card inserted in the top of the gap (the entry end for `variant`, the slide
        direction), as the paper's experimenter left it. Exp. 2: the card 20 cm in front of the slot."""
        seed = anchors.phases[phases[0]][0]
        if phases[0] == "slide":
            p_R, _ = slot_path(station.scenario, SwipeRequest(direction=variant))
        else:
            p_R = np.array([0.0, 0.0, EXP2_START_HEIGHT])
        return solve_card_pose(station, card_pose_in_world(station, p_R), seed)

    def add_oracle(self, builder, station: StationParts) -> OracleHandles:
        plant = station.plant
        oracle = builder.AddNamedSystem("card_reader", card_reader_oracle(station.scenario, station.models))
        builder.Connect(plant.get_body_poses_output_port(), oracle.GetInputPort("body_poses"))
        return OracleHandles(system=oracle, success=oracle.GetOutputPort("success"),
                             reason=oracle.GetOutputPort("reason"), successes=oracle.GetOutputPort("successes"))

    def add_damage_monitor(self, builder, station: StationParts) -> DamageHandles:
        scenario, plant, models = station.scenario, station.plant, station.models
        damage = builder.AddNamedSystem("damage_monitor", DamageMonitor(
            models.card, scenario, models.workcell.X_WR, plant, DAMAGE_PERIOD))
        builder.Connect(plant.get_state_output_port(models.card.instance), damage.GetInputPort("card_state"))
        builder.Connect(plant.get_body_poses_output_port(), damage.GetInputPort("body_poses"))
        return DamageHandles(system=damage, damaged=damage.GetOutputPort("damaged"),
                             damage_reason=damage.GetOutputPort("damage_reason"))

    def add_inspector(self, builder, station: StationParts, meshcat, ports):
        """The TrialInspector: the card and reader drawn, the detector's firings, the reader's verdicts and the
        sequencer's moves noted on a timeline."""
        scenario, plant, models = station.scenario, station.plant, station.models
        inspector = builder.AddNamedSystem("inspector", TrialInspector(
            meshcat, plant, models.card, scenario, models.workcell.X_WR, models.workcell.X_WH,
            StripeSpec.from_config(scenario.card), view=scenario.station.view, head_body=models.workcell.head_body))
        builder.Connect(plant.get_body_poses_output_port(), inspector.GetInputPort("body_poses"))
        for name, port in (("constrained", "constrained"), ("detection_time", "detection_time"),
                           ("oracle_status", "reader_status"), ("move_command", "move_command")):
            if ports.get(name) is not None:
                builder.Connect(ports[name], inspector.GetInputPort(port))
        return inspector

    def conditions(self) -> Dict[str, Dict[str, Condition]]:
        grouped: Dict[str, Dict[str, Condition]] = {}
        for condition in CONDITIONS.values():
            grouped.setdefault(f"exp{condition.experiment}", {})[condition.name] = condition
        return grouped
