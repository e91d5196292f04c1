"""Property tests (hypothesis): hostile values for every scenario key, and hostile bytes for the detector's model
file, through the real command line in-process. Each must end in exit status 2 with a message naming the key or
the file, never a traceback or another status."""

import contextlib
import io
import math
import traceback
import zipfile

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from cardswipe_drake import cli
from cardswipe_drake.detection.background_model import BackgroundModel
from cardswipe_drake.scenario import Scenario
from cardswipe_drake.scenario_fields import FIELD_SPECS, leaf_fields

LEAVES = {key: value for key, _, value in leaf_fields(Scenario())}
LIST_KEYS = sorted(key for key, value in LEAVES.items() if isinstance(value, list))
NUMBER_KEYS = sorted(key for key, value in LEAVES.items() if isinstance(value, (int, float))
                     and not isinstance(value, bool))
ALL_KEYS = sorted(LEAVES)


def run_cli(argv):
    """(exit status, stdout, stderr) of cli.main; an exception escaping main is a failure of the test."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = cli.main(argv)
        except SystemExit as e:  # argparse
            rc = e.code
        except Exception:  # noqa: BLE001 (what the user would see as a traceback)
            return "traceback", out.getvalue(), err.getvalue() + traceback.format_exc()
    return rc, out.getvalue(), err.getvalue()


# Values that no key accepts, as YAML text: non-finite, absurdly large, of another kind, of another length, empty.
NON_FINITE = st.sampled_from([".nan", "nan", ".inf", "-.inf", "inf", "-inf", "1e400", "-1e400"])
HUGE = st.sampled_from(["1.0e+300", "-1.0e+300", "1e300", str(10 ** 30), str(-10 ** 30)])
WRONG_KIND = st.sampled_from(["abc", "'abc'", "{a: 1}", "true", "[1, [2]]", "{}"])
EMPTY = st.sampled_from(["", "''", "[]", "~", "null"])


def _wrong_length(key: str):
    low, high = FIELD_SPECS[key].length
    lengths = [n for n in (0, 1, low - 1, high + 1, 2 * high + 3) if n >= 0 and not low <= n <= high]
    return st.sampled_from(lengths).map(lambda n: "[" + ", ".join(["0.001"] * n) + "]")


def _in_a_list(key: str, bad):
    """A list of the right length with one hostile entry."""
    length = FIELD_SPECS[key].length[0]
    return st.tuples(st.integers(0, length - 1), bad).map(
        lambda t: "[" + ", ".join(t[1] if i == t[0] else "0.001" for i in range(length)) + "]")


def hostile_value(key: str):
    scalar = st.one_of(NON_FINITE, HUGE, WRONG_KIND, EMPTY)
    if key in LIST_KEYS:
        return st.one_of(_wrong_length(key), _in_a_list(key, st.one_of(NON_FINITE, HUGE, WRONG_KIND)),
                         NON_FINITE, WRONG_KIND, EMPTY)
    if isinstance(LEAVES[key], str):
        return st.one_of(st.sampled_from(["1", "1.5", "true", "[a]", "{a: b}"]), EMPTY)
    if isinstance(LEAVES[key], bool):
        return st.one_of(st.sampled_from(["1", "0", "yes please", "[true]"]), NON_FINITE, EMPTY)
    return scalar


@st.composite
def key_and_hostile_value(draw):
    key = draw(st.sampled_from(ALL_KEYS))
    return key, draw(hostile_value(key))


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(key_and_hostile_value())
@example(("key_lock", "{}"))  # found by this test: a whole task section given as one value was accepted
def test_every_scenario_key_refuses_hostile_values_with_exit_2_naming_it(case):
    key, value = case
    rc, out, err = run_cli(["scenario", "show", "--set", f"{key}={value}"])
    assert rc == 2, (key, value, rc, out, err)
    assert "Traceback" not in err
    # Named by the message itself, not only by its echo of the override.
    assert key in err.replace(f"--set {key}={value}", ""), (key, value, err)


@settings(max_examples=120, deadline=None)
@given(st.sampled_from(NUMBER_KEYS), st.floats(allow_nan=False, allow_infinity=False, width=64))
def test_any_finite_number_for_a_numeric_key_is_accepted_or_refused_by_name(key, number):
    """Negative, tiny and large finite numbers: either the scenario takes it (and shows it), or exit 2 names
    the key (or, for a relation between fields, the other field). Never a traceback."""
    if isinstance(LEAVES[key], int):
        number = int(number) if math.isfinite(number) and abs(number) < 1e18 else 10 ** 19
    rc, out, err = run_cli(["scenario", "show", "--set", f"{key}={number!r}"])
    assert rc in (0, 2), (key, number, rc, err)
    assert "Traceback" not in err
    if rc == 0:  # `scenario show` prints the effective scenario, with the value set
        node = yaml.safe_load(out)
        for part in key.split("."):
            node = node[part]
        assert node == pytest.approx(number)
    else:
        message = err.replace(f"--set {key}={number!r}", "")
        assert any(k in message for k in ALL_KEYS), err


@pytest.mark.parametrize("key", NUMBER_KEYS)
def test_nan_is_refused_for_every_numeric_key(key):
    rc, _, err = run_cli(["scenario", "show", "--set", f"{key}=.nan"])
    assert rc == 2 and key in err and "Traceback" not in err, err


# --- the detector's model file ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def model_bytes(tmp_path_factory):
    rng = np.random.default_rng(3)
    T = rng.normal(size=(400, 7)) @ np.diag([3, 2, 1, 0.5, 0.4, 0.3, 0.2])
    path = tmp_path_factory.mktemp("model") / "model.npz"
    BackgroundModel.fit(T, delta=0.25, components=2).save(path)
    return path.read_bytes()


def _assert_refused(path, tmp_path):
    rc, out, err = run_cli(["plot", "calibration", "--model", str(path), "--out", str(tmp_path / "figs")])
    assert rc == 2, (rc, out, err)
    assert path.name in err and "Traceback" not in err and "allow_pickle" not in err, err


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(min_size=0, max_size=4096))
def test_random_bytes_as_the_model_file_exit_2_naming_it(tmp_path, data):
    path = tmp_path / "random.npz"
    path.write_bytes(data)
    _assert_refused(path, tmp_path)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.data())
def test_truncated_or_flipped_model_files_exit_2_naming_them(tmp_path, model_bytes, data):
    """A model file cut short anywhere, or with bytes overwritten, is refused (or, when the damage misses every
    member the loader reads, loads and the verb goes on to the missing torques file: still exit 2, named)."""
    length = len(model_bytes)
    cut = data.draw(st.integers(0, length - 1), label="cut")
    damaged = bytearray(model_bytes[:cut])
    if data.draw(st.booleans(), label="also flip bytes") and damaged:
        for _ in range(data.draw(st.integers(1, 8), label="flips")):
            damaged[data.draw(st.integers(0, len(damaged) - 1))] ^= 0xFF
    path = tmp_path / "model.npz"
    path.write_bytes(bytes(damaged))
    _assert_refused(path, tmp_path)


def test_a_model_member_that_would_need_pickle_is_refused(tmp_path, model_bytes):
    good = tmp_path / "good.npz"
    good.write_bytes(model_bytes)
    with np.load(good) as archive:
        fields = {name: archive[name] for name in archive.files}
    path = tmp_path / "pickled.npz"
    np.savez(path, **{**fields, "mean": np.array([{"a": 1}] * 7, dtype=object)})
    _assert_refused(path, tmp_path)
    assert zipfile.is_zipfile(path)
