"""sweep_report.md and its figures, from a sweep's store (sweep.sqlite) alone.

- success rate against each swept key, one line per condition, Wilson 95 % intervals, the paper's rate as a
  dashed line; with several keys, each figure pools the trials over the other keys (and says so)
- for a two-key grid, a heat map of the success rate per condition
- damage rate against each swept key, in the same figure
- a table per (point, condition): k/n, rate, interval, damaged, bound hits, errors, first read, mean moves, wall time
  (point_table; `cardswipe sweep --json` carries the same rows, sweep_results)
- wall time per point (sum of its trials; and of its units' wall and CPU time), the engine, nodes and CPUs
"""

from __future__ import annotations

import datetime
import json
from collections import defaultdict
from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
import numpy as np  # noqa: E402

from cardswipe_drake.experiments.conditions import PAPER_RESULTS, split_condition  # noqa: E402
from cardswipe_drake.experiments.records import ERROR_REASON_PREFIX  # noqa: E402
from cardswipe_drake.experiments.report import wilson_interval  # noqa: E402
from cardswipe_drake.experiments.sweep_store import SWEEP_DB_FILENAME, SweepStore  # noqa: E402
from cardswipe_drake.sequencing.planner import REASON_NOT_READ, REASON_READ  # noqa: E402

SWEEP_REPORT_FILENAME = "sweep_report.md"


def _figure_name(key: str) -> str:
    return "sweep_" + "".join(c if c.isalnum() else "_" for c in key) + ".png"


def _paper_rate(condition: str):
    parsed = split_condition(condition)
    return PAPER_RESULTS[parsed[0]][parsed[1]] if parsed else None


def _save(figure, path: Path) -> Path:
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
    return path


def _axis(values: Sequence):
    """x positions and tick labels: the values themselves if all are numbers, else their order."""
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return [float(v) for v in values], None
    return list(range(len(values))), [json.dumps(v) for v in values]


def point_table(store: SweepStore) -> list[dict]:
    """One row per stored (point, condition): counts, rates, intervals, times. The one computation of a sweep's
    results: sweep_report.md's table and figures and `sweep --json`'s results (sweep_results) are made from it.
    errors: trials whose runner raised (stored as failures, reason "error: ..."); first_read: the trial index of
    the first success (None: none), as report.ConditionSummary counts them for an experiment."""
    labels = {p["point"]: p for p in store.points()}
    groups = defaultdict(list)
    for row in store.trial_rows():
        groups[(row["point"], row["condition"])].append(row)
    table = []
    for (point, condition), rows in sorted(groups.items()):
        n, k = len(rows), sum(r["success"] for r in rows)
        table.append({"point": point, "label": labels[point]["label"], "values": labels[point]["overrides"],
                      "condition": condition, "n": n, "k": k, "rate": k / n, "ci95": wilson_interval(k, n),
                      "damaged": sum(r["damaged"] for r in rows), "bound_hits": sum(r["bound_hit"] for r in rows),
                      "errors": sum(r["reason"].startswith(ERROR_REASON_PREFIX) for r in rows),
                      "completed": sum(r["reason"] in (REASON_READ, REASON_NOT_READ) for r in rows),
                      "first_read": min((r["trial_index"] for r in rows if r["success"]), default=None),
                      "mean_moves": float(np.mean([r["n_moves"] for r in rows])),
                      "wall_time_s": float(sum(r["wall_time_s"] or 0.0 for r in rows)),
                      "paper": _paper_rate(condition)})
    return table


def sweep_results(out_dir) -> list[dict]:
    """What each point gave, for `cardswipe sweep --json`: the rows of point_table (the report's table) by point,
    from `out_dir/sweep.sqlite`. One entry per stored point, by index: {"point", "label", "overrides",
    "conditions": {condition key: {"trials", "successes", "success_rate", "ci95": [low, high] (Wilson 95 %),
    "paper_success_rate", "damaged", "errors", "bound_hits", "completed" (sequences neither bounded nor damaged:
    report.ConditionSummary.completed), "first_read", "mean_moves", "wall_time_s"}}}."""
    with SweepStore(Path(out_dir) / SWEEP_DB_FILENAME) as store:
        table = point_table(store)
        points = store.points()
    results = {p["point"]: {"point": p["point"], "label": p["label"], "overrides": p["overrides"], "conditions": {}}
               for p in points}
    for row in table:
        results[row["point"]]["conditions"][row["condition"]] = {
            "trials": row["n"], "successes": row["k"], "success_rate": row["rate"], "ci95": list(row["ci95"]),
            "paper_success_rate": row["paper"], "damaged": row["damaged"], "errors": row["errors"],
            "bound_hits": row["bound_hits"], "completed": row["completed"], "first_read": row["first_read"],
            "mean_moves": row["mean_moves"],
            "wall_time_s": row["wall_time_s"]}
    return [results[index] for index in sorted(results)]


def _pooled(table: Sequence[dict], key: str, condition: str) -> list[tuple]:
    """(value, k, n, damaged) per value of `key` for `condition`, pooled over the other keys."""
    pooled: dict[str, list] = {}
    for row in table:
        if row["condition"] != condition or key not in row["values"]:
            continue
        value = row["values"][key]
        entry = pooled.setdefault(json.dumps(value, sort_keys=True), [value, 0, 0, 0])
        entry[1] += row["k"]
        entry[2] += row["n"]
        entry[3] += row["damaged"]
    return [tuple(v) for v in pooled.values()]


def plot_against_key(table: Sequence[dict], key: str, several_keys: bool, out_path: Path) -> Path:
    """Success and damage rate against one swept key, a line per condition, Wilson intervals, paper lines."""
    figure, (success_axes, damage_axes) = plt.subplots(1, 2, figsize=(11, 4.2))
    conditions = sorted({row["condition"] for row in table})
    ticks = None
    for index, condition in enumerate(conditions):
        entries = _pooled(table, key, condition)
        if not entries:
            continue
        x, ticks_here = _axis([e[0] for e in entries])
        ticks = ticks_here or ticks
        order = np.argsort(x)
        x = np.asarray(x)[order]
        color = f"C{index}"
        for axes, column in ((success_axes, 1), (damage_axes, 3)):
            k = np.array([entries[i][column] for i in order])
            n = np.array([entries[i][2] for i in order])
            intervals = np.array([wilson_interval(int(a), int(b)) for a, b in zip(k, n)])
            rate = k / n
            axes.errorbar(x, rate, yerr=np.vstack([rate - intervals[:, 0], intervals[:, 1] - rate]), marker="o",
                          capsize=4, color=color, label=condition)
        paper = _paper_rate(condition)
        if paper is not None:
            success_axes.axhline(paper, color=color, linestyle="--", linewidth=1, label=f"{condition}: paper")
    for axes, title in ((success_axes, "success rate"), (damage_axes, "damage rate")):
        axes.set_xlabel(key)
        axes.set_ylim(-0.02, 1.05)
        axes.set_ylabel(title)
        axes.grid(alpha=0.3)
        if ticks is not None:
            axes.set_xticks(range(len(ticks)), ticks, rotation=20, fontsize=7)
        pooled = ", pooled over the other swept keys" if several_keys else ""
        axes.set_title(f"{title} vs {key}\nWilson 95 % intervals{pooled}", fontsize=9)
    success_axes.legend(fontsize=7)
    return _save(figure, out_path)


def plot_heat_map(table: Sequence[dict], keys: Sequence[str], out_path: Path) -> Path:
    """Success rate over a two-key grid, one panel per condition, each cell labelled k/n."""
    conditions = sorted({row["condition"] for row in table})
    first = sorted({json.dumps(row["values"][keys[0]]) for row in table}, key=lambda s: json.loads(s))
    second = sorted({json.dumps(row["values"][keys[1]]) for row in table}, key=lambda s: json.loads(s))
    figure, panels = plt.subplots(1, len(conditions), figsize=(4.6 * len(conditions), 4.0), squeeze=False)
    for axes, condition in zip(panels[0], conditions):
        rate = np.full((len(first), len(second)), np.nan)
        labels = {}
        for row in table:
            if row["condition"] == condition:
                i = first.index(json.dumps(row["values"][keys[0]]))
                j = second.index(json.dumps(row["values"][keys[1]]))
                rate[i, j] = row["rate"]
                labels[(i, j)] = f"{row['k']}/{row['n']}"
        image = axes.imshow(rate, vmin=0, vmax=1, cmap="viridis", origin="lower", aspect="auto")
        for (i, j), text in labels.items():
            axes.text(j, i, text, ha="center", va="center", color="w" if rate[i, j] < 0.6 else "k", fontsize=8)
        axes.set_xticks(range(len(second)), second, fontsize=7)
        axes.set_yticks(range(len(first)), first, fontsize=7)
        axes.set_xlabel(keys[1])
        axes.set_ylabel(keys[0])
        paper = _paper_rate(condition)
        axes.set_title(condition + ("" if paper is None else f" (paper {paper:.2f})"), fontsize=9)
        figure.colorbar(image, ax=axes, label="success rate")
    return _save(figure, out_path)


def write_sweep_report(out_dir) -> Path:
    """Writes sweep_report.md and its figures into `out_dir` from `out_dir/sweep.sqlite`."""
    out_dir = Path(out_dir)
    with SweepStore(out_dir / SWEEP_DB_FILENAME) as store:
        table = point_table(store)
        meta = store.meta()
        units = store.units()
        points = store.points()
    definition = meta.get("sweep", {})
    keys = list(dict.fromkeys(k for p in definition.get("points", []) for k in p))
    lines = ["# Sweep", "",
             f"Generated {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M UTC} from "
             f"`{SWEEP_DB_FILENAME}` alone.", "",
             f"- swept keys: {', '.join(keys) or '(none)'}; {len(points)} points; conditions: "
             f"{', '.join(definition.get('conditions', []))}; {meta.get('trials')} trials per (point, condition)",
             f"- base seed {definition.get('base_seed')}; trial seeds: {definition.get('seed_scheme')}",
             f"- duplicate deliveries dropped (retried tasks): {meta.get('duplicates_dropped', 0)}", ""]
    lines += ["## Results", "",
              "| point | condition | k/n | rate | 95 % Wilson CI | paper | damaged | damage rate | bound hits | "
              "successes / completed | errors | first read | mean moves | wall s |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in table:
        low, high = row["ci95"]
        paper = "-" if row["paper"] is None else f"{row['paper']:.2f}"
        first_read = "none" if row["first_read"] is None else str(row["first_read"])
        lines.append(f"| {row['point']}: {row['label']} | {row['condition']} | {row['k']}/{row['n']} | "
                     f"{row['rate']:.2f} | [{low:.2f}, {high:.2f}] | {paper} | {row['damaged']} | "
                     f"{row['damaged'] / row['n']:.2f} | {row['bound_hits']} | {row['k']}/{row['completed']} | "
                     f"{row['errors']} | {first_read} | "
                     f"{row['mean_moves']:.1f} | {row['wall_time_s']:.1f} |")
    lines.append("")
    if table:
        for key in keys:
            name = _figure_name(key)
            plot_against_key(table, key, len(keys) > 1, out_dir / name)
            lines += [f"![success and damage rate vs {key}]({name})", ""]
        # A two-key grid; not a --points list whose points set different keys (no cell for a point without both).
        if len(keys) == 2 and all(key in row["values"] for row in table for key in keys):
            plot_heat_map(table, keys, out_dir / "sweep_heatmap.png")
            lines += ["![success rate over the grid](sweep_heatmap.png)", ""]
    lines += ["## Time per point", "", "| point | trials' wall s | units' wall s | units' CPU s | units |",
              "|---|---|---|---|---|"]
    for point in points:
        trial_wall = sum(r["wall_time_s"] for r in table if r["point"] == point["point"])
        mine = [u for u in units if u["point"] == point["point"]]
        lines.append(f"| {point['point']}: {point['label']} | {trial_wall:.1f} | "
                     f"{sum(u['wall_time_s'] for u in mine):.1f} | {sum(u['cpu_time_s'] for u in mine):.1f} | "
                     f"{len(mine)} |")
    lines += ["", "## Sessions (engine, nodes, CPUs)", "",
              "| # | started | engine | nodes | CPUs | where | wall s |", "|---|---|---|---|---|---|---|"]
    for index, session in enumerate(meta.get("sessions", [])):
        engine = session.get("engine", {})
        wall = session.get("wall_time_s")
        lines.append(f"| {index} | {session.get('started_at')} | {engine.get('engine')} "
                     f"{engine.get('ray_version', '')} | {engine.get('nodes')} | {engine.get('cpus')} | "
                     f"{engine.get('address', engine.get('node_names', ''))} | "
                     f"{'-' if wall is None else f'{wall:.1f}'} |")
    machine = meta.get("machine", {})
    lines += ["", f"Driver machine: {machine.get('platform')}, {machine.get('cpu_count')} CPUs, Python "
                  f"{machine.get('python')}.", ""]
    path = out_dir / SWEEP_REPORT_FILENAME
    path.write_text("\n".join(lines), encoding="utf-8")
    return path
