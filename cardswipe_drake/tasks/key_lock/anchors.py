"""Where the key should be, the WAM configuration that puts it there, and the task's anchors (paper §V), by
Drake's InverseKinematics from the lock's pose, as anchors.py places the card's from the reader's.

A key pose is given in the lock frame K by its tip (the origin of Y) and a turn about z_K in the lock's opening
direction; the key is otherwise seated (R_KY = RotZ(turn)). Each phase has four anchors, the corners in cyclic
order of the region learner.sample_candidates samples joint-space destinations from:

  start   the tip key_anchors.start_distance out from the face, over a square +- start_half_width across (y_K)
          and up (x_K) around the keyway's axis; not turned.
  insert  the tip at full depth (the shoulder on the face) plus insert_depth_offset, +- insert_half_width
          across and up: a blade aimed off the keyway by more than its 0.2 mm clearance meets the face.
  turn    fully inserted on the axis, turned turn_low_deg..turn_high_deg, +- turn_depth_half_range along z_K:
          success needs 80 deg, so part of the region turns too little.

The insert and the turn move along a tool path (STRAIGHT_PHASES, straight_tip_path): the insert carries the tip
along a straight line, since a blade enters a keyway in a line; the turn rotates the key about its own axis
with the tip held, since a turn in joint space between the two end poses swings the blade's axis off the
plug's (measured: the tip came 0.7 mm out of the keyway and the blade's root carried 6.6 N m of bending, four
times its yield, on a 90 deg turn of the right key).
"""

from __future__ import annotations

import dataclasses as dc
from typing import Dict

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.trajectories import PiecewisePolynomial

from cardswipe_drake.scenario import Scenario
from cardswipe_drake.tasks.key_lock.config import KeyLockConfig
from cardswipe_drake.tasks.key_lock.models import KeyModel, LockModel
from cardswipe_drake.world.min_jerk import min_jerk
from cardswipe_drake.world.poses import MAX_WAYPOINT_STEP, IkError, solve_frame_pose
from cardswipe_drake.world.robot import WAM_HOME

PHASES = ("start", "insert", "turn")
STRAIGHT_PHASES = frozenset({"insert", "turn"})
# The IK's cost on the distance from its seed, per joint: J7 a hundred times cheaper, so that a turn of the key
# about its own axis (the hand's approach axis, J7's) is a turn of the wrist, as the issue's "rotate the wrist
# about the blade's axis" says. With equal weights the IK shared a 90 deg turn among J1, J3, J5 and J7, and the
# arm's tracking error in that sweep pressed the blade on the keyway's walls: J2 residual spikes of 0.9 N m,
# past the detector's threshold, on the right key's turn (measured with benchmarks/bench_key_lock.py's cases).
IK_JOINT_WEIGHTS = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.01])
START_OUT = 0.15  # m: the start configuration's tip, out from the face on the keyway's axis


@dc.dataclass
class KeyLockView:
    """What this module's helpers (and scripted, calibration) read off a station: the plant, the arm, the key, the
    trial's lock, the key_lock section (`task`) and the scenario."""

    plant: object
    wam: object
    key: KeyModel
    lock: LockModel
    task: KeyLockConfig
    scenario: Scenario


def view(station) -> KeyLockView:
    """The view of a key-lock station.build.Station or StationParts."""
    models = station.models
    return KeyLockView(plant=station.plant, wam=station.wam, key=models.key, lock=models.lock, task=models.config,
                       scenario=station.scenario)


@dc.dataclass
class KeyAnchors:
    """phases: phase -> (4, 7) WAM joint angles (rad), corners in cyclic order. targets: phase -> (4, 4) rows
    [tip x_K, y_K, z_K (m), turn (rad)]."""

    phases: Dict[str, np.ndarray]
    targets: Dict[str, np.ndarray]


def key_pose_in_world(station, p_K_tip, turn: float = 0.0) -> RigidTransform:
    """X_WY for the key's tip at p_K_tip (in K), turned by `turn` rad in the lock's opening direction."""
    R_KY = RotationMatrix.MakeZRotation(station.task.lock.open_direction * turn)
    return station.lock.X_WK @ RigidTransform(R_KY, np.asarray(p_K_tip, dtype=float))


def solve_key_pose(station, X_WY: RigidTransform, q_seed, position_tolerance=1e-5,
                   orientation_tolerance=1e-4, max_step=None) -> np.ndarray:
    """The WAM joint angles that put the key frame at X_WY, the closest solution to q_seed (within `max_step` rad
    of it in every joint, if given: poses.solve_frame_pose); the plug at 0."""
    plant = station.plant
    blade = plant.GetBodyByName(station.key.blade_body, station.key.instance).body_frame()
    return solve_frame_pose(station, blade, X_WY @ station.key.X_BladeKey.inverse(), q_seed, "the key's blade",
                            joint_weights=IK_JOINT_WEIGHTS, position_tolerance=position_tolerance,
                            orientation_tolerance=orientation_tolerance, max_step=max_step)


def key_tip_in_lock(station, q) -> np.ndarray:
    """[tip in K (3, m), turn (rad, in the opening direction)] for WAM angles q, plug at 0, by forward kinematics."""
    plant = station.plant
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, station.wam, np.asarray(q, dtype=float))
    X_WB = plant.GetBodyByName(station.key.blade_body, station.key.instance).body_frame().CalcPoseInWorld(context)
    X_KY = station.lock.X_WK.InvertAndCompose(X_WB @ station.key.X_BladeKey)
    R = X_KY.rotation().matrix()
    turn = station.task.lock.open_direction * np.arctan2(R[1, 0], R[0, 0])
    return np.append(X_KY.translation(), turn)


def _square(centre, half_a, half_b, turn=0.0):
    """Four corners in cyclic order over (x_K, y_K) around `centre`: rows [x, y, z, turn]."""
    cx, cy, cz = centre
    return np.array([[cx + a * half_a, cy + b * half_b, cz, turn] for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))])


def anchor_targets(task) -> Dict[str, np.ndarray]:
    a, L = task.key_anchors, task.blank.blade_length
    full = -(L + a.insert_depth_offset)
    low, high = np.radians(a.turn_low_deg), np.radians(a.turn_high_deg)
    d = a.turn_depth_half_range
    turn = np.array([[0.0, 0.0, -L - d, low], [0.0, 0.0, -L - d, high], [0.0, 0.0, -L + d, high],
                     [0.0, 0.0, -L + d, low]])
    return {"start": _square((0.0, 0.0, a.start_distance), a.start_half_width, a.start_half_width),
            "insert": _square((0.0, 0.0, full), a.insert_half_width, a.insert_half_width),
            "turn": turn}


def compute_key_anchors(station, q_seed=None) -> KeyAnchors:
    """The twelve anchors, solved start -> insert -> turn, each corner seeded from the previous solution so all
    lie on one IK branch. Raises poses.IkError naming the corner."""
    targets = anchor_targets(station.task)
    q = np.array(WAM_HOME if q_seed is None else q_seed, dtype=float)
    phases = {}
    for phase in PHASES:
        corners = []
        if phase == "turn":
            q = phases["insert"].mean(axis=0)
        for i, row in enumerate(targets[phase]):
            try:
                q = solve_key_pose(station, key_pose_in_world(station, row[:3], row[3]), q)
            except IkError as e:
                raise IkError(f"key-lock anchor {phase}[{i}] at tip {np.round(1e3 * row[:3], 1)} mm, turn "
                              f"{np.degrees(row[3]):.0f} deg: {e}") from None
            corners.append(q)
        phases[phase] = np.array(corners)
    return KeyAnchors(phases=phases, targets=targets)


def straight_tip_path(station, q_from, q_to, duration: float, waypoints: int = 13) -> PiecewisePolynomial:
    """A move from q_from toward q_to that carries the key's tip along the straight line between their tip
    points (in K) while turning it uniformly from q_from's turn to q_to's about the keyway's axis, with
    minimum-jerk timing, time 0..duration (as poses.straight_edge_path moves the card). Each waypoint is solved
    within poses.MAX_WAYPOINT_STEP of the previous one, the card's bound (issue 9): a waypoint on the WAM's other
    IK branch would have the spline whip the key between them, so it is an IkError instead."""
    a, b = key_tip_in_lock(station, q_from), key_tip_in_lock(station, q_to)
    # The turns are read modulo a full turn: take the shorter way (a key held turned over reads +-180 deg).
    b[3] = a[3] + (b[3] - a[3] + np.pi) % (2 * np.pi) - np.pi
    q = np.asarray(q_from, dtype=float)
    times, samples = [], []
    for s in np.linspace(0.0, 1.0, waypoints):
        f = min_jerk(s)[0]
        p = (1 - f) * a + f * b
        q = solve_key_pose(station, key_pose_in_world(station, p[:3], p[3]), q, max_step=MAX_WAYPOINT_STEP)
        times.append(duration * s)
        samples.append(q)
    zero = np.zeros(len(q))
    return PiecewisePolynomial.CubicWithContinuousSecondDerivatives(np.array(times), np.array(samples).T, zero, zero)


def start_configuration(station, anchors) -> np.ndarray:
    """Where the task's sequences and its calibration start: the tip START_OUT out from the face on the keyway's
    axis, the key not turned (station: a KeyLockView; anchors: its KeyAnchors or tasks.base.Anchors)."""
    return solve_key_pose(station, key_pose_in_world(station, [0.0, 0.0, START_OUT]), anchors.phases["start"][0])
