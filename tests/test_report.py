"""Tests for the Wilson interval, the figures and report.md built from a trial store."""

import math

import numpy as np
import pytest

from cardswipe_drake.experiments.records import DB_FILENAME, META_SCENARIO_YAML, TrialRecord, TrialStore
from cardswipe_drake.experiments.report import (
    PAPER_RESULTS, PAPER_TRIALS, ReportInputError, compact_ranges, plot_exp1, plot_exp2,
    plot_learning_curves, running_rates, summarize, wilson_interval, write_report)

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def wilson_by_quadratic(k, n, z=1.96):
    """The Wilson bounds as the roots p of (k/n - p)^2 = z^2 p (1 - p) / n."""
    p_hat = k / n
    a = 1 + z * z / n
    b = -(2 * p_hat + z * z / n)
    c = p_hat * p_hat
    return tuple(sorted(np.roots([a, b, c]).real))


def test_wilson_zero_of_ten_by_hand():
    # Upper bound for k = 0 reduces to (z^2/n) / (1 + z^2/n) = 0.38416 / 1.38416.
    low, high = wilson_interval(0, 10)
    assert low == 0.0
    assert high == pytest.approx(0.38416 / 1.38416, abs=1e-12)
    assert high == pytest.approx(0.2775, abs=1e-4)


@pytest.mark.parametrize("k, n", [(93, 100), (22, 100), (5, 100), (1, 3), (50, 50), (7, 10)])
def test_wilson_matches_the_quadratic_roots(k, n):
    np.testing.assert_allclose(wilson_interval(k, n), wilson_by_quadratic(k, n), atol=1e-9)


def test_wilson_matches_scipy():
    stats = pytest.importorskip("scipy.stats")
    z = stats.norm.ppf(0.975)
    for k, n in ((93, 100), (0, 10), (10, 10), (22, 100)):
        ci = stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
        np.testing.assert_allclose(wilson_interval(k, n, z=z), (ci.low, ci.high), atol=1e-9)


def test_wilson_ninety_three_of_a_hundred_by_hand():
    # centre = (0.93 + 0.019208) / 1.038416 = 0.914092
    # half   = 1.96 * sqrt(0.000651 + 0.00009604) / 1.038416 = 0.051589
    low, high = wilson_interval(93, 100)
    assert (round(low, 4), round(high, 4)) == (0.8625, 0.9657)


@pytest.mark.parametrize("k, n, field", [(1, 0, "n"), (-1, 10, "k"), (11, 10, "k"),
                                         (1.5, 10, "k")])
def test_wilson_rejects_bad_counts(k, n, field):
    with pytest.raises(ReportInputError, match=field):
        wilson_interval(k, n)


def test_paper_numbers():
    assert PAPER_RESULTS["exp1"] == {"neither": 0.0, "learning": 0.90, "detector": 0.22,
                                     "both": 0.93}
    assert PAPER_RESULTS["exp2"] == {"top-down": 0.85, "bottom-up": 0.96,
                                     "top-down-no-learning": 0.05, "bottom-up-no-learning": 0.10}
    assert PAPER_TRIALS["exp1"]["neither"] == 3


def test_running_rates_by_hand():
    moving, cumulative = running_rates([1, 0, 1, 1, 0], window=2)
    np.testing.assert_allclose(moving, [1, 0.5, 0.5, 1, 0.5])
    np.testing.assert_allclose(cumulative, [1, 0.5, 2 / 3, 0.75, 0.6])


def test_compact_ranges():
    assert compact_ranges([3, 0, 1, 2, 7, 9, 10]) == "0–3, 7, 9–10"


def assert_png(path):
    assert path.exists() and path.read_bytes()[:8] == PNG_SIGNATURE and path.stat().st_size > 5000


def test_plots_are_written(tmp_path):
    assert_png(plot_exp1({"both": (9, 10), "neither": (0, 3)}, tmp_path / "exp1.png"))
    assert_png(plot_exp2({"top-down": (8, 10), "bottom-up-no-learning": (1, 10)},
                         tmp_path / "sub" / "exp2.png"))
    assert_png(plot_learning_curves({"exp1/both": [0, 1, 1, 1], "exp1/detector": [0, 0, 1]},
                                    tmp_path / "curves.png"))
    with pytest.raises(ReportInputError, match="results"):
        plot_exp1({"top-down": (1, 2)}, tmp_path / "bad.png")


def fill_store(store, condition, outcomes, first_seed, damaged=(), bound=()):
    for index, success in enumerate(outcomes):
        store.write_trial(TrialRecord(
            condition=condition, trial_index=index, seed=first_seed + index, success=success,
            read=success, reason=("read" if success else "bound" if index in bound else
                                  "damaged" if index in damaged else "not_read"), damaged=index in damaged,
            bound_hit=index in bound, detector_firings=1, sim_time_s=2.0, wall_time_s=5.0))


def test_report_is_built_from_the_store(tmp_path):
    db = tmp_path / DB_FILENAME
    with TrialStore(db) as store:
        fill_store(store, "exp1/both", [True] * 7 + [False] * 3, 1000, damaged={8})
        fill_store(store, "exp2/top-down", [False, True, True, True], 2000, bound={0})
        fill_store(store, "pilot", [True, False], 50)
        store.set_meta(META_SCENARIO_YAML, "card:\n  segments: 20\n")
    with TrialStore(db) as store:
        path = write_report(store, tmp_path / "report", machine="test box, 2 cores",
                            extra={"command": "cardswipe run"})
        summaries = summarize(store)
    text = path.read_text(encoding="utf-8")
    low, high = wilson_by_quadratic(7, 10)
    # first read at trial 0; one damaged trial (index 8, so none in the first half); the paper's: never
    # and 9 of the 10 completed (the damaged one did not): 7/9 successes among them
    assert (f"| exp1 | both | 0.93 (n=100) | 7/10 | 0.70 | [{low:.3f}, {high:.3f}] | no | 0 | 1 (0) | 8 | never | 0 | "
            "7/9 (0.78) |" in text)
    low, high = wilson_by_quadratic(3, 4)
    # one sequence reached the move bound, the three others read: 3/3 of the completed ones
    assert (f"| exp2 | top-down | 0.85 (n=100) | 3/4 | 0.75 | [{low:.3f}, {high:.3f}] | yes | 1 | 0 (0) | none | never | 1 "
            "| 3/3 (1.00) |" in text)
    assert "| - | pilot | - | 1/2 |" in text
    assert "exp1/both: 10 trials, seeds 1000–1009" in text
    assert "test box, 2 cores" in text and "command: cardswipe run" in text
    assert "segments: 20" in text
    assert "wall time (sum over trials): 80.0 s" in text
    for name in ("fig8_exp1.png", "fig9_exp2.png", "learning_curves.png"):
        assert f"]({name})" in text
        assert_png(tmp_path / "report" / name)
    assert list(summaries) == ["exp1/both", "exp2/top-down", "pilot"]
    assert summaries["exp1/both"].k == 7 and summaries["exp1/both"].damaged == 1
    assert summaries["exp1/both"].first_read == 0 and summaries["exp2/top-down"].first_read == 1
    assert summaries["pilot"].first_read == 0


def test_damage_by_half_and_no_read_are_reported(tmp_path):
    with TrialStore(tmp_path / DB_FILENAME) as store:
        fill_store(store, "exp1/learning", [False] * 3 + [True] * 3, 0, damaged={0, 1, 4})
        fill_store(store, "exp1/neither", [False] * 3, 10, damaged={0, 1, 2})
        summaries = summarize(store)
        text = write_report(store, tmp_path).read_text(encoding="utf-8")
    learning, neither = summaries["exp1/learning"], summaries["exp1/neither"]
    assert (learning.damaged, learning.damaged_first_half, learning.first_read) == (3, 2, 3)
    assert (neither.damaged, neither.damaged_first_half, neither.first_read) == (3, 2, None)
    assert neither.damage_rate == 1.0
    row = next(line for line in text.splitlines() if "| neither |" in line)
    assert "| none | 3 (2) | 0 | every time (3/3) |" in row
    assert learning.first_damage == 0 and neither.first_damage == 0


def test_paper_rate_outside_the_interval_is_flagged(tmp_path):
    with TrialStore(tmp_path / DB_FILENAME) as store:
        fill_store(store, "exp1/detector", [True] * 20, 0)
        text = write_report(store, tmp_path).read_text(encoding="utf-8")
    assert "| exp1 | detector | 0.22 (n=100) | 20/20 | 1.00 |" in text
    row = next(line for line in text.splitlines() if "| detector |" in line)
    assert row.split("|")[7].strip() == "no"
    assert not math.isnan(wilson_interval(20, 20)[0])


def test_empty_store_gives_a_report_without_figures(tmp_path):
    with TrialStore(tmp_path / DB_FILENAME) as store:
        text = write_report(store, tmp_path / "r").read_text(encoding="utf-8")
    assert "No trials stored yet." in text
    assert not (tmp_path / "r" / "fig8_exp1.png").exists()
