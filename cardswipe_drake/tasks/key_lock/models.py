"""The key and the lock, built into a MultibodyPlant from the task's config (as card.py and workcell.py do).

The key (frames in config.py): a brass bow welded to the hand's card_grip frame (the card's Velcro reasoning:
the grasp does not slip, so slip is outside the study, and a weld costs nothing at 2 ms), and a blade welded to
the bow at the shoulder. Two welds rather than one body, so that the plant's reaction forces give the moments the
blade carries at its root, where a key bends or twists (the damage monitor reads them).

A lock: a housing welded to the world at X_WK, standing out from the fixture board, and a plug on a revolute joint
about z_K carrying the keyway. The keyway is the blade's section plus `keyway_clearance` per side, with a ward
on the +y_K wall over the upper half that fills the keys' groove: a key turned over meets the ward at the
face. The plug's joint has an actuator whose SAP implicit PD (stiff, `hold_stiffness`) stands for the pin
stacks: oracle.LockOracle drives its set point, holding the plug locked until the right key is fully inserted.
All contact geometry is compliant hydroelastic boxes.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.geometry import (AddCompliantHydroelasticProperties, Box, CollisionFilterDeclaration, Cylinder,
                              GeometrySet, ProximityProperties)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import (ModelInstanceIndex, PdControllerGains, RevoluteJoint, SpatialInertia,
                                    UnitInertia, WeldJoint)

from cardswipe_drake.tasks.key_lock.config import KeyBlankConfig, KeyConfig, KeyLockConfig, LockConfig, LockPlacement
from cardswipe_drake.world.robot import CARD_GRIP_FRAME, make_arm_model
from cardswipe_drake.world.workcell import BOARD_SIZE, BOARD_THICKNESS, BOARD_WOOD

KEY_MODEL_NAME = "key"
PLUG_JOINT = "plug_joint"
BLADE_WELD = "key_blade_weld"
_BRASS = np.array([0.80, 0.66, 0.30, 1.0])
_STEEL = np.array([0.55, 0.56, 0.60, 1.0])
_CUT = np.array([0.25, 0.2, 0.1, 1.0])
_HOUSING_HALF = 15.0e-3  # m: the housing's face, 30 x 30 mm


@dc.dataclass(frozen=True)
class KeyModel:
    instance: ModelInstanceIndex
    name: str
    bow_body: str
    blade_body: str
    blade_weld: str  # the WeldJoint at the shoulder (its reaction is the blade's load)
    X_BladeKey: RigidTransform  # key frame Y (tip) in the blade body frame (origin at the shoulder)


@dc.dataclass(frozen=True)
class LockModel:
    name: str  # the placement's name, also the model instance's
    instance: ModelInstanceIndex
    housing_body: str
    plug_body: str
    plug_joint: str
    X_WK: RigidTransform


def lock_pose(placement: LockPlacement) -> RigidTransform:
    """X_WK: x_K = world up, z_K = toward the robot (world -x), turned by the lock's yaw (as the reader's R)."""
    R_WK0 = RotationMatrix(np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]))
    return RigidTransform(RotationMatrix.MakeZRotation(np.radians(placement.yaw_deg)) @ R_WK0,
                          placement.face_position)


def X_GripBow(blank: KeyBlankConfig) -> RigidTransform:
    """The bow's body frame (origin at the shoulder, axes of Y) in card_grip: blade away from the palm along
    +z_G, its height along y_G (the card's length direction, vertical at the WAM's home posture), as the card."""
    R = RotationMatrix(np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]))
    return RigidTransform(R, [0.0, 0.0, blank.grip_height])


def X_GripKey(blank: KeyBlankConfig) -> RigidTransform:
    """Key frame Y (the blade's tip) in card_grip."""
    return X_GripBow(blank) @ RigidTransform([0.0, 0.0, -blank.blade_length])


def blade_boxes(blank: KeyBlankConfig):
    """(name, size, centre) in the blade body frame (origin at the shoulder, the blade along -z): the lower half
    at full thickness, the upper half with the groove milled off its +y face."""
    h, t, g, L = blank.blade_height, blank.blade_thickness, blank.groove_depth, blank.blade_length
    return [("blade_lower", (h / 2, t, L), (-h / 4, 0.0, -L / 2)),
            ("blade_upper", (h / 2, t - g, L), (h / 4, -g / 2, -L / 2))]


def keyway_boxes(lock: LockConfig, blank: KeyBlankConfig):
    """(name, size, centre) of the plug's solid parts around the keyway, in the plug frame P (= K when locked)."""
    h, t, c, w = blank.blade_height, blank.blade_thickness, lock.keyway_clearance, lock.ward_depth
    R, D, L = lock.plug_radius, lock.keyway_depth, lock.plug_length
    top, side = h / 2 + c, t / 2 + c

    def box(name, x0, x1, y0, y1, z0, z1):
        return (name, (x1 - x0, y1 - y0, z1 - z0), ((x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2))

    return [box("ceiling", top, R, -R, R, -D, 0.0), box("floor", -R, -top, -R, R, -D, 0.0),
            box("wall_minus", -top, top, -R, -side, -D, 0.0), box("wall_plus", -top, c, side, R, -D, 0.0),
            box("ward", c, top, t / 2 - w + c, R, -D, 0.0), box("back", -R, R, -R, R, -L, -D)]


def _proximity(modulus: float, friction: float) -> ProximityProperties:
    props = ProximityProperties()
    AddCompliantHydroelasticProperties(resolution_hint=1.0, hydroelastic_modulus=modulus, properties=props)
    props.AddProperty("material", "hunt_crossley_dissipation", 5.0)
    props.AddProperty("material", "relaxation_time", 0.01)
    props.AddProperty("material", "coulomb_friction", CoulombFriction(friction, friction))
    return props


def _box_inertia(density: float, boxes) -> SpatialInertia:
    total = SpatialInertia.Zero()
    for _, size, centre in boxes:
        mass = density * size[0] * size[1] * size[2]
        total += SpatialInertia(mass, centre, UnitInertia.SolidBox(*size).ShiftFromCenterOfMass(-np.asarray(centre)))
    return total


def add_key(plant: MultibodyPlant, blank: KeyBlankConfig, key: KeyConfig, grip_frame) -> KeyModel:
    """The held key, welded to `grip_frame` (the hand's card_grip)."""
    instance = plant.AddModelInstance(KEY_MODEL_NAME)
    bow_box = [("bow", (blank.bow_width, blank.blade_thickness, blank.bow_height), (0.0, 0.0, blank.bow_height / 2))]
    blades = blade_boxes(blank)
    bow = plant.AddRigidBody("key_bow", instance, _box_inertia(blank.density, bow_box))
    blade = plant.AddRigidBody("key_blade", instance, _box_inertia(blank.density, blades))
    plant.AddJoint(WeldJoint("key_grip_weld", grip_frame, bow.body_frame(), X_GripBow(blank)))
    plant.AddJoint(WeldJoint(BLADE_WELD, bow.body_frame(), blade.body_frame(), RigidTransform()))
    props = _proximity(blank.hydroelastic_modulus, blank.friction)
    for body, boxes in ((bow, bow_box), (blade, blades)):
        for name, size, centre in boxes:
            X = RigidTransform(np.asarray(centre, dtype=float))
            plant.RegisterCollisionGeometry(body, X, Box(*size), f"{name}_collision", props)
            plant.RegisterVisualGeometry(body, X, Box(*size), f"{name}_visual", _BRASS)
    # The bitting, drawn only: one dark mark per cut on the top edge, as deep as the cut.
    for i, cut in enumerate(key.bitting):
        depth = max(cut * blank.cut_step, 0.2e-3)
        z = -(blank.first_cut + i * blank.cut_spacing)
        plant.RegisterVisualGeometry(blade, RigidTransform([blank.blade_height / 2 - depth / 2 + 0.05e-3, 0.0, z]),
                                     Box(depth, blank.blade_thickness + 0.1e-3, 1.2e-3), f"cut{i}_visual", _CUT)
    return KeyModel(instance=instance, name=key.name, bow_body="key_bow", blade_body="key_blade",
                    blade_weld=BLADE_WELD, X_BladeKey=RigidTransform([0.0, 0.0, -blank.blade_length]))


def add_lock(plant: MultibodyPlant, config: KeyLockConfig, placement: LockPlacement,
             with_board: bool = False) -> LockModel:
    """One lock at `placement`: the housing (welded; with the fixture board behind it if `with_board`), the plug
    on its revolute joint with the pins' PD actuator. With lock.present False only the visual geometry is added
    (the calibration's mid-air world)."""
    lock, blank = config.lock, config.blank
    X_WK = lock_pose(placement)
    instance = plant.AddModelInstance(placement.name)
    housing = plant.AddRigidBody("lock_housing", instance)
    plant.WeldFrames(plant.world_frame(), housing.body_frame(), X_WK)
    R, S, L = lock.plug_radius, _HOUSING_HALF, lock.plug_length
    housing_boxes = [("housing_top", (S - R, 2 * S, L), ((S + R) / 2, 0.0, -L / 2)),
                     ("housing_bottom", (S - R, 2 * S, L), (-(S + R) / 2, 0.0, -L / 2)),
                     ("housing_minus", (2 * R, S - R, L), (0.0, -(S + R) / 2, -L / 2)),
                     ("housing_plus", (2 * R, S - R, L), (0.0, (S + R) / 2, -L / 2))]
    if with_board:
        housing_boxes.append(("board", (BOARD_SIZE, BOARD_SIZE, BOARD_THICKNESS),
                              (0.0, 0.0, -L - BOARD_THICKNESS / 2)))
    plug_boxes = keyway_boxes(lock, blank)
    plug_mass = lock.density * np.pi * R * R * L
    plug = plant.AddRigidBody("lock_plug", instance, SpatialInertia(
        plug_mass, [0.0, 0.0, -L / 2], UnitInertia.SolidCylinder(R, L, [0.0, 0.0, 1.0]).ShiftFromCenterOfMass(
            [0.0, 0.0, L / 2])))
    joint = plant.AddJoint(RevoluteJoint(PLUG_JOINT, housing.body_frame(), plug.body_frame(), [0.0, 0.0, 1.0]))
    actuator = plant.AddJointActuator("plug_pins", joint, effort_limit=np.inf)
    actuator.set_controller_gains(PdControllerGains(p=lock.hold_stiffness, d=lock.hold_damping))
    props = _proximity(lock.hydroelastic_modulus, lock.friction)
    alpha = 1.0 if lock.present else 0.3
    for body, boxes, colour in ((housing, housing_boxes, _STEEL), (plug, plug_boxes, _BRASS)):
        for name, size, centre in boxes:
            X = RigidTransform(np.asarray(centre, dtype=float))
            shown = BOARD_WOOD if name == "board" else colour
            plant.RegisterVisualGeometry(body, X, Box(*size), f"{name}_visual", np.append(shown[:3], alpha))
            if lock.present:
                plant.RegisterCollisionGeometry(body, X, Box(*size), f"{name}_collision", props)
    # A thin ring on the plug's face, so its turn shows.
    plant.RegisterVisualGeometry(plug, RigidTransform([R * 0.8, 0.0, 0.2e-3]), Cylinder(0.6e-3, 0.4e-3),
                                 "index_mark_visual", np.array([0.8, 0.1, 0.1, 1.0]))
    return LockModel(name=placement.name, instance=instance, housing_body="lock_housing", plug_body="lock_plug",
                     plug_joint=PLUG_JOINT,
                     X_WK=X_WK)


def exclude_collisions(plant: MultibodyPlant, scene_graph, groups) -> None:
    """No contact within each group of model instances (the robot and the key it holds; the lock's parts)."""
    for instances in groups:
        ids = [g for instance in instances for b in plant.GetBodyIndices(instance)
               for g in plant.GetCollisionGeometriesForBody(plant.get_body(b))]
        scene_graph.collision_filter_manager().Apply(CollisionFilterDeclaration().ExcludeWithin(GeometrySet(ids)))


def key_mass(blank: KeyBlankConfig) -> float:
    bow = blank.bow_width * blank.blade_thickness * blank.bow_height
    blade = sum(s[0] * s[1] * s[2] for _, s, _ in blade_boxes(blank))
    return blank.density * (bow + blade)


def make_key_control_plant(config: KeyLockConfig, joint_damping=None) -> MultibodyPlant:
    """The controller's model: arm and hand with the key as one rigid body in the grasp (its 12 g). `joint_damping`
    (N m s/rad, J1..J7; None: none, the controller's own model): the joints' friction, for the expected torque."""
    b = config.blank
    length = b.blade_length + b.bow_height
    centre_z = b.grip_height + b.blade_length / 2 - b.bow_height / 2  # along card_grip z, roughly

    def rigid_key(plant, hand):
        body = plant.AddRigidBody("key_rigid", hand, SpatialInertia(
            key_mass(b), [0.0, 0.0, centre_z], UnitInertia.SolidBox(b.blade_thickness, b.bow_width, length)
            .ShiftFromCenterOfMass([0.0, 0.0, -centre_z])))
        plant.WeldFrames(plant.GetFrameByName(CARD_GRIP_FRAME, hand), body.body_frame())

    return make_arm_model(joint_damping, rigid_key)
