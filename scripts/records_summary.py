"""Figures quoted in the README and the closing note, from exported trial CSVs (trials.csv or sweep_trials.csv).

    python scripts/records_summary.py first-read docs/results/trials.csv
        per condition (and sweep point): reads, the first read's trial index, and reads after it
    python scripts/records_summary.py compare docs/results/narrow/trials.csv runs/check/trials.csv
        the trials both files hold, column by column, leaving out the clock columns; floats compared to 1e-6
    python scripts/records_summary.py outcomes before/trials.csv after/trials.csv
        per condition, each file side by side: successes, damaged trials, detector stops, moves, simulated s
    python scripts/records_summary.py phases runs/x/moves.csv
        per condition and phase (the moves export): phase moves, and how many the detector stopped
    python scripts/records_summary.py completed docs/results/fidelity-friction/trials.csv
        per condition (and sweep point): sequences that reached the move bound, those that completed (a slide
        ran to its end, read or not), and the reads among the completed ones with a 95 % Wilson interval.
        Without learning the attempts are independent, so reads/completed estimates the paper's per-sequence
        rate whatever the bound (the paper's sequences always completed); damaged sequences count as neither.
"""

import argparse
import math
import sys
from collections import defaultdict

from cardswipe_drake.experiments.records import RecordsInputError, read_table_csv
from cardswipe_drake.experiments.report import wilson_interval

CLOCK_COLUMNS = {"wall_time_s", "completed_at"}


def first_read(path: str) -> int:
    groups = defaultdict(list)
    for row in read_table_csv(path, "trials"):
        key = (row.get("point", ""), row["condition"])
        groups[key].append((row["trial_index"], bool(row["success"]), bool(row["damaged"])))
    for (point, condition), trials in sorted(groups.items()):
        trials.sort()
        first = next((i for i, success, _ in trials if success), None)
        after = [success for i, success, _ in trials if first is not None and i > first]
        label = f"point {point} {condition}" if point != "" else condition
        print(f"{label}: {sum(s for _, s, _ in trials)}/{len(trials)} reads, damaged {sum(d for *_, d in trials)}, "
              f"first read {first}, after it {sum(after)}/{len(after)}" if first is not None else
              f"{label}: 0/{len(trials)} reads, damaged {sum(d for *_, d in trials)}, no read")
    return 0


def _same(a, b) -> bool:
    if a == b:
        return True
    if isinstance(a, float) and isinstance(b, float):
        return math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-9)
    return False


def compare(path_a: str, path_b: str) -> int:
    def load(path):
        return {(r["condition"], r["trial_index"]): r for r in read_table_csv(path, "trials")}
    a, b = load(path_a), load(path_b)
    common = sorted(set(a) & set(b))
    differences = 0
    for key in common:
        for column in a[key]:
            if column in CLOCK_COLUMNS or column not in b[key]:
                continue
            if not _same(a[key][column], b[key][column]):
                differences += 1
                print(f"{key}: {column}: {a[key][column]!r} != {b[key][column]!r}")
    print(f"{len(common)} trials in both files; {differences} differing values outside the clock columns")
    return 1 if differences else 0


def outcomes(paths) -> int:
    """Per condition and file: trials, successes, damaged, detector firings (stops), moves, simulated seconds."""
    tables = []
    for path in paths:
        table = defaultdict(lambda: [0, 0, 0, 0, 0, 0.0])
        for row in read_table_csv(path, "trials"):
            t = table[row["condition"]]
            t[0] += 1
            t[1] += bool(row["success"])
            t[2] += bool(row["damaged"])
            t[3] += row["detector_firings"]
            t[4] += row["n_moves"]
            t[5] += row["sim_time_s"] or 0.0
        tables.append(table)
    conditions = sorted(set().union(*tables))
    header = "".join(f" | {p}: trials, successes, damaged, stops, moves, sim s" for p in paths)
    print(f"condition{header}")
    totals = [[0, 0, 0, 0, 0, 0.0] for _ in paths]
    for condition in conditions:
        cells = []
        for table, total in zip(tables, totals):
            t = table.get(condition, [0, 0, 0, 0, 0, 0.0])
            total[:] = [a + b for a, b in zip(total, t)]
            cells.append(f" | {t[0]}, {t[1]}, {t[2]}, {t[3]}, {t[4]}, {t[5]:.1f}")
        print(condition + "".join(cells))
    print("all" + "".join(f" | {t[0]}, {t[1]}, {t[2]}, {t[3]}, {t[4]}, {t[5]:.1f}" for t in totals))
    return 0


def phases(path: str) -> int:
    counts = defaultdict(lambda: [0, 0])
    for row in read_table_csv(path, "moves"):
        if row["kind"] == "phase":
            c = counts[(row["condition"], row["phase"])]
            c[0] += 1
            c[1] += bool(row["constrained"])
    for (condition, phase), (moves, stopped) in sorted(counts.items()):
        print(f"{condition} {phase}: {stopped}/{moves} stopped ({100 * stopped / moves:.1f} %)")
    return 0


COMPLETED_REASONS = ("read", "not_read")


def completed(path: str) -> int:
    groups = defaultdict(lambda: defaultdict(int))
    for row in read_table_csv(path, "trials"):
        g = groups[(row.get("point", ""), row["condition"])]
        g["trials"] += 1
        g[row["reason"]] += 1
    for (point, condition), g in sorted(groups.items()):
        done = sum(g[r] for r in COMPLETED_REASONS)
        label = f"point {point} {condition}" if point != "" else condition
        rate = ""
        if done:
            low, high = wilson_interval(g["read"], done)
            rate = f" ({100 * g['read'] / done:.0f} %, [{100 * low:.0f}, {100 * high:.0f}])"
        print(f"{label}: {g['trials']} sequences, {g['bound']} reached the bound, {g['damaged']} damaged, "
              f"{done} completed, {g['read']}/{done} completed ones read{rate}")
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    verbs = parser.add_subparsers(dest="verb", required=True)
    verbs.add_parser("first-read").add_argument("csv")
    p = verbs.add_parser("compare")
    p.add_argument("a")
    p.add_argument("b")
    verbs.add_parser("outcomes").add_argument("csv", nargs="+")
    verbs.add_parser("phases").add_argument("csv")
    verbs.add_parser("completed").add_argument("csv")
    args = parser.parse_args()
    try:
        if args.verb == "outcomes":
            return outcomes(args.csv)
        if args.verb == "phases":
            return phases(args.csv)
        if args.verb == "completed":
            return completed(args.csv)
        return first_read(args.csv) if args.verb == "first-read" else compare(args.a, args.b)
    except BrokenPipeError:  # piped into head
        return 0
    except RecordsInputError as error:  # not an export of the store, or a cell of the wrong type
        print(f"records_summary: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
