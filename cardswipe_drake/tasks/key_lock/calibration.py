"""The key-lock task's background model (paper §IV-A): this task's own moves in mid-air, the lock's collision
geometry removed, then the package's BackgroundModel.fit as it is.

The moves are the sequencer's kinds for this task (anchors.py): from the start configuration (the tip 15 cm out
on the keyway's axis) a minimum-jerk joint move to a start destination, a straight insert to an insert
destination, a turn about the blade's axis to a turn destination, and the returns that undo them along the same
paths (turn back, withdraw, back to the start configuration), each destination drawn from its phase's anchors
with learner.sample_candidates.
"""

from typing import Optional

import numpy as np

from cardswipe_drake.detection.background_model import BackgroundModel
from cardswipe_drake.sequencing.learner import sample_candidates
from cardswipe_drake.station.simulator import make_simulator
from cardswipe_drake.scenario import Scenario, with_station
from cardswipe_drake.station.build import build_station
from cardswipe_drake.tasks.key_lock.anchors import (STRAIGHT_PHASES, compute_key_anchors, start_configuration,
                                                  straight_tip_path, view)
from cardswipe_drake.tasks.key_lock.config import mid_air
from cardswipe_drake.world.poses import IkError

SIGNAL_PORTS = {"measured": "measured_torque", "residual": "external_torque_estimate"}
PAUSE = 0.05  # s at rest between moves, as the card's calibration


def calibration_moves(station, rng: np.random.Generator, count: int):
    """`count` (destination, duration, straight) moves of this task's kinds (see the module docstring)."""
    anchors = compute_key_anchors(station)
    home = start_configuration(station, anchors)
    d = station.task.key_moves
    moves = []
    while len(moves) < count:
        start, insert, turn = (sample_candidates(anchors.phases[p], n=1, rng=rng)[0] for p in ("start", "insert",
                                                                                             "turn"))
        moves += [(start, d.start, "start" in STRAIGHT_PHASES), (insert, d.insert, "insert" in STRAIGHT_PHASES),
                  (turn, d.turn, "turn" in STRAIGHT_PHASES), (insert, d.back, "turn" in STRAIGHT_PHASES),
                  (start, d.back, "insert" in STRAIGHT_PHASES), (home, d.back, "start" in STRAIGHT_PHASES)]
    return home, moves[:count]


def record_free_space(scenario: Scenario, samples: int, signal: str = "residual",
                      seed: Optional[int] = None) -> np.ndarray:
    """(samples, 7) torques of `signal`, logged at 500 Hz while the arm makes this task's moves in mid-air (a
    key-lock scenario, e.g. config.load_key_lock_scenario's)."""
    if signal not in SIGNAL_PORTS:
        raise ValueError(f"signal {signal!r}: expected one of {sorted(SIGNAL_PORTS)}")
    station = build_station(with_station(mid_air(scenario), oracle=False, contact_monitor=False, inspection=False))
    key_lock = view(station)
    rng = np.random.default_rng(scenario.seed if seed is None else seed)
    needed = samples * scenario.time_step
    home, moves = calibration_moves(key_lock, rng, count=int(np.ceil(needed / 0.5)) + 6)
    simulator = make_simulator(station, home, seed=seed)
    context = simulator.get_mutable_context()
    source = station.move_source
    source_context = source.GetMyMutableContextFromRoot(context)
    for destination, duration, straight in moves:
        if context.get_time() >= needed:
            break
        if straight:
            q_now = station.plant.GetPositions(station.plant_context(context), station.wam)
            try:
                path = straight_tip_path(key_lock, q_now, destination, duration)
            except IkError:
                continue  # no path on the arm's IK branch (the waypoint bound): never sent, as in runs.calibration
            path.shiftRight(context.get_time())
            source.SetTrajectory(source_context, path)
        else:
            source.SetMove(source_context, destination, duration)
        simulator.AdvanceTo(context.get_time() + duration + PAUSE)
    torques = station.logs(context)[SIGNAL_PORTS[signal]][:samples]
    if len(torques) < samples:
        raise RuntimeError(f"calibration logged {len(torques)} samples, fewer than the {samples} asked for")
    return torques


def calibrate(scenario: Scenario, samples: int, seed: Optional[int] = None) -> BackgroundModel:
    """The background model with the scenario's detector settings (signal, delta, components)."""
    d = scenario.detector
    torques = record_free_space(scenario, samples, d.signal, seed)
    return BackgroundModel.fit(torques, delta=d.delta, components=d.components, scenario_name="key-lock",
                               signal=d.signal)
