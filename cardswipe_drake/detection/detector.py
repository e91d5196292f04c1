"""Constrained-movement detection from joint torques (paper §IV).

`BackgroundModel` is the background calibration model of §IV-A: the mean torque M (eq. 1), the first
principal components P of cov(T) (eq. 2-4) and the set S of occupied integer cells in the space of those
components (eq. 5-7). `ConstraintDetector` is the real-time test of §IV-B (eq. 8-10) as a 500 Hz Drake
LeafSystem with a latch.

Rounding. The paper's `round` is applied with round-half-to-even (`np.rint` in the vectorised paths, Python's
built-in `round` in the per-sample path): the two agree exactly on every IEEE double, so the LeafSystem and
`classify` can never disagree about a tie, and both are odd functions, so the cells do not depend on the
(arbitrary) sign of a principal component. `np.floor(x + 0.5)` would be neither (it maps -0.5 to 0 but 0.5 to
1, and 0.49999999999999994 + 0.5 rounds up to 1.0 before the floor). Ties have measure zero on real torques; the
paper's worked example, (0.83, -6.3) -> (0, -2) and (0.83, 5.9) -> (0, 1), comes out the same under any rule.

Arithmetic. Every path (fit, `classify`, `cell`, the LeafSystem) computes the coordinates with the same IEEE
operations in the same order: c_i = (((0 + (τ_1 - M_1)·P_i1) + (τ_2 - M_2)·P_i2) + ...), then round(δ·c_i). So
the detector running in a diagram and the model evaluated offline give bit-identical cells and never disagree at
a cell edge (a BLAS matmul promises no summation order).

Non-finite torque (NaN or inf on any joint) has no cell and always counts as constrained (fail safe).
"""

from __future__ import annotations

import math
import operator
import os
import tempfile
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Union

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

NUM_JOINTS = 7
FORMAT_VERSION = 1
SIGNALS = ("measured", "residual")

# An orthonormal basis from an SVD is orthonormal to ~1e-15; a file edited by hand or written in float32 is not.
_ORTHONORMAL_TOLERANCE = 1e-9
# `classify` encodes a cell as its float64 index in S's bounding box, exact below 2**53; a larger box (only a
# pathological model has one) falls back to set lookups.
_MAX_KEY_SPACE = 2**53

PathLike = Union[str, os.PathLike]


class BackgroundModelError(ValueError):
    """A BackgroundModel field is invalid. `field` names it."""

    def __init__(self, field_name: str, message: str):
        super().__init__(f"BackgroundModel.{field_name}: {message}")
        self.field = field_name
        self.detail = message


class BackgroundModelFileError(ValueError):
    """A background-model file cannot be loaded. `path` and `field` (or None) say where."""

    def __init__(self, path: PathLike, field_name: Optional[str], message: str):
        where = f"field '{field_name}': " if field_name else ""
        super().__init__(f"background model file {os.fspath(path)!r}: {where}{message}")
        self.path = os.fspath(path)
        self.field = field_name


# ---------------------------------------------------------------------------------------------------------------
# Field validation, shared by the constructor and `load` so both reject the same things with the same words.


def _finite_float_array(name: str, value, shape_text: str) -> np.ndarray:
    array = np.asarray(value)
    if array.dtype.kind not in "fiu":
        raise BackgroundModelError(name, f"expected a real-valued array {shape_text}, got dtype {array.dtype}")
    array = array.astype(np.float64)
    if not np.all(np.isfinite(array)):
        raise BackgroundModelError(name, f"contains NaN or inf ({np.count_nonzero(~np.isfinite(array))} entries)")
    return array


def _validated_mean(value) -> np.ndarray:
    mean = _finite_float_array("mean", value, f"of shape ({NUM_JOINTS},)")
    if mean.shape != (NUM_JOINTS,):
        raise BackgroundModelError("mean", f"expected shape ({NUM_JOINTS},), got {mean.shape}")
    return mean


def _validated_components(value) -> np.ndarray:
    components = _finite_float_array("components", value, f"of shape (k, {NUM_JOINTS})")
    if components.ndim != 2 or components.shape[1] != NUM_JOINTS or not 1 <= components.shape[0] <= NUM_JOINTS:
        raise BackgroundModelError(
            "components", f"expected shape (k, {NUM_JOINTS}) with 1 <= k <= {NUM_JOINTS}, got {components.shape}")
    gram_error = np.max(np.abs(components @ components.T - np.eye(components.shape[0])))
    if gram_error > _ORTHONORMAL_TOLERANCE:
        raise BackgroundModelError(
            "components", f"rows are not orthonormal (max |P P^T - I| = {gram_error:.3g} > {_ORTHONORMAL_TOLERANCE})")
    return components


def _validated_delta(value) -> float:
    try:
        delta = float(value)
    except (TypeError, ValueError):
        raise BackgroundModelError("delta", f"expected a positive number, got {value!r}") from None
    if not math.isfinite(delta) or delta <= 0.0:
        raise BackgroundModelError("delta", f"expected a finite number > 0, got {delta!r}")
    return delta


def _validated_cells(value, k: int) -> frozenset:
    cells = set()
    for entry in value:
        try:
            cell = tuple(operator.index(c) for c in entry)
        except TypeError:
            raise BackgroundModelError("cells", f"entries must be tuples of integers, got {entry!r}") from None
        if len(cell) != k:
            raise BackgroundModelError("cells", f"expected {k} integers per cell (one per component), got {entry!r}")
        cells.add(cell)
    if not cells:
        raise BackgroundModelError("cells", "is empty: every torque would count as constrained")
    return frozenset(cells)


def _validated_explained_variance_ratio(value) -> Optional[np.ndarray]:
    if value is None:
        return None
    ratio = _finite_float_array("explained_variance_ratio", value, f"of shape ({NUM_JOINTS},)")
    if ratio.shape != (NUM_JOINTS,):
        raise BackgroundModelError("explained_variance_ratio", f"expected shape ({NUM_JOINTS},), got {ratio.shape}")
    if np.any(ratio < 0.0) or np.any(ratio > 1.0 + 1e-12):
        raise BackgroundModelError("explained_variance_ratio", f"expected values in [0, 1], got {ratio}")
    return ratio


def _validated_signal(value) -> str:
    if value not in SIGNALS:
        raise BackgroundModelError("signal", f"expected one of {SIGNALS}, got {value!r}")
    return str(value)


def _coordinates_by_joint(T: np.ndarray, mean: np.ndarray, components: np.ndarray) -> np.ndarray:
    """(T - M)·P^T for T (n × 7) as a (k × n) array, in the order of `_coordinates_of_one`.

    Non-finite or huge torques give non-finite coordinates, silently: callers treat those as constrained."""
    coordinates = np.zeros((components.shape[0], T.shape[0]))
    deviation = np.empty(T.shape[0])
    term = np.empty(T.shape[0])
    with np.errstate(invalid="ignore", over="ignore"):
        for joint, (joint_mean, column) in enumerate(zip(mean.tolist(), components.T.tolist())):
            np.subtract(T[:, joint], joint_mean, out=deviation)
            for coefficient, accumulator in zip(column, coordinates):
                np.multiply(deviation, coefficient, out=term)
                accumulator += term
    return coordinates


def _coordinates_of_one(tau: list, mean: list, component_rows: list) -> list:
    """(τ - M)·P^T for one torque in Python floats: c_i = ((0 + (τ_1 - M_1)·P_i1) + ...) + (τ_7 - M_7)·P_i7.

    Used per sample by the detector; for 7 × k numbers plain floats beat numpy's per-call overhead."""
    coordinates = []
    for row in component_rows:
        c = 0.0
        for t, m, p in zip(tau, mean, row):
            c += (t - m) * p
        coordinates.append(c)
    return coordinates


def _cell_of_one(coordinates: list, delta: float) -> Optional[tuple]:
    """round(δ·c) per coordinate (eq. 8-9), or None if a coordinate is not finite."""
    try:
        return tuple([round(delta * c) for c in coordinates])
    except (ValueError, OverflowError):  # round() of NaN or inf
        return None


def _read_only(array: np.ndarray) -> np.ndarray:
    array = np.array(array, dtype=np.float64, copy=True)
    array.flags.writeable = False
    return array


# ---------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class BackgroundModel:
    """The background calibration model of paper §IV-A.

    Construct it with `BackgroundModel.fit(T)` from free-space torques, or directly (e.g. the paper's worked
    example) as `BackgroundModel(mean, components, cells, delta=0.25, explained_variance_ratio=None,
    n_samples=0, scenario="", signal="measured")`; arguments are validated and copied (arrays become read-only).

    Attributes:
        mean: (7,) M, the mean torque per joint, N·m (eq. 1).
        components: (k, 7) the rows P^(1..k), orthonormal principal directions of cov(T) (eq. 2-4).
        cells: frozenset of k-tuples of int, S (eq. 5-7).
        delta: the discretisation sensitivity δ, 1/N·m (paper: 1/4); a cell is 1/δ N·m wide.
        explained_variance_ratio: (7,) variance fraction of every principal component, or None if unknown.
        n_samples: n, the number of torque vectors the model was fitted on (0 if built directly).
        scenario: the scenario it was calibrated in (name or YAML text), for provenance.
        signal: "measured" (raw joint torque) or "residual" (measured minus expected torque).
    """

    mean: np.ndarray
    components: np.ndarray
    cells: frozenset
    delta: float = 0.25
    explained_variance_ratio: Optional[np.ndarray] = None
    n_samples: int = 0
    scenario: str = ""
    signal: str = "measured"

    # Precomputed once: M and P as Python lists for the per-sample path; for `classify`, S's bounding box
    # [low, high] per component, the row-major strides that number the box's cells, and S's numbers sorted.
    _mean_list: list = field(init=False, repr=False)
    _component_rows: list = field(init=False, repr=False)
    _box_low: np.ndarray = field(init=False, repr=False)
    _box_high: np.ndarray = field(init=False, repr=False)
    _box_strides: Optional[np.ndarray] = field(init=False, repr=False)
    _sorted_keys: Optional[np.ndarray] = field(init=False, repr=False)

    def __post_init__(self):
        components = _validated_components(self.components)
        values = dict(
            mean=_read_only(_validated_mean(self.mean)),
            components=_read_only(components),
            cells=_validated_cells(self.cells, components.shape[0]),
            delta=_validated_delta(self.delta),
            explained_variance_ratio=_validated_explained_variance_ratio(self.explained_variance_ratio),
            n_samples=int(self.n_samples),
            scenario=str(self.scenario),
            signal=_validated_signal(self.signal),
        )
        if values["explained_variance_ratio"] is not None:
            values["explained_variance_ratio"] = _read_only(values["explained_variance_ratio"])
        if values["n_samples"] < 0:
            raise BackgroundModelError("n_samples", f"expected >= 0, got {values['n_samples']}")
        for name, value in values.items():
            object.__setattr__(self, name, value)
        self._precompute_lookup()

    def _precompute_lookup(self):
        object.__setattr__(self, "_mean_list", self.mean.tolist())
        object.__setattr__(self, "_component_rows", self.components.tolist())
        cell_array = self.cell_array()
        low = cell_array.min(axis=0)
        high = cell_array.max(axis=0)
        extent = [int(h) - int(lo) + 1 for lo, h in zip(low, high)]
        object.__setattr__(self, "_box_low", low.astype(np.float64))
        object.__setattr__(self, "_box_high", high.astype(np.float64))
        if math.prod(extent) < _MAX_KEY_SPACE:
            strides = np.cumprod([1] + extent[:0:-1])[::-1].astype(np.float64)
            keys = np.sort((cell_array - low).astype(np.float64) @ strides)
            object.__setattr__(self, "_box_strides", strides)
            object.__setattr__(self, "_sorted_keys", keys)
        else:
            object.__setattr__(self, "_box_strides", None)
            object.__setattr__(self, "_sorted_keys", None)

    # -- construction ---------------------------------------------------------------------------------------

    @classmethod
    def fit(cls, T, delta: float = 0.25, components: int = 2, scenario_name: str = "",
            signal: str = "measured") -> "BackgroundModel":
        """Fits the model to torques T (n × 7, N·m) recorded while moving in free space (eq. 1-7).

        The principal directions are the first `components` columns of U from the SVD of cov(T) (eq. 2); each
        is given the sign that makes its largest-magnitude entry positive, so the same T always gives the same
        model. Raises BackgroundModelError for T that is not (n >= 2) × 7, has NaN/inf, or has no variance.
        """
        T = np.asarray(T)
        if T.ndim != 2 or T.shape[1] != NUM_JOINTS or T.shape[0] < 2:
            raise BackgroundModelError("T", f"expected torques of shape (n >= 2, {NUM_JOINTS}), got {T.shape}")
        if T.dtype.kind not in "fiu":
            raise BackgroundModelError("T", f"expected real-valued torques, got dtype {T.dtype}")
        T = T.astype(np.float64, copy=False)
        bad_rows = np.count_nonzero(~np.all(np.isfinite(T), axis=1))
        if bad_rows:
            raise BackgroundModelError("T", f"{bad_rows} of {T.shape[0]} torque vectors contain NaN or inf")
        if not isinstance(components, (int, np.integer)) or not 1 <= components <= NUM_JOINTS:
            raise BackgroundModelError("components", f"expected an integer in [1, {NUM_JOINTS}], got {components!r}")
        delta = _validated_delta(delta)

        mean = T.mean(axis=0)
        U, variances, _ = np.linalg.svd(np.cov(T, rowvar=False))
        total_variance = variances.sum()
        if not total_variance > 0.0:
            raise BackgroundModelError("T", "has zero variance: the torques never change")
        directions = U[:, :components].T.copy()
        largest = np.argmax(np.abs(directions), axis=1)
        directions *= np.sign(directions[np.arange(components), largest])[:, None]

        occupied = set(zip(*np.rint(delta * _coordinates_by_joint(T, mean, directions)).astype(np.int64).tolist()))
        return cls(mean=mean, components=directions, cells=occupied, delta=delta,
                   explained_variance_ratio=variances / total_variance, n_samples=T.shape[0],
                   scenario=scenario_name, signal=signal)

    # -- queries --------------------------------------------------------------------------------------------

    @property
    def num_components(self) -> int:
        return self.components.shape[0]

    def cell_array(self) -> np.ndarray:
        """S as an (m × k) int64 array, rows in lexicographic order."""
        return np.array(sorted(self.cells), dtype=np.int64).reshape(len(self.cells), self.num_components)

    def project(self, tau) -> np.ndarray:
        """PCA coordinates (tau - M)·P^T, unscaled, N·m: (k,) for one torque (7,), (n, k) for (n, 7)."""
        tau = np.asarray(tau, dtype=np.float64)
        if tau.shape == (NUM_JOINTS,):
            return np.array(_coordinates_of_one(tau.tolist(), self._mean_list, self._component_rows))
        if tau.ndim != 2 or tau.shape[1] != NUM_JOINTS:
            raise ValueError(f"project: expected torque of shape ({NUM_JOINTS},) or (n, {NUM_JOINTS}), got {tau.shape}")
        return _coordinates_by_joint(tau, self.mean, self.components).T

    def _rounded_cells(self, T: np.ndarray) -> np.ndarray:
        """round(δ·(T - M)·P^T) of eq. 6-9 as floats, (k × n); NaN or ±inf where T is not finite."""
        with np.errstate(over="ignore"):
            return np.rint(self.delta * _coordinates_by_joint(T, self.mean, self.components))

    def cell(self, tau) -> Optional[tuple]:
        """(x(τ), y(τ), ...) of eq. 8-9 for one torque τ (7,), or None if τ is not finite (it has no cell)."""
        tau = self._as_single_torque(tau).tolist()
        return _cell_of_one(_coordinates_of_one(tau, self._mean_list, self._component_rows), self.delta)

    def is_constrained(self, tau) -> bool:
        """MoveConstrained(τ) of eq. 10: True if τ's cell is not in S (or τ is not finite)."""
        cell = self.cell(tau)
        return cell is None or cell not in self.cells

    def classify(self, T) -> np.ndarray:
        """Eq. 10 for every row of T (n × 7): bool (n,), True = constrained. NaN/inf rows are constrained."""
        T = np.asarray(T, dtype=np.float64)
        if T.ndim != 2 or T.shape[1] != NUM_JOINTS:
            raise ValueError(f"classify: expected torques of shape (n, {NUM_JOINTS}), got {T.shape}")
        rounded = self._rounded_cells(T)
        # Outside S's bounding box means outside S; NaN fails every comparison, so non-finite rows land here too.
        in_box = np.ones(T.shape[0], dtype=bool)
        for values, low, high in zip(rounded, self._box_low, self._box_high):
            in_box &= (values >= low) & (values <= high)
        if self._sorted_keys is None:
            constrained = np.ones(T.shape[0], dtype=bool)
            rows = np.flatnonzero(in_box)
            cells = self.cells
            constrained[rows] = [tuple(c) not in cells for c in rounded[:, rows].T.astype(np.int64).tolist()]
            return constrained
        keys = np.zeros(T.shape[0])
        with np.errstate(invalid="ignore"):  # inf - inf on rows outside the box, overwritten below
            for values, low, stride in zip(rounded, self._box_low, self._box_strides):
                keys += (values - low) * stride
        keys[~in_box] = -1.0  # no cell of S has a negative key
        slot = np.minimum(np.searchsorted(self._sorted_keys, keys), self._sorted_keys.size - 1)
        return self._sorted_keys[slot] != keys

    @staticmethod
    def _as_single_torque(tau) -> np.ndarray:
        tau = np.asarray(tau, dtype=np.float64)
        if tau.shape != (NUM_JOINTS,):
            raise ValueError(f"expected one torque vector of shape ({NUM_JOINTS},), got {tau.shape}")
        return tau

    def __repr__(self) -> str:
        ratio = "unknown" if self.explained_variance_ratio is None else \
            f"{100 * self.explained_variance_ratio[:self.num_components].sum():.1f}%"
        return (f"BackgroundModel(k={self.num_components}, delta={self.delta}, |S|={len(self.cells)}, "
                f"n_samples={self.n_samples}, explained={ratio}, signal={self.signal!r})")

    # -- files ----------------------------------------------------------------------------------------------

    def save(self, path: PathLike) -> Path:
        """Writes the model to `path` as .npz of plain arrays (no pickle), atomically; returns the path."""
        path = Path(path)
        ratio = np.empty(0) if self.explained_variance_ratio is None else self.explained_variance_ratio
        arrays = dict(
            format_version=np.array(FORMAT_VERSION, dtype=np.int64),
            delta=np.array(self.delta, dtype=np.float64),
            mean=self.mean,
            components=self.components,
            cells=self.cell_array(),
            explained_variance_ratio=ratio,
            n_samples=np.array(self.n_samples, dtype=np.int64),
            scenario=np.array(self.scenario, dtype=np.str_),
            signal=np.array(self.signal, dtype=np.str_),
        )
        # Parallel experiment runs may read the file while it is being replaced: never expose a partial file.
        fd, temporary = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as f:
                np.savez(f, **arrays)
            os.chmod(temporary, 0o644)  # mkstemp's 0600 would make the model unreadable to other users
            os.replace(temporary, path)
        except BaseException:
            if os.path.exists(temporary):
                os.unlink(temporary)
            raise
        return path

    @classmethod
    def load(cls, path: PathLike) -> "BackgroundModel":
        """Reads a model written by `save`. Raises BackgroundModelFileError naming the file and the field."""
        fields = _read_npz_fields(path)
        version = _scalar(path, fields, "format_version", "i")
        if version != FORMAT_VERSION:
            raise BackgroundModelFileError(path, "format_version",
                                           f"unknown version {version} (this code reads {FORMAT_VERSION})")
        components = fields["components"]
        if components.ndim != 2:
            raise BackgroundModelFileError(path, "components",
                                           f"expected shape (k, {NUM_JOINTS}), got {components.shape}")
        cells = fields["cells"]
        if cells.dtype.kind not in "iu":
            raise BackgroundModelFileError(path, "cells", f"expected an integer array, got dtype {cells.dtype}")
        if cells.ndim != 2 or cells.shape[1] != components.shape[0]:
            raise BackgroundModelFileError(
                path, "cells", f"expected shape (m, {components.shape[0]}) (k from components), got {cells.shape}")
        ratio = fields["explained_variance_ratio"]
        try:
            return cls(
                mean=fields["mean"],
                components=components,
                cells=map(tuple, cells.tolist()),
                delta=_scalar(path, fields, "delta", "fiu"),
                explained_variance_ratio=None if ratio.shape == (0,) else ratio,
                n_samples=_scalar(path, fields, "n_samples", "iu"),
                scenario=_scalar(path, fields, "scenario", "U"),
                signal=_scalar(path, fields, "signal", "U"),
            )
        except BackgroundModelError as error:
            raise BackgroundModelFileError(path, error.field, error.detail) from None


_FILE_FIELDS = ("format_version", "delta", "mean", "components", "cells", "explained_variance_ratio",
                "n_samples", "scenario", "signal")


_READ_ERRORS = (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError)


def _read_npz_fields(path: PathLike) -> dict:
    if not os.path.isfile(path):
        raise BackgroundModelFileError(path, None, "no such file")
    with open(path, "rb") as f:
        is_npy = f.read(6) == b"\x93NUMPY"
    if is_npy:
        raise BackgroundModelFileError(path, None, "is a single .npy array, not an .npz archive")
    # Checked before np.load, which would call a non-zip file "pickled data" and suggest loading it unsafely.
    if not zipfile.is_zipfile(path):
        raise BackgroundModelFileError(path, None, "truncated or corrupt: not a readable .npz (zip) archive")
    fields = {}
    try:
        with np.load(path, allow_pickle=False) as archive:
            for name in _FILE_FIELDS:
                if name not in archive.files:
                    raise BackgroundModelFileError(path, name, "missing")
                try:
                    fields[name] = archive[name]
                except _READ_ERRORS as error:  # a damaged member, or an object array that would need pickle
                    raise BackgroundModelFileError(path, name, _unreadable(error)) from None
    except BackgroundModelFileError:
        raise
    except _READ_ERRORS as error:
        raise BackgroundModelFileError(path, None, f"truncated or corrupt ({type(error).__name__}: {error})"
                                       ) from None
    return fields


def _unreadable(error: Exception) -> str:
    """Why a member cannot be read, without numpy's advice to allow pickles (never load a pickle)."""
    if "allow_pickle" in str(error) or "pickle" in str(error).lower():
        return "holds Python objects (pickled data), which are never loaded; write the file again with " \
               "`cardswipe calibrate`"
    return f"unreadable ({type(error).__name__}: {error})"


def load_torques(path: PathLike) -> tuple:
    """(torques (n, 7), times (n,)) from the plain-array `*.torques.npz` that `cardswipe calibrate` writes beside
    its model. Raises BackgroundModelFileError naming the file (never suggests allow_pickle: never load a
    pickle)."""
    if not os.path.isfile(path):
        raise BackgroundModelFileError(path, None, "no such file (written by `cardswipe calibrate` beside the model)")
    if not zipfile.is_zipfile(path):
        raise BackgroundModelFileError(path, None, "truncated or corrupt: not a readable .npz (zip) archive; "
                                                   "rerun `cardswipe calibrate` to write it again")
    try:
        with np.load(path, allow_pickle=False) as archive:
            missing = [name for name in ("torques", "times") if name not in archive.files]
            if missing:
                raise BackgroundModelFileError(path, missing[0], "missing")
            torques, times = archive["torques"], archive["times"]
    except BackgroundModelFileError:
        raise
    except _READ_ERRORS as error:
        raise BackgroundModelFileError(path, None, _unreadable(error)) from None
    if torques.dtype.kind != "f" or torques.ndim != 2 or torques.shape[1] != NUM_JOINTS:
        raise BackgroundModelFileError(path, "torques", f"expected floats of shape (n, {NUM_JOINTS}), got "
                                                        f"{torques.dtype} {torques.shape}")
    if times.dtype.kind != "f" or times.shape != (torques.shape[0],):
        raise BackgroundModelFileError(path, "times", f"expected {torques.shape[0]} floats, got {times.dtype} "
                                                      f"{times.shape}")
    return torques, times


def _scalar(path: PathLike, fields: dict, name: str, kinds: str):
    value = fields[name]
    if value.shape != () or value.dtype.kind not in kinds:
        raise BackgroundModelFileError(path, name, f"expected a scalar of kind {kinds!r}, got "
                                                   f"shape {value.shape} dtype {value.dtype}")
    if value.dtype.kind == "f" and not np.isfinite(value):
        raise BackgroundModelFileError(path, name, f"is {value}")
    return value.item()


# ---------------------------------------------------------------------------------------------------------------


def _constant(values) -> np.ndarray:
    array = np.array(values, dtype=np.float64)
    array.flags.writeable = False
    return array


class ConstraintDetector(LeafSystem):
    """Real-time constrained-movement detector (paper §IV-B, eq. 8-10), with a latch.

    Every `period` seconds (default 2 ms, the WAM's 500 Hz) it projects the input torque τ onto the model's
    principal components, c = (τ - M)·P^T (eq. 8-9 before rounding), takes the cell round(δ·c) and tests it
    against S (eq. 10). A sample outside S sets `constrained` (latched) until the latch is reset, by
    `ResetLatch(context)` or by a change of the `move_index` input. Non-finite torque counts as constrained.

    All outputs are discrete state, so none depends directly on an input: wiring `constrained` into a sequencer
    that drives `move_index` makes no algebraic loop. The value computed at sample time t_k shows on the outputs
    from t_k on; with a fixed torque, the output is current after at most one period.

    Input ports:
        torque (7): joint torque τ, N·m, the same signal the model was fitted on (`model.signal`).
        move_index (1, optional): any finite number that changes at each new move; a change clears the latch
            (and a constrained sample in that same step sets it again). Unconnected: only ResetLatch clears it.
    Output ports:
        constrained (1): 1.0 once a constrained sample has been seen since the last reset, else 0.0.
        constrained_now (1): 1.0 if the latest sample is constrained (eq. 10), else 0.0.
        pca_coordinates (k): c = (τ - M)·P^T of the latest sample, N·m (not finite for non-finite torque).
        cell (k): round(δ·c) of the latest sample as floats (NaN for non-finite torque).
        first_detection_time (1): sample time of the first constrained sample since the last reset, s;
            NaN until the detector fires.

    Cost per sample is constant: a few Python float operations, one set lookup of a tuple of ints, and a
    handful of state writes (see scripts/bench_detector.py for the measured µs).
    """

    def __init__(self, model: BackgroundModel, period: float = 0.002):
        super().__init__()
        if not isinstance(model, BackgroundModel):
            raise TypeError(f"ConstraintDetector: expected a BackgroundModel, got {type(model).__name__}")
        if not (isinstance(period, (int, float)) and math.isfinite(period) and period > 0):
            raise ValueError(f"ConstraintDetector.period: expected a finite number of seconds > 0, got {period!r}")
        self._model = model
        k = model.num_components
        self._mean = model.mean.tolist()
        self._component_rows = model.components.tolist()
        self._delta = model.delta
        self._cells = model.cells
        # set_value copies an ndarray twice as fast as it converts a list; these constants are never written.
        self._nan_cell = _constant([math.nan] * k)
        self._one, self._zero, self._nan = _constant([1.0]), _constant([0.0]), _constant([math.nan])

        self._torque_port = self.DeclareVectorInputPort("torque", NUM_JOINTS)
        self._move_index_port = self.DeclareVectorInputPort("move_index", 1)

        self._constrained_state = self.DeclareDiscreteState(1)
        self._now_state = self.DeclareDiscreteState(1)
        self._coordinates_state = self.DeclareDiscreteState(k)
        self._cell_state = self.DeclareDiscreteState(k)
        self._first_time_state = self.DeclareDiscreteState(BasicVector([math.nan]))
        # NaN so that the first move_index seen counts as a change (a harmless reset of a clear latch).
        self._last_move_state = self.DeclareDiscreteState(BasicVector([math.nan]))

        self.DeclareStateOutputPort("constrained", self._constrained_state)
        self.DeclareStateOutputPort("constrained_now", self._now_state)
        self.DeclareStateOutputPort("pca_coordinates", self._coordinates_state)
        self.DeclareStateOutputPort("cell", self._cell_state)
        self.DeclareStateOutputPort("first_detection_time", self._first_time_state)

        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=period, offset_sec=0.0, update=self._UpdateDetection)

    @property
    def model(self) -> BackgroundModel:
        return self._model

    def get_torque_input_port(self):
        return self._torque_port

    def get_move_index_input_port(self):
        return self._move_index_port

    def get_constrained_output_port(self):
        return self.GetOutputPort("constrained")

    def ResetLatch(self, context) -> None:
        """Clears `constrained` and `first_detection_time`. `context`: the detector's own or the root context."""
        context = self._own_context(context)
        context.SetDiscreteState(self._constrained_state, self._zero)
        context.SetDiscreteState(self._first_time_state, self._nan)

    def _own_context(self, context):
        try:
            self.ValidateContext(context)
            return context
        except RuntimeError:
            return self.GetMyMutableContextFromRoot(context)

    def _UpdateDetection(self, context, discrete_state):
        coordinates = _coordinates_of_one(self._torque_port.Eval(context).tolist(), self._mean, self._component_rows)
        cell = _cell_of_one(coordinates, self._delta)
        if cell is None:  # the torque was not finite
            now = True
            cell_value = self._nan_cell
        else:
            now = cell not in self._cells
            cell_value = np.array(cell, dtype=np.float64)
        discrete_state.set_value(self._coordinates_state, np.array(coordinates))
        discrete_state.set_value(self._cell_state, cell_value)
        discrete_state.set_value(self._now_state, self._one if now else self._zero)

        reset = False
        if self._move_index_port.HasValue(context):
            move = self._move_index_port.Eval(context)
            if move[0] != discrete_state.value(self._last_move_state)[0]:
                discrete_state.set_value(self._last_move_state, move)
                reset = True
        if now and (reset or discrete_state.value(self._constrained_state)[0] == 0.0):
            discrete_state.set_value(self._constrained_state, self._one)
            discrete_state.set_value(self._first_time_state, np.array([context.get_time()]))
        elif reset:
            discrete_state.set_value(self._constrained_state, self._zero)
            discrete_state.set_value(self._first_time_state, self._nan)
