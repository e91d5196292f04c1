"""The package's detector on the key-lock task (issue 13: "calibrated in mid-air on this task's own moves; it
stops an insert that hits the lock's face ...; it stops a turn attempted with a wrong key or with the key not
fully inserted"). BackgroundModel.fit and ConstraintDetector are used as they are, with the scenario's detector
settings (the residual, 7 components, delta = 0.75); the moves are scripted (scripted.run_insert_turn), the
plant and contact real. Calibration: 5000 samples (10 s of mid-air moves, ~2 s of wall time)."""

import pytest

from cardswipe_drake.tasks.key_lock.calibration import calibrate
from cardswipe_drake.tasks.key_lock.config import load_key_lock_scenario, with_held_key
from cardswipe_drake.tasks.key_lock.scripted import InsertTurn, run_insert_turn
from cardswipe_drake.station.build import build_station

SCENARIO = load_key_lock_scenario("scenarios/key-lock.yaml")
FULL = SCENARIO.key_lock.blank.blade_length


@pytest.fixture(scope="module")
def model():
    return calibrate(SCENARIO, samples=5000)


@pytest.fixture(scope="module")
def right_key(model):
    return build_station(with_held_key(SCENARIO, "key_a"), detector=model)


def test_the_right_key_opens_the_lock_unstopped(right_key):
    r = run_insert_turn(right_key, InsertTurn(depth=FULL, turn_deg=90.0))
    assert not r["insert_stopped"] and not r["turn_stopped"] and not r["constrained"]
    assert r["success"] and r["plug_angle_deg"] >= 80.0


def test_an_insert_aimed_at_the_lock_face_is_stopped_before_damage(right_key):
    # 3 mm across the keyway: the blade's tip meets the plug's face.
    r = run_insert_turn(right_key, InsertTurn(depth=FULL, turn_deg=90.0, offset=(0.0, 3e-3)))
    assert r["insert_stopped"] and r["depth_after_insert"] == 0.0
    assert not r["damaged"] and r["max_bend_thin"] < 0.5 * SCENARIO.key_lock.max_blade_bending()


def test_a_key_turned_over_is_stopped_at_the_ward(right_key):
    r = run_insert_turn(right_key, InsertTurn(depth=FULL, turn_deg=0.0, held_turn_deg=180.0))
    assert r["insert_stopped"] and r["depth_after_insert"] < 1e-3 and not r["damaged"]


def test_a_turn_with_the_wrong_key_is_stopped_before_damage(model):
    # Without the detector this turn twists the key past its rating (test_key_lock_physics).
    station = build_station(with_held_key(SCENARIO, "key_b"), detector=model)
    r = run_insert_turn(station, InsertTurn(depth=FULL, turn_deg=90.0))
    assert not r["insert_stopped"] and r["turn_stopped"]
    assert not r["success"] and r["max_plug_angle_deg"] < 1.0
    assert not r["damaged"] and r["max_twist"] < 0.5 * SCENARIO.key_lock.key_damage.max_blade_torsion


def test_a_turn_with_the_key_half_inserted_is_stopped_before_damage(right_key):
    r = run_insert_turn(right_key, InsertTurn(depth=FULL / 2, turn_deg=90.0))
    assert not r["insert_stopped"] and r["turn_stopped"]
    assert not r["success"] and r["max_plug_angle_deg"] < 1.0 and not r["damaged"]
