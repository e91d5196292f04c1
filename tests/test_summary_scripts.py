"""The issue-20 figure scripts on their inputs: records_summary's phase counts from a moves export, and
mechanism_table's refusal of a folder that is not a sweep (exit 2, naming it). The counts are written here by
hand, so the script's arithmetic is checked against them, not against its own output."""

import csv
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ROOT / "scripts"
MOVE_COLUMNS = ["condition", "trial_index", "move_index", "kind", "phase", "attempt_index", "origin_json",
                "destination_json", "final_q_json", "constrained", "read", "damaged", "label"]


def _moves_csv(path, rows):
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(MOVE_COLUMNS)
        for i, (condition, kind, phase, constrained) in enumerate(rows):
            writer.writerow([condition, 0, i, kind, phase, 0, "[]", "[]", "", constrained, 0, 0, ""])


def test_phases_counts_the_detector_stops_of_each_phase_and_leaves_out_the_returns(tmp_path):
    path = tmp_path / "moves.csv"
    _moves_csv(path, [("exp2/top-down", "phase", "insert", 1), ("exp2/top-down", "phase", "insert", 1),
                      ("exp2/top-down", "phase", "insert", 0), ("exp2/top-down", "return", "insert", 1),
                      ("exp2/top-down", "phase", "slide", 0)])
    out = subprocess.run([sys.executable, str(SCRIPTS / "records_summary.py"), "phases", str(path)],
                         capture_output=True, text=True, check=True).stdout.splitlines()
    assert out == ["exp2/top-down insert: 2/3 stopped (66.7 %)", "exp2/top-down slide: 0/1 stopped (0.0 %)"]


def test_mechanism_table_refuses_a_folder_without_a_sweep_store(tmp_path):
    (tmp_path / "exp2").mkdir()
    done = subprocess.run([sys.executable, str(ROOT / "studies" / "fidelity" / "mechanism_table.py"), str(tmp_path / "nothing"),
                           str(tmp_path / "exp2")], capture_output=True, text=True)
    assert done.returncode == 2
    assert "nothing" in done.stderr and "sweep.sqlite" in done.stderr


TRIAL_COLUMNS = ["condition", "trial_index", "seed", "success", "read", "reason", "damaged", "bound_hit",
                 "detector_firings", "n_moves", "max_bend_deg", "sim_time_s", "wall_time_s", "extra_json",
                 "completed_at"]


def test_completed_counts_the_reads_among_the_sequences_that_did_not_reach_the_bound(tmp_path):
    # Five sequences: two reached the bound, one was damaged, two completed and one of them read.
    path = tmp_path / "trials.csv"
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(TRIAL_COLUMNS)
        for i, reason in enumerate(["bound", "read", "not_read", "bound", "damaged"]):
            writer.writerow(["exp2/top-down", i, i, int(reason == "read"), int(reason == "read"), reason,
                             int(reason == "damaged"), int(reason == "bound"), 3, 12, 1.0, 5.0, 1.0, "{}",
                             "2026-12-22T00:00:00+00:00"])
    out = subprocess.run([sys.executable, str(SCRIPTS / "records_summary.py"), "completed", str(path)],
                         capture_output=True, text=True, check=True).stdout.splitlines()
    # 1 of 2: 50 %, Wilson 95 % interval [9.5, 90.5] %.
    assert out == ["exp2/top-down: 5 sequences, 2 reached the bound, 1 damaged, 2 completed, "
                   "1/2 completed ones read (50 %, [9, 91])"]
