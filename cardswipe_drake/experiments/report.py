"""Paper-vs-simulation summary, figures and report, made from the trial store alone.

Conditions are named "<experiment>/<key>", with the paper's keys (see `PAPER_RESULTS`), e.g.
"exp1/both" or "exp2/top-down-no-learning"; other names are reported without a paper column.
"""

from __future__ import annotations

import datetime
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Optional, Sequence, Union

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
import numpy as np  # noqa: E402

from cardswipe_drake.experiments.conditions import (  # noqa: E402
    EXPERIMENT_TITLES, PAPER_DAMAGE, PAPER_LABELS, PAPER_RESULTS, PAPER_TRIALS, condition_name, split_condition)
from cardswipe_drake.experiments.records import (  # noqa: E402
    ERROR_REASON_PREFIX, META_MACHINE, META_SCENARIO_YAML, META_VERSIONS, TrialStore)
from cardswipe_drake.sequencing.planner import REASON_NOT_READ, REASON_READ  # noqa: E402

FIG_EXP1 = "fig8_exp1.png"
FIG_EXP2 = "fig9_exp2.png"
FIG_LEARNING = "learning_curves.png"
REPORT_FILENAME = "report.md"


class ReportInputError(ValueError):
    """An argument to a report function is malformed."""


def _save(figure, out_path) -> Path:
    figure.tight_layout()
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out_path, dpi=120)
    plt.close(figure)
    return out_path


def wilson_interval(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval for k successes in n trials (z = 1.96 -> about 95 %)."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ReportInputError(f"n: expected a positive integer number of trials, got {n!r}")
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 0 <= k <= n:
        raise ReportInputError(f"k: expected an integer in [0, n={n}], got {k!r}")
    if not z > 0:
        raise ReportInputError(f"z: expected a positive number, got {z!r}")
    p = k / n
    z2 = z * z
    denominator = 1 + z2 / n
    centre = (p + z2 / (2 * n)) / denominator
    half_width = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / denominator
    # The bounds are exactly 0 and 1 at the extremes; rounding must not push them across.
    low = 0.0 if k == 0 else max(0.0, centre - half_width)
    high = 1.0 if k == n else min(1.0, centre + half_width)
    return low, high


@dataclass(frozen=True)
class ConditionSummary:
    """Aggregate of one condition's trials."""

    condition: str
    n: int
    k: int
    damaged: int
    bound_hits: int
    mean_moves: float
    mean_detector_firings: float
    wall_time_s: float
    sim_time_s: float
    seeds: tuple
    errors: int = 0  # trials whose runner raised (counted as failures in k/n)
    first_read: Optional[int] = None  # trial index of the first successful sequence (None: no read)
    damaged_first_half: int = 0  # damaged trials in the first half of the run (by trial index)
    # Trial index of the first damaged trial (None: none). The paper's "neither" ran until the experimenter
    # interrupted it (§VI-A: "attempted three times and each time the robot eventually bent ... the card"), so
    # the number of trials before the first damage is what its three attempts measured.
    first_damage: Optional[int] = None
    # Trials whose sequence completed (it succeeded, or its last phase ran to its end without success), neither
    # ended by the move bound nor by damage. Without learning the attempts are independent, so k / completed is
    # the per-sequence rate whatever the bound (the paper's sequences always completed; sequencer.max_moves).
    completed: int = 0

    @property
    def completed_rate(self) -> Optional[float]:
        return self.k / self.completed if self.completed else None

    @property
    def damage_rate(self) -> float:
        return self.damaged / self.n

    @property
    def rate(self) -> float:
        return self.k / self.n

    @property
    def interval(self) -> tuple[float, float]:
        return wilson_interval(self.k, self.n)


def _paper_order(conditions) -> list[str]:
    paper = [condition_name(e, key) for e, keys in PAPER_RESULTS.items() for key in keys]
    known = [c for c in paper if c in conditions]
    return known + sorted(c for c in conditions if c not in paper)


def summarize(store: TrialStore) -> dict[str, ConditionSummary]:
    """One summary per stored condition, paper conditions first in the paper's order."""
    summaries = {}
    for condition in _paper_order(store.conditions()):
        trials = store.load_trials(condition)
        summaries[condition] = ConditionSummary(
            condition=condition, n=len(trials), k=sum(t.success for t in trials),
            damaged=sum(t.damaged for t in trials), bound_hits=sum(t.bound_hit for t in trials),
            mean_moves=float(np.mean([t.n_moves for t in trials])),
            mean_detector_firings=float(np.mean([t.detector_firings for t in trials])),
            wall_time_s=float(sum(t.wall_time_s or 0.0 for t in trials)),
            sim_time_s=float(sum(t.sim_time_s or 0.0 for t in trials)),
            seeds=tuple(t.seed for t in trials),
            first_read=min((t.trial_index for t in trials if t.success), default=None),
            damaged_first_half=sum(t.damaged for t in trials if t.trial_index < (len(trials) + 1) // 2),
            first_damage=min((t.trial_index for t in trials if t.damaged), default=None),
            errors=sum(t.reason.startswith(ERROR_REASON_PREFIX) for t in trials),
            completed=sum(t.reason in (REASON_READ, REASON_NOT_READ) for t in trials))
    return summaries


def experiment_results(summaries: Mapping[str, ConditionSummary], experiment: str
                       ) -> dict[str, tuple[int, int]]:
    """paper key -> (k, n) for one experiment, from `summarize`'s output."""
    results = {}
    for condition, summary in summaries.items():
        parsed = split_condition(condition)
        if parsed and parsed[0] == experiment:
            results[parsed[1]] = (summary.k, summary.n)
    return results


# --- figures -------------------------------------------------------------------------------------
def _as_counts(value, key: str) -> tuple[int, int]:
    if isinstance(value, ConditionSummary):
        return value.k, value.n
    try:
        k, n = value
    except (TypeError, ValueError) as error:
        raise ReportInputError(
            f"results[{key!r}]: expected (successes, trials) or a ConditionSummary, got {value!r}"
        ) from error
    wilson_interval(k, n)  # validates k and n
    return int(k), int(n)


def _plot_experiment(experiment: str, results: Mapping, out_path) -> Path:
    if not isinstance(results, Mapping):
        raise ReportInputError(f"results: expected a mapping paper key -> (k, n), got {results!r}")
    unknown = [key for key in results if key not in PAPER_RESULTS[experiment]]
    if unknown:
        raise ReportInputError(
            f"results: unknown {experiment} condition(s) {unknown}; expected keys among "
            f"{list(PAPER_RESULTS[experiment])}")
    keys = list(PAPER_RESULTS[experiment])
    x = np.arange(len(keys))
    width = 0.38
    figure, axes = plt.subplots(figsize=(7.5, 4.2))
    for offset, label, color, counts in (
            (-width / 2, "paper", "0.6",
             {key: (round(PAPER_RESULTS[experiment][key] * PAPER_TRIALS[experiment][key]),
                    PAPER_TRIALS[experiment][key]) for key in keys}),
            (width / 2, "simulation", "tab:blue",
             {key: _as_counts(results[key], key) for key in keys if key in results})):
        positions = [x[i] + offset for i, key in enumerate(keys) if key in counts]
        if not positions:
            continue
        rates = np.array([counts[key][0] / counts[key][1] for key in keys if key in counts])
        intervals = np.array([wilson_interval(*counts[key]) for key in keys if key in counts])
        errors = np.vstack([rates - intervals[:, 0], intervals[:, 1] - rates])
        axes.bar(positions, rates, width, yerr=errors, capsize=4, color=color, label=label)
        for position, key, top in zip(positions, [k for k in keys if k in counts],
                                      intervals[:, 1]):
            axes.text(position, top + 0.01, f"{counts[key][0]}/{counts[key][1]}",
                      ha="center", va="bottom", fontsize=8)
    axes.set_xticks(x, [PAPER_LABELS[experiment][key] for key in keys])
    axes.set_ylim(0, 1.22)
    axes.set_ylabel("successful card reads (fraction of sequences)")
    axes.set_title(EXPERIMENT_TITLES[experiment] + "\nerror bars: Wilson 95 % interval")
    axes.legend(loc="upper center", ncol=2, frameon=False)
    return _save(figure, out_path)


def plot_exp1(results: Mapping, out_path) -> Path:
    """Fig. 8 bars, paper vs simulation; `results`: paper key -> (k, n) or ConditionSummary."""
    return _plot_experiment("exp1", results, out_path)


def plot_exp2(results: Mapping, out_path) -> Path:
    """Fig. 9 bars, paper vs simulation; `results`: paper key -> (k, n) or ConditionSummary."""
    return _plot_experiment("exp2", results, out_path)


def running_rates(successes: Sequence[bool], window: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """(moving-window rate over the last `window` trials, cumulative rate), per trial."""
    if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 1:
        raise ReportInputError(f"window: expected a positive integer, got {window!r}")
    outcomes = np.asarray(successes, dtype=float)
    counted = np.concatenate([[0.0], np.cumsum(outcomes)])
    index = np.arange(1, outcomes.size + 1)
    start = np.maximum(index - window, 0)
    moving = (counted[index] - counted[start]) / (index - start)
    return moving, counted[1:] / index


def plot_learning_curves(source: Union[TrialStore, Mapping[str, Sequence[bool]]], out_path,
                         window: int = 10) -> Path:
    """Success rate against trial index per condition: moving window and cumulative."""
    if isinstance(source, TrialStore):
        series = {}
        for condition in _paper_order(source.conditions()):
            trials = source.load_trials(condition)
            series[condition] = ([t.trial_index for t in trials], [t.success for t in trials])
    elif isinstance(source, Mapping):
        series = {c: (list(range(len(s))), list(s)) for c, s in source.items()}
    else:
        raise ReportInputError(
            f"source: expected a TrialStore or condition -> success list, got {type(source).__name__}")
    figure, (moving_axes, cumulative_axes) = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for condition, (indices, successes) in series.items():
        if not successes:
            continue
        moving, cumulative = running_rates(successes, window)
        moving_axes.plot(indices, moving, label=condition)
        cumulative_axes.plot(indices, cumulative, label=condition)
    moving_axes.set_title(f"success rate over the last {window} trials")
    cumulative_axes.set_title("cumulative success rate")
    for axes in (moving_axes, cumulative_axes):
        axes.set_xlabel("trial index")
        axes.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
        axes.set_ylim(-0.02, 1.02)
        axes.grid(alpha=0.3)
    moving_axes.set_ylabel("success rate")
    cumulative_axes.legend(fontsize=7, loc="lower right")
    return _save(figure, out_path)


# --- report --------------------------------------------------------------------------------------
def compact_ranges(values: Sequence[int]) -> str:
    """"0–3, 7, 9–10" for [0, 1, 2, 3, 7, 9, 10]."""
    values = sorted(set(int(v) for v in values))
    parts, start = [], None
    for i, value in enumerate(values):
        if start is None:
            start = value
        if i + 1 == len(values) or values[i + 1] != value + 1:
            parts.append(str(start) if start == value else f"{start}–{value}")
            start = None
    return ", ".join(parts)


def _per_completed(s: ConditionSummary) -> str:
    """"k/completed (rate)", or "0/0" when no sequence completed."""
    return f"{s.k}/{s.completed}" + ("" if s.completed_rate is None else f" ({s.completed_rate:.2f})")


def _results_table(summaries: Mapping[str, ConditionSummary]) -> list[str]:
    lines = [
        "| experiment | condition | paper rate | simulation k/n | simulation rate | "
        "95 % Wilson CI | paper in CI | first read | damaged (first half) | first damage | paper's damage | "
        "bound hits | successes / completed | mean moves | mean detector firings | errors |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for condition, s in summaries.items():
        parsed = split_condition(condition)
        low, high = s.interval
        if parsed:
            experiment, key = parsed
            paper_rate = PAPER_RESULTS[experiment][key]
            paper = f"{paper_rate:.2f} (n={PAPER_TRIALS[experiment][key]})"
            inside = "yes" if low <= paper_rate <= high else "no"
            paper_damage = PAPER_DAMAGE[experiment][key]
        else:
            experiment, key, paper, inside, paper_damage = "-", condition, "-", "-", "-"
        first_read = "none" if s.first_read is None else str(s.first_read)
        first_damage = "none" if s.first_damage is None else str(s.first_damage)
        lines.append(
            f"| {experiment} | {key} | {paper} | {s.k}/{s.n} | {s.rate:.2f} | "
            f"[{low:.3f}, {high:.3f}] | {inside} | {first_read} | {s.damaged} ({s.damaged_first_half}) | "
            f"{first_damage} | {paper_damage} | {s.bound_hits} | {_per_completed(s)} | "
            f"{s.mean_moves:.1f} | {s.mean_detector_firings:.1f} | {s.errors} |")
    errors = sum(s.errors for s in summaries.values())
    if errors:
        lines += ["", f"**{errors} trial(s) raised an error** and count as failures above: their reason in "
                      f"trials.csv starts with `{ERROR_REASON_PREFIX}`."]
    return lines


def _format_value(value) -> str:
    if isinstance(value, dict):
        return ", ".join(f"{k}={v}" for k, v in value.items())
    return str(value)


def write_report(store: TrialStore, out_dir, machine: Optional[str] = None,
                 extra: Optional[dict] = None) -> Path:
    """Writes report.md and its figures into `out_dir` from the store's contents.

    machine: a description of the computer; None uses the store's "machine" metadata.
    extra: further key -> value lines for the "Run" section (e.g. the command line).
    """
    if not isinstance(store, TrialStore):
        raise ReportInputError(f"store: expected a TrialStore, got {type(store).__name__}")
    if extra is not None and not isinstance(extra, dict):
        raise ReportInputError(f"extra: expected a dict or None, got {type(extra).__name__}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    summaries = summarize(store)
    meta = store.meta()

    lines = ["# Card swiping: simulation vs paper", "",
             f"Generated {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M UTC} "
             f"from `{store.path.name}` alone.", "", "## Results", ""]
    if summaries:
        lines += _results_table(summaries)
    else:
        lines.append("No trials stored yet.")
    lines.append("")
    for experiment, figure_name, plot in (("exp1", FIG_EXP1, plot_exp1),
                                          ("exp2", FIG_EXP2, plot_exp2)):
        results = experiment_results(summaries, experiment)
        if results:
            plot(results, out_dir / figure_name)
            lines += [f"![{EXPERIMENT_TITLES[experiment]}]({figure_name})", ""]
    if summaries:
        plot_learning_curves(store, out_dir / FIG_LEARNING)
        lines += [f"![learning curves]({FIG_LEARNING})", ""]

    total_wall = sum(s.wall_time_s for s in summaries.values())
    total_sim = sum(s.sim_time_s for s in summaries.values())
    if machine is None:
        machine = _format_value(meta.get(META_MACHINE, "unknown"))
    lines += ["## Run", "",
              f"- machine: {machine}",
              f"- versions: {_format_value(meta.get(META_VERSIONS, 'unknown'))}",
              f"- wall time (sum over trials): {total_wall:.1f} s",
              f"- simulated time (sum over trials): {total_sim:.1f} s"]
    for key, value in (extra or {}).items():
        lines.append(f"- {key}: {_format_value(value)}")
    lines += ["", "### Seeds", ""]
    for condition, s in summaries.items():
        lines.append(f"- {condition}: {s.n} trials, seeds {compact_ranges(s.seeds)}")
    scenario = meta.get(META_SCENARIO_YAML)
    if scenario:
        lines += ["", "## Scenario", "", "```yaml", str(scenario).rstrip(), "```"]
    path = out_dir / REPORT_FILENAME
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
