"""The scenario's `plant:` section is Drake's own MultibodyPlantConfig; the old top-level keys still load."""

import subprocess
import sys

import pytest
from pydrake.multibody.plant import DiscreteContactApproximation, MultibodyPlantConfig

from cardswipe_drake.scenario import LEGACY_PLANT_KEYS, ScenarioError, load_scenario, scenario_to_yaml, with_station
from cardswipe_drake.station.build import build_station


def test_plant_section_is_drakes_config_with_the_papers_plant():
    plant = load_scenario().plant
    assert isinstance(plant, MultibodyPlantConfig)
    assert (plant.time_step, plant.discrete_contact_approximation, plant.contact_model) == (
        0.002, "sap", "hydroelastic_with_fallback")
    assert "plant:\n" in scenario_to_yaml(load_scenario())
    assert not any(f"\n{key}:" in "\n" + scenario_to_yaml(load_scenario()) for key in LEGACY_PLANT_KEYS)


def test_old_top_level_keys_load_into_the_plant_section(tmp_path):
    old = tmp_path / "old.yaml"
    old.write_text("time_step: 0.001\ncontact_model: point\nsap_near_rigid_threshold: 1e-1\nseed: 3\n")
    new = tmp_path / "new.yaml"
    new.write_text("plant:\n  time_step: 0.001\n  contact_model: point\n  sap_near_rigid_threshold: 0.1\nseed: 3\n")
    loaded = load_scenario(old)
    assert loaded == load_scenario(new)
    assert (loaded.plant.time_step, loaded.plant.contact_model, loaded.plant.sap_near_rigid_threshold) == (
        0.001, "point", 0.1)
    assert loaded.plant.discrete_contact_approximation == "sap"  # untouched: the default file's
    assert load_scenario(overrides=["discrete_contact_approximation=lagged"]).plant.discrete_contact_approximation \
        == "lagged"


def test_a_key_given_both_ways_names_the_new_key(tmp_path):
    both = tmp_path / "both.yaml"
    both.write_text("time_step: 0.002\nplant:\n  time_step: 0.001\n")
    with pytest.raises(ScenarioError, match=r"plant\.time_step"):
        load_scenario(both)
    run = subprocess.run([sys.executable, "-m", "cardswipe_drake.cli", "simulate", "--scenario", str(both)],
                         capture_output=True, text=True)
    assert run.returncode == 2 and "plant.time_step" in run.stderr


@pytest.mark.parametrize("override, words", [
    ("plant.use_sampled_output_ports=3", ["plant.use_sampled_output_ports", "true or false"]),
    ("plant.contact_surface_representation=mesh", ["plant.contact_surface_representation", "polygon"]),
    ("plant.time_step=0", ["plant.time_step", "0.0001"]),
    ("plant.penetration_allowance=-1", ["plant.penetration_allowance", "> 0"]),
])
def test_bad_plant_values_name_the_field(override, words):
    with pytest.raises(ScenarioError) as error:
        load_scenario(overrides=[override])
    assert all(w in str(error.value) for w in words)


def test_the_station_is_built_from_the_plant_section():
    scenario = load_scenario(overrides=["plant.discrete_contact_approximation=lagged", "plant.time_step=0.001"])
    plant = build_station(with_station(scenario, oracle=False, contact_monitor=False)).plant
    assert plant.time_step() == 0.001
    assert plant.get_discrete_contact_approximation() == DiscreteContactApproximation.kLagged
