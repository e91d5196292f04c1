"""Tests for candidate sampling and the per-phase k-NN model (pure numpy / scikit-learn)."""

import numpy as np
import pytest

from cardswipe_drake.sequencing.learner import (
    LearnerInputError, PhaseModel, make_phase_models, sample_candidates)

N_JOINTS = 7


def embedded_rectangle(width=0.4, height=0.2, seed=0):
    """A width x height rectangle on a random plane of joint space, plus its frame.

    Returns anchors in cyclic order and (centre-free) basis so that a point q maps to
    rectangle coordinates ((q - a0) . e1 / width, (q - a0) . e2 / height).
    """
    rng = np.random.default_rng(seed)
    basis, _ = np.linalg.qr(rng.normal(size=(N_JOINTS, N_JOINTS)))
    e1, e2 = basis[:, 0], basis[:, 1]
    a0 = rng.uniform(-1, 1, N_JOINTS)
    anchors = np.array([a0, a0 + width * e1, a0 + width * e1 + height * e2, a0 + height * e2])
    return anchors, a0, e1, e2, basis[:, 2:]


def test_candidates_fill_the_rectangle_evenly_and_stay_on_it():
    anchors, a0, e1, e2, normals = embedded_rectangle()
    q = sample_candidates(anchors, 4000, np.random.default_rng(1))
    assert q.shape == (4000, N_JOINTS)
    u = (q - a0) @ e1 / 0.4
    v = (q - a0) @ e2 / 0.2
    assert np.all((u >= 0) & (u <= 1) & (v >= 0) & (v <= 1))
    np.testing.assert_allclose((q - a0) @ normals, 0.0, atol=1e-12)
    counts, _, _ = np.histogram2d(u, v, bins=4, range=[[0, 1], [0, 1]])
    # 250 expected per cell, binomial sd ~15: a 5-sd band.
    assert counts.min() > 175 and counts.max() < 325


def test_candidates_lie_in_the_convex_hull_of_skewed_anchors():
    optimize = pytest.importorskip("scipy.optimize")
    anchors = np.random.default_rng(3).uniform(-1.5, 1.5, (4, N_JOINTS))
    q = sample_candidates(anchors, 200, np.random.default_rng(4))
    low, high = anchors.min(axis=0), anchors.max(axis=0)
    assert np.all(q >= low - 1e-12) and np.all(q <= high + 1e-12)
    # q is in the hull iff q = A^T w with w >= 0, sum w = 1: a non-negative least-squares
    # problem with the sum constraint appended as a heavily weighted row.
    weight = 1e3
    system = np.vstack([anchors.T, weight * np.ones((1, 4))])
    for point in q:
        w, residual = optimize.nnls(system, np.append(point, weight))
        assert residual < 1e-8


def test_candidates_reach_every_corner_of_the_region():
    anchors = np.random.default_rng(5).uniform(-1, 1, (4, N_JOINTS))
    q = sample_candidates(anchors, 1000, np.random.default_rng(6))
    for i, corner in enumerate(anchors):
        # Within a tenth of the way along both edges that meet at this corner.
        reach = 0.1 * (np.linalg.norm(anchors[i - 1] - corner)
                       + np.linalg.norm(anchors[(i + 1) % 4] - corner))
        assert np.min(np.linalg.norm(q - corner, axis=1)) < reach


def test_sampling_is_reproducible_for_a_seed():
    anchors = np.random.default_rng(5).uniform(-1, 1, (4, N_JOINTS))
    first = sample_candidates(anchors, 50, np.random.default_rng(11))
    again = sample_candidates(anchors, 50, np.random.default_rng(11))
    other = sample_candidates(anchors, 50, np.random.default_rng(12))
    np.testing.assert_array_equal(first, again)
    assert not np.allclose(first, other)


@pytest.mark.parametrize("anchors, n, rng, field", [
    (np.zeros((3, N_JOINTS)), 10, np.random.default_rng(0), "anchors"),
    (np.full((4, N_JOINTS), np.nan), 10, np.random.default_rng(0), "anchors"),
    (np.zeros((4, N_JOINTS)), 0, np.random.default_rng(0), "n"),
    (np.zeros((4, N_JOINTS)), 10, None, "rng"),
])
def test_sampling_rejects_bad_input(anchors, n, rng, field):
    with pytest.raises(LearnerInputError, match=field):
        sample_candidates(anchors, n, rng)


def point(x, y=0.0):
    """A joint vector with the first two joints set and the rest zero."""
    q = np.zeros(N_JOINTS)
    q[0], q[1] = x, y
    return q


def test_model_without_data_predicts_the_prior():
    model = PhaseModel("slide")
    np.testing.assert_array_equal(model.predict_success(np.zeros((5, N_JOINTS))), 0.5)


def test_model_with_one_class_predicts_that_class_everywhere():
    model = PhaseModel("slide")
    model.record(point(0.0), True)
    np.testing.assert_array_equal(model.predict_success([point(5.0), point(-5.0)]), 1.0)
    model = PhaseModel("slide")
    for x in (0.0, 1.0, 2.0, 3.0):
        model.record(point(x), False)
    np.testing.assert_array_equal(model.predict_success([point(0.0), point(9.0)]), 0.0)


def test_model_with_fewer_samples_than_k_uses_them_all():
    model = PhaseModel("slide")
    model.record(point(0.0), True)
    model.record(point(1.0), False)
    # k is capped at 2 samples, and a vote of one each is 1/2 wherever the candidate is.
    np.testing.assert_allclose(model.predict_success([point(-3.0), point(0.4), point(7.0)]), 0.5)


def test_model_votes_among_the_three_nearest_destinations():
    model = PhaseModel("slide")
    for x in (0.0, 0.1, 0.2):
        model.record(point(x), True)
    for x in (1.0, 1.1, 1.2):
        model.record(point(x), False)
    # Neighbours by hand: left of 0 -> three successes; right of 1.2 -> three failures;
    # at 0.52 the three nearest are 0.2 (0.32), 0.1 (0.42) and 1.0 (0.48): two of three.
    np.testing.assert_allclose(
        model.predict_success([point(-0.5), point(1.5), point(0.52)]), [1.0, 0.0, 2 / 3])


def test_model_refits_only_after_new_data():
    model = PhaseModel("slide")
    for x, ok in ((0.0, True), (0.1, True), (1.0, False), (1.1, False)):
        model.record(point(x), ok)
    candidates = [point(0.05), point(1.05)]
    model.predict_success(candidates)
    model.predict_success(candidates)
    model.choose(np.array(candidates), np.random.default_rng(0))
    assert model.n_fits == 1
    model.record(point(2.0), False)
    model.predict_success(candidates)
    assert model.n_fits == 2


def test_feature_scale_changes_which_neighbour_is_nearest():
    candidate = [point(0.7, 0.6)]
    raw = PhaseModel("slide", n_neighbors=1)
    scaled = PhaseModel("slide", n_neighbors=1, feature_scale=[10, 1, 1, 1, 1, 1, 1])
    for model in (raw, scaled):
        model.record(point(0.0, 1.0), True)
        model.record(point(1.0, 0.0), False)
    # Raw: failure at distance 0.67 beats success at 0.81. Joint 0 divided by 10:
    # success at 0.41 beats failure at 0.60.
    assert raw.predict_success(candidate)[0] == 0.0
    assert scaled.predict_success(candidate)[0] == 1.0


def test_model_trained_on_one_corner_chooses_that_corner():
    anchors, a0, e1, e2, _ = embedded_rectangle(seed=2)
    model = PhaseModel("insert")
    history = sample_candidates(anchors, 300, np.random.default_rng(20))
    u = (history - a0) @ e1 / 0.4
    v = (history - a0) @ e2 / 0.2
    for q, in_corner in zip(history, (u > 0.75) & (v > 0.75)):
        model.record(q, bool(in_corner))
    for seed in range(10):
        rng = np.random.default_rng(seed)
        candidates = sample_candidates(anchors, 1000, rng)
        q = candidates[model.choose(candidates, rng)]
        assert (q - a0) @ e1 / 0.4 > 0.65 and (q - a0) @ e2 / 0.2 > 0.65


def test_ties_are_broken_at_random_and_reproducibly():
    model = PhaseModel("start")
    candidates = np.zeros((20, N_JOINTS))
    picks = [model.choose(candidates, np.random.default_rng(s)) for s in range(200)]
    assert len(set(picks)) == 20
    again = [model.choose(candidates, np.random.default_rng(s)) for s in range(200)]
    assert picks == again


def test_choice_among_ties_only_picks_the_best():
    model = PhaseModel("start")
    for x, ok in ((0.0, True), (0.1, True), (0.2, True), (5.0, False), (5.1, False), (5.2, False)):
        model.record(point(x), ok)
    candidates = np.array([point(5.0), point(0.1), point(4.9), point(0.05)])
    picks = {model.choose(candidates, np.random.default_rng(s)) for s in range(50)}
    assert picks == {1, 3}


def test_no_learning_is_uniform_and_ignores_the_data():
    model = PhaseModel("slide", learning=False)
    for x, ok in ((0.0, True), (0.1, True), (0.2, True), (5.0, False), (5.1, False), (5.2, False)):
        model.record(point(x), ok)
    candidates = np.array([point(0.1)] + [point(5.0)] * 9)
    rng = np.random.default_rng(0)
    counts = np.bincount([model.choose(candidates, rng) for _ in range(5000)], minlength=10)
    # 500 expected per candidate, binomial sd ~21: a 5-sd band. A learner would pick 0 always.
    assert counts.min() > 395 and counts.max() < 605
    assert model.n_samples == 6


def test_model_rejects_bad_records():
    model = PhaseModel("slide")
    model.record(point(0.0), True)
    with pytest.raises(LearnerInputError, match="destination"):
        model.record(np.zeros(3), False)
    with pytest.raises(LearnerInputError, match="success"):
        model.record(point(1.0), 1)
    with pytest.raises(LearnerInputError, match="candidates"):
        model.predict_success(np.zeros((2, 3)))
    with pytest.raises(LearnerInputError, match="feature_scale"):
        PhaseModel("slide", feature_scale=[1.0, -1.0])


def test_make_phase_models_gives_one_model_per_phase():
    models = make_phase_models(["start", "insert", "slide"], learning=True)
    assert list(models) == ["start", "insert", "slide"]
    assert all(m.learning and m.name == p for p, m in models.items())
    with pytest.raises(LearnerInputError, match="phases"):
        make_phase_models(["slide", "slide"], learning=True)
