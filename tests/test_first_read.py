"""experiments.first_read: the statistics that tell a pose's defect from the wait for a first read (issue 9 §3)."""

import numpy as np
import pytest

from cardswipe_drake.experiments.first_read import censored_geometric_rate, chance_homogeneity, goal_probability


def test_one_rate_is_not_rejected_for_counts_drawn_at_one_rate_and_is_for_very_different_counts():
    rng = np.random.default_rng(1)
    same = chance_homogeneity([2, 1, 3, 2, 0, 2, 4, 1, 2], [60] * 9, rng, n_samples=4000)
    assert same["pooled_rate"] == pytest.approx(17 / 540)
    assert same["p_value"] > 0.2
    different = chance_homogeneity([0, 0, 1, 20, 0], [60] * 5, rng, n_samples=4000)
    assert different["p_value"] < 0.001


def test_the_geometric_rate_counts_the_trials_each_run_waited_censored_runs_whole():
    # Reads at trial 0 (waited 1) and 9 (waited 10); the third run waited all 10 trials without one.
    assert censored_geometric_rate([0, 9, None], [10, 10, 10]) == pytest.approx(2 / 21)
    assert censored_geometric_rate([None, None], [60, 30]) == 0.0


def test_the_goal_probability_matches_the_geometric_wait_it_models():
    # After the first read every trial reads; no learning reads 10 %. Over 10 trials, learning minus no learning
    # is >= 35 points exactly when the first read comes at trial index 5 or earlier: 1 - 0.9^6.
    rng = np.random.default_rng(2)
    p = goal_probability(0.1, 1.0, trials=10, no_learning_trials=10000, rng=rng, goal_points=35.0, n_samples=40000)
    assert p == pytest.approx(1 - 0.9 ** 6, abs=0.012)
    assert goal_probability(0.0, 1.0, 60, 60, rng) == 0.0  # no first read ever: learning never starts
    more_trials = [goal_probability(0.033, 0.65, n, 60, rng) for n in (60, 200)]
    assert more_trials[1] > more_trials[0] + 0.2


def test_bad_inputs_name_what_was_expected():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="successes, trials"):
        chance_homogeneity([3], [2], rng)
    with pytest.raises(ValueError, match="first_reads, lengths"):
        censored_geometric_rate([], [])
    with pytest.raises(ValueError, match="chance"):
        goal_probability(1.5, 0.5, 60, 60, rng)
