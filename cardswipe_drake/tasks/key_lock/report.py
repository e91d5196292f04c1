"""The key-lock task's report from a run's store (the same trials.sqlite `cardswipe experiment --task key-lock`
writes): per condition the success and damage rates with 95 % Wilson intervals, the learning curves, and the
key-to-lock association as a learned table.

The learned table is what the robot knows after its trials, from the locks' feedback alone: for each (key, lock)
pair, how many trials opened it out of how many were run, with the interval; a pair is "opens" once it opened at
least once (a lock's oracle never opens for a key that does not fit, so one success is proof), "does not open"
when its interval's upper end is under 0.1 (the 2 locks x 3 keys were each tried and never turned), "unknown"
otherwise. The bitting (KeyLockConfig.fits) is shown beside it as the truth the table can be checked against;
the robot never reads it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Dict, List, Optional

from cardswipe_drake.experiments.records import TrialStore
from cardswipe_drake.experiments.report import plot_learning_curves, wilson_interval
from cardswipe_drake.tasks.key_lock.conditions import KEY_LOCK_CONDITIONS, KEYS, LOCKS, parse_variant
from cardswipe_drake.world.key_lock_config import KeyLockConfig

REPORT_FILENAME = "report.md"
NOT_OPENING_UPPER = 0.1


def condition_rows(store: TrialStore) -> List[dict]:
    rows = []
    stored = set(store.conditions())
    for key, condition in KEY_LOCK_CONDITIONS.items():
        if key not in stored:
            continue
        trials = sorted(store.load_trials(key), key=lambda t: t.trial_index)
        n, k, d = len(trials), sum(t.success for t in trials), sum(t.damaged for t in trials)
        if n == 0:
            continue
        half = n // 2
        rows.append(dict(condition=key, experiment=condition.experiment, variant=condition.direction,
                         learning=condition.learning, detector=condition.detector, target=condition.target_rate,
                         trials=n, successes=k, rate=k / n, ci95=wilson_interval(k, n), damaged=d,
                         damage_rate=d / n, damage_ci95=wilson_interval(d, n),
                         first_half=sum(t.success for t in trials[:half]), second_half=sum(
                             t.success for t in trials[half:]), half=half,
                         mean_moves=sum(t.n_moves for t in trials) / n,
                         detector_firings=sum(t.detector_firings for t in trials) / n,
                         successes_list=[bool(t.success) for t in trials]))
    return rows


def learned_table(rows: List[dict], config: Optional[KeyLockConfig] = None) -> Dict[tuple, dict]:
    """(key, lock) -> {"successes", "trials", "ci95", "learned", "fits"} from the association's conditions."""
    config = config or KeyLockConfig()
    table = {}
    for row in rows:
        if row["experiment"] != "association":
            continue
        key, lock = parse_variant(row["variant"])
        low, high = row["ci95"]
        learned = "opens" if row["successes"] > 0 else ("does not open" if high < NOT_OPENING_UPPER else "unknown")
        table[(key, lock)] = dict(successes=row["successes"], trials=row["trials"], ci95=(low, high),
                                  learned=learned, fits=config.fits(key, lock))
    return table


def _fmt_ci(ci) -> str:
    return f"[{ci[0]:.2f}, {ci[1]:.2f}]"


def write_key_lock_report(stores, out_dir, note: str = "") -> Path:
    """report.md, learning_curves.png (and association_curves.png) in out_dir, from one TrialStore or several
    (their conditions side by side; a condition held by two stores is listed twice)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    stores = [stores] if isinstance(stores, TrialStore) else list(stores)
    rows = [row for store in stores for row in condition_rows(store)]
    lines = ["# Key into a lock and turn it (issue 13): results", ""]
    if note:
        lines += [note, ""]
    lines += ["| condition | learning | detector | success k/n | rate | 95 % Wilson CI | target | first half | "
              "second half | damaged | damage rate [95 % CI] | mean moves | mean detector firings |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        target = "-" if r["target"] is None else f"{r['target']:.2f}"
        lines.append(f"| {r['condition']} | {'yes' if r['learning'] else 'no'} | {'on' if r['detector'] else 'off'} "
                     f"| {r['successes']}/{r['trials']} | {r['rate']:.2f} | {_fmt_ci(r['ci95'])} | {target} | "
                     f"{r['first_half']}/{r['half']} | {r['second_half']}/{r['trials'] - r['half']} | {r['damaged']} | "
                     f"{r['damage_rate']:.2f} {_fmt_ci(r['damage_ci95'])} | {r['mean_moves']:.1f} | "
                     f"{r['detector_firings']:.1f} |")
    learning = {r["condition"]: r["successes_list"] for r in rows if r["experiment"] == "learning"}
    if learning:
        plot_learning_curves(learning, out_dir / "learning_curves.png")
        lines += ["", "![learning curves](learning_curves.png)"]
    table = learned_table(rows)
    if table:
        association = {r["condition"]: r["successes_list"] for r in rows if r["experiment"] == "association"}
        plot_learning_curves(association, out_dir / "association_curves.png")
        lines += ["", "## Which key opens which lock: the learned table", "",
                  "Each cell: trials that opened the lock / trials run, 95 % Wilson interval, and what the robot "
                  "has learned from the locks' feedback (\"opens\" after one success; \"does not open\" when the "
                  f"interval's upper end is under {NOT_OPENING_UPPER}); in brackets the bitting's truth, which the "
                  "robot never reads.", "",
                  "| key | " + " | ".join(LOCKS) + " |", "|---|" + "---|" * len(LOCKS)]
        for key in KEYS:
            cells = []
            for lock in LOCKS:
                cell = table.get((key, lock))
                cells.append("not run" if cell is None else
                             f"{cell['successes']}/{cell['trials']} {_fmt_ci(cell['ci95'])} **{cell['learned']}** "
                             f"({'fits' if cell['fits'] else 'does not fit'})")
            lines.append(f"| {key} | " + " | ".join(cells) + " |")
        right = sum((t["learned"] == "opens") == t["fits"] for t in table.values() if t["learned"] != "unknown")
        decided = sum(t["learned"] != "unknown" for t in table.values())
        lines += ["", f"Pairs decided: {decided} of {len(table)}; decided as the bitting says: {right}.",
                  "", "![association curves](association_curves.png)"]
    path = out_dir / REPORT_FILENAME
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
