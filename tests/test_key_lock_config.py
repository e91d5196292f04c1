"""The key-lock task's scenario tree, and the oracle's and damage monitor's decision rules (pure Python, fast)."""

import dataclasses as dc
import math

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.math import RigidTransform, RotationMatrix

from cardswipe_drake.scenario import ScenarioError
from cardswipe_drake.tasks.key_lock import oracle
from cardswipe_drake.tasks.key_lock.config import (KeyLockConfig, KeyLockConfigError, load_key_lock_scenario,
                                                   mid_air, validate)
from cardswipe_drake.tasks.key_lock.damage import KEY_BENT, KEY_TWISTED, PLUG_FORCED, damage_reason


def test_the_scenario_file_loads_into_the_scenario_and_its_key_lock_section(tmp_path):
    s = load_key_lock_scenario("scenarios/key-lock.yaml")
    assert s.time_step == 0.002 and s.task == "key-lock"
    assert [k.name for k in s.key_lock.keys] == ["key_a", "key_b", "key_c"]
    # Exactly one of the three keys fits each lock: its bitting is the lock's pinning.
    assert [s.key_lock.fits(k.name, "lock_1") for k in s.key_lock.keys] == [True, False, False]
    assert [s.key_lock.fits(k.name, "lock_2") for k in s.key_lock.keys] == [False, False, True]
    # A Scenario key and a task key in one file each reach their tree.
    f = tmp_path / "s.yaml"
    f.write_text("seed: 7\nlock: {keyway_clearance: 0.00015}\nheld_key: key_c\n")
    s = load_key_lock_scenario(f)
    assert (s.seed, s.key_lock.lock.keyway_clearance, s.key_lock.held_key) == (7, 0.00015, "key_c")


@pytest.mark.parametrize("text, field", [
    ("locks: [{name: a, pinning: [3, 5, 2, 6, 12]}]\ntarget_lock: a", "locks[a].pinning"),
    ("locks: [{name: a}, {name: b, face_position: [0.78, 0.01, 0.6]}]\ntarget_lock: a", "locks[b].face_position"),
    ("target_lock: lock_9", "target_lock"),
    ("keys: [{name: k, bitting: [1, 2]}]\nheld_key: k", "keys[k].bitting"),
    ("held_key: key_z", "held_key"),
    ("lock: {ward_depth: 0.0009}", "lock.ward_depth"),
    ("blank: {blade_length: 0.029}", "blank.blade_length"),
    ("lock: {open_direction: 0}", "lock.open_direction"),
    ("key_anchors: {turn_low_deg: 120.0}", "key_anchors.turn_low_deg"),
    ("lockk: {present: true}", "lockk"),
    ("lock: 5", "lock"),
    ("seed: 1\nseed: 2", "seed"),
    ("lock: {hold_stiffness: .nan}", "lock.hold_stiffness"),
    ("keys: [{name: k, bitting: [1.5, 2, 3, 4, 5]}]\nheld_key: k", "1.5"),
])
def test_bad_input_names_the_field(tmp_path, text, field):
    f = tmp_path / "bad.yaml"
    f.write_text(text + "\n")
    with pytest.raises((KeyLockConfigError, ScenarioError)) as e:
        load_key_lock_scenario(f)
    assert field in str(e.value)


def test_a_bad_scenario_key_goes_through_the_package_checks(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text("time_step: -1\n")
    with pytest.raises(ScenarioError, match="time_step"):
        load_key_lock_scenario(f)


def test_task_overrides_and_mid_air():
    s = load_key_lock_scenario(task_overrides=["target_lock=lock_2"])
    assert s.key_lock.fits("key_c") and not s.key_lock.fits("key_a")
    with pytest.raises(KeyLockConfigError, match="lock.nope"):
        load_key_lock_scenario(task_overrides=["lock.nope=1"])
    assert mid_air(s).key_lock.lock.present is False and s.key_lock.lock.present is True


def test_blade_bending_limit_is_the_brass_blades_first_yield():
    c = validate(KeyLockConfig())
    # sigma_y h t^2 / 6 with 310 MPa, 8 mm, 2 mm: 1.653 N m.
    assert c.max_blade_bending() == pytest.approx(310e6 * 8e-3 * 2e-3 ** 2 / 6)


def _X(x=0.0, y=0.0, depth=0.0, roll_deg=0.0):
    return RigidTransform(RotationMatrix.MakeZRotation(math.radians(roll_deg)), [x, y, -depth])


def test_key_in_plug_depth_section_and_roll():
    c = KeyLockConfig()
    depth, in_keyway, fully, roll = oracle.key_in_plug(_X(depth=0.028, roll_deg=3.0), c)
    assert depth == pytest.approx(0.028) and in_keyway and fully and math.degrees(roll) == pytest.approx(3.0)
    assert not oracle.key_in_plug(_X(depth=0.0274), c)[2]  # 0.6 mm short of the shoulder: not fully in
    assert not oracle.key_in_plug(_X(y=3e-3, depth=0.028), c)[1]  # 3 mm across, off the keyway: not in it
    assert not oracle.key_in_plug(_X(x=5e-3, depth=0.028), c)[1]  # 5 mm up: above the keyway
    assert not oracle.key_in_plug(_X(depth=-0.001), c)[1]  # in front of the face


def test_the_pins_release_only_the_right_key_fully_in_at_the_locked_angle():
    c = KeyLockConfig()
    two_deg = math.radians(c.lock.release_angle_deg)
    assert oracle.next_released(False, fully=True, right_key=True, plug_angle=0.0, config=c)
    assert not oracle.next_released(False, fully=True, right_key=False, plug_angle=0.0, config=c)
    assert not oracle.next_released(False, fully=False, right_key=True, plug_angle=0.0, config=c)
    assert not oracle.next_released(False, fully=True, right_key=True, plug_angle=1.5 * two_deg, config=c)
    # Released, it stays released while turned, even if the key slips short of full depth there;
    # back at the locked angle with the key not fully in, it locks again.
    assert oracle.next_released(True, fully=False, right_key=True, plug_angle=math.radians(45), config=c)
    assert not oracle.next_released(True, fully=False, right_key=True, plug_angle=0.0, config=c)


def test_the_verdict_names_the_first_thing_missing():
    c = KeyLockConfig()
    r80 = math.radians(80.5)
    assert oracle.verdict(True, True, True, True, r80, 0.0, c) == oracle.OPEN
    assert oracle.verdict(True, True, True, True, math.radians(79), 0.0, c) == oracle.NOT_TURNED
    assert oracle.verdict(True, True, True, True, r80, math.radians(12), c) == oracle.JAMMED
    assert oracle.verdict(False, True, True, False, 0.0, 0.0, c) == oracle.WRONG_KEY
    assert oracle.verdict(False, True, False, True, 0.0, 0.0, c) == oracle.NOT_INSERTED
    assert oracle.verdict(False, False, False, True, 0.0, 0.0, c) == oracle.MISSED_KEYWAY


def test_damage_limits():
    c = KeyLockConfig()
    assert damage_reason(0.1, 0.1, 0.1, 0.1, c) == ""
    assert damage_reason(2.6, 0.0, 0.0, 0.0, c) == KEY_TWISTED
    assert damage_reason(0.0, 1.7, 0.0, 0.0, c) == KEY_BENT
    assert damage_reason(0.0, 0.0, 6.0, 0.0, c) == ""  # the stiff direction yields at 6.6 N m
    assert damage_reason(0.0, 0.0, 7.0, 0.0, c) == KEY_BENT
    assert damage_reason(0.0, 0.0, 0.0, 2.6, c) == PLUG_FORCED
    assert np.isfinite(c.max_blade_bending())


_FLOAT_FIELDS = [(section, f.name) for section in ("lock", "blank", "key_damage", "key_anchors", "key_moves")
                 for f in dc.fields(getattr(KeyLockConfig(), section)) if isinstance(f.default, float)]
_HOSTILE = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6), st.text(max_size=8),
                     st.booleans(), st.none(), st.lists(st.floats(), max_size=3))


@settings(max_examples=60, deadline=None)
@given(field=st.sampled_from(_FLOAT_FIELDS), value=_HOSTILE)
def test_hostile_values_are_refused_with_the_field_or_accepted(tmp_path_factory, field, value):
    section, name = field
    f = tmp_path_factory.mktemp("hostile") / "s.yaml"
    f.write_text(yaml.safe_dump({section: {name: value}}))
    try:
        s = load_key_lock_scenario(f)
    except (KeyLockConfigError, ScenarioError) as e:
        assert name in str(e) or section in str(e) or "expected" in str(e)
        return
    loaded = getattr(getattr(s.key_lock, section), name)
    assert isinstance(loaded, float) and math.isfinite(loaded)
