"""Scenario loading: defaults, files, --set overrides, and clear errors for bad input."""

import pytest

from cardswipe_drake.scenario import ScenarioError, load_scenario, scenario_to_yaml


def test_default_scenario_is_the_papers_setup():
    s = load_scenario()
    assert s.time_step == 0.002 and s.discrete_contact_approximation == "sap"
    assert s.card.length == pytest.approx(85.60e-3) and s.card.thickness == pytest.approx(0.76e-3)
    assert s.reader.gap > s.card.thickness and s.reader.present


def test_file_then_overrides_layer_on_the_defaults(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("reader:\n  gap: 0.0015\nseed: 7\n")
    s = load_scenario(path, ["reader.depth=0.02", "card.held_flipped=true"])
    assert (s.reader.gap, s.seed, s.reader.depth, s.card.held_flipped) == (0.0015, 7, 0.02, True)
    assert s.card.friction == load_scenario().card.friction  # untouched keys keep their defaults


def test_round_trip_through_yaml(tmp_path):
    s = load_scenario(overrides=["reader.gap=0.0014"])
    path = tmp_path / "dump.yaml"
    path.write_text(scenario_to_yaml(s))
    assert load_scenario(path) == s


@pytest.mark.parametrize("override, words", [
    ("reader.gapp=1", ["reader.gapp", "gap"]),
    ("reader.gap=abc", ["reader.gap", "number"]),
    ("reader.gap=-0.001", ["reader.gap", "> 0"]),
    ("reader.gap=0.0005", ["reader.gap", "wider than the card"]),
    ("seed=1.5", ["seed", "int"]),
    ("controller.kp=[1, 2]", ["controller.kp", "7"]),
    ("reader.head_wall=0", ["reader.head_wall", "-1 or +1"]),
    ("time_step=0.5", ["time_step"]),
    ("no_equals_sign", ["key=value"]),
])
def test_bad_overrides_name_the_field(override, words):
    with pytest.raises(ScenarioError) as error:
        load_scenario(overrides=[override])
    for word in words:
        assert word in str(error.value), str(error.value)


def test_bad_file_names_the_file_and_the_key(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("reader:\n  slot_gap: 0.002\n")
    with pytest.raises(ScenarioError, match=r"bad.yaml.*slot_gap"):
        load_scenario(path)
    with pytest.raises(ScenarioError, match="no such file"):
        load_scenario(tmp_path / "missing.yaml")
    path.write_text("reader: [1, 2\n")
    with pytest.raises(ScenarioError, match="bad.yaml"):
        load_scenario(path)
