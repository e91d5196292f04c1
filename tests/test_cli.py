"""The cardswipe command line: a thin layer, so these check its contract (keys, exit codes, files)."""

import json
import subprocess
import sys

import pytest

SIMULATE_KEYS = {"sim_time_s", "wall_time_s", "realtime_factor", "time_step_s", "contact_model",
                 "hydroelastic_contact_steps", "peak_contact_force_n", "max_bend_deg", "card_left_gap"}
SWIPE_KEYS = {"read", "message", "reason", "pass_speed_m_s", "constrained", "damaged", "max_bend_deg"}


def cardswipe(*args, check=True):
    return subprocess.run([sys.executable, "-m", "cardswipe_drake.cli", *args], capture_output=True, text=True,
                          check=check)


def test_simulate_json_has_the_stable_keys():
    out = json.loads(cardswipe("simulate", "--motion", "free-swipe", "--json").stdout)
    assert SIMULATE_KEYS <= out.keys()
    assert out["time_step_s"] == 0.002 and out["hydroelastic_contact_steps"] == 0
    assert set(out["max_bend_deg"]) == {"height", "length"}


def test_swipe_with_no_arguments_reads():
    out = json.loads(cardswipe("swipe", "--json").stdout)
    assert SWIPE_KEYS <= out.keys()
    assert out["read"] is True and out["reason"] is None and out["message"].startswith(";")


@pytest.mark.parametrize("args, words", [
    (["simulate", "--set", "reader.gap=0.0001"], ["reader.gap", "wider than the card"]),
    (["simulate", "--set", "reader.gapp=1"], ["reader.gapp"]),
    (["swipe", "--speed", "-1"], ["speed"]),
    (["swipe", "--detector", "missing.npz"], ["missing.npz"]),
])
def test_bad_input_exits_2_with_a_message_naming_the_field(args, words):
    result = cardswipe(*args, check=False)
    assert result.returncode == 2, result.stderr
    for word in words:
        assert word in result.stderr
    assert "Traceback" not in result.stderr


def test_diagram_draws_the_wired_systems(tmp_path):
    out = tmp_path / "diagram.svg"
    cardswipe("diagram", "--out", str(out))
    svg = out.read_text()
    for system in ("wam_controller", "move_source", "card_reader", "damage_monitor", "expected_torque"):
        assert system in svg
