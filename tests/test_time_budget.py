"""time_budget: every 2 ms sample of a move_status log lands in one bucket, and the buckets add up to the log.

A scripted stand-in for a sequence's log (no simulation): move 1 (an insert) runs 0.1 s and settles 0.06 s,
move 2 (its return) is stopped after 0.04 s and brakes 0.1 s, move 3 (a slide) runs to the end of the sequence.
"""

import numpy as np
import pytest

from cardswipe_drake.sequencing.planner import PHASE_MOVE, RETURN_MOVE, Move, MoveOutcome, MoveRecord
from cardswipe_drake.benchmarks.time_budget import AFTER_LAST, BEFORE_FIRST, BRAKING, SETTLING, time_budget

STEP = 0.002


def _record(kind, phase, index):
    q = np.zeros(7)
    return MoveRecord(Move(kind=kind, phase=phase, origin=q, destination=q, move_index=index, attempt_index=0),
                      MoveOutcome())


def _log(pieces):
    """[(move_id, done, stopped, samples)] -> (times, move_status)."""
    rows = []
    for move_id, done, stopped, samples in pieces:
        rows += [[move_id, 1.0 if done else 0.5, done, stopped]] * samples
    return STEP * np.arange(len(rows)), np.array(rows, dtype=float)


def test_every_sample_is_counted_once_in_its_bucket():
    moves = [_record(PHASE_MOVE, "insert", 0), _record(RETURN_MOVE, "insert", 1), _record(PHASE_MOVE, "slide", 2)]
    times, status = _log([(0, 1, 0, 5), (1, 0, 0, 50), (1, 1, 0, 30), (2, 0, 0, 20), (2, 0, 1, 50),
                          (3, 0, 0, 40), (3, 1, 0, 10)])
    budget = time_budget(times, status, moves)
    assert budget == pytest.approx({BEFORE_FIRST: 0.010, "moving: insert": 0.100, SETTLING: 0.060,
                                    "moving: return": 0.040, BRAKING: 0.100, "moving: slide": 0.080,
                                    AFTER_LAST: 0.020})
    assert sum(budget.values()) == pytest.approx(STEP * len(times))


def test_a_log_too_short_for_a_step_has_no_budget():
    assert time_budget(np.zeros(1), np.zeros((1, 4)), []) == {}
