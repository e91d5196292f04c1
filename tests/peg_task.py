"""A third task, written only against the framework's interfaces (issue 22 §2: "a third task would touch no
framework file"): a square peg held in the BarrettHand's grasp, put into a square hole in a block.

Nothing in cardswipe_drake/ names it. It is registered at run time with tasks.register_task, and the station,
the k-NN sequencer, the planner's rules, the trial runner and the records run it as they run the card and the key.
Its parameters are this module's constants (a real task would give them a scenario section).

  object   an aluminium peg, 8 x 8 x 50 mm, its frame P at the tip, z_P along the peg toward the hand; held
           where the card is held (the card's grip transform), so the arm reaches it where it reaches the card
  target   a block welded to the world, its face toward the robot, as the card reader's is: the task frame T at
           the hole's mouth, z_T out of the face (R_WT the reader's), a 12 x 12 mm hole 25 mm deep along -z_T (2 mm
           of clearance each side of the peg), a rigid hydroelastic peg on a compliant block
  phases   approach (the tip 4 cm out from the mouth, +-1 cm) -> insert (the tip 15 mm into the hole, +-12 mm
           across: aimed within about 8 mm the compliant wrist lets the rim turn the peg in, aimed 10 mm or more
           off it stays on the face, measured), joint-space moves
  oracle   success once the tip is 10 mm below the mouth inside the hole's footprint (latched)
  damage   none: a constant "not damaged"
"""

from __future__ import annotations

import dataclasses as dc
from typing import Dict, FrozenSet

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (AddCompliantHydroelasticProperties, AddRigidHydroelasticProperties, Box,
                              ProximityProperties)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import CoulombFriction
from pydrake.multibody.tree import SpatialInertia, UnitInertia
from pydrake.systems.framework import LeafSystem
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource

from cardswipe_drake.scenario import CardConfig
from cardswipe_drake.tasks.base import Anchors, DamageHandles, OracleHandles, StationParts, Task, TaskModels
from cardswipe_drake.tasks.conditions import Condition
from cardswipe_drake.world.card import X_GripCard
from cardswipe_drake.world.poses import solve_frame_pose
from cardswipe_drake.world.robot import CARD_GRIP_FRAME, WAM_HOME

NAME = "test-peg"
MID_AIR_NAME = "test-peg-mid-air"
PHASES = ("approach", "insert")
PEG_SIZE = (0.008, 0.008, 0.050)  # m, x y z; the tip at z_P = 0
PEG_DENSITY = 2700.0  # kg/m^3, aluminium
# The mouth in the world and the block's orientation: where and as the card task's reader faces the robot (its
# frame R: z_R = -x_W, out of the board), so the arm reaches the hole where it reaches the slot.
X_WT = RigidTransform(RotationMatrix(np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])),
                      [0.78, 0.0, 0.62])
HOLE_HALF = 0.006  # m: a 12 mm square hole
HOLE_DEPTH = 0.025
BLOCK_HALF = 0.025  # m: a 50 mm square block
FLOOR = 0.005  # m, the block's floor under the hole
FRICTION = 0.3
BLOCK_MODULUS = 1.0e8  # Pa, hydroelastic modulus: a hard plastic block (a test fixture, not a measured part)
IN_DEPTH = 0.010  # m below the mouth: the oracle's "in"


@dc.dataclass(frozen=True)
class PegMoves:
    """Seconds per phase move and per return (the sequencer's `move_durations`)."""

    approach: float = 0.7
    insert: float = 0.6
    back: float = 0.5


@dc.dataclass(frozen=True)
class PegModels(TaskModels):
    peg_body: object = None
    block: object = None


def _proximity(compliant: bool) -> ProximityProperties:
    """Hydroelastic, as the card and reader are: a rigid peg on a compliant block (BLOCK_MODULUS). With the plant's
    point-contact fallback, or with the peg compliant, a peg aimed onto the rim was pushed sideways into the hole
    (measured: aimed 6 mm off, it ended 1.9 mm off at full depth): the rim's edge inside the peg's pressure field
    pushes toward the peg's nearest side face."""
    properties = ProximityProperties()
    properties.AddProperty("material", "coulomb_friction", CoulombFriction(FRICTION, FRICTION))
    if compliant:
        AddCompliantHydroelasticProperties(0.004, BLOCK_MODULUS, properties)
        properties.AddProperty("material", "hunt_crossley_dissipation", 5.0)
    else:
        AddRigidHydroelasticProperties(0.01, properties)
    return properties


def add_peg_and_block(plant, grip_frame, block_collision: bool = True) -> PegModels:
    peg_instance = plant.AddModelInstance("test_peg")
    x, y, z = PEG_SIZE
    mass = PEG_DENSITY * x * y * z
    peg = plant.AddRigidBody("peg", peg_instance, SpatialInertia(
        mass, [0.0, 0.0, z / 2], UnitInertia.SolidBox(x, y, z).ShiftFromCenterOfMass([0.0, 0.0, -z / 2])))
    X_PG = RigidTransform([0.0, 0.0, z / 2])  # the box's centre in P
    plant.RegisterCollisionGeometry(peg, X_PG, Box(x, y, z), "peg", _proximity(compliant=False))
    plant.RegisterVisualGeometry(peg, X_PG, Box(x, y, z), "peg", [0.7, 0.7, 0.75, 1.0])
    # Held as the card is held (its grip transform for the default card): the tip where the card's edge is.
    plant.WeldFrames(grip_frame, peg.body_frame(), X_GripCard(CardConfig()))

    block_instance = plant.AddModelInstance("test_peg_block")
    wall = BLOCK_HALF - HOLE_HALF
    pieces = {  # name: (size, centre in world)
        "floor": ((2 * BLOCK_HALF, 2 * BLOCK_HALF, FLOOR), (0.0, 0.0, -HOLE_DEPTH - FLOOR / 2)),
        "wall_px": ((wall, 2 * BLOCK_HALF, HOLE_DEPTH), (HOLE_HALF + wall / 2, 0.0, -HOLE_DEPTH / 2)),
        "wall_nx": ((wall, 2 * BLOCK_HALF, HOLE_DEPTH), (-HOLE_HALF - wall / 2, 0.0, -HOLE_DEPTH / 2)),
        "wall_py": ((2 * HOLE_HALF, wall, HOLE_DEPTH), (0.0, HOLE_HALF + wall / 2, -HOLE_DEPTH / 2)),
        "wall_ny": ((2 * HOLE_HALF, wall, HOLE_DEPTH), (0.0, -HOLE_HALF - wall / 2, -HOLE_DEPTH / 2)),
    }
    block = plant.AddRigidBody("block", block_instance, SpatialInertia.SolidBoxWithMass(1.0, 0.05, 0.05, 0.03))
    for name, (size, centre) in pieces.items():
        X_TS = RigidTransform(np.array(centre))  # the block's body frame is T
        if block_collision:
            plant.RegisterCollisionGeometry(block, X_TS, Box(*size), name, _proximity(compliant=True))
        plant.RegisterVisualGeometry(block, X_TS, Box(*size), name, [0.55, 0.4, 0.25, 1.0])
    plant.WeldFrames(plant.world_frame(), block.body_frame(), X_WT)
    return PegModels(object=peg_instance, targets=(block_instance,), X_WT=X_WT, peg_body=peg.index(),
                     block=block_instance)


class PegInHoleOracle(LeafSystem):
    """Success once the peg's tip is IN_DEPTH below the mouth, inside the hole's footprint (latched).

    Input ports:  body_poses (abstract std::vector<RigidTransform>, MultibodyPlant's).
    Output ports: success (1: 1 once in, else 0), reason (abstract str: "" once in, else "not_in_hole").
    State: the latch, one discrete value, updated every 2 ms."""

    def __init__(self, peg_body: int, period: float):
        super().__init__()
        self._peg = int(peg_body)
        self._X_TW = X_WT.inverse()
        self._poses = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self._latch = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._UpdateLatch)
        self.DeclareVectorOutputPort("success", 1, self._CalcSuccess, prerequisites_of_calc={self.xd_ticket()})
        self.DeclareAbstractOutputPort("reason", lambda: AbstractValue.Make(""), self._CalcReason,
                                       prerequisites_of_calc={self.xd_ticket()})

    def _UpdateLatch(self, context, discrete_state):
        tip = self._X_TW @ self._poses.Eval(context)[self._peg].translation()
        inside = abs(tip[0]) < HOLE_HALF and abs(tip[1]) < HOLE_HALF and tip[2] < -IN_DEPTH
        latched = context.get_discrete_state(self._latch).get_value()[0] > 0.5
        discrete_state.get_mutable_vector(self._latch).SetAtIndex(0, 1.0 if (latched or inside) else 0.0)

    def _CalcSuccess(self, context, output):
        output.SetFromVector(context.get_discrete_state(self._latch).get_value())

    def _CalcReason(self, context, output):
        output.set_value("" if context.get_discrete_state(self._latch).get_value()[0] > 0.5 else "not_in_hole")


def tip_pose(offset_xy, height: float) -> RigidTransform:
    """The peg along the hole's axis (z_P = z_T, as the card stands in its slot) with its tip at (x, y, height)
    in T: height > 0 out in front of the face, < 0 in the hole."""
    return X_WT @ RigidTransform([offset_xy[0], offset_xy[1], height])


def solve_tip(station, X_WP: RigidTransform, q_seed) -> np.ndarray:
    frame = station.plant.get_body(station.models.peg_body).body_frame()
    return solve_frame_pose(station, frame, X_WP, q_seed, "the peg's tip")


class PegTask(Task):
    """The task; PegTask(mid_air=True) is its calibration world, registered beside it as MID_AIR_NAME (the block
    without collision geometry: a real task would switch that with a scenario field, as the card's reader.present)."""

    phases = PHASES

    def __init__(self, mid_air: bool = False):
        self._mid_air = bool(mid_air)
        self.name = MID_AIR_NAME if mid_air else NAME

    def add_models(self, plant, parser, scenario) -> PegModels:
        return add_peg_and_block(plant, plant.GetFrameByName(CARD_GRIP_FRAME), block_collision=not self._mid_air)

    def mid_air(self, scenario):
        return dc.replace(scenario, task=MID_AIR_NAME)

    def anchors(self, station, variant: str) -> Anchors:
        corners = ((-1, -1), (1, -1), (1, 1), (-1, 1))  # cyclic
        regions = {"approach": (0.010, 0.040), "insert": (0.012, -0.015)}  # half width, tip height (m)
        q = np.array(WAM_HOME)
        phases, points = {}, {}
        for phase in PHASES:
            half, height = regions[phase]
            rows = []
            for sx, sy in corners:
                q = solve_tip(station, tip_pose((sx * half, sy * half), height), q)
                rows.append(q)
            phases[phase] = np.array(rows)
            points[phase] = np.array([[sx * half, sy * half, height] for sx, sy in corners])
        return Anchors(variant=variant, phases=phases, points_T=points)

    def straight_phases(self) -> FrozenSet[str]:
        return frozenset()

    def move_durations(self, scenario):
        return PegMoves()

    def start_configuration(self, station, phases, variant: str, anchors: Anchors) -> np.ndarray:
        """The tip 10 cm above the mouth."""
        return solve_tip(station, tip_pose((0.0, 0.0), 0.10), anchors.phases["approach"][0])

    def add_oracle(self, builder, station: StationParts) -> OracleHandles:
        oracle = builder.AddNamedSystem("peg_oracle", PegInHoleOracle(station.models.peg_body,
                                                                      station.scenario.time_step))
        builder.Connect(station.plant.get_body_poses_output_port(), oracle.GetInputPort("body_poses"))
        return OracleHandles(system=oracle, success=oracle.GetOutputPort("success"),
                             reason=oracle.GetOutputPort("reason"))

    def add_damage_monitor(self, builder, station: StationParts) -> DamageHandles:
        never = builder.AddNamedSystem("peg_never_damaged", ConstantVectorSource(np.zeros(1)))
        reason = builder.AddNamedSystem("peg_no_damage_reason", ConstantValueSource(AbstractValue.Make("")))
        return DamageHandles(system=never, damaged=never.get_output_port(), damage_reason=reason.get_output_port())

    def conditions(self) -> Dict[str, Dict[str, Condition]]:
        return {"peg": {c.name: c for c in PEG_CONDITIONS}}


@dc.dataclass(frozen=True)
class PegCondition(Condition):
    """Stored as "test-peg/<name>"."""

    @property
    def key(self) -> str:
        return f"{NAME}/{self.name}"


PEG_CONDITIONS = (PegCondition(1, "learning", True, False, "default", PHASES, None),
                  PegCondition(1, "no-learning", False, False, "default", PHASES, None))
