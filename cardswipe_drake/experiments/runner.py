"""The experiment runner of paper §VI: conditions, trial seeds, parallel runs, resume, report.

Exp 1 (Fig. 8) starts with the card in the top of the gap and only slides it (phase "slide"),
under the four combinations of learning from the reader and the constraint detector. Exp 2
(Fig. 9) runs whole sequences (start, insert, slide) with the detector on, top-down and
bottom-up, with and without learning. Each condition is a run of trials (sequences); the robot
learns within a condition, so its trials are sequential, while the conditions are independent
and run in parallel on a process pool.

This module only orchestrates. The physics of one trial is a *trial runner* plugged in by name:

    factory "package.module:function", a module-level `make_runner(scenario_yaml, options)`
        returning a runner; called once per process (a worker builds its station once and
        reuses it for every trial and condition it is given).
        options also hold RUN_FOLDER_OPTION, the output folder's absolute path (not stored in
        meta): resolve relative paths of the options against it.
    runner(condition, trial_index, seed, models, record_html) -> records.TrialRecord
        runs one sequence of `condition`: a `SequencePlanner(condition.phases, ...,
        learning=condition.learning, rng_seed=seed, models=models)` driven by the physics,
        returning `TrialRecord.from_sequence_result(condition.key, trial_index, seed, ...)`.
        Contract:
          - the result depends only on the arguments and the scenario, never on which trials
            the process ran before (otherwise the worker count would change the results);
          - the runner learns only through `models`, and the record lists the planner's moves
            with their labels (this module checks it after every trial: the saved labels are
            what a resumed run replays to rebuild the memory);
          - `record_html`, when not None, is where to save a Meshcat HTML replay of the trial;
          - a failed simulation raises. The trial is then saved as failed with reason
            "error: <type>: <message>" and the models are rolled back to their state before
            the trial, so that a crashed trial teaches nothing, live or on resume.

Determinism: trial i of condition c gets the seed `trial_seed(base_seed, c.key, i)`, a hash of
the three, so a trial's seed does not depend on the worker count or on the order in which the
conditions run. The memory of a condition is a pure function of its earlier trials' records,
which makes a resumed run equal to an uninterrupted one.

Output folder: trials.sqlite (records.TrialStore; every trial committed the moment it ends),
trials.csv / moves.csv / meta.csv, report.md with Fig. 8, Fig. 9 and the learning curves
(report.write_report), and replays/ when `record_every` is set.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import datetime
import difflib
import fcntl
import importlib
import json
import multiprocessing
import os
import queue as queue_module
import shutil
import sqlite3
import sys
import time
import traceback
import zlib
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Mapping, Optional, Protocol, Sequence, Union

import numpy as np
from tqdm import tqdm

from cardswipe_drake.sequencing.learner import PhaseModel, make_phase_models
from cardswipe_drake.sequencing.planner import PHASE_MOVE
from cardswipe_drake.experiments.records import (
    DB_FILENAME, ERROR_REASON_PREFIX, META_MACHINE, META_SCENARIO_YAML, META_SEEDS, RecordsInputError, TrialRecord,
    TrialStore, to_json,
    run_metadata)
from cardswipe_drake.experiments.conditions import (
    PAPER_RESULTS, PAPER_TRIALS, Condition, ExperimentError, condition_by_key)
from cardswipe_drake.experiments.report import REPORT_FILENAME, summarize, wilson_interval, write_report

MAX_REASON_CHARS = 300
REPLAY_FOLDER = "replays"
LOCK_FILENAME = "trials.sqlite.lock"
TRIAL_SEED_SCHEME = ("numpy.random.SeedSequence([base_seed, zlib.crc32(condition), trial_index])"
                     ".generate_state(1, numpy.uint32)[0]")

META_RUNNER = "runner"
META_SESSIONS = "sessions"
# Handed to the runner factory with its options, never stored: the run folder's absolute path, against which a
# runner resolves relative paths in its options (a detector model inside the folder), so a moved or copied run
# folder still resumes.
RUN_FOLDER_OPTION = "run_folder"


# --- seeds and memory ----------------------------------------------------------------------------
def trial_seed(base_seed: int, condition_key: str, trial_index: int) -> int:
    """The seed of one trial, in [0, 2**32): a hash of the base seed, condition and index."""
    base_seed = _non_negative_int(base_seed, "seed")
    trial_index = _non_negative_int(trial_index, "trial_index")
    entropy = [base_seed, zlib.crc32(condition_key.encode("utf-8")), trial_index]
    return int(np.random.SeedSequence(entropy).generate_state(1, np.uint32)[0])


def make_models(condition: Condition) -> dict[str, PhaseModel]:
    """The fresh memory of a condition: one PhaseModel per phase."""
    return make_phase_models(condition.phases, condition.learning)


def _learned_labels(record: TrialRecord, phases: Sequence[str]) -> list[tuple[str, list, bool]]:
    """(phase, destination, label) of the record's labelled phase moves, in move order.

    The planner labels each phase's moves in move order (a phase's unlabelled move is the one
    in the current chain, and the phase is not attempted again until that move is labelled),
    so replaying them in move order gives every PhaseModel the live sequence of `record()`
    calls. `_check_learning_matches` verifies this after every live trial.
    """
    learned = []
    for move in sorted(record.moves, key=lambda m: m["move_index"]):
        if move["kind"] != PHASE_MOVE or move["label"] is None:
            continue
        if move["phase"] not in phases:
            raise ExperimentError(
                f"moves: trial {record.trial_index} of {record.condition} has a move of phase "
                f"{move['phase']!r}, expected one of {list(phases)}")
        learned.append((move["phase"], move["destination"], bool(move["label"])))
    return learned


def replay_record(models: Mapping[str, PhaseModel], record: TrialRecord) -> None:
    """Teaches `models` the labels of one saved trial, as the live trial did."""
    for phase, destination, label in _learned_labels(record, list(models)):
        models[phase].record(np.asarray(destination, dtype=float), label)


def rebuild_models(condition: Condition, records: Iterable[TrialRecord]) -> dict[str, PhaseModel]:
    """The memory after `records` (trials 0, 1, ... of `condition`, in order)."""
    models = make_models(condition)
    for expected_index, record in enumerate(records):
        if record.trial_index != expected_index:
            raise ExperimentError(
                f"trial_index: {condition.key} has trial {record.trial_index} where trial "
                f"{expected_index} was expected; the memory can only be rebuilt from an "
                "unbroken run of trials 0, 1, 2, ...")
        replay_record(models, record)
    return models


# --- the trial-runner interface ------------------------------------------------------------------
class TrialRunner(Protocol):
    """Runs one trial; see the module docstring for the contract."""

    def __call__(self, condition: Condition, trial_index: int, seed: int,
                 models: dict[str, PhaseModel], record_html: Optional[str]) -> TrialRecord: ...


class RunnerFactory(Protocol):
    """Builds a TrialRunner (and its station) once per process."""

    def __call__(self, scenario_yaml: str, options: dict) -> TrialRunner: ...


def runner_factory_name(factory: Union[str, Callable]) -> str:
    """The "module:function" name of a factory given by name or as a module-level function."""
    if isinstance(factory, str):
        name = factory
    elif callable(factory) and hasattr(factory, "__module__") and hasattr(factory, "__qualname__"):
        name = f"{factory.__module__}:{factory.__qualname__}"
    else:
        raise ExperimentError(
            f"runner_factory: expected 'package.module:function' or a module-level function, "
            f"got {factory!r}")
    resolved = resolve_runner_factory(name)
    if callable(factory) and not isinstance(factory, str) and resolved is not factory:
        raise ExperimentError(
            f"runner_factory: {name} does not name the function given; worker processes find "
            "the factory by name, so it must be a module-level function of an importable module")
    return name


def resolve_runner_factory(name: str) -> RunnerFactory:
    """Imports and returns the factory called "package.module:function"."""
    module_name, separator, attribute = name.partition(":")
    if not separator or not module_name or not attribute or "<locals>" in attribute:
        raise ExperimentError(
            f"runner_factory: expected 'package.module:function' (a module-level function), "
            f"got {name!r}")
    try:
        target = importlib.import_module(module_name)
    except ImportError as error:
        raise ExperimentError(f"runner_factory: cannot import {module_name!r} ({error})") from error
    for part in attribute.split("."):
        if not hasattr(target, part):
            raise ExperimentError(f"runner_factory: {module_name!r} has no attribute {attribute!r}")
        target = getattr(target, part)
    if not callable(target):
        raise ExperimentError(f"runner_factory: {name} is not callable")
    return target


_RUNNER_CACHE: dict[tuple, TrialRunner] = {}


def _runner_for(factory: str, scenario_yaml: str, options_json: str) -> TrialRunner:
    """This process's runner; built on first use and kept, since building a station is slow."""
    key = (factory, scenario_yaml, options_json)
    if key not in _RUNNER_CACHE:
        _RUNNER_CACHE.clear()  # one station per process is enough; free the previous one
        runner = resolve_runner_factory(factory)(scenario_yaml, json.loads(options_json))
        if not callable(runner):
            raise ExperimentError(f"runner_factory: {factory} returned {runner!r}, not a callable")
        _RUNNER_CACHE[key] = runner
    return _RUNNER_CACHE[key]


# --- one trial -----------------------------------------------------------------------------------
def _error_record(condition: Condition, index: int, seed: int, error: Exception,
                  wall_time_s: float) -> TrialRecord:
    message = f"{type(error).__name__}: {error}".strip()
    reason = (ERROR_REASON_PREFIX + message)[:MAX_REASON_CHARS]
    return TrialRecord(
        condition=condition.key, trial_index=index, seed=seed, success=False, read=False,
        reason=reason, wall_time_s=wall_time_s,
        extra={"error": {"type": type(error).__name__, "message": str(error),
                         "traceback": traceback.format_exc()}})


def _check_record_identity(record, condition: Condition, index: int, seed: int) -> None:
    if not isinstance(record, TrialRecord):
        raise ExperimentError(
            f"trial runner: expected a records.TrialRecord for {condition.key} trial {index}, "
            f"got {type(record).__name__}")
    got = (record.condition, record.trial_index, record.seed)
    if got != (condition.key, index, seed):
        raise ExperimentError(
            f"trial runner: record names (condition, trial_index, seed) = {got}, expected "
            f"{(condition.key, index, seed)}")


def _check_learning_matches(models: Mapping[str, PhaseModel], before: Mapping[str, int],
                            record: TrialRecord) -> None:
    """The labels the models learned during the trial are exactly those the record lists."""
    replayed = {phase: ([], []) for phase in models}
    for phase, destination, label in _learned_labels(record, list(models)):
        replayed[phase][0].append(destination)
        replayed[phase][1].append(label)
    for phase, model in models.items():
        live_destinations = model.destinations[before[phase]:]
        live_labels = model.labels[before[phase]:]
        destinations, labels = replayed[phase]
        same = (len(labels) == live_labels.size
                and np.array_equal(np.array(labels, dtype=bool), live_labels)
                and (not labels or np.array_equal(np.array(destinations, dtype=float),
                                                  live_destinations)))
        if not same:
            raise ExperimentError(
                f"trial runner: during {record.condition} trial {record.trial_index} the "
                f"{phase!r} model learned {live_labels.size} label(s) but the record lists "
                f"{len(labels)} (or other destinations/labels); a resumed run could not "
                "rebuild the memory. Return the planner's moves with their labels "
                "(TrialRecord.from_sequence_result) and learn only through the planner")


def execute_trial(runner: TrialRunner, condition: Condition, index: int, seed: int,
                  models: dict[str, PhaseModel], record_html: Optional[str] = None
                  ) -> TrialRecord:
    """Runs one trial, turning a runner exception into an "error: ..." record.

    On an exception `models` is restored to its state before the trial (the record of a
    crashed trial has no moves to replay). The record's wall_time_s is filled in if the
    runner left it None.
    """
    snapshot = copy.deepcopy(models)
    before = {phase: model.n_samples for phase, model in models.items()}
    started = time.perf_counter()
    try:
        record = runner(condition, index, seed, models, record_html)
    except Exception as error:  # noqa: BLE001 (any simulation failure; Ctrl-C still stops)
        models.update(snapshot)
        return _error_record(condition, index, seed, error, time.perf_counter() - started)
    _check_record_identity(record, condition, index, seed)
    _check_learning_matches(models, before, record)
    if record.wall_time_s is None:
        record = dataclasses.replace(record, wall_time_s=time.perf_counter() - started)
    return record


# --- one condition (in a worker or in this process) ----------------------------------------------
@dataclass(frozen=True)
class _ConditionTask:
    condition: Condition
    trials: int
    base_seed: int
    out_dir: str
    factory: str
    scenario_yaml: str
    options_json: str
    record_every: Optional[int]


def replay_path(out_dir, condition: Condition, index: int) -> Path:
    """Where the Meshcat replay of a trial goes."""
    return Path(out_dir) / REPLAY_FOLDER / (
        f"exp{condition.experiment}_{condition.name}_trial{index:04d}.html")


def _parent_alive() -> bool:
    """False in a pool worker whose main process died (e.g. was killed)."""
    parent = multiprocessing.parent_process()
    return parent is None or parent.is_alive()


def is_error(record: TrialRecord) -> bool:
    """The trial raised (its runner failed) rather than ran to an outcome."""
    return record.reason.startswith(ERROR_REASON_PREFIX)


def _run_condition(task: _ConditionTask, on_trial: Callable[[str, bool, bool], None],
                   should_stop: Callable[[], bool]) -> int:
    """Runs the missing trials of one condition; returns how many it ran."""
    condition = task.condition
    with TrialStore.open_folder(task.out_dir) as store:
        done = store.load_trials(condition.key)
        models = rebuild_models(condition, done)
        first = len(done)
        if first >= task.trials:
            return 0
        runner = _runner_for(task.factory, task.scenario_yaml, task.options_json)
        ran = 0
        for index in range(first, task.trials):
            if should_stop() or not _parent_alive():
                break
            record_html = None
            if task.record_every and index % task.record_every == 0:
                record_html = str(replay_path(task.out_dir, condition, index))
                Path(record_html).parent.mkdir(parents=True, exist_ok=True)
            seed = trial_seed(task.base_seed, condition.key, index)
            record = execute_trial(runner, condition, index, seed, models, record_html)
            # An orphan of a killed run must not write: the resumed run redoes this trial.
            if not _parent_alive():
                break
            store.write_trial(record)
            ran += 1
            on_trial(condition.key, record.success, is_error(record))
    return ran


_WORKER_QUEUE = None
_WORKER_STOP = None


def _init_worker(queue, stop_event) -> None:
    global _WORKER_QUEUE, _WORKER_STOP
    _WORKER_QUEUE, _WORKER_STOP = queue, stop_event


def _condition_worker(task: _ConditionTask) -> int:
    ran = _run_condition(task, lambda key, success, error: _WORKER_QUEUE.put((key, success, error)), _WORKER_STOP.is_set)
    if not _parent_alive():
        # The pool's worker loop would wait for its dead parent's next task forever (measured: orphans of a
        # killed run idled for 45 min until killed by hand).
        os._exit(0)
    return ran


# --- progress ------------------------------------------------------------------------------------
class _ProgressBars:
    """One tqdm bar per condition with the running success rate of its stored trials, and their errors."""

    def __init__(self, conditions: Sequence[Condition], trials: int,
                 counts: Mapping[str, tuple[int, int]], enabled: bool):
        self._counts = dict(counts)
        self._bars = {}
        for position, condition in enumerate(conditions):
            n = self._counts[condition.key][0]
            self._bars[condition.key] = tqdm(
                total=max(trials, n), initial=n, desc=condition.key, position=position,
                leave=True, disable=not enabled, dynamic_ncols=True, file=sys.stderr)
            self._show_rate(condition.key)

    def trial_done(self, key: str, success: bool, error: bool = False) -> None:
        n, k, e = self._counts[key]
        self._counts[key] = (n + 1, k + int(success), e + int(error))
        self._show_rate(key)  # before update(), which draws: the bar shows this trial's counts, not the last's
        self._bars[key].update(1)

    def _show_rate(self, key: str) -> None:
        n, k, e = self._counts[key]
        if n:
            errors = f", ERRORS {e}" if e else ""
            self._bars[key].set_postfix_str(f"success {k}/{n} = {k / n:.0%}{errors}", refresh=False)

    def close(self) -> None:
        for bar in self._bars.values():
            bar.close()


def _drain(queue, bars: _ProgressBars) -> None:
    while True:
        try:
            key, success, error = queue.get_nowait()
        except queue_module.Empty:
            return
        bars.trial_done(key, success, error)


def expected_cost(condition: Condition) -> tuple:
    """A sort key, larger = longer to run: Exp. 2 before Exp. 1, without learning before with it (a robot that
    has learned reaches the reader in three moves), with the detector before without (stops and retries). In
    the 100-trial reproduction the two Exp. 2 no-learning conditions took 12 min each and Exp. 1 without the
    detector about a minute."""
    return (condition.experiment == 2, not condition.learning, condition.detector)


def _run_tasks(tasks: Sequence[_ConditionTask], workers: int, bars: _ProgressBars) -> None:
    n_processes = min(workers, len(tasks))
    if n_processes <= 1:
        for task in tasks:
            _run_condition(task, bars.trial_done, lambda: False)
        return
    # Longest first: the pool stays busy to the end instead of finishing on the two longest conditions, which
    # the paper's order puts last. The order changes no result (each trial's seed is its own).
    tasks = sorted(tasks, key=lambda task: expected_cost(task.condition), reverse=True)
    # spawn, not fork: the parent may hold Drake or BLAS threads, which fork does not copy.
    context = multiprocessing.get_context("spawn")
    queue, stop = context.Queue(), context.Event()
    with ProcessPoolExecutor(n_processes, mp_context=context, initializer=_init_worker,
                             initargs=(queue, stop)) as pool:
        futures = [pool.submit(_condition_worker, task) for task in tasks]
        try:
            pending = set(futures)
            while pending:
                finished, pending = wait(pending, timeout=0.25, return_when=FIRST_COMPLETED)
                _drain(queue, bars)
                for future in finished:
                    future.result()  # re-raises a worker's error here
        except BrokenProcessPool as error:
            stop.set()
            raise ExperimentError(
                f"a worker process died ({error}); the trials finished so far are saved in "
                f"{Path(tasks[0].out_dir) / DB_FILENAME}: rerun with --resume") from error
        except BaseException:
            stop.set()
            for future in futures:
                future.cancel()
            raise
        finally:
            _drain(queue, bars)


# --- the output folder ---------------------------------------------------------------------------
@contextlib.contextmanager
def _exclusive_folder(out_dir: Path):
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
        raise ExperimentError(_corrupt_store_message(path, error)) from None


def _corrupt_store_message(path: Path, error) -> str:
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


def _normalised(value):
    return json.loads(to_json(value, "meta"))


def _first_difference(stored: str, expected: str) -> str:
    for line in difflib.unified_diff(str(stored).splitlines(), str(expected).splitlines(),
                                     "stored", "requested", lineterm="", n=0):
        if line.startswith(("-", "+")) and not line.startswith(("---", "+++")):
            return f" (first difference: {line!r})"
    return ""


def _check_run_matches(store: TrialStore, out_dir: Path, expected: Mapping) -> None:
    stored = store.meta()
    hints = {META_SCENARIO_YAML: "scenario", META_SEEDS: "--seed",
             META_RUNNER: "trial runner or runner options"}
    for key, value in expected.items():
        if stored.get(key) == value:
            continue
        detail = (_first_difference(stored.get(key, ""), value) if key == META_SCENARIO_YAML
                  else f": stored {stored.get(key)!r}, requested {value!r}")
        raise ExperimentError(
            f"out_dir: {out_dir} holds trials made with a different {hints[key]} ({key}){detail}; "
            "use the same settings to continue it, or choose another --out folder")


def _prepare_store(store: TrialStore, out_dir: Path, conditions: Sequence[Condition],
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


def _stored_counts(store: TrialStore, conditions: Sequence[Condition]) -> dict[str, tuple]:
    counts = {}
    for condition in conditions:
        trials = store.load_trials(condition.key)
        counts[condition.key] = (len(trials), sum(t.success for t in trials), sum(map(is_error, trials)))
    return counts


# --- summary -------------------------------------------------------------------------------------
def summarize_conditions(store: TrialStore, conditions: Sequence[Condition]) -> dict[str, dict]:
    """JSON-ready statistics per condition key, from the stored trials."""
    summaries = summarize(store)
    result = {}
    for condition in conditions:
        experiment = f"exp{condition.experiment}"
        trials = store.load_trials(condition.key)
        entry = {
            "experiment": condition.experiment, "name": condition.name,
            "trials": 0, "successes": 0, "success_rate": None, "ci95": None,
            "paper_success_rate": PAPER_RESULTS[experiment][condition.name],
            "paper_trials": PAPER_TRIALS[experiment][condition.name],
            "damaged": 0, "bound_hits": 0,
            "errors": sum(map(is_error, trials)),
            "mean_moves": None, "mean_detector_firings": None,
            "wall_time_s": 0.0, "sim_time_s": 0.0,
        }
        summary = summaries.get(condition.key)
        if summary is not None:
            entry.update(
                trials=summary.n, successes=summary.k, success_rate=summary.rate,
                ci95=list(wilson_interval(summary.k, summary.n)), damaged=summary.damaged,
                bound_hits=summary.bound_hits, mean_moves=summary.mean_moves,
                mean_detector_firings=summary.mean_detector_firings,
                wall_time_s=summary.wall_time_s, sim_time_s=summary.sim_time_s)
        result[condition.key] = entry
    return result


# --- the run -------------------------------------------------------------------------------------
def _non_negative_int(value, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ExperimentError(f"{name}: expected an integer >= 0, got {value!r}")
    return int(value)


def _positive_int(value, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ExperimentError(f"{name}: expected a positive integer, got {value!r}")
    return int(value)


def _check_conditions(conditions) -> list[Condition]:
    if isinstance(conditions, (str, Condition)):
        conditions = [conditions]
    checked = [condition_by_key(c) if isinstance(c, str) else c for c in conditions]
    if not checked or not all(isinstance(c, Condition) for c in checked):
        raise ExperimentError(
            f"conditions: expected a non-empty list of Condition or condition keys, got "
            f"{conditions!r}")
    keys = [c.key for c in checked]
    if len(set(keys)) != len(keys):
        raise ExperimentError(f"conditions: each condition at most once, got {keys}")
    return checked


def default_workers() -> int:
    """The number of cores (the --workers default)."""
    return os.cpu_count() or 1


def run_conditions(conditions, trials: int, seed: int, workers: Optional[int], out_dir,
                   resume: bool, runner_factory: Union[str, Callable],
                   record_every: Optional[int] = None, progress: bool = True, *,
                   scenario_yaml: str, runner_options: Optional[dict] = None
                   ) -> dict[str, dict]:
    """Runs (or continues) the trials of `conditions` into `out_dir`; see the module docstring.

    Args:
        conditions: Condition objects or keys ("exp1/both"), each at most once.
        trials: trials per condition (indices 0 .. trials-1).
        seed: the base seed; trial seeds are `trial_seed(seed, condition.key, index)`.
        workers: processes for the conditions; None -> the number of cores. 1 runs everything
            in this process. The results do not depend on it.
        out_dir: the output folder (created if missing).
        resume: continue conditions the folder already holds; without it they are an error.
            Either way the folder's scenario, seed and runner must match the stored ones.
        runner_factory: "package.module:function" (or that function) with the signature of
            `RunnerFactory`.
        record_every: save a Meshcat replay of trials 0, N, 2N, ... (None: none).
        progress: show a tqdm bar per condition on stderr.
        scenario_yaml: the scenario as YAML text, handed to the factory and stored.
        runner_options: JSON-serialisable options handed to the factory and stored.

    Returns:
        condition key -> {"experiment", "name", "trials", "successes", "success_rate", "ci95",
        "paper_success_rate", "paper_trials", "damaged", "bound_hits", "errors", "mean_moves",
        "mean_detector_firings", "wall_time_s", "sim_time_s"}, over all stored trials of the
        condition (earlier sessions included). Also writes the CSV files and report.md.
    """
    conditions = _check_conditions(conditions)
    trials = _positive_int(trials, "trials")
    seed = _non_negative_int(seed, "seed")
    workers = default_workers() if workers is None else _positive_int(workers, "workers")
    if record_every is not None:
        record_every = _positive_int(record_every, "record_every")
    if not isinstance(scenario_yaml, str):
        raise ExperimentError(
            f"scenario_yaml: expected the scenario as YAML text, got {type(scenario_yaml).__name__}")
    factory = runner_factory_name(runner_factory)
    options = _normalised({} if runner_options is None else runner_options)
    if not isinstance(options, dict):
        raise ExperimentError(f"runner_options: expected a dict, got {runner_options!r}")
    out_dir = Path(out_dir)

    expected_meta = {
        META_SCENARIO_YAML: scenario_yaml,
        META_SEEDS: {"base_seed": seed, "trial_seed": TRIAL_SEED_SCHEME},
        META_RUNNER: {"factory": factory, "options": options},
    }
    session = {
        "started_at": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "conditions": [c.key for c in conditions], "trials": trials, "workers": workers,
        "resume": bool(resume), "machine": run_metadata()[META_MACHINE],
    }
    started = time.perf_counter()
    check_store(out_dir)
    with _exclusive_folder(out_dir):
        try:
            with TrialStore.open_folder(out_dir) as store:
                _prepare_store(store, out_dir, conditions, resume, expected_meta, session)
                counts = _stored_counts(store, conditions)
        except sqlite3.DatabaseError as error:
            raise ExperimentError(_corrupt_store_message(out_dir / DB_FILENAME, error)) from None
        factory_options = {**options, RUN_FOLDER_OPTION: str(out_dir.resolve())}
        # A finished condition needs no worker (and no station built for it).
        tasks = [_ConditionTask(c, trials, seed, str(out_dir), factory, scenario_yaml,
                                json.dumps(factory_options, sort_keys=True), record_every)
                 for c in conditions if counts[c.key][0] < trials]
        bars = _ProgressBars(conditions, trials, counts, enabled=progress)
        try:
            _run_tasks(tasks, workers, bars)
        finally:
            bars.close()
        with TrialStore.open_folder(out_dir) as store:
            store.export_csv(out_dir)
            write_report(store, out_dir, extra={
                "base seed": seed, "trial seeds": TRIAL_SEED_SCHEME,
                "trials per condition": trials, "workers": workers, "trial runner": factory,
                "wall time of the last session": f"{time.perf_counter() - started:.1f} s"})
            return summarize_conditions(store, conditions)


def report_path(out_dir) -> Path:
    """Where `run_conditions` writes the Markdown report."""
    return Path(out_dir) / REPORT_FILENAME
