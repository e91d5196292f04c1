"""Where a trial's simulated seconds go: moving, settling after a move, braking after a stop, waiting.

From a sequence's 500 Hz `move_status` log ([move_id, progress, done, stopped], station.build_station logs it)
and the planner's moves (planner.SequenceResult.moves, in command order: move_id k is moves[k - 1]), every 2 ms
sample is put in one bucket:

  before the first move     move_id 0: from rest until the sequencer's first decision
  moving: <phase>           a phase move (start, insert, slide) still under way
  moving: return            a return still under way
  settling after a move     the move finished; the sequencer's SETTLE, then its next 20 ms tick
  braking after a stop      the detector stopped the move; the sequencer's STOP_SETTLE, then its next tick
  after the last move       the sequence is over (the run loop stops within 0.1 s)
"""

from collections import Counter
from typing import Dict, Sequence

import numpy as np

BEFORE_FIRST = "before the first move"
SETTLING = "settling after a move"
BRAKING = "braking after a stop"
AFTER_LAST = "after the last move"


def time_budget(times: np.ndarray, move_status: np.ndarray, moves: Sequence) -> Dict[str, float]:
    """Seconds per bucket (see the module docstring); they add up to the logged span."""
    times = np.asarray(times, dtype=float)
    if times.size < 2:
        return {}
    step = float(np.median(np.diff(times)))
    buckets = Counter()
    for move_id, progress, done, stopped in np.asarray(move_status):
        k = int(round(move_id))
        if k == 0:
            buckets[BEFORE_FIRST] += step
        elif k > len(moves):
            buckets[AFTER_LAST] += step
        elif stopped > 0.5:
            buckets[BRAKING] += step
        elif done > 0.5:
            buckets[AFTER_LAST if k == len(moves) else SETTLING] += step
        else:
            move = moves[k - 1].move
            buckets["moving: return" if move.is_return else f"moving: {move.phase}"] += step
    return dict(buckets)


def add_budgets(total: Dict[str, float], budget: Dict[str, float]) -> Dict[str, float]:
    for bucket, seconds in budget.items():
        total[bucket] = total.get(bucket, 0.0) + seconds
    return total
