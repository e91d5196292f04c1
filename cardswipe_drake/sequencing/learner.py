"""Candidate destinations and the per-phase k-NN outcome model (paper §V).

Each behavioural phase ends at a destination in joint space. The paper samples 1000 candidate
destinations "using the four anchor points" of the phase, asks a k-NN classifier (k = 3) for the
probability of success of each, and moves to the most promising one. This module holds those
two pure pieces; the sequencing rules (when a phase fails, where to backtrack) live in
`planner.py`.
"""

from __future__ import annotations

from typing import Optional

import numpy as np
from sklearn.neighbors import KNeighborsClassifier

from cardswipe_drake.scenario import SequencerConfig

N_CANDIDATES = SequencerConfig().candidates  # the scenario's sequencer.candidates (the paper: 1000)
N_NEIGHBORS = 3
UNINFORMED_PRIOR = 0.5


class LearnerInputError(ValueError):
    """A learner input has the wrong shape, type or value."""


def _as_anchor_array(anchors) -> np.ndarray:
    anchors = np.asarray(anchors, dtype=float)
    if anchors.ndim != 2 or anchors.shape[0] != 4 or anchors.shape[1] < 1:
        raise LearnerInputError(
            f"anchors: expected shape (4, n_joints) (four corners in joint space), got {anchors.shape}")
    if not np.all(np.isfinite(anchors)):
        raise LearnerInputError("anchors: expected finite joint angles, got NaN or inf")
    return anchors


def sample_candidates(anchors, n: int = N_CANDIDATES, rng: Optional[np.random.Generator] = None
                      ) -> np.ndarray:
    """Samples `n` destinations in the region spanned by a phase's four anchors.

    The anchors are the corners of a quadrilateral in joint space, given in cyclic order
    (a0 -> a1 -> a2 -> a3 around the quadrilateral, not along a diagonal). A candidate is the
    bilinear interpolation

        q(u, v) = (1-u)(1-v) a0 + u(1-v) a1 + u v a2 + (1-u) v a3,   (u, v) ~ U[0, 1]^2.

    Why bilinear rather than random convex combinations of the four points: the anchors were
    taught as the corners of a rectangle (Fig. 5), and the experimenter meant "somewhere in
    that rectangle". Bilinear sampling covers the rectangle evenly and keeps its shape, whereas
    Dirichlet-weighted convex combinations pile up in the middle and thin out at the corners and
    edges, where the paper's interesting destinations (the reader's corners) are. The bilinear
    weights are non-negative and sum to one, so every candidate still lies in the anchors'
    convex hull (and hence within their per-joint bounding box).

    Args:
        anchors: (4, n_joints) corners, radians, in cyclic order.
        n: number of candidates (the paper uses 1000).
        rng: numpy Generator; required so that runs are reproducible.

    Returns:
        (n, n_joints) array of joint-space destinations.
    """
    anchors = _as_anchor_array(anchors)
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise LearnerInputError(f"n: expected a positive integer number of candidates, got {n!r}")
    if not isinstance(rng, np.random.Generator):
        raise LearnerInputError(
            f"rng: expected a numpy.random.Generator (seeded explicitly), got {type(rng).__name__}")
    uv = rng.random((int(n), 2))
    u, v = uv[:, 0], uv[:, 1]
    weights = np.column_stack([(1 - u) * (1 - v), u * (1 - v), u * v, (1 - u) * v])
    return weights @ anchors


class PhaseModel:
    """Predictive model of one phase's outcome from the phase's joint-space destination.

    A scikit-learn `KNeighborsClassifier(n_neighbors=3)` trained on the destinations the robot
    has tried in this phase, labelled success / failure. It persists across sequences (the
    experiment runner owns it), so the robot keeps learning from trial to trial.

    Before the data can inform a choice the model says so honestly instead of guessing:
      - no samples: every candidate gets the prior `UNINFORMED_PRIOR` (0.5);
      - fewer samples than k: the classifier is fitted on what there is with k = n_samples
        (scikit-learn cannot use more neighbours than samples);
      - one class only: every candidate gets that class's probability (1 or 0).
    In all of these cases the predictions are constant, so `choose` falls through to its random
    tie-break and the robot explores uniformly, which is what the plain k-NN rule of the paper
    does in the same situation.

    Features are raw joint angles in radians, as in the paper. `feature_scale` (one positive
    number per joint) divides each joint before the distance is taken, for experiments where
    joints with small ranges should weigh as much as those with large ones; the default `None`
    keeps the paper's raw angles.

    With `learning=False` the model still stores what it is told (for the record) but `choose`
    picks uniformly at random, ignoring the data.
    """

    def __init__(self, name: str = "", learning: bool = True, n_neighbors: int = N_NEIGHBORS,
                 feature_scale=None):
        if isinstance(n_neighbors, bool) or not isinstance(n_neighbors, (int, np.integer)) \
                or n_neighbors < 1:
            raise LearnerInputError(f"n_neighbors: expected a positive integer, got {n_neighbors!r}")
        self.name = str(name)
        self.learning = bool(learning)
        self.n_neighbors = int(n_neighbors)
        self._scale = None
        if feature_scale is not None:
            scale = np.asarray(feature_scale, dtype=float)
            if scale.ndim != 1 or not np.all(np.isfinite(scale)) or np.any(scale <= 0):
                raise LearnerInputError(
                    "feature_scale: expected a 1-D array of positive finite numbers (one per joint),"
                    f" got {feature_scale!r}")
            self._scale = scale
        self._destinations: list[np.ndarray] = []
        self._labels: list[bool] = []
        self._classifier: Optional[KNeighborsClassifier] = None
        self._constant_probability: Optional[float] = UNINFORMED_PRIOR
        self._stale = False
        self._n_fits = 0

    # --- data -------------------------------------------------------------------------------
    @property
    def n_joints(self) -> Optional[int]:
        """Dimension of the destinations seen so far (None before the first record)."""
        return self._destinations[0].shape[0] if self._destinations else None

    @property
    def n_samples(self) -> int:
        return len(self._labels)

    @property
    def n_successes(self) -> int:
        return int(sum(self._labels))

    @property
    def n_failures(self) -> int:
        return self.n_samples - self.n_successes

    @property
    def destinations(self) -> np.ndarray:
        """(n_samples, n_joints) copy of the recorded destinations."""
        if not self._destinations:
            return np.zeros((0, 0))
        return np.array(self._destinations)

    @property
    def labels(self) -> np.ndarray:
        """(n_samples,) bool copy of the recorded outcomes (True = success)."""
        return np.array(self._labels, dtype=bool)

    @property
    def n_fits(self) -> int:
        """How many times the classifier was (re)fitted; it refits only after new data."""
        return self._n_fits

    def record(self, destination, success: bool) -> None:
        """Adds one labelled destination; the classifier refits lazily on the next query."""
        destination = np.array(destination, dtype=float)
        if destination.ndim != 1 or destination.size == 0:
            raise LearnerInputError(
                f"destination: expected a 1-D joint vector, got shape {np.shape(destination)}")
        if not np.all(np.isfinite(destination)):
            raise LearnerInputError("destination: expected finite joint angles, got NaN or inf")
        if self.n_joints is not None and destination.shape[0] != self.n_joints:
            raise LearnerInputError(
                f"destination: expected {self.n_joints} joints like earlier records,"
                f" got {destination.shape[0]}")
        self._check_scale_size(destination.shape[0], "destination")
        if not isinstance(success, (bool, np.bool_)):
            raise LearnerInputError(f"success: expected a bool, got {success!r}")
        self._destinations.append(destination)
        self._labels.append(bool(success))
        self._stale = True

    # --- prediction ---------------------------------------------------------------------------
    def predict_success(self, candidates) -> np.ndarray:
        """Predicted probability of success, shape (n_candidates,), from the data so far."""
        candidates = self._check_candidates(candidates)
        self._refit_if_stale()
        if self._constant_probability is not None:
            return np.full(candidates.shape[0], self._constant_probability)
        proba = self._classifier.predict_proba(self._features(candidates))
        success_column = list(self._classifier.classes_).index(True)
        return proba[:, success_column]

    def choose(self, candidates, rng: np.random.Generator) -> int:
        """Index of the candidate with the highest predicted success; ties broken with `rng`."""
        candidates = self._check_candidates(candidates)
        if not isinstance(rng, np.random.Generator):
            raise LearnerInputError(
                f"rng: expected a numpy.random.Generator, got {type(rng).__name__}")
        if not self.learning:
            return int(rng.integers(candidates.shape[0]))
        probability = self.predict_success(candidates)
        # k-NN probabilities are multiples of 1/k, so exact ties are the norm; the tolerance
        # only guards against float noise in the division.
        best = np.flatnonzero(probability >= probability.max() - 1e-12)
        return int(best[rng.integers(best.size)])

    # --- internals ----------------------------------------------------------------------------
    def _features(self, q: np.ndarray) -> np.ndarray:
        return q if self._scale is None else q / self._scale

    def _refit_if_stale(self) -> None:
        if not self._stale:
            return
        self._stale = False
        labels = np.array(self._labels, dtype=bool)
        if labels.size == 0:
            self._classifier, self._constant_probability = None, UNINFORMED_PRIOR
            return
        if labels.all() or not labels.any():
            self._classifier, self._constant_probability = None, float(labels[0])
            return
        classifier = KNeighborsClassifier(n_neighbors=min(self.n_neighbors, labels.size))
        classifier.fit(self._features(np.array(self._destinations)), labels)
        self._classifier, self._constant_probability = classifier, None
        self._n_fits += 1

    def _check_candidates(self, candidates) -> np.ndarray:
        candidates = np.asarray(candidates, dtype=float)
        if candidates.ndim != 2 or candidates.shape[0] < 1:
            raise LearnerInputError(
                f"candidates: expected shape (n_candidates >= 1, n_joints), got {candidates.shape}")
        if self.n_joints is not None and candidates.shape[1] != self.n_joints:
            raise LearnerInputError(
                f"candidates: expected {self.n_joints} joints like the recorded destinations,"
                f" got {candidates.shape[1]}")
        self._check_scale_size(candidates.shape[1], "candidates")
        return candidates

    def _check_scale_size(self, n_joints: int, field: str) -> None:
        if self._scale is not None and self._scale.shape[0] != n_joints:
            raise LearnerInputError(
                f"{field}: has {n_joints} joints but feature_scale has {self._scale.shape[0]}")

    def __repr__(self) -> str:
        return (f"PhaseModel(name={self.name!r}, learning={self.learning}, "
                f"samples={self.n_samples}, successes={self.n_successes})")


def make_phase_models(phases, learning: bool, n_neighbors: int = N_NEIGHBORS,
                      feature_scale=None) -> dict[str, PhaseModel]:
    """One fresh `PhaseModel` per phase name, for an experiment runner to carry across trials."""
    phases = list(phases)
    if not phases or len(set(phases)) != len(phases):
        raise LearnerInputError(f"phases: expected a non-empty list of distinct names, got {phases!r}")
    return {phase: PhaseModel(phase, learning, n_neighbors, feature_scale) for phase in phases}
