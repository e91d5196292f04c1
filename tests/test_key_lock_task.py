"""The key-lock task on the Task interface (issue 13 stage 2): the registry and `cardswipe tasks`, the scenario's
key_lock section, the station built by station.build from the task's hooks, the CLI's --task, and a short real
run that learns (the real plant, detector, k-NN sequencer and runner; nothing scripted)."""

import csv
import json

import numpy as np
import pytest

from cardswipe_drake.cli import main
from cardswipe_drake.runs.simulation import make_simulator
from cardswipe_drake.experiments.report import wilson_interval
from cardswipe_drake.scenario import ScenarioError, apply_override, load_scenario, scenario_from_yaml, scenario_to_yaml
from cardswipe_drake.station.build import build_station
from cardswipe_drake.tasks import KEY_LOCK, get_task
from cardswipe_drake.tasks.key_lock import anchors as key_lock_anchors
from cardswipe_drake.tasks.key_lock.conditions import FITS, KEY_LOCK_CONDITIONS
from cardswipe_drake.tasks.key_lock.report import learned_table
from cardswipe_drake.tasks.key_lock.config import key_lock_section
from cardswipe_drake.world.key_lock_config import KeyLockConfig
from cardswipe_drake.world.poses import MAX_WAYPOINT_STEP, IkError


def key_lock_scenario(*overrides):
    return load_scenario(overrides=["task=key-lock", *overrides])


def test_the_registry_and_cardswipe_tasks_list_the_key_lock_task(capsys):
    assert get_task("key-lock") is KEY_LOCK and KEY_LOCK.phases == ("start", "insert", "turn")
    assert main(["tasks", "--json"]) == 0
    rows = {row["name"]: row for row in json.loads(capsys.readouterr().out)}
    assert rows["key-lock"]["phases"] == ["start", "insert", "turn"]
    assert rows["key-lock"]["straight_phases"] == ["insert", "turn"]


def test_a_card_scenario_has_no_key_lock_section_and_a_key_lock_one_round_trips():
    assert "key_lock" not in scenario_to_yaml(load_scenario())
    scenario = key_lock_scenario("key_lock.held_key=key_c", "key_lock.target_lock=lock_2")
    again = scenario_from_yaml(scenario_to_yaml(scenario))
    assert again.key_lock == scenario.key_lock and again.key_lock.fits()


@pytest.mark.parametrize("override, field", [("key_lock.held_key=key_z", "held_key"),
                                             ("key_lock.lock.plug_radius=-1", "plug_radius"),
                                             ("key_lock.lock.bogus=1", "bogus"),
                                             ("key_lock=3", "key_lock")])
def test_a_bad_key_lock_value_names_its_field(override, field):
    with pytest.raises(ScenarioError, match=field):
        scenario = apply_override(load_scenario(), override)
        scenario_from_yaml(scenario_to_yaml(scenario))


def test_the_variants_name_a_key_and_a_lock():
    scenario = key_lock_scenario()
    world = KEY_LOCK.scenario_for_variant(scenario, "key_b@lock_2")
    assert (world.key_lock.held_key, world.key_lock.target_lock) == ("key_b", "lock_2")
    assert KEY_LOCK.scenario_for_variant(scenario, "default") is scenario
    with pytest.raises(ScenarioError, match="key_q"):
        KEY_LOCK.scenario_for_variant(scenario, "key_q@lock_1")
    with pytest.raises(ValueError, match="KEY@LOCK"):
        KEY_LOCK.scenario_for_variant(scenario, "lock_1")
    # The association's conditions: every pair once, and the pairs that fit are the bitting's.
    pairs = {c.direction for c in KEY_LOCK_CONDITIONS.values() if c.experiment == "association"}
    assert len(pairs) == 6
    config = KeyLockConfig()
    assert {(k.name, p.name) for k in config.keys for p in config.locks if config.fits(k.name, p.name)} == FITS


def test_the_station_built_from_the_hooks_holds_the_plug_and_reports_success_and_damage():
    station = build_station(key_lock_scenario())
    assert station.task is KEY_LOCK and key_lock_section(station.scenario) == KeyLockConfig()
    for port in ("success", "reason", "damaged", "damage_reason", "task_damage"):
        assert station.diagram.HasOutputPort(port)
    assert not station.diagram.HasOutputPort("damage")  # the card's detail, which the runs read as bends
    anchors = KEY_LOCK.anchors(station, "key_a@lock_1")
    assert set(anchors.phases) == {"start", "insert", "turn"}
    # The insert's anchors put the tip at full depth (the shoulder on the face), the start's 10 cm out.
    assert np.allclose(anchors.points_T["insert"][:, 2], -KeyLockConfig().blank.blade_length)
    assert np.allclose(anchors.points_T["start"][:, 2], KeyLockConfig().key_anchors.start_distance)
    # At rest, nothing has opened or been damaged; the plug is held at 0 by the oracle's pins.
    q0 = KEY_LOCK.start_configuration(station, KEY_LOCK.phases, "", anchors)
    simulator = make_simulator(station, q0)
    simulator.AdvanceTo(0.2)
    context = simulator.get_context()
    assert station.diagram.GetOutputPort("success").Eval(context)[0] == 0
    assert station.diagram.GetOutputPort("damaged").Eval(context)[0] == 0
    lock = station.models.lock
    plug = station.plant.GetJointByName(lock.plug_joint, lock.instance)
    assert abs(plug.get_angle(station.plant_context(context))) < 1e-3


@pytest.mark.parametrize("args, message", [
    (["experiment", "--task", "key-lock", "--exp", "1"], "--exp"),
    (["experiment", "--task", "key-lock", "--condition", "both"], "--condition 'both'"),
    (["experiment", "--task", "peg-in-hole"], "peg-in-hole"),
    (["experiment"], "--exp"),
])
def test_bad_task_options_exit_2_naming_them(args, message, tmp_path, capsys):
    assert main(args + ["--out", str(tmp_path / "run")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_a_short_real_run_learns(tmp_path, capsys):
    # The learning condition (key_a in lock_1, detector on), 8 trials with the package's seed: the second half
    # opens the lock more often than the first, the k-NN memory carrying the successes over.
    out = tmp_path / "run"
    assert main(["experiment", "--task", "key-lock", "--condition", "learning", "--trials", "8", "--workers", "1",
                 "--calibration-samples", "5000", "--out", str(out), "--json"]) == 0
    with open(out / "trials.csv", newline="") as f:
        rows = sorted(csv.DictReader(f), key=lambda r: int(r["trial_index"]))
    successes = [r["success"] in ("1", "True") for r in rows]
    assert len(successes) == 8
    assert sum(successes[4:]) > sum(successes[:4]), successes


def test_the_learned_table_decides_a_pair_from_the_locks_feedback_only():
    # Rows as report.condition_rows makes them from a store (fixed counts, not a run's output).
    def row(variant, successes, trials):
        return dict(experiment="association", variant=variant, successes=successes, trials=trials,
                    ci95=wilson_interval(successes, trials))
    table = learned_table([row("key_a@lock_1", 40, 50), row("key_b@lock_1", 0, 50), row("key_c@lock_2", 0, 5)])
    assert table[("key_a", "lock_1")]["learned"] == "opens" and table[("key_a", "lock_1")]["fits"]
    assert table[("key_b", "lock_1")]["learned"] == "does not open" and not table[("key_b", "lock_1")]["fits"]
    # Five failures are not enough to say a key does not open a lock (Wilson upper end 0.43).
    assert table[("key_c", "lock_2")]["learned"] == "unknown"



def test_the_keys_straight_paths_keep_the_waypoint_bound(monkeypatch):
    """Issue 22 §3: the key's insert and turn paths (the task's straight_path hook) are solved waypoint by waypoint
    within the card's bound (poses.MAX_WAYPOINT_STEP) of the previous one, so they never switch the WAM's IK
    branch mid-path; a bound too tight to meet raises IkError naming it instead of building the path."""
    station = build_station(key_lock_scenario())
    found = KEY_LOCK.anchors(station, "")
    start, insert, turn = (found.phases[phase].mean(axis=0) for phase in ("start", "insert", "turn"))
    for q_from, q_to in ((start, insert), (insert, turn)):
        path = KEY_LOCK.straight_path(station, q_from, q_to, 1.0)
        knots = np.array([path.value(t).ravel() for t in path.get_segment_times()])
        assert len(knots) == 13 and np.abs(np.diff(knots, axis=0)).max() <= MAX_WAYPOINT_STEP + 1e-9
    monkeypatch.setattr(key_lock_anchors, "MAX_WAYPOINT_STEP", 1e-4)
    with pytest.raises(IkError, match="within 0.0001 rad of the previous waypoint"):
        KEY_LOCK.straight_path(station, start, insert, 1.0)
