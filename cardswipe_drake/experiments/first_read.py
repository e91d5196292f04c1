"""Is it the pose, or the wait for a first read? The statistics behind issue 9 §3's reader-pose grid.

Under the paper's rule a phase is labelled a success only when its sequence reads, so until the first read every
k-NN label is a failure, every prediction is 0, and the learner picks at random (learner.PhaseModel.choose): a
learning run waits for its first read as a run without learning does. This module tests that reading against the
grid's records, with one chance rate p for every pose and one rate r after the first read:

  - chance_homogeneity: are the poses' no-learning read counts consistent with one rate? (a Monte Carlo
    chi-square test: exact enough at counts of 0-4, where the chi-square approximation is not);
  - censored_geometric_rate: the per-trial rate at which the learning runs found their first read (the
    maximum-likelihood rate of a geometric wait, runs without a read censored at their length), to set beside p;
  - goal_probability: how often a pose would meet the goal (learning at least 40 points above no learning) if
    every pose had the same p and r: the number of poses expected to meet it, and how it grows with the trials.

If the grid's poses differ only by chance, the counts are homogeneous, the first reads come at about p, and the
number of poses meeting the goal is what goal_probability predicts for one p and one r.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np


def _chi_square(successes: np.ndarray, trials: np.ndarray) -> float:
    pooled = successes.sum() / trials.sum()
    if pooled <= 0.0 or pooled >= 1.0:
        return 0.0
    expected_success = trials * pooled
    expected_failure = trials * (1.0 - pooled)
    failures = trials - successes
    return float(np.sum((successes - expected_success) ** 2 / expected_success
                        + (failures - expected_failure) ** 2 / expected_failure))


def chance_homogeneity(successes: Sequence[int], trials: Sequence[int], rng: np.random.Generator,
                       n_samples: int = 20000) -> dict:
    """Monte Carlo test that binomial counts (successes[i] of trials[i]) share one rate.
    Returns {"pooled_rate", "chi_square", "p_value"}: p_value = P(chi-square >= the observed | one rate)."""
    k, n = np.asarray(successes, dtype=float), np.asarray(trials, dtype=float)
    if k.shape != n.shape or k.size < 2 or np.any(n <= 0) or np.any(k < 0) or np.any(k > n):
        raise ValueError("successes, trials: expected two equal-length sequences (>= 2 groups) with "
                         "0 <= successes <= trials and trials > 0")
    observed = _chi_square(k, n)
    pooled = k.sum() / n.sum()
    draws = rng.binomial(n.astype(int)[None, :], pooled, size=(int(n_samples), k.size)).astype(float)
    stats = np.array([_chi_square(row, n) for row in draws])
    return {"pooled_rate": float(pooled), "chi_square": observed,
            "p_value": float(np.mean(stats >= observed - 1e-12))}


def censored_geometric_rate(first_reads: Sequence[int | None], lengths: Sequence[int]) -> float:
    """Maximum-likelihood per-trial rate of a geometric wait: first_reads[i] is the 0-based trial index of run
    i's first read (None: no read in its lengths[i] trials). rate = runs with a read / trials waited in all."""
    if len(first_reads) != len(lengths) or not lengths:
        raise ValueError("first_reads, lengths: expected two equal, non-empty sequences")
    waited = sum((f + 1) if f is not None else n for f, n in zip(first_reads, lengths))
    found = sum(f is not None for f in first_reads)
    return found / waited


def goal_probability(chance: float, after_first_read: float, trials: int, no_learning_trials: int,
                     rng: np.random.Generator, goal_points: float = 40.0, n_samples: int = 20000) -> float:
    """P(learning's rate - no learning's rate >= goal_points / 100) at one pose, if a learning run reads at
    `chance` per trial until its first read and at `after_first_read` after it, and no learning reads at
    `chance`: the same p and r at every pose."""
    for name, value in (("chance", chance), ("after_first_read", after_first_read)):
        if not 0.0 <= value <= 1.0:
            raise ValueError(f"{name}: expected a probability in [0, 1], got {value!r}")
    n = int(n_samples)
    # First read at trial index f (geometric from 0), then Binomial(trials - f - 1, r) more reads.
    first = rng.geometric(chance, size=n) - 1 if chance > 0 else np.full(n, trials)
    found = first < trials
    later = rng.binomial(np.maximum(trials - first - 1, 0), after_first_read)
    learning = np.where(found, 1 + later, 0) / trials
    baseline = rng.binomial(no_learning_trials, chance, size=n) / no_learning_trials
    return float(np.mean(learning - baseline >= goal_points / 100.0 - 1e-12))
