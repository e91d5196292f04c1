"""A third task run by the framework untouched (issue 22 §2): tests/peg_task.py, a peg into a hole, registered at
run time, built by build_station, moved by the k-NN sequencer and run by the trial runner into the records. The
plant and contact are real; nothing in cardswipe_drake/ names the task."""

import pytest

from cardswipe_drake.experiments.records import TrialStore
from cardswipe_drake.experiments.runner import run_conditions
from cardswipe_drake.runs.simulation import make_simulator
from cardswipe_drake.scenario import load_scenario, scenario_to_yaml, with_station
from cardswipe_drake.station.build import build_station
from cardswipe_drake.tasks import TASKS, get_task, register_task
from cardswipe_drake.world.robot import WAM_HOME

import peg_task


@pytest.fixture(scope="module")
def registered():
    task, mid_air = register_task(peg_task.PegTask()), register_task(peg_task.PegTask(mid_air=True))
    yield task
    TASKS.pop(task.name)
    TASKS.pop(mid_air.name)


@pytest.fixture(scope="module")
def scenario(registered):
    return with_station(load_scenario(overrides=[f"task={peg_task.NAME}"]), contact_monitor=False, inspection=False)


def _tip_after_move(station, q_from, q_to, duration=0.8):
    simulator = make_simulator(station, q_from, seed=0)
    context = simulator.get_mutable_context()
    source = station.move_source
    simulator.AdvanceTo(0.2)
    source.SetMove(source.GetMyMutableContextFromRoot(context), q_to, duration)
    simulator.AdvanceTo(context.get_time() + duration + 0.3)
    X_WP = station.plant.get_body(station.models.peg_body).EvalPoseInWorld(station.plant_context(context))
    success = station.diagram.GetOutputPort("success").Eval(context)[0] > 0.5
    return peg_task.X_WT.inverse() @ X_WP.translation(), success


def test_register_task_refuses_a_name_taken_by_another_task(registered):
    assert get_task(peg_task.NAME) is registered
    with pytest.raises(ValueError, match="taken"):
        register_task(peg_task.PegTask())
    with pytest.raises(ValueError, match="Task instance"):
        register_task(object())


def test_in_the_task_s_mid_air_world_the_peg_passes_through_the_block(scenario, registered):
    station = build_station(registered.mid_air(scenario))
    beside = peg_task.solve_tip(station, peg_task.tip_pose((0.012, 0.0), 0.03), WAM_HOME)
    through = peg_task.solve_tip(station, peg_task.tip_pose((0.012, 0.0), -0.015), beside)
    tip, _ = _tip_after_move(station, beside, through)
    assert tip[2] < -0.012  # where, with the block's collision geometry, it stays on the face (below)


def test_the_peg_goes_into_the_hole_when_aimed_at_it_and_stays_on_the_face_when_aimed_beside_it(scenario):
    station = build_station(scenario)
    above = peg_task.solve_tip(station, peg_task.tip_pose((0.0, 0.0), 0.03), WAM_HOME)
    centred = peg_task.solve_tip(station, peg_task.tip_pose((0.0, 0.0), -0.015), above)
    tip, success = _tip_after_move(station, above, centred)
    assert success and tip[2] < -0.012  # within 3 mm of the aimed depth, in the hole
    # 12 mm off, the whole peg over the block's face (8 to 16 mm from the hole's axis): it stays on the face.
    beside = peg_task.solve_tip(station, peg_task.tip_pose((0.012, 0.0), 0.03), WAM_HOME)
    off = peg_task.solve_tip(station, peg_task.tip_pose((0.012, 0.0), -0.015), beside)
    tip, success = _tip_after_move(station, beside, off)
    assert not success and tip[2] > -0.002


def test_the_framework_runs_the_task_s_conditions_into_the_records(scenario, tmp_path):
    trials = 4
    summary = run_conditions(list(peg_task.PEG_CONDITIONS), trials, 3, 1, tmp_path, False,
                             "cardswipe_drake.runs.trials:make_runner", progress=False,
                             scenario_yaml=scenario_to_yaml(scenario))
    assert set(summary) == {"test-peg/learning", "test-peg/no-learning"}
    assert all(s["errors"] == 0 and s["trials"] == trials for s in summary.values())
    store = TrialStore(tmp_path / "trials.sqlite")
    rows = [r for key in summary for r in store.load_trials(key)]
    assert len(rows) == 2 * trials and all(r.moves for r in rows)
    # Every trial ended by one of the planner's rules, a success is the oracle's, and the chain is labelled with
    # the sequence's outcome for the k-NN models (rule 3: a completed chain without success fails every phase).
    assert {r.reason for r in rows} <= {"read", "not_read", "bound"}
    assert all(r.success == (r.reason == "read") for r in rows)
    for r in rows:
        if r.reason in ("read", "not_read"):
            assert [m["phase"] for m in r.moves if m["kind"] == "phase"][-2:] == list(peg_task.PHASES)
            assert all(m["label"] == r.success for m in r.moves if m["kind"] == "phase")
