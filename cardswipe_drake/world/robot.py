"""The robot: a 7-DOF Barrett WAM carrying a BarrettHand frozen in the card grasp.

The models live in ``models/`` (installed as ``cardswipe_drake.models``); their SDF headers record where every
number comes from.  This module only adds them to a plant, welds them together and keeps the robot from
colliding with itself.
"""

from __future__ import annotations

import importlib.resources
from dataclasses import dataclass

import numpy as np
from pydrake.geometry import CollisionFilterDeclaration
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex

WAM_URL = "package://cardswipe_drake/wam7.sdf"
HAND_URL = "package://cardswipe_drake/barrett_hand.sdf"

WAM_JOINT_NAMES = tuple(f"wam_joint{i}" for i in range(1, 8))

# Ready posture: elbow bent, approach axis (link 7 z, hence card_grip z) within 2 deg of world +x, i.e. toward the
# fixture, and q7 = pi/2 so that the card's length (card_grip y) is vertical like the reader slot.  Away from the
# shoulder (q2 = 0), elbow (q4 = 0) and wrist (q6 = 0) singularities and from every joint stop.
WAM_HOME = np.array([0.0, 0.4, 0.0, 2.0, 0.0, -0.8, np.pi / 2])

# Frame names other modules rely on.
WAM_BASE_FRAME = "wam_base"
WAM_FLANGE_FRAME = "wam_flange"
HAND_ROOT_FRAME = "hand_root"
CARD_GRIP_FRAME = "card_grip"


@dataclass(frozen=True)
class RobotInstances:
    """Model instances of the arm and the hand in one plant."""

    wam: ModelInstanceIndex
    hand: ModelInstanceIndex


def models_package_xml() -> str:
    """Path of models/package.xml, for ``parser.package_map().AddPackageXml``."""
    return str(importlib.resources.files("cardswipe_drake.models") / "package.xml")


def add_wam_and_hand(
    plant: MultibodyPlant, parser: Parser, X_WBase: RigidTransform = RigidTransform()
) -> RobotInstances:
    """Adds the WAM and the hand to ``plant`` through ``parser`` (which must add to the same plant).

    Welds ``wam_base`` to the world at ``X_WBase`` and the hand's ``hand_root`` to ``wam_flange``, and excludes
    collisions among all robot bodies (the hand's fingers touch the arm's flange by construction, and the real
    arm's self-collision is the controller's business, not the contact solver's).  The plant must not be
    finalized yet.  A plant without a SceneGraph (a controller's model) gets the same bodies and joints, with
    no geometry to filter.
    """
    if plant.is_finalized():
        raise ValueError("plant: expected a MultibodyPlant that is not finalized yet")
    if parser.plant() is not plant:
        raise ValueError("parser: expected a Parser that adds models to the given plant")
    # A plant without a SceneGraph (e.g. a controller's model) gets the dynamics only: nothing to filter.
    scene_graph = parser.scene_graph() if plant.geometry_source_is_registered() else None
    if not isinstance(X_WBase, RigidTransform):
        raise ValueError(f"X_WBase: expected a pydrake RigidTransform, got {type(X_WBase).__name__}")

    package_map = parser.package_map()
    if not package_map.Contains("cardswipe_drake"):
        package_map.AddPackageXml(models_package_xml())
    (wam,) = parser.AddModels(url=WAM_URL)
    (hand,) = parser.AddModels(url=HAND_URL)

    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(WAM_BASE_FRAME, wam), X_WBase)
    plant.WeldFrames(
        plant.GetFrameByName(WAM_FLANGE_FRAME, wam), plant.GetFrameByName(HAND_ROOT_FRAME, hand), RigidTransform()
    )

    if scene_graph is not None:
        robot_bodies = [plant.get_body(i) for instance in (wam, hand) for i in plant.GetBodyIndices(instance)]
        robot_geometries = plant.CollectRegisteredGeometries(robot_bodies)
        scene_graph.collision_filter_manager().Apply(CollisionFilterDeclaration().ExcludeWithin(robot_geometries))
    return RobotInstances(wam=wam, hand=hand)


def set_joint_damping(plant: MultibodyPlant, wam: ModelInstanceIndex, damping) -> None:
    """The WAM joints' viscous damping (N m s/rad, J1..J7; scenario robot.joint_damping: the motors' friction
    reflected to the joints). Before Finalize; Drake integrates joint damping implicitly in the discrete step."""
    for name, b in zip(WAM_JOINT_NAMES, damping, strict=True):
        plant.GetJointByName(name, wam).set_default_damping(float(b))


def make_arm_model(joint_damping=None, held_body=None) -> MultibodyPlant:
    """A continuous-time model of the arm and hand for the controller and the expected torque (finalized).
    `joint_damping` (N m s/rad, J1..J7; None: none, the controller's own model): the joints' viscous friction.
    `held_body(plant, hand)`: adds what the hand holds, as one rigid body welded in the grasp (a task's object as
    the controller sees it); None: nothing."""
    plant = MultibodyPlant(time_step=0.0)
    robot = add_wam_and_hand(plant, Parser(plant))
    if joint_damping is not None:
        set_joint_damping(plant, robot.wam, joint_damping)
    if held_body is not None:
        held_body(plant, robot.hand)
    plant.Finalize()
    return plant
