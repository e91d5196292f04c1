"""The reader oracle's and the damage monitor's "far from the reader" shortcuts (issue 10: cheaper per-step
Python) must never skip a pose that the full geometry would have judged in the slot, in a wall or below the floor.

The real station's plant puts the card where the WAM's joint angles take it: configurations around the card's own
anchors (inside and above the slot) and around the arm's start, with random offsets. For every pose the shortcut
calls far, the full test must agree; and both verdicts must occur, so that the check has something to check.
"""

import numpy as np
import pytest

from cardswipe_drake.scenario import load_scenario
from cardswipe_drake.station.build import build_station
from cardswipe_drake.world.poses import card_pose_in_world, solve_card_pose


@pytest.fixture(scope="module")
def poses_around_the_slot():
    station = build_station(load_scenario())
    plant = station.plant
    context = plant.CreateDefaultContext()
    anchors = station.task.anchors(station, "down")
    seeds = [np.asarray(q) for phase in ("start", "insert", "slide") for q in np.asarray(anchors.phases[phase])]
    # And the card seated in the slot's mid-plane from 1 mm below its top face to 5 mm above it, from one end of
    # the slot past the other: the poses where only part of one body's edge is in the slot (the shortcuts'
    # bounds are tight there).
    depth = station.scenario.reader.depth
    for z in (depth - 1e-3, depth + 5e-3):
        for x in np.linspace(-0.1, 0.1, 21):
            seeds.append(solve_card_pose(station, card_pose_in_world(station, [x, 0.0, z]), seeds[-1]))
    rng = np.random.default_rng(10)
    poses = []
    for seed in seeds:
        for scale in (0.0, 0.01, 0.05, 0.2):
            plant.SetPositions(context, station.wam, seed + scale * rng.standard_normal(7))
            poses.append(plant.get_body_poses_output_port().Eval(context))
    return station, poses


def _origin_distance_to(box, X_RB):
    """Distance from the body origin (X_RB's translation) to {|x| <= hl, |y| <= hg, z <= top} (hg may be inf)."""
    hl, hg, top = box
    x, y, z = X_RB.translation()
    return np.linalg.norm([max(abs(x) - hl, 0.0), max(abs(y) - hg, 0.0), max(z - top, 0.0)])


def test_the_readers_far_test_never_rejects_a_card_in_the_slot(poses_around_the_slot):
    station, poses = poses_around_the_slot
    oracle = station.oracle.system
    X_RW = station.workcell.X_WR.inverse()
    r = oracle._reader  # the ReaderSpec the oracle was built with (slot_length = body_length, ...)
    box = (r.slot_length / 2, r.slot_gap / 2, r.slot_depth)
    verdicts, tight = [], 0
    for body_poses in poses:
        in_slot = oracle._card_in_slot(oracle._body_rows(body_poses))
        far = oracle._body_rows_if_near(body_poses) is None
        assert not (far and in_slot)
        verdicts.append((far, in_slot))
        # Per body: an edge sample in the slot lies within the body's reach of its origin; count the poses where
        # one lies farther than half of it (a bound too small by half would be caught there).
        for (body, xs, y_B, z_B), (_, reach_squared) in zip(oracle._bottom_edges, oracle._edge_reach):
            X_RB = X_RW @ body_poses[body]
            P = X_RB.multiply(np.array([xs, np.full(len(xs), y_B), np.full(len(xs), z_B)]))
            inside = (np.abs(P[0]) <= box[0]) & (np.abs(P[1]) < box[1]) & (P[2] < box[2])
            if inside.any():
                assert _origin_distance_to(box, X_RB) ** 2 <= reach_squared
                tight += _origin_distance_to(box, X_RB) ** 2 > reach_squared / 4
    assert any(far for far, _ in verdicts) and any(in_slot for _, in_slot in verdicts) and tight > 0


def test_the_damage_monitors_far_test_never_skips_a_point_in_the_slot_a_wall_or_the_floor(poses_around_the_slot):
    station, poses = poses_around_the_slot
    monitor = station.damage.system
    X_RW = station.workcell.X_WR.inverse()
    r = station.scenario.reader
    # Where a point can be in the slot, in a wall or below the floor: over the reader's length, below its top.
    box = (r.body_length / 2 - 2e-3, np.inf, r.depth)
    far_count = near_with_contact = tight = 0
    for body_poses in poses:
        inside, _, wall, floor = monitor._edge_inside_and_out(body_poses)
        if monitor._all_far_from_reader(body_poses):
            far_count += 1
            assert (inside, wall, floor) == (False, 0.0, 0.0)
        elif inside or wall > 0.0 or floor > 0.0:
            near_with_contact += 1
        for (body, pts), (_, reach_squared) in zip(monitor._edge_points, monitor._point_reach):
            X_RB = X_RW @ body_poses[body]
            P = X_RB.multiply(pts)
            if ((np.abs(P[0]) <= box[0]) & (P[2] <= box[2])).any():
                assert _origin_distance_to(box, X_RB) ** 2 <= reach_squared
                tight += _origin_distance_to(box, X_RB) ** 2 > reach_squared / 4
    assert far_count > 0 and near_with_contact > 0 and tight > 0
