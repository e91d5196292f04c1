"""The benchmark diagrams (benchmarks/sim_diagrams.py) and the callback timer (benchmarks/sim_probes.py) on the
real plant: each case builds, simulates a few steps of the slot-swipe, and has the physics its case says (the
slot case has card-reader contact, the free case, with the reader removed, none). No timing is asserted."""

import numpy as np
import pytest

from cardswipe_drake.benchmarks.sim_diagrams import (PYTHON_SYSTEMS, build_bench_diagram, new_simulator,
                                                     variant_scenario, DEFAULT)
from cardswipe_drake.benchmarks.sim_probes import CALLBACKS, timed_callbacks
from cardswipe_drake.runs.simulation import plan_motion
from cardswipe_drake.scenario import load_scenario
from cardswipe_drake.station.build import build_station

STEPS = 40  # 2 ms each: the card seated in the slot from the start rubs the head within them


@pytest.fixture(scope="module")
def scenario_and_plan():
    scenario = load_scenario()
    return scenario, plan_motion(build_station(scenario), "slot-swipe")


def _contact_after_steps(bench, plan):
    simulator = new_simulator(bench, plan)
    simulator.AdvanceTo(STEPS * bench.scenario.time_step)
    context = simulator.get_context()
    monitor = bench.contact_monitor
    stats = monitor.GetOutputPort("contact_stats").Eval(monitor.GetMyContextFromRoot(context))
    plant_context = bench.plant.GetMyContextFromRoot(context)
    assert np.all(np.isfinite(bench.plant.GetPositionsAndVelocities(plant_context)))
    return stats


def test_the_slot_case_touches_the_reader_and_the_free_case_touches_nothing(scenario_and_plan):
    scenario, plan = scenario_and_plan
    slot = _contact_after_steps(build_bench_diagram(scenario, plan, monitors=True), plan)
    free_bench = build_bench_diagram(scenario, plan, free=True, monitors=True)
    assert not free_bench.scenario.reader.present
    free = _contact_after_steps(free_bench, plan)
    assert slot[0] > 0 and slot[1] > 0.0  # steps with a hydroelastic surface, peak force N
    assert free[0] == 0 and free[1] == 0.0 and free[4] == 0


def test_the_python_systems_are_those_asked_for_and_their_callbacks_run(scenario_and_plan):
    scenario, plan = scenario_and_plan
    saved = [getattr(cls, name) for cls, name in CALLBACKS]
    totals = {}
    with timed_callbacks(totals):
        bench = build_bench_diagram(scenario, plan, python=("move_source", "contact_monitor", "reader"))
        assert bench.move_source is not None and bench.oracle is not None and bench.detector is None
        assert bench.damage is None
        simulator = new_simulator(bench, plan)
        simulator.AdvanceTo(10 * scenario.time_step)
    assert [getattr(cls, name) for cls, name in CALLBACKS] == saved  # unwrapped again
    assert set(totals) == {"JointMoveSource._UpdateSample", "ContactMonitor._UpdateStats",
                           "CardReaderOracle._UpdateModel"}
    assert all(calls >= 10 for calls, _ in totals.values())


def test_a_diagram_asks_for_known_systems_and_a_detector_for_its_model(scenario_and_plan):
    scenario, plan = scenario_and_plan
    with pytest.raises(ValueError, match="python: expected names from"):
        build_bench_diagram(scenario, plan, python=("sequencer",))
    with pytest.raises(ValueError, match="the detector needs a background model"):
        build_bench_diagram(scenario, plan, python=PYTHON_SYSTEMS)
    assert variant_scenario(scenario, DEFAULT, free=False) is scenario
