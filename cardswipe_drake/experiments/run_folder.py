"""The run's output folder: one run at a time (a lock), the store checked, its meta matched on --resume, and a
new store restored from a CSV export."""

from __future__ import annotations

import contextlib
import difflib
import fcntl
import json
import shutil
import sqlite3
from pathlib import Path
from typing import Mapping, Sequence


from cardswipe_drake.experiments.trial_runner import is_error
from cardswipe_drake.experiments.records import (
    DB_FILENAME, META_SCENARIO_YAML, META_SEEDS, RecordsInputError, TrialStore, to_json, run_metadata)
from cardswipe_drake.experiments.conditions import Condition, ExperimentError
from cardswipe_drake.scenario import ScenarioError, scenario_from_yaml


LOCK_FILENAME = "trials.sqlite.lock"
META_RUNNER = "runner"
META_SESSIONS = "sessions"


@contextlib.contextmanager
def exclusive_folder(out_dir: Path):
    """Refuses a second run writing into the same folder (the lock dies with its process)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / LOCK_FILENAME
    with open(path, "a+", encoding="utf-8") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError as error:
            raise ExperimentError(
                f"out_dir: {out_dir} is in use by another run (lock {path}); wait for it to "
                "end or choose another --out folder") from error
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def check_store(out_dir) -> None:
    """Raises ExperimentError saying how to recover when `out_dir`'s trials.sqlite exists and is not a readable
    store (truncated, overwritten, random bytes); nothing is written."""
    path = Path(out_dir) / DB_FILENAME
    if not path.exists():
        return
    try:
        connection = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        try:
            problems = [row[0] for row in connection.execute("PRAGMA quick_check")]
            if problems != ["ok"]:
                raise sqlite3.DatabaseError("; ".join(problems[:3]))
            tables = {row[0] for row in connection.execute("SELECT name FROM sqlite_master WHERE type='table'")}
            if tables and not {"trials", "moves", "meta"} <= tables:
                raise sqlite3.DatabaseError(f"it has the tables {sorted(tables)}, not trials, moves and meta")
        finally:
            connection.close()
    except sqlite3.DatabaseError as error:
        raise ExperimentError(corrupt_store_message(path, error)) from None


def corrupt_store_message(path: Path, error) -> str:
    return (f"out_dir: the trial store {path} is corrupt ({error}); nothing was run or changed. To recover: "
            f"resume in a new folder from the CSV export beside it (trials.csv, moves.csv, meta.csv: the trials up "
            f"to the last finished session) with `cardswipe restore {path.parent} --out NEW` and then the same "
            f"command with --resume --out NEW; or start anew with another --out folder")


def restore_from_csv(run_dir, out_dir) -> int:
    """A new trial store in `out_dir` from the CSV export of `run_dir` (trials.csv, moves.csv, meta.csv), with
    its background_model.npz, so that a run whose trials.sqlite was damaged continues with --resume. Returns the
    number of trials restored. Raises ExperimentError."""
    run_dir, out_dir = Path(run_dir), Path(out_dir)
    if (out_dir / DB_FILENAME).exists():
        raise ExperimentError(f"out_dir: {out_dir / DB_FILENAME} exists; restore into a new folder (nothing was "
                              "changed)")
    if out_dir.exists() and not out_dir.is_dir():
        raise ExperimentError(f"out_dir: {out_dir} is a file, not a folder")
    try:
        with TrialStore.open_folder(out_dir) as store:
            count = store.import_csv(run_dir)
            store.export_csv(out_dir)
    except RecordsInputError as error:
        (out_dir / DB_FILENAME).unlink(missing_ok=True)
        raise ExperimentError(f"restore: {error}") from None
    model = run_dir / "background_model.npz"
    if model.is_file() and not (out_dir / model.name).exists():
        shutil.copy2(model, out_dir / model.name)
    return count


def normalised(value):
    return json.loads(to_json(value, "meta"))


def _first_difference(stored: str, expected: str) -> str:
    for line in difflib.unified_diff(str(stored).splitlines(), str(expected).splitlines(),
                                     "stored", "requested", lineterm="", n=0):
        if line.startswith(("-", "+")) and not line.startswith(("---", "+++")):
            return f" (first difference: {line!r})"
    return ""


def _same_scenario(stored, requested) -> bool:
    """Whether two scenario texts say the same: a run folder stores its scenario as text, and the text a version
    of the package writes for the same scenario changes when sections are added (the defaults they hold are the
    same). Unreadable text is not the same."""
    if not isinstance(stored, str) or not isinstance(requested, str):
        return False
    try:
        return scenario_from_yaml(stored, "stored in the run folder") == scenario_from_yaml(requested, "requested")
    except ScenarioError:
        return False


def _check_run_matches(store: TrialStore, out_dir: Path, expected: Mapping) -> None:
    stored = store.meta()
    hints = {META_SCENARIO_YAML: "scenario", META_SEEDS: "--seed",
             META_RUNNER: "trial runner or runner options"}
    for key, value in expected.items():
        if stored.get(key) == value:
            continue
        if key == META_SCENARIO_YAML and _same_scenario(stored.get(key), value):
            continue  # the same scenario in other words (e.g. stored before the task, station and plant sections)
        detail = (_first_difference(stored.get(key, ""), value) if key == META_SCENARIO_YAML
                  else f": stored {stored.get(key)!r}, requested {value!r}")
        raise ExperimentError(
            f"out_dir: {out_dir} holds trials made with a different {hints[key]} ({key}){detail}; "
            "use the same settings to continue it, or choose another --out folder")


def prepare_store(store: TrialStore, out_dir: Path, conditions: Sequence[Condition],
                   resume: bool, expected_meta: Mapping, session: Mapping) -> None:
    stored = set(store.conditions())
    clash = [c.key for c in conditions if c.key in stored]
    if clash and not resume:
        raise ExperimentError(
            f"out_dir: {out_dir} already holds trials of {clash}; pass --resume to continue "
            "them, or choose another --out folder (nothing was overwritten)")
    if stored:
        _check_run_matches(store, out_dir, expected_meta)
        sessions = list(store.get_meta(META_SESSIONS, []))
        store.update_meta({META_SESSIONS: sessions + [session]})
    else:
        store.update_meta({**run_metadata(), **expected_meta, META_SESSIONS: [session]})


def stored_counts(store: TrialStore, conditions: Sequence[Condition]) -> dict[str, tuple]:
    counts = {}
    for condition in conditions:
        trials = store.load_trials(condition.key)
        counts[condition.key] = (len(trials), sum(t.success for t in trials), sum(map(is_error, trials)))
    return counts
