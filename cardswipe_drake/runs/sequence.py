"""One behavioural sequence run end to end on a station built with the sequencer (scenario station.sequencer)."""

import dataclasses as dc
import time
from typing import Dict, Optional

import numpy as np

from cardswipe_drake.runs.simulation import make_simulator
from cardswipe_drake.sequencing.planner import SequencePlanner
from cardswipe_drake.sequencing.sequencer import SEQUENCER_PERIOD, SETTLE
from cardswipe_drake.station.visualization import meshcat_recording


def run_sequence(station, planner: SequencePlanner, q_start, time_limit: Optional[float] = None,
                 record_html: Optional[str] = None, seed: Optional[int] = None, realtime_rate: float = 0.0) -> Dict:
    """Simulates one behavioural sequence on a station built with the sequencer (station.sequencer), from rest at q_start,
    until the planner is done (or `time_limit` simulated seconds, a backstop behind the planner's bound).
    Returns the planner's result and what the physics saw (with the station's 500 Hz logs).
    `realtime_rate`: see simulation.make_simulator (1.0 to watch it live in Meshcat)."""
    sequencer = station.sequencer
    inspector = station.inspector
    if inspector is not None:
        inspector.SetPlanner(planner)  # names the moves as they start (display only)
    simulator = make_simulator(station, q_start, seed=seed, realtime_rate=realtime_rate)
    context = simulator.get_mutable_context()
    sequencer.SetPlanner(sequencer.GetMyMutableContextFromRoot(context), planner, q_start)
    q = station.scenario.sequencer
    longest = max(dc.astuple(q.move_duration))
    time_limit = time_limit or 3 * q.max_moves * (longest + SETTLE + 2 * SEQUENCER_PERIOD)
    state_port = sequencer.GetOutputPort("sequence_state")
    sequencer_context = sequencer.GetMyContextFromRoot(context)
    timed_out = False
    decorate = inspector.decorate_replay if inspector is not None else None
    with meshcat_recording(station.meshcat, record_html, frames_per_second=30.0, decorate=decorate):
        wall = time.perf_counter()
        while state_port.Eval(sequencer_context)[0] < 0.5:
            if context.get_time() >= time_limit:
                timed_out = True
                break
            simulator.AdvanceTo(context.get_time() + 0.1)
            if not np.all(np.isfinite(station.plant.GetPositionsAndVelocities(station.plant_context(context)))):
                raise RuntimeError(f"the simulation diverged at t = {context.get_time():.3f} s")
        wall = time.perf_counter() - wall
    oracle = station.oracle.system
    oracle_context = oracle.GetMyMutableContextFromRoot(context)
    if hasattr(oracle, "GetStatus"):  # the card reader: every pass's verdict
        oracle.Finish(oracle_context)  # an episode with no pass is a missed_slot (or incomplete)
        status = oracle.GetStatus(oracle_context)
        reasons = [a.reason or "read" for a in status.attempts]
        reason = None if status.read else (status.last_reason or "missed_slot")
    else:  # any task's oracle: its interface ports
        reasons = []
        reason = None if station.oracle.success.Eval(oracle_context)[0] > 0.5 else \
            (station.oracle.reason.Eval(oracle_context) or "no_success")
    if station.diagram.HasOutputPort("damage"):  # the card's bends and the gap
        damage = station.diagram.GetOutputPort("damage").Eval(context)
        max_bend, left_gap = float(max(damage[1], damage[2])), bool(damage[3])
    else:
        max_bend, left_gap = 0.0, False
    return dict(result=planner.result, timed_out=timed_out, sim_time_s=float(context.get_time()),
                logs=station.logs(context), wall_time_s=float(wall), max_bend_deg=max_bend,
                card_left_gap=left_gap, reader_reasons=reasons, reader_reason=reason)
