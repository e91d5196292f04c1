"""The Task interface: one insertion-style manipulation the framework can learn (issue 12 §5).

A task is the object in the hand, its target fixture, its phases and anchors, its success oracle, its damage
criteria and its experiment conditions. The station, the detector, the k-NN sequencer, the rules, the runs,
the records and the report know a task only through this interface; card swiping (tasks/card_swipe.py) is one
task. A new task is a module under tasks/ with a `Task` subclass, its models and a scenario file, registered in
tasks/__init__.py (docs/adding_a_task.md).

The hooks are called in Drake's build order by station.build.build_station:

    robot = add_wam_and_hand(plant, parser)          # the station's own: arm and hand
    models = task.add_models(plant, parser, scenario)  # the held object and the target fixture
    plant.Finalize()
    ... controller, sensing, detector ...
    oracle = task.add_oracle(builder, parts)         # success / reason
    damage = task.add_damage_monitor(builder, parts)  # damaged / damage_reason
    ... sequencer (fed by oracle and damage), loggers, visualisation ...

where `parts` (StationParts) is the station as far as it is built: the finalized plant, the scene graph, the
scenario, the robot's instances and the task's models.
"""

from __future__ import annotations

import abc
import dataclasses as dc
from typing import Dict, FrozenSet, Optional, Tuple

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.framework import OutputPort

from cardswipe_drake.tasks.conditions import Condition

# Every task's damage monitor samples at 100 Hz: the experimenter watching the object needs no 500 Hz (100 Hz is
# far faster than a person), and it keeps the monitor's geometry off the critical 2 ms path.
DAMAGE_PERIOD = 0.01


@dc.dataclass(frozen=True)
class TaskModels:
    """What `Task.add_models` added: the held object's model instance, the target fixture's instances, and the
    target frame T in the world (the frame the task's anchors are placed in). Tasks subclass it to add their
    own named handles (the card task: its CardModel and Workcell)."""

    object: ModelInstanceIndex
    targets: Tuple[ModelInstanceIndex, ...]
    X_WT: RigidTransform


@dc.dataclass
class StationParts:
    """The station while it is built (what the oracle and damage hooks see): the plant is finalized, the diagram
    not yet built. Has the attributes the kinematics helpers read (plant, scenario, wam, card, workcell)."""

    plant: MultibodyPlant
    scene_graph: object
    scenario: object
    wam: ModelInstanceIndex
    hand: ModelInstanceIndex
    models: TaskModels

    def __getattr__(self, name):
        # The task's own handles (e.g. `card`, `workcell`) read through, so a task's kinematics helpers take
        # a StationParts or a built Station alike.
        if name == "models":
            raise AttributeError(name)
        return getattr(self.models, name)


@dc.dataclass(frozen=True)
class OracleHandles:
    """The success oracle in the diagram.

    success: output port (1): 1 once the task's goal is reached (latched for the current attempt), else 0.
    reason: output port (abstract str): why the latest attempt did not succeed ("" when it did, or before any).
    successes: optional output port (1): how many successful attempts so far. The sequencer judges each move
        by whether it rose; without it, by whether `success` rose (an oracle that can succeed only once).
    """

    system: object
    success: OutputPort
    reason: OutputPort
    successes: Optional[OutputPort] = None


@dc.dataclass(frozen=True)
class DamageHandles:
    """The damage monitor (the paper's human experimenter) in the diagram.

    damaged: output port (1): 1 once the object is damaged (latched); a damaged trial fails and the next one
        starts from a fresh object.
    damage_reason: output port (abstract str): what was damaged ("" while nothing is).
    """

    system: object
    damaged: OutputPort
    damage_reason: OutputPort


@dc.dataclass
class Anchors:
    """The four joint-space anchors of each phase for one variant (paper §V, Fig. 5).

    variant: which of the task's variants (the card: "down" / "up", the slide direction).
    phases: phase -> (4, n_joints) joint angles (rad), corners in cyclic order (what learner.sample_candidates
        and planner.SequencePlanner take).
    points_T: phase -> (4, 3) the object's reference point at each corner, in the target frame T (m).
    """

    variant: str
    phases: Dict[str, np.ndarray]
    points_T: Dict[str, np.ndarray]


class Task(abc.ABC):
    """One insertion task. Subclasses set `name` and `phases` and implement every hook."""

    name: str  # the CLI's --task NAME and the scenario's `task:`
    phases: Tuple[str, ...]  # in order; the last one's success is the sequence's success
    # The diagram's export of the damage monitor's detail vector, if it has a "damage" output port.
    damage_export: str = "task_damage"
    # The oracle's own output ports the diagram exports beside success and reason: port name -> export name.
    oracle_exports: Dict[str, str] = {}

    # --- World ----------------------------------------------------------------------------------
    @abc.abstractmethod
    def add_models(self, plant: MultibodyPlant, parser, scenario) -> TaskModels:
        """Adds the object welded in the BarrettHand's grasp and the target fixture (and its joints) to the
        not yet finalized plant, after the robot; returns their handles."""

    @abc.abstractmethod
    def mid_air(self, scenario):
        """The calibration world: `scenario` with the target's collision geometry removed."""

    # --- Method (paper §V) -----------------------------------------------------------------------
    @abc.abstractmethod
    def anchors(self, station, variant: str) -> Anchors:
        """Four joint-space anchors per phase, by IK from the target's pose (station: built or StationParts)."""

    @abc.abstractmethod
    def straight_phases(self) -> FrozenSet[str]:
        """The phases whose moves (and the returns that undo them) follow a straight tool path."""

    def straight_path(self, station, q_from, q_to, duration: float):
        """The joint trajectory (PiecewisePolynomial, time from 0 to duration) of a move of a straight phase.
        Needed only when `straight_phases()` is not empty."""
        raise NotImplementedError(f"task {self.name!r}: straight_phases() names phases but straight_path is missing")

    def scenario_for_variant(self, scenario, variant: str):
        """The scenario a station for `variant` (a condition's `direction`) is built from; by default `scenario`
        itself (the card's variants differ only in their anchors; the key-lock task's name a key and a lock)."""
        return scenario

    def move_durations(self, scenario):
        """Seconds per phase and "back" (attributes named after the phases): the sequencer's and the
        calibration's. By default the scenario's sequencer.move_duration."""
        return scenario.sequencer.move_duration

    def make_control_plant(self, scenario, joint_damping=None) -> Optional[MultibodyPlant]:
        """The controller's model of the arm and what it holds; None: station.build's (the arm and hand alone).
        `joint_damping` (N m s/rad, J1..J7, or None): the joints' friction, for the expected torque's model."""
        return None

    def add_inspector(self, builder, station: StationParts, meshcat, ports: Dict[str, Optional[OutputPort]]):
        """With a Meshcat and station.inspection set: a system that draws the task's state there (only publishing,
        so the physics is unchanged), connected to what it needs of `ports` (constrained, detection_time,
        oracle_status, move_command; None where the station has no such system); returns it, or None (the
        default: Meshcat shows the plant alone)."""
        return None

    def logged_ports(self, station: StationParts, oracle: Optional[OracleHandles],
                     damage: DamageHandles) -> Dict[str, OutputPort]:
        """The task's own signals to log at the plant's rate beside the station's (name -> vector output port;
        Station.logs returns them); none by default."""
        return {}

    def exclude_collisions(self, plant: MultibodyPlant, scene_graph, models: TaskModels) -> None:
        """Collision filters within the task's fixtures, after Finalize (the robot and its object are the
        station's). None by default."""

    def calibration_moves(self, station, rng: np.random.Generator, count: int):
        """`count` (destination, duration, straight) mid-air moves of this task's own kinds, the first one's
        destination the calibration's start (runs/calibration.py); None: the card's moves."""
        return None

    def start_configuration(self, station, phases, variant: str, anchors: Anchors) -> np.ndarray:
        """Where a sequence of `phases` starts (joint angles); by default the first anchor of its first phase."""
        return np.array(anchors.phases[phases[0]][0], dtype=float)

    # --- Feedback --------------------------------------------------------------------------------
    @abc.abstractmethod
    def add_oracle(self, builder, station: StationParts) -> OracleHandles:
        """Adds the success oracle (a LeafSystem) and connects its inputs."""

    @abc.abstractmethod
    def add_damage_monitor(self, builder, station: StationParts) -> DamageHandles:
        """Adds the damage monitor and connects its inputs."""

    # --- Experiments (paper §VI) -------------------------------------------------------------------
    @abc.abstractmethod
    def conditions(self) -> Dict[str, Dict[str, Condition]]:
        """experiment -> condition name -> Condition, each with its target rate (`Condition.target_rate`)."""
