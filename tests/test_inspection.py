"""The Meshcat inspection (issue 15) and live watching (issue 11 §5) on the real station, without a browser:
the views' geometry, that drawing a trial changes none of its physics, and that watched trials are paced."""

import dataclasses as dc

import numpy as np
import pytest

from cardswipe_drake.experiments.memory import rebuild_models
from cardswipe_drake.experiments.conditions import conditions_for
from cardswipe_drake.runs import trials
from cardswipe_drake.station.inspection_scene import VIEWS, bend_colour, view_pose
from cardswipe_drake.scenario import load_scenario, scenario_to_yaml
from cardswipe_drake.runs.simulation import make_simulator, plan_motion, run_plan
from cardswipe_drake.station.build import build_station
from cardswipe_drake.runs.trials import make_runner
from cardswipe_drake.station.visualization import start_meshcat
from cardswipe_drake.world.workcell import reader_pose

READ_TRIAL = (2, 4190735365)  # exp1/neither trial 2 of docs/results/narrow/trials.csv (one slide, read there; any trial serves here)


def test_the_views_look_at_the_reader_one_of_them_along_the_slot():
    X_WR = reader_pose(load_scenario(None, ["reader.yaw_deg=20"]).reader)
    x_R = X_WR.rotation().col(0)
    for view in VIEWS:
        camera, target = view_pose(X_WR, view)
        assert np.linalg.norm(target - X_WR.translation()) < 0.02, f"{view}: the target is at the slot"
        assert 0.05 < np.linalg.norm(camera - target) < 0.25, f"{view}: close enough to see a 1.2 mm gap"
    camera, target = view_pose(X_WR, "slot")
    along = (camera - target) / np.linalg.norm(camera - target)
    assert np.degrees(np.arccos(along @ x_R)) < 15, "the slot view looks down the slot (x_R)"
    camera, target = view_pose(X_WR, "reader")
    assert abs((camera - target) @ x_R) < 0.5 * np.linalg.norm(camera - target), "the reader view looks from the side"
    with pytest.raises(ValueError, match="--view"):
        view_pose(X_WR, "top")


def test_the_bend_colour_runs_from_flat_to_the_damage_threshold_and_marks_beyond():
    limit = np.radians(25.0)
    flat, half, at, beyond = (np.array(bend_colour(b, limit).rgba) for b in (0.0, limit / 2, limit, 1.2 * limit))
    assert flat[2] > flat[0] and at[0] > at[2], "blue when flat, amber at the threshold"
    assert np.allclose(half, (flat + at) / 2)
    assert np.linalg.norm(beyond - at) > 0.5, "beyond the threshold is unmistakable"


@pytest.fixture
def no_live_watch():
    yield
    trials.watch_live(None, 0.0)


def _physics(record):
    """The record without its wall time (the only field that depends on the machine)."""
    return {k: v for k, v in dc.asdict(record).items() if k != "wall_time_s"}


def test_drawing_or_watching_a_trial_changes_none_of_its_record_and_watching_paces_it(tmp_path, no_live_watch):
    condition = conditions_for(1, "neither")[0]
    index, seed = READ_TRIAL
    yaml = scenario_to_yaml(load_scenario())

    def run(record_html=None):
        runner = make_runner(yaml)
        return runner, runner(condition, index, seed, rebuild_models(condition, []), record_html)

    _, plain = run()
    runner, recorded = run(str(tmp_path / "trial.html"))
    assert (tmp_path / "trial.html").stat().st_size > 0
    assert _physics(recorded) == _physics(plain)
    station = next(iter(runner._stations.values()))[0]
    inspector = station.inspector
    assert [entry["label"] for entry in inspector.timeline] == ["move 0: slide (attempt 1)"]
    assert [m["phase"] for m in recorded.moves] == [entry["phase"] for entry in inspector.timeline]
    assert [v["verdict"] for v in inspector.verdicts] == [a for a in recorded.extra["reader_attempts"]]

    meshcat = start_meshcat()
    rate = 0.5
    trials.watch_live(meshcat, rate)
    runner, watched = run()
    station = next(iter(runner._stations.values()))[0]
    assert station.meshcat is meshcat, "the watched trial is drawn in the watcher's Meshcat"
    assert _physics(watched) == _physics(plain)
    # Paced at half real time, the sequence cannot finish sooner than its simulated time / rate (a lower bound
    # only: a busy machine makes it slower, never faster). Unpaced, this trial takes about 0.35 s.
    assert watched.wall_time_s >= 0.9 * watched.sim_time_s / rate


def test_pressing_the_card_into_a_wall_colours_its_segments_by_their_bend():
    scenario = load_scenario()
    station = build_station(scenario, meshcat=start_meshcat())
    plan = plan_motion(station, "press-wall")
    simulator = make_simulator(station, plan.q_initial)
    summary = run_plan(station, plan, simulator=simulator)
    plant, card = station.plant, station.card
    q = {name: plant.GetJointByName(name, card.instance).get_angle(
        station.plant_context(simulator.get_context())) for name in card.height_hinges}
    h1, h2 = (q[name] for name in card.height_hinges)  # top -> strip1 -> bottom
    limit = np.radians(scenario.damage.max_bend_deg)
    colours = station.inspector.segment_colours
    # The hinge angles (joint coordinates) against the colours drawn from the bodies' poses.
    assert np.allclose(colours["top"], bend_colour(0.0, limit).rgba, atol=1e-6)
    assert np.allclose(colours["strip1"], bend_colour(abs(h1), limit).rgba, atol=0.02)
    assert np.allclose(colours["bottom"], bend_colour(abs(h1 + h2), limit).rgba, atol=0.02)
    # Pressed 8 mm into the head's wall the card bends into an S (the slot holds the bottom strip square while
    # the hand turns the top): the middle strip shows a visible share of the damage threshold (measured: 17 of
    # 25 degrees), the bottom strip, turned back, much less.
    assert summary["max_bend_deg"]["height"] > 0.3 * scenario.damage.max_bend_deg
    assert abs(h1) > 0.3 * limit and abs(h1 + h2) < abs(h1)
