"""Scenario loading: defaults, files, --set overrides, and clear errors for bad input."""

import pytest

from cardswipe_drake.scenario import ScenarioError, load_scenario, scenario_from_yaml, scenario_to_yaml


def test_default_scenario_is_the_papers_setup():
    s = load_scenario()
    assert s.plant.time_step == 0.002 and s.plant.discrete_contact_approximation == "sap"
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
    ("reader.stop_speed=0.5", ["reader.stop_speed", "< reader.speed_min"]),
    ("reader.start_travel=0.0001", ["reader.reverse_distance", "< reader.start_travel"]),
    ("reader.speed_window=0.001", ["reader.speed_window", ">= time_step"]),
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


def test_every_field_has_its_range_and_every_range_its_field():
    from cardswipe_drake.scenario import Scenario
    from cardswipe_drake.scenario_fields import FIELD_SPECS, TASK_SECTIONS, leaf_fields
    # A task's own section (key_lock) is checked by its task's validator (tests/test_key_lock_config.py).
    assert [key for key, _, _ in leaf_fields(Scenario()) if key.split(".")[0] not in TASK_SECTIONS] == \
        list(FIELD_SPECS)


@pytest.mark.parametrize("override", [
    "reader.yaw_deg=nan", "reader.yaw_deg=.nan", "sap_near_rigid_threshold=nan", "card.hinge_rotor_inertia=.inf",
    "reader.slot_floor_position=[0.8, .nan, 0.6]", "seed=100000000000000000000", "sensing.torque_noise_std=-.inf",
    "anchors.end_offset=.nan", "controller.kd=[1, 1, 1, 1, 1, 1, 1e400]"])
def test_non_finite_or_absurd_values_are_refused_before_drake_sees_them(override):
    key = override.partition("=")[0]
    with pytest.raises(ScenarioError) as error:
        load_scenario(overrides=[override])
    assert key in str(error.value).replace(f"--set {override}", "")


def test_the_built_tree_is_checked_too():
    """The same table guards a Scenario built in Python, which no YAML check saw."""
    from cardswipe_drake.scenario import validate
    s = load_scenario()
    s.card.hinge_rotor_inertia = float("inf")
    with pytest.raises(ScenarioError, match="card.hinge_rotor_inertia"):
        validate(s)


def test_numbers_in_yaml_1_2_notation_are_numbers():
    s = load_scenario(overrides=["reader.gap=1.3e-3", "card.youngs_modulus=3e9"])
    assert (s.reader.gap, s.card.youngs_modulus) == (1.3e-3, 3e9)


def test_a_duplicate_key_is_refused_with_its_line(tmp_path):
    path = tmp_path / "dup.yaml"
    path.write_text("seed: 1\nreader:\n  gap: 0.0013\nseed: 2\n")
    with pytest.raises(ScenarioError, match=r"dup.yaml.*'seed' appears twice.*line 4"):
        load_scenario(path)
    path.write_text("reader:\n  gap: 0.0013\n  gap: 0.0014\n")
    with pytest.raises(ScenarioError, match="'gap' appears twice"):
        load_scenario(path)


@pytest.mark.parametrize("text", ["", "\n\n", "# nothing to change\n", "---\n"])
def test_an_empty_overlay_changes_nothing(tmp_path, text):
    path = tmp_path / "empty.yaml"
    path.write_text(text)
    assert load_scenario(path) == load_scenario()


@pytest.mark.parametrize("text, words", [
    ("- seed: 1\n", "the top level is a list"),
    ("null\n", "the top level is null"),
    ("~\n", "the top level is null"),
    ("42\n", "the top level is a number"),
    ("reader: 1\n", "reader is a section, not a value"),
    ("reader:\n", "reader is a section, not a value (it is null"),
    ("reader:\n  gap: [1, 2]\n", "reader.gap is a list"),
    ("!!python/object/apply:os.system ['true']\n", "not valid YAML"),
])
def test_a_file_of_the_wrong_shape_is_said_in_plain_words(tmp_path, text, words):
    path = tmp_path / "shape.yaml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as error:
        load_scenario(path)
    assert words in str(error.value) and "shape.yaml" in str(error.value)
    assert "<class" not in str(error.value) and "NoneType" not in str(error.value)


def test_a_section_given_a_value_names_its_keys():
    with pytest.raises(ScenarioError) as error:
        load_scenario(overrides=["reader=1"])
    assert "reader is a section" in str(error.value) and "reader.gap" not in str(error.value).split(";")[0]
    assert "gap" in str(error.value) and "--set reader.present=" in str(error.value)


def test_scenario_keys_lists_every_key_with_type_default_unit_and_comment():
    from cardswipe_drake.scenario import scenario_keys
    from cardswipe_drake.scenario_fields import FIELD_SPECS
    rows = {row["key"]: row for row in scenario_keys()}
    assert list(rows) == list(FIELD_SPECS)
    gap = rows["reader.gap"]
    assert (gap["type"], gap["default"], gap["unit"]) == ("float", load_scenario().reader.gap, "m")
    assert "slot width" in gap["comment"] and "> 0" in gap["accepts"]
    assert rows["controller.kp"]["type"] == "list[float]" and len(rows["controller.kp"]["default"]) == 7
    assert "stick-slip" in rows["card.friction"]["comment"]  # a comment on the lines above the field


def test_a_stored_scenario_reloads_through_the_same_checks():
    """scenario_from_yaml (a worker's copy, a run's stored scenario) gives back the scenario, and refuses what
    load_scenario refuses, naming the key."""

    scenario = load_scenario(overrides=["reader.gap=0.0014", "station.sequencer=true"])
    assert scenario_from_yaml(scenario_to_yaml(scenario)) == scenario
    with pytest.raises(ScenarioError, match="reader.gapp"):
        scenario_from_yaml("reader:\n  gapp: 0.001\n")
    with pytest.raises(ScenarioError, match="reader.gap"):
        scenario_from_yaml("reader:\n  gap: 0.0001\n")
