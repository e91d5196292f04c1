"""The batched reader and damage monitor (reader_batch, monitors_batch) against the 500 Hz CardReaderOracle and
the 100 Hz DamageMonitor on the real station.

Two stations differ only in these observers; they feed nothing back, so both simulate the same slide. Their
ReaderStatus (every attempt, its times, speeds and reason) and damage vector (bends, penetrations, latches) must
be identical whenever they are read: every 10 ms (between the batches too) and at the end, after Finish.
"""

import pytest

from cardswipe_drake.monitors import DamageMonitor
from cardswipe_drake.monitors_batch import BatchedDamageMonitor
from cardswipe_drake.reader import CardReaderOracle
from cardswipe_drake.reader_batch import BatchedReaderOracle
from cardswipe_drake.scenario import load_scenario
from cardswipe_drake.simulation import make_simulator, plan_motion
from cardswipe_drake.station import build_station


def _statuses(batched: bool, motion: str, overrides=()):
    station = build_station(load_scenario(overrides=list(overrides)), with_contact_monitor=False,
                            batched_reader=batched)
    oracle = station.systems["reader"]
    assert isinstance(oracle, BatchedReaderOracle if batched else CardReaderOracle)
    assert isinstance(station.systems["damage_monitor"], BatchedDamageMonitor if batched else DamageMonitor)
    plan = plan_motion(station, motion)
    simulator = make_simulator(station, plan.q_initial)
    context = simulator.get_mutable_context()
    moves = station.systems["move_source"]
    moves.SetTrajectory(moves.GetMyMutableContextFromRoot(context), plan.trajectory)
    oracle_context = oracle.GetMyMutableContextFromRoot(context)
    seen = []
    steps = int(round(plan.duration / 0.01))
    for k in range(1, steps + 1):
        simulator.AdvanceTo(0.01 * k)
        seen.append(repr(oracle.GetStatus(oracle_context)))
        seen.append(repr(station.diagram.GetOutputPort("reader_status").Eval(context)))
        seen.append(repr(station.diagram.GetOutputPort("damage").Eval(context).tolist()))
    oracle.Finish(oracle_context)
    seen.append(repr(oracle.GetStatus(oracle_context)))
    return seen, oracle.GetStatus(oracle_context), station.diagram.GetOutputPort("damage").Eval(context)


@pytest.mark.parametrize("overrides", [(), ("plant.use_sampled_output_ports=false",)])
def test_batched_reader_reports_what_the_500_hz_reader_reports(overrides):
    # With sampled output ports (the default) the poses lag the state by a step; without, they do not.
    every_500_hz, status, damage = _statuses(False, "slot-swipe", overrides)
    batched, _, _ = _statuses(True, "slot-swipe", overrides)
    assert status.read, "the gentle slide reads: the comparison covers a whole pass"
    assert damage[1] > 0.1 and damage[4] == 1.0, "the card bent and was in the gap: the damage check had work"
    assert len(batched) == len(every_500_hz)
    for i, (a, b) in enumerate(zip(every_500_hz, batched)):
        assert a == b, f"reading {i}: {a} != {b}"
