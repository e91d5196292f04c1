"""The card reader and the fixture board it is mounted on, built from the scenario.

Reader frame R (README, Geometry): origin at the centre of the slot floor, x_R up the slot (the slot is
vertical, as in the paper's Fig. 2c), y_R across the gap, z_R out of the slot toward the robot. The body is a
90 x 26 x 27 mm block with a through slot open at both ends and at the top face; the reading head sits in one
slot wall at the stripe's height. All reader geometry is rigid hydroelastic, so the compliant card makes
hydroelastic contact with it; the arm's primitives fall back to point contact.
"""

import dataclasses as dc

import numpy as np
from pydrake.geometry import (AddCompliantHydroelasticProperties, AddRigidHydroelasticProperties, Box,
                              ProximityProperties)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex

from cardswipe_drake.scenario import ReaderConfig

READER_MODEL_NAME = "card_reader"
FIXTURE_MODEL_NAME = "fixture"
_BODY_GREY = np.array([0.25, 0.25, 0.28, 1.0])
_HEAD_GOLD = np.array([0.85, 0.65, 0.15, 1.0])
# The board the fixture is mounted on (the key-lock task's locks sit on the same board).
BOARD_WOOD = np.array([0.72, 0.58, 0.40, 1.0])
BOARD_THICKNESS = 0.018  # m
BOARD_SIZE = 0.40  # m


@dc.dataclass(frozen=True)
class Workcell:
    reader: ModelInstanceIndex
    fixture: ModelInstanceIndex
    X_WR: RigidTransform  # the reader frame in the world
    X_WH: RigidTransform  # the reading head frame (y_H from the wall into the gap)


def reader_pose(config: ReaderConfig) -> RigidTransform:
    """X_WR: x_R = world up, z_R = toward the robot (world -x, turned by the fixture's yaw)."""
    R_WR0 = RotationMatrix(np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]))
    R = RotationMatrix.MakeZRotation(np.radians(config.yaw_deg)) @ R_WR0
    return RigidTransform(R, config.slot_floor_position)


def head_position_in_reader(head_wall: int, gap: float, head_height: float) -> np.ndarray:
    """p_RH: the head's centre, on the surface of the wall at y_R = head_wall * gap / 2, head_height above the
    slot floor. The one definition: the workcell draws the head there and the reader oracle reads from there."""
    return np.array([0.0, head_wall * gap / 2, head_height])


def in_slot(x, y, z, half_length: float, half_gap: float, depth: float):
    """Whether points at reader-frame coordinates (x, y, z) [m] lie in the slot: within `half_length` of its
    middle along it, closer than `half_gap` to its mid-plane, below the top face (`depth` above the floor). The
    one "in the slot" test of the package: the reader asks it of the card's bottom edge with the slot's own
    half-gap, the damage monitor with a card's thickness of slack. Takes floats (the reader's per-sample loop)
    or numpy arrays (the monitor's all-points pass) alike."""
    return (abs(x) <= half_length) & (abs(y) < half_gap) & (z < depth)


def head_pose_in_reader(config: ReaderConfig) -> RigidTransform:
    """X_RH: on the head wall's surface, y_H pointing into the gap (toward the card): y_H = -head_wall * y_R."""
    # For the wall at -gap/2 the gap lies toward +y_R; keep x_H = x_R, so flip y and z together otherwise.
    R = RotationMatrix() if config.head_wall < 0 else RotationMatrix.MakeXRotation(np.pi)
    return RigidTransform(R, head_position_in_reader(config.head_wall, config.gap, config.head_height))


def add_workcell(plant: MultibodyPlant, config: ReaderConfig) -> Workcell:
    """Adds the reader (welded to the world) and its fixture board. With config.present False only the
    visual geometry is added (the paper's calibration: the reader moved away, Fig. 3a)."""
    X_WR = reader_pose(config)
    reader = plant.AddModelInstance(READER_MODEL_NAME)
    body = plant.AddRigidBody("reader_body", reader)
    plant.WeldFrames(plant.world_frame(), body.body_frame(), X_WR)
    for name, size, centre in _reader_boxes(config):
        _add_box(plant, body, name, size, centre, _BODY_GREY, config)
    head_size = (3.0e-3, 0.2e-3, 2 * config.head_window)
    X_RH = head_pose_in_reader(config)
    head_centre = X_RH.translation() + np.array([0.0, config.head_wall * head_size[1] / 2, 0.0])
    plant.RegisterVisualGeometry(body, RigidTransform(head_centre), Box(*head_size), "reading_head", _HEAD_GOLD)

    fixture = plant.AddModelInstance(FIXTURE_MODEL_NAME)
    board = plant.AddRigidBody("board", fixture)
    plant.WeldFrames(plant.world_frame(), board.body_frame(), X_WR)
    z_board = config.depth - config.body_height - BOARD_THICKNESS / 2
    _add_box(plant, board, "board", (BOARD_SIZE, BOARD_SIZE, BOARD_THICKNESS), (0.0, 0.0, z_board), BOARD_WOOD,
             config)
    return Workcell(reader=reader, fixture=fixture, X_WR=X_WR, X_WH=X_WR @ X_RH)


def _reader_boxes(config: ReaderConfig):
    """(name, size, centre in R) of the reader's solid parts: the base below the slot floor and two walls."""
    L, W, g, d = config.body_length, config.body_width, config.gap, config.depth
    base_h = config.body_height - d
    wall_w = (W - g) / 2
    return [
        ("base", (L, W, base_h), (0.0, 0.0, -base_h / 2)),
        ("wall_minus", (L, wall_w, d), (0.0, -(g / 2 + wall_w / 2), d / 2)),
        ("wall_plus", (L, wall_w, d), (0.0, g / 2 + wall_w / 2, d / 2)),
    ]


def _add_box(plant, body, name, size, centre, colour, config: ReaderConfig):
    X = RigidTransform(np.asarray(centre, dtype=float))
    plant.RegisterVisualGeometry(body, X, Box(*size), f"{name}_visual",
                                 colour if config.present else np.append(colour[:3], 0.25))
    if config.present:
        props = ProximityProperties()
        if _point_contact_only(name, config):
            pass  # no hydroelastic representation: the card's contact with this part falls back to point contact
        elif config.hydroelastic_modulus > 0:
            AddCompliantHydroelasticProperties(resolution_hint=1.0, hydroelastic_modulus=config.hydroelastic_modulus,
                                               properties=props)
            props.AddProperty("material", "hunt_crossley_dissipation", 5.0)
            props.AddProperty("material", "relaxation_time", 0.01)
        else:
            AddRigidHydroelasticProperties(properties=props)
        props.AddProperty("material", "coulomb_friction", CoulombFriction(config.friction, config.friction))
        plant.RegisterCollisionGeometry(body, X, Box(*size), f"{name}_collision", props)


def _point_contact_only(name: str, config: ReaderConfig) -> bool:
    """reader.point_contact: the parts left without hydroelastic properties. "away_from_head" keeps the head's
    wall (the one a read rubs) hydroelastic and gives the floor's base, the other wall and the board point
    contact."""
    if config.point_contact == "none":
        return False
    head_side = "wall_plus" if config.head_wall > 0 else "wall_minus"
    return name != head_side
