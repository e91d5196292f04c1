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

import datetime
import json
import multiprocessing
import os
import queue as queue_module
import sqlite3
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping, Optional, Sequence, Union

from tqdm import tqdm

from cardswipe_drake.experiments.process_pool import wait_for_futures
from cardswipe_drake.experiments.memory import (
    TRIAL_SEED_SCHEME, non_negative_int, positive_int, rebuild_models, trial_seed)
from cardswipe_drake.experiments.run_folder import (
    META_RUNNER, check_store, corrupt_store_message, exclusive_folder, normalised, prepare_store, stored_counts)
from cardswipe_drake.experiments.trial_runner import (
    RUN_FOLDER_OPTION, execute_trial, is_error, runner_factory_name, runner_for)
from cardswipe_drake.experiments.records import (
    DB_FILENAME, META_MACHINE, META_SCENARIO_YAML, META_SEEDS, TrialStore, run_metadata)
from cardswipe_drake.experiments.conditions import (
    PAPER_RESULTS, PAPER_TRIALS, Condition, ExperimentError, condition_by_key)
from cardswipe_drake.experiments.report import REPORT_FILENAME, summarize, wilson_interval, write_report

REPLAY_FOLDER = "replays"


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
        runner = runner_for(task.factory, task.scenario_yaml, task.options_json)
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

        def worker_died(error):
            return ExperimentError(f"a worker process died ({error}); the trials finished so far are saved in "
                                   f"{Path(tasks[0].out_dir) / DB_FILENAME}: rerun with --resume")

        wait_for_futures(futures, stop, lambda: _drain(queue, bars), lambda _: None, worker_died)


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
            # Another task's conditions carry their own target rate (Condition.target_rate).
            "paper_success_rate": PAPER_RESULTS.get(experiment, {}).get(condition.name, condition.target_rate),
            "paper_trials": PAPER_TRIALS.get(experiment, {}).get(condition.name),
            "damaged": 0, "bound_hits": 0, "completed": 0, "success_rate_of_completed": None,
            "errors": sum(map(is_error, trials)),
            "mean_moves": None, "mean_detector_firings": None,
            "wall_time_s": 0.0, "sim_time_s": 0.0,
        }
        summary = summaries.get(condition.key)
        if summary is not None:
            entry.update(
                trials=summary.n, successes=summary.k, success_rate=summary.rate,
                ci95=list(wilson_interval(summary.k, summary.n)), damaged=summary.damaged,
                bound_hits=summary.bound_hits, completed=summary.completed,
                success_rate_of_completed=summary.completed_rate, mean_moves=summary.mean_moves,
                mean_detector_firings=summary.mean_detector_firings,
                wall_time_s=summary.wall_time_s, sim_time_s=summary.sim_time_s)
        result[condition.key] = entry
    return result


# --- the run -------------------------------------------------------------------------------------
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
        "paper_success_rate", "paper_trials", "damaged", "bound_hits", "completed", "success_rate_of_completed",
        "errors", "mean_moves",
        "mean_detector_firings", "wall_time_s", "sim_time_s"}, over all stored trials of the
        condition (earlier sessions included). Also writes the CSV files and report.md.
    """
    conditions = _check_conditions(conditions)
    trials = positive_int(trials, "trials")
    seed = non_negative_int(seed, "seed")
    workers = default_workers() if workers is None else positive_int(workers, "workers")
    if record_every is not None:
        record_every = positive_int(record_every, "record_every")
    if not isinstance(scenario_yaml, str):
        raise ExperimentError(
            f"scenario_yaml: expected the scenario as YAML text, got {type(scenario_yaml).__name__}")
    factory = runner_factory_name(runner_factory)
    options = normalised({} if runner_options is None else runner_options)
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
    with exclusive_folder(out_dir):
        try:
            with TrialStore.open_folder(out_dir) as store:
                prepare_store(store, out_dir, conditions, resume, expected_meta, session)
                counts = stored_counts(store, conditions)
        except sqlite3.DatabaseError as error:
            raise ExperimentError(corrupt_store_message(out_dir / DB_FILENAME, error)) from None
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
