"""The key-lock world on the real MultibodyPlant (issue 13, Tests): the plug turns with the right key fully
inserted and not with the wrong key or a half-inserted one; the keyway admits only the right orientation.
Moves are scripted (scripted.run_insert_turn, a stand-in for the learner); the plant, hydroelastic contact,
controller, oracle and damage monitor are the real ones. Each attempt is about 2.4 s simulated."""

import pytest

from cardswipe_drake.tasks.key_lock.config import load_key_lock_scenario, with_held_key
from cardswipe_drake.tasks.key_lock.scripted import InsertTurn, run_insert_turn
from cardswipe_drake.station.build import build_station

SCENARIO = load_key_lock_scenario("scenarios/key-lock.yaml")
FULL = SCENARIO.key_lock.blank.blade_length  # the shoulder on the face


@pytest.fixture(scope="module")
def right_key_station():
    assert SCENARIO.key_lock.fits("key_a")
    return build_station(with_held_key(SCENARIO, "key_a"))


@pytest.fixture(scope="module")
def wrong_key_station():
    assert not SCENARIO.key_lock.fits("key_b")  # key_b differs from the pinning in its last cut only
    return build_station(with_held_key(SCENARIO, "key_b"))


def test_the_right_key_fully_inserted_turns_the_plug_and_opens_the_lock(right_key_station):
    r = run_insert_turn(right_key_station, InsertTurn(depth=FULL, turn_deg=90.0))
    assert r["depth_after_insert"] > FULL - 0.3e-3  # the shoulder reached the face
    assert r["released"] and r["success"] and r["reason"] == "open"
    assert r["plug_angle_deg"] >= 80.0  # the threshold, on the plant's joint
    assert abs(r["key_roll_deg"]) < SCENARIO.key_lock.lock.jam_roll_deg  # turning with the plug, not jammed
    assert not r["damaged"], r["damage_reason"]
    # Released, the plug turns freely: the blade's root carries under a tenth of the key's 2.5 N m rating
    # (the residual of the released PD is an added inertia, not a drag).
    assert r["max_twist"] < 0.25


def test_a_wrong_key_fully_inserted_does_not_turn_the_plug(wrong_key_station):
    r = run_insert_turn(wrong_key_station, InsertTurn(depth=FULL, turn_deg=90.0))
    assert r["depth_after_insert"] > FULL - 0.3e-3  # same blank, same keyway: it goes in all the way
    assert not r["released"] and not r["success"]
    # The pins hold: the plug gives only as its hold's stiffness lets the forcing arm push it (150 N m/rad: the
    # forced wrist and the arm behind it load it with up to ~9 N m, 3.6 deg), against >= 80 deg when it opens.
    assert r["max_plug_angle_deg"] < 5.0
    # Forcing it is the analogue of the bent card: the WAM's wrist out-torques the key's rating.
    assert r["damaged"] and r["damage_reason"] in ("key_twisted", "key_bent", "plug_forced")


def test_a_half_inserted_right_key_does_not_turn_the_plug(right_key_station):
    r = run_insert_turn(right_key_station, InsertTurn(depth=FULL / 2, turn_deg=90.0))
    assert FULL / 2 - 1e-3 < r["depth_after_insert"] < FULL - 1e-3
    assert not r["released"] and not r["success"]
    assert r["max_plug_angle_deg"] < 5.0


def test_the_keyway_admits_only_the_right_orientation(right_key_station):
    upright = run_insert_turn(right_key_station, InsertTurn(depth=FULL, turn_deg=0.0))
    assert upright["depth_after_insert"] > FULL - 0.3e-3 and upright["released"]
    # Turned over (180 deg about the blade's axis) the blade's full-thickness half meets the ward at the face.
    over = run_insert_turn(right_key_station, InsertTurn(depth=FULL, turn_deg=0.0, held_turn_deg=180.0))
    assert over["depth_after_insert"] < 2e-3 and not over["released"]
    # On its side (90 deg) the 8 mm blade does not fit the 2.4 mm slot (pushed on, it slides off the face).
    side = run_insert_turn(right_key_station, InsertTurn(depth=FULL, turn_deg=0.0, held_turn_deg=90.0))
    assert side["depth_after_insert"] < 2e-3 and not side["released"]


def test_each_lock_opens_with_its_own_key_only():
    # lock_2, 6 cm beside lock_1, is pinned for key_c; the anchors and the oracle follow the trial's lock.
    assert SCENARIO.key_lock.fits("key_c", "lock_2") and not SCENARIO.key_lock.fits("key_a", "lock_2")
    own = run_insert_turn(build_station(with_held_key(SCENARIO, "key_c", "lock_2")),
                          InsertTurn(depth=FULL, turn_deg=90.0))
    assert own["success"] and own["plug_angle_deg"] >= 80.0 and not own["damaged"]
    other = run_insert_turn(build_station(with_held_key(SCENARIO, "key_a", "lock_2")),
                            InsertTurn(depth=FULL, turn_deg=0.0))
    assert other["depth_after_insert"] > FULL - 0.3e-3 and not other["released"]


def test_the_same_attempt_gives_the_same_outcome(right_key_station):
    # Same station, same seed (the torque noise's): the same physics, to the last bit.
    request = InsertTurn(depth=FULL, turn_deg=85.0)
    a, b = (run_insert_turn(right_key_station, request, seed=3) for _ in range(2))
    a.pop("wall_time"), b.pop("wall_time")
    assert a == b
