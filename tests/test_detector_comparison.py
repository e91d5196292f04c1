"""The alternative detectors and their scoring (detection/comparison.py), on fixed torques: no simulation."""

import numpy as np
import pytest

from cardswipe_drake.detection.background_model import BackgroundModel
from cardswipe_drake.detection.comparison import (
    FRANKA_COLLISION_THRESHOLDS, LATENCY_BUDGET_MS, ONSET_FORCE, WAM_MOTOR_LIMITS, Case, DetectorSpec, FreeSpace,
    Trace, evaluate, fp_rates, score_case)

RNG = np.random.default_rng(7)
T = RNG.normal(0.0, 1.0, size=(2000, 7))


def test_the_envelope_fires_only_beyond_k_times_the_calibration_deviation():
    fitted = DetectorSpec("envelope", "measured", k=2.0).fit(T)
    mean = T.mean(axis=0)
    bound = 2.0 * np.abs(T - mean).max(axis=0)
    inside = mean + 0.99 * bound * np.eye(7)
    outside = mean - 1.01 * bound * np.eye(7)
    assert not fitted.classify(inside).any() and fitted.classify(outside).all()


def test_the_fixed_limits_are_the_motor_limits_on_measured_and_frankas_on_residual():
    measured = DetectorSpec("fixed", "measured").fit(T)
    residual = DetectorSpec("fixed", "residual").fit(T)
    just_below = 0.99 * np.diag(WAM_MOTOR_LIMITS)
    assert not measured.classify(just_below).any() and measured.classify(1.01 * np.diag(WAM_MOTOR_LIMITS)).all()
    assert residual.classify(1.01 * np.diag(FRANKA_COLLISION_THRESHOLDS)).all()
    assert not residual.classify(0.99 * np.diag(FRANKA_COLLISION_THRESHOLDS)).any()


def test_the_pca_grid_is_the_papers_background_model():
    fitted = DetectorSpec("pca-grid", "residual", delta=0.5, components=3).fit(T)
    model = BackgroundModel.fit(T, delta=0.5, components=3, signal="residual")
    probe = RNG.normal(0.0, 3.0, size=(500, 7))
    assert np.array_equal(fitted.classify(probe), model.classify(probe)) and fitted.cells == len(model.cells)
    with pytest.raises(ValueError, match="kind"):
        DetectorSpec("neural", "measured").fit(T)


def _trace(force, fired_at=None, n=50, step=0.002):
    time = step * np.arange(n)
    torques = {"measured": np.zeros((n, 7)), "residual": np.zeros((n, 7))}
    if fired_at is not None:
        torques["measured"][fired_at:] = 1e3  # beyond any motor limit
    first = next((time[i] for i in range(n) if force[i] > 0.5), None)
    return Trace("case", time, torques, np.linspace(0.0, 10.0, n), np.zeros(n, bool), np.asarray(force), first)


def test_a_firing_is_scored_by_its_latency_from_the_first_contact():
    force = np.where(np.arange(50) >= 10, 2.0, 0.0)  # contact from sample 10
    trace = _trace(force, fired_at=15)
    wall = Case("wall", "wall", make=None)
    fixed = DetectorSpec("fixed", "measured").fit(T)
    score = score_case(trace, wall, fixed.classify(trace.torques["measured"]))
    assert score.detected and score.latency_ms == pytest.approx(10.0) and score.in_time
    assert score.bend_deg == pytest.approx(trace.bend_deg[15])
    late = score_case(trace, wall, np.arange(50) >= 10 + int(LATENCY_BUDGET_MS / 2) + 5)
    assert late.detected and not late.in_time


def test_a_firing_before_any_contact_is_a_false_alarm_and_none_is_a_miss():
    force = np.where(np.arange(50) >= 30, 2.0, 0.0)
    assert ONSET_FORCE < 2.0
    early = score_case(_trace(force), Case("wall", "wall", make=None), np.arange(50) >= 5)
    assert early.false_alarm and not early.detected
    missed = score_case(_trace(force), Case("wall", "wall", make=None), np.zeros(50, bool))
    assert missed.fired_s is None and not missed.detected and missed.fired_fraction == 0.0


def test_held_out_false_positives_count_samples_and_the_moves_they_would_stop():
    n = 100
    time = 0.002 * np.arange(n)
    torques = np.zeros((n, 7))
    torques[[12, 13, 60], 0] = 1e3  # two samples in move 1, one in move 3
    run = FreeSpace(seed=1, time=time, torques={"measured": torques}, move_starts=np.array([0.01, 0.05, 0.1, 0.15]))
    fitted = DetectorSpec("fixed", "measured").fit(T)
    samples_pct, moves_pct = fp_rates(fitted, [run])
    assert samples_pct == pytest.approx(3.0) and moves_pct == pytest.approx(50.0)


def test_evaluate_fits_on_the_first_n_calibration_samples():
    calibration = FreeSpace(seed=0, time=np.arange(len(T)) * 0.002, torques={"measured": T}, move_starts=np.array([0.0]))
    held_out = [FreeSpace(seed=1, time=np.arange(10) * 0.002, torques={"measured": np.zeros((10, 7))},
                          move_starts=np.array([0.0]))]
    score = evaluate(DetectorSpec("pca-grid", "measured"), calibration, 500, held_out, [], [])
    assert score.n == 500 and score.cells == len(BackgroundModel.fit(T[:500], delta=0.25, components=2).cells)
    assert score.fp_samples_pct == 0.0 and score.cases == []
