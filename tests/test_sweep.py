"""Tests for parameter sweeps (cardswipe_drake/sweep*.py) on the process pool and on real Ray.

Most tests run the trials with the SCRIPTED STAND-IN of tests/test_experiments.py, `FakeReaderRunner` (the real
SequencePlanner and k-NN memory in a toy environment): what is tested here is the sequencing, seeding, streaming,
retry, dedup and resume of the engines, and a physics trial costs seconds where the stand-in costs milliseconds.
Ray, its local instance, its 2-node cluster (started and stopped here, on 127.0.0.1) and the killed worker are
real. `test_a_tiny_real_physics_sweep_on_the_local_engine` runs the real station.
"""

import json
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import textwrap
import threading
import time
import uuid
from pathlib import Path

import pytest

from cardswipe_drake.cli import main as cli_main
from cardswipe_drake.experiments.conditions import CONDITIONS
from cardswipe_drake.experiments.memory import make_models
from cardswipe_drake.experiments.report import wilson_interval
from cardswipe_drake.experiments.sweep import (
    LocalEngine, SweepError, SweepPoint, grid_points, load_points_file, parse_grid, point_scenarios, run_sweep,
    sweep_trial_seed)
from cardswipe_drake.experiments.sweep_ray import RayEngine
from cardswipe_drake.experiments.sweep_report import sweep_results, write_sweep_report
from cardswipe_drake.experiments.sweep_store import SWEEP_DB_FILENAME
from cardswipe_drake.experiments import sweep_command

import test_experiments

HERE = Path(__file__).resolve().parent
FACTORY = "test_experiments:make_fake_runner"
CONDITION = CONDITIONS["exp1/both"]
GRID = ["reader.gap=[0.0012,0.0014]"]
CLOCK = ("wall_time_s", "completed_at")
MARKER_ENV = "CARDSWIPE_SWEEP_TEST"


# --- helpers -------------------------------------------------------------------------------------------------
def sweep(out, engine, trials=3, options=None, resume=False, grid=GRID, conditions=(CONDITION,)):
    points = grid_points(parse_grid(grid))
    return run_sweep(points, point_scenarios(points), list(conditions), trials, out, base_seed=7, engine=engine,
                     runner_factory=FACTORY, runner_options_for=lambda index: dict(options or {}),
                     resume=resume, progress=False)


def stored(out):
    """Every trial and move row of a sweep store, without the columns that measure the clock."""
    connection = sqlite3.connect(Path(out) / SWEEP_DB_FILENAME)
    connection.row_factory = sqlite3.Row
    trials = [{k: row[k] for k in row.keys() if k not in CLOCK} for row in
              connection.execute("SELECT * FROM trials ORDER BY point, condition, trial_index")]
    moves = [tuple(row) for row in connection.execute(
        "SELECT * FROM moves ORDER BY point, condition, trial_index, move_index")]
    connection.close()
    return trials, moves


def count(out):
    path = Path(out) / SWEEP_DB_FILENAME
    if not path.exists():
        return 0
    connection = sqlite3.connect(path)
    try:
        return connection.execute("SELECT COUNT(*) FROM trials").fetchone()[0]
    except sqlite3.OperationalError:
        return 0
    finally:
        connection.close()


def per_point_counts(out):
    """{point: trials stored} of a sweep store (empty while it has none)."""
    path = Path(out) / SWEEP_DB_FILENAME
    if not path.exists():
        return {}
    connection = sqlite3.connect(path)
    try:
        return dict(connection.execute("SELECT point, COUNT(*) FROM trials GROUP BY point").fetchall())
    except sqlite3.OperationalError:
        return {}
    finally:
        connection.close()


def marked_processes(marker):
    """PIDs of live Ray processes whose environment holds `marker` (Ray's processes inherit their starter's; other
    children of this test, such as multiprocessing's resource tracker, carry it too and are left alone)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and int(entry.name) != os.getpid():
            try:
                if (marker.encode() in (entry / "environ").read_bytes()
                        and b"ray" in (entry / "cmdline").read_bytes()):
                    found.append(int(entry.name))
            except OSError:
                continue
    return found


def stop_marked(marker, timeout=20.0):
    """Ends the processes this test started (found by their marker), TERM first, then KILL."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        for pid in marked_processes(marker):
            try:
                os.kill(pid, sig)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + timeout / 2
        while marked_processes(marker) and time.monotonic() < deadline:
            time.sleep(0.2)
    return marked_processes(marker)


def free_port():
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def ray_listeners():
    """(process, local address) of every listening TCP socket of a Ray process on this machine."""
    output = subprocess.run(["ss", "-ltnpH"], capture_output=True, text=True, check=True).stdout
    listeners = []
    for line in output.splitlines():
        fields = line.split()
        if len(fields) < 6:
            continue
        process = fields[5]
        if any(name in process for name in ("gcs_server", "raylet", "ray::", f"pid={os.getpid()},")):
            listeners.append((process, fields[3]))
    return listeners


@pytest.fixture
def ray_env(monkeypatch):
    """Ray workers import the stand-in from tests/, and carry a marker so that the test can find (and end) them."""
    marker = f"{os.getpid()}-{uuid.uuid4().hex[:8]}"
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")]))
    monkeypatch.setenv(MARKER_ENV, marker)
    yield marker
    stop_marked(marker)


# --- points and seeds ------------------------------------------------------------------------------------------
def test_a_grid_is_the_full_factorial_and_each_point_has_its_own_seeds(tmp_path):
    points = grid_points(parse_grid(["reader.gap=[0.0012, 0.0014]", "detector.delta=[0.5, 0.75, 1]"]))
    assert [p.values for p in points[:4]] == [
        {"reader.gap": 0.0012, "detector.delta": 0.5}, {"reader.gap": 0.0012, "detector.delta": 0.75},
        {"reader.gap": 0.0012, "detector.delta": 1}, {"reader.gap": 0.0014, "detector.delta": 0.5}]
    assert len(points) == 6 and [p.index for p in points] == list(range(6))
    scenarios = point_scenarios(points)
    assert "gap: 0.0014" in scenarios[3] and "delta: 0.75" in scenarios[1]
    seeds = {sweep_trial_seed(0, p, c, i) for p in points for c in ("exp1/both", "exp1/neither") for i in range(20)}
    assert len(seeds) == 6 * 2 * 20
    # A point keeps its seeds whatever its index in the sweep; they depend on its overrides.
    moved = SweepPoint(5, points[0].overrides)
    assert sweep_trial_seed(0, moved, "exp1/both", 3) == sweep_trial_seed(0, points[0], "exp1/both", 3)
    listed = tmp_path / "points.yaml"
    listed.write_text("- {reader.gap: 0.0013}\n- {reader.gap: 0.0015, sequencer.max_moves: 8}\n", encoding="utf-8")
    assert [p.values for p in load_points_file(listed)] == [
        {"reader.gap": 0.0013}, {"reader.gap": 0.0015, "sequencer.max_moves": 8}]


@pytest.mark.parametrize("arguments, named", [
    (["--grid", "reader.gap"], "--grid"),
    (["--grid", "reader.gap=0.0012"], "--grid"),
    (["--grid", "reader.gap=[]"], "--grid"),
    (["--grid", "reader.gap=[0.0012]", "--grid", "reader.gap=[0.0014]"], "given twice"),
    (["--grid", "reader.gapp=[0.0012]"], "reader.gapp"),
    (["--grid", "reader.gap=[0.0005]"], "reader.gap"),  # narrower than the card
    ([], "--grid/--points"),
    (["--points", "missing.yaml"], "--points"),
    (["--grid", "reader.gap=[0.0012]", "--engine", "local", "--address", "127.0.0.1:1"], "--address"),
    (["--grid", "reader.gap=[0.0012]", "--condition", "top-down"], "condition"),
    (["--grid", "reader.gap=[0.0012]", "--trials", "0"], "--trials"),
    (["--grid", "reader.gap=[0.0012]", "--condition", "neither", "--condition", "neither"], "--condition"),
])
def test_bad_sweep_arguments_exit_2_naming_the_option(tmp_path, capsys, arguments, named):
    out = tmp_path / "out"
    code = cli_main(["sweep", "--exp", "1", "--trials", "1", "--out", str(out), *arguments])
    assert code == 2
    assert named in capsys.readouterr().err
    assert not (out / SWEEP_DB_FILENAME).exists()


def test_the_report_comes_from_the_store_alone(tmp_path):
    conditions = [CONDITIONS["exp1/both"], CONDITIONS["exp1/neither"]]
    grid = ["reader.gap=[0.0012,0.0014]", "sequencer.max_moves=[6,12]"]
    sweep(tmp_path, LocalEngine(1), trials=4, grid=grid, conditions=conditions)
    path = write_sweep_report(tmp_path)
    report = path.read_text(encoding="utf-8")
    connection = sqlite3.connect(tmp_path / SWEEP_DB_FILENAME)
    rows = connection.execute(
        'SELECT p.label, t.condition, SUM(t.success), COUNT(*), SUM(t.damaged) FROM trials t JOIN points p '
        'USING (point) WHERE p."reader.gap" = \'0.0014\' GROUP BY t.point, t.condition').fetchall()
    connection.close()
    assert len(rows) == 2 * 2  # the swept keys are columns of the points table
    for label, condition, k, n, damaged in rows:
        low, high = wilson_interval(k, n)
        assert f"{label} | {condition} | {k}/{n} | {k / n:.2f} | [{low:.2f}, {high:.2f}] |" in report
        assert f"| {damaged} | {damaged / n:.2f} |" in report
    for figure in ("sweep_reader_gap.png", "sweep_sequencer_max_moves.png", "sweep_heatmap.png"):
        assert (tmp_path / figure).stat().st_size > 10_000 and f"({figure})" in report
    assert "pooled over the other swept keys" not in report  # that is said in the figures
    assert "| 0 | " in report and "| local " in report  # the session, its engine


def counted_by_hand(out):
    """({(point, condition): counts}, {point: (label, overrides)}) from the store's rows by plain SQL: what
    `sweep --json`'s results must say, counted without sweep_report."""
    connection = sqlite3.connect(Path(out) / SWEEP_DB_FILENAME)
    counts = {}
    for point, condition, index, success, damaged, bound_hit, reason in connection.execute(
            "SELECT point, condition, trial_index, success, damaged, bound_hit, reason FROM trials"):
        c = counts.setdefault((point, condition), dict(trials=0, successes=0, damaged=0, bound_hits=0, errors=0,
                                                       completed=0, first_read=None))
        c["trials"] += 1
        c["completed"] += reason in ("read", "not_read")  # the planner's two endings of a sequence that ran out
        c["successes"] += success
        c["damaged"] += damaged
        c["bound_hits"] += bound_hit
        c["errors"] += reason.startswith("error: ")
        if success and (c["first_read"] is None or index < c["first_read"]):
            c["first_read"] = index
    points = {point: (label, json.loads(overrides)) for point, label, overrides in connection.execute(
        "SELECT point, label, overrides_json FROM points")}
    connection.close()
    return counts, points


def assert_results_are_the_stores(results, out):
    """`results` (sweep --json) agree with the hand counts, and sweep_report.md's table says the same."""
    counts, points = counted_by_hand(out)
    assert [entry["point"] for entry in results] == sorted(points)
    report = (Path(out) / "sweep_report.md").read_text(encoding="utf-8")
    for entry in results:
        assert (entry["label"], entry["overrides"]) == points[entry["point"]]
        assert sorted(entry["conditions"]) == sorted(c for p, c in counts if p == entry["point"])
        for condition, got in entry["conditions"].items():
            want = counts[(entry["point"], condition)]
            k, n = want["successes"], want["trials"]
            assert {key: got[key] for key in want} == want, (entry["label"], condition)
            assert got["success_rate"] == k / n and got["ci95"] == list(wilson_interval(k, n))
            low, high = got["ci95"]
            first = "none" if want["first_read"] is None else want["first_read"]
            assert (f"| {entry['point']}: {entry['label']} | {condition} | {k}/{n} | {k / n:.2f} | "
                    f"[{low:.2f}, {high:.2f}] |") in report
            assert (f"| {want['damaged']} | {want['damaged'] / n:.2f} | {want['bound_hits']} | "
                    f"{k}/{want['completed']} | {want['errors']} | {first} |") in report


def test_the_json_results_are_the_stores_counts_point_by_point(tmp_path):
    """The stand-in reads, damages and (fail_at) raises, so every count is non-zero somewhere."""
    conditions = [CONDITIONS["exp1/both"], CONDITIONS["exp1/neither"]]
    sweep(tmp_path, LocalEngine(1), trials=8, conditions=conditions,
          options={"fail_at": [["exp1/both", 2], ["exp1/neither", 5], ["exp1/neither", 6]]})
    write_sweep_report(tmp_path)
    results = sweep_results(tmp_path)
    assert_results_are_the_stores(results, tmp_path)
    rows = [row for entry in results for row in entry["conditions"].values()]
    assert len(rows) == 2 * 2 and all(row["trials"] == 8 for row in rows)
    assert sorted(row["errors"] for row in rows) == [1, 1, 2, 2]
    for key in ("successes", "damaged"):
        assert any(row[key] for row in rows), key
    assert any(row["first_read"] not in (None, 0) for row in rows)


def test_a_points_list_of_different_keys_has_its_report_without_a_heat_map(tmp_path):
    listed = tmp_path / "points.yaml"
    listed.write_text("- {reader.gap: 0.0012}\n- {sequencer.max_moves: 8}\n", encoding="utf-8")
    points = load_points_file(listed)
    run_sweep(points, point_scenarios(points), [CONDITION], 2, tmp_path, base_seed=7, engine=LocalEngine(1),
              runner_factory=FACTORY, runner_options_for=lambda index: {}, progress=False)
    report = write_sweep_report(tmp_path).read_text(encoding="utf-8")  # it raised KeyError: 'reader.gap'
    assert "| 1: sequencer.max_moves=8 | exp1/both | " in report and "sweep_heatmap" not in report
    assert (tmp_path / "sweep_reader_gap.png").exists() and (tmp_path / "sweep_sequencer_max_moves.png").exists()


# --- the same records on every engine ------------------------------------------------------------------------
def hand_loop(point, trials):
    """What a unit must store: the stand-in trial by trial with one carried memory and the sweep's seeds."""
    runner, models = test_experiments.make_fake_runner("", {}), make_models(CONDITION)
    return [runner(CONDITION, i, sweep_trial_seed(7, point, CONDITION.key, i), models, None).moves
            for i in range(trials)]


def test_same_records_on_local_on_a_ray_instance_and_on_a_two_node_ray_cluster(tmp_path, ray_env):
    sweep(tmp_path / "local", LocalEngine(2))
    reference = stored(tmp_path / "local")
    assert len(reference[0]) == 2 * 1 * 3
    points = grid_points(parse_grid(GRID))
    moves_by_trial = {}
    for row in reference[1]:
        moves_by_trial.setdefault((row[0], row[2]), []).append(row)
    assert [[json.loads(row[8]) for row in moves_by_trial[(0, i)]] for i in range(3)] == [
        [move["destination"] for move in moves] for moves in hand_loop(points[0], 3)]
    assert [t["seed"] for t in reference[0][3:]] == [sweep_trial_seed(7, points[1], CONDITION.key, i)
                                                     for i in range(3)]

    with RayEngine(workers=2) as engine:
        summary = sweep(tmp_path / "ray-local", engine)
        listeners = ray_listeners()
        assert listeners and all(address.startswith(("127.0.0.1:", "[::ffff:127.0.0.1]:"))
                                 for _, address in listeners), listeners
    assert summary["engine"]["token_auth"] and not summary["engine"]["dashboard"]
    assert summary["engine"]["nodes"] == 1 and summary["engine"]["cpus"] == 2
    assert stored(tmp_path / "ray-local") == reference

    port = free_port()
    node_env = {**os.environ, "RAY_AUTH_MODE": "token"}
    loopback = [sys.executable, "-m", "cardswipe_drake.experiments.ray_loopback"]
    started = subprocess.run(loopback + ["--head", "--port", str(port), "--num-cpus", "1"],
                             env=node_env, capture_output=True, text=True, timeout=120)
    assert started.returncode == 0, started.stderr[-2000:]
    joined = subprocess.run(loopback + ["--address", f"127.0.0.1:{port}", "--num-cpus", "1"],
                            env=node_env, capture_output=True, text=True, timeout=120)
    assert joined.returncode == 0, joined.stderr[-2000:]
    try:
        # Each trial sleeps, so that the two units overlap and need both nodes' CPUs.
        with RayEngine(address=f"127.0.0.1:{port}") as engine:
            summary = sweep(tmp_path / "ray-cluster", engine, options={"trial_sleep": 0.3})
            listeners = ray_listeners()
            assert all(address.startswith(("127.0.0.1:", "[::ffff:127.0.0.1]:")) for _, address in listeners)
        assert summary["engine"]["nodes"] == 2 and summary["engine"]["cpus"] == 2
        assert stored(tmp_path / "ray-cluster") == reference
        connection = sqlite3.connect(tmp_path / "ray-cluster" / SWEEP_DB_FILENAME)
        nodes = {row[0] for row in connection.execute("SELECT node FROM units")}
        connection.close()
        assert len(nodes) == 2, f"both units ran on one node: {nodes}"
    finally:
        assert stop_marked(ray_env) == [], "Ray processes outlived the test's cluster"


def test_ray_runs_at_most_one_unit_per_declared_cpu(tmp_path, ray_env):
    """A task that blocked on Ray (e.g. waiting for each record's hand-over) would give its CPU back and let Ray
    start more units than CPUs; the units' start and end times show how many ran at once."""
    with RayEngine(workers=2) as engine:
        sweep(tmp_path, engine, trials=2, options={"trial_sleep": 0.3},
              grid=["reader.gap=[0.0012,0.0013,0.0014,0.0015]"])
    connection = sqlite3.connect(tmp_path / SWEEP_DB_FILENAME)
    spans = connection.execute("SELECT started_at, finished_at FROM units").fetchall()
    connection.close()
    assert len(spans) == 4
    at_once = max(sum(start <= moment < end for start, end in spans) for moment, _ in spans)
    assert at_once == 2


# --- failures ---------------------------------------------------------------------------------------------------
def test_a_killed_ray_worker_is_retried_and_the_store_holds_each_trial_once(tmp_path, ray_env):
    options = {"trial_sleep": 0.4}
    sweep(tmp_path / "reference", LocalEngine(1), trials=4, options=options)
    out = tmp_path / "killed"
    killed = []
    sweep_over = threading.Event()

    def kill_one_worker_mid_unit():
        # No deadline of its own: Ray's start takes minutes on a loaded machine; the watch ends with the sweep.
        while not sweep_over.is_set() and not killed:
            # Kill only when both units have delivered a trial and neither has finished: then whichever
            # worker is killed had delivered something its retry must deliver again (a duplicate to drop).
            # Waiting for the first trial alone can kill a worker that had delivered nothing yet (under load).
            delivered = per_point_counts(out)
            if len(delivered) == 2 and all(1 <= n <= 3 for n in delivered.values()):
                for pid in marked_processes(ray_env):
                    try:
                        title = Path(f"/proc/{pid}/cmdline").read_bytes()
                    except OSError:
                        continue
                    if title.startswith(b"ray::_unit_task"):
                        os.kill(pid, signal.SIGKILL)
                        killed.append(pid)
                        return
            time.sleep(0.05)

    killer = threading.Thread(target=kill_one_worker_mid_unit)
    killer.start()
    try:
        with RayEngine(workers=2) as engine:
            summary = sweep(out, engine, trials=4, options=options)
    finally:
        sweep_over.set()
        killer.join()
    assert killed, "no Ray worker was found running a unit"
    assert summary["trials_stored"] == 2 * 4
    assert stored(out) == stored(tmp_path / "reference")
    connection = sqlite3.connect(out / SWEEP_DB_FILENAME)
    keys = connection.execute("SELECT point, condition, trial_index FROM trials").fetchall()
    pids = {row[0] for row in connection.execute("SELECT pid FROM units")}
    connection.close()
    assert len(keys) == len(set(keys)) == 8
    assert killed[0] not in pids  # the killed attempt's unit was finished by a retry in another worker
    # The retry delivered again what the killed attempt had delivered, and the store kept one copy.
    assert summary["duplicates_dropped"] >= 1


def test_resume_after_the_driver_is_killed(tmp_path, ray_env):
    options = {"trial_sleep": 0.3}
    grid = ["reader.gap=[0.0012,0.0014]", "sequencer.max_moves=[12]"]
    sweep(tmp_path / "whole", LocalEngine(1), trials=5, options=options, grid=grid)
    out = tmp_path / "killed"
    script = textwrap.dedent(f"""
        import test_sweep as t
        from cardswipe_drake.experiments.sweep_ray import RayEngine
        with RayEngine(workers=2) as engine:
            t.sweep({str(out)!r}, engine, trials=5, options={options!r}, grid={grid!r})
        print("not killed")
    """)
    driver = subprocess.Popen([sys.executable, "-c", script], cwd=HERE, env=os.environ.copy(),
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 600  # Ray's start takes minutes on a loaded machine
    while count(out) < 3:
        assert time.monotonic() < deadline and driver.poll() is None, driver.stderr.read().decode()[-2000:]
        time.sleep(0.05)
    driver.kill()
    driver.wait(timeout=30)
    stop_marked(ray_env)  # the killed driver's Ray instance and workers, found by the marker
    interrupted = count(out)
    assert 3 <= interrupted < 10

    with pytest.raises(SweepError, match="--resume"):
        sweep(out, LocalEngine(1), trials=5, options=options, grid=grid)
    with pytest.raises(SweepError, match="--seed"):
        points = grid_points(parse_grid(grid))
        run_sweep(points, point_scenarios(points), [CONDITION], 5, out, base_seed=8, engine=LocalEngine(1),
                  runner_factory=FACTORY, runner_options_for=lambda index: options, resume=True, progress=False)
    with RayEngine(workers=2) as engine:
        summary = sweep(out, engine, trials=5, options=options, grid=grid, resume=True)
    assert summary["trials_new"] == 10 - interrupted
    assert stored(out) == stored(tmp_path / "whole")
    # --resume on the other engine, one more trial per unit: the same as an uninterrupted 6-trial sweep.
    sweep(tmp_path / "whole6", LocalEngine(1), trials=6, options=options, grid=grid)
    summary = sweep(out, LocalEngine(2), trials=6, options=options, grid=grid, resume=True)
    assert summary["trials_new"] == 2 and stored(out) == stored(tmp_path / "whole6")


def test_an_unreachable_point_is_bad_input_before_any_calibration(tmp_path, capsys):
    """A points file with one reader pose the WAM cannot serve (the first of studies/reader-poses-unreachable.yaml)
    exits 2 naming the point and the reader's fields, before any point calibrates its detector or runs a trial
    (it was an IkError traceback from the per-point calibration)."""
    points = tmp_path / "points.yaml"
    points.write_text("- {}\n- {reader.slot_floor_position: [0.75, 0.0, 0.60], reader.yaw_deg: 0.0}\n")
    out = tmp_path / "sweep"
    code = cli_main(["sweep", "--exp", "2", "--condition", "bottom-up", "--points", str(points), "--trials", "1",
                     "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "point 1 (reader.slot_floor_position=[0.75, 0.0, 0.6], reader.yaw_deg=0.0)" in err
    assert "reader.slot_floor_position" in err.split("):", 1)[1] and "reader.yaw_deg" in err.split("):", 1)[1]
    assert not (out / "detectors").exists() and not (out / SWEEP_DB_FILENAME).exists()


# --- the real physics -----------------------------------------------------------------------------------------------
def test_a_tiny_real_physics_sweep_on_the_local_engine(tmp_path, capsys):
    """Exp. 1 without learning or detector (no calibration needed), 2 gaps x 2 trials, on the real station."""
    out = tmp_path / "physics"
    code = cli_main(["sweep", "--exp", "1", "--condition", "neither", "--grid", "reader.gap=[0.0012,0.0016]",
                     "--trials", "2", "--out", str(out), "--workers", "2", "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["trials_stored"] == 4 and summary["engine"]["engine"] == "local"
    trials, moves = stored(out)
    for trial in trials:
        extra = json.loads(trial["extra_json"])
        assert trial["n_moves"] == 1 and trial["sim_time_s"] > 0  # one slide, simulated
        assert bool(trial["success"]) == bool(trial["read"]) == (trial["reason"] == "read")
        # The experimenter's rule: damaged exactly when the card bent past 25 degrees or was forced out.
        assert bool(trial["damaged"]) == (trial["max_bend_deg"] > 25 or bool(extra["card_left_gap"]))
    assert {row[5] for row in moves} == {"slide"}
    report = (out / "sweep_report.md").read_text(encoding="utf-8")
    assert "reader.gap=0.0016" in report and "| local " in report
    assert (out / "sweep_reader_gap.png").exists()


def test_sweep_json_carries_what_each_point_gave(tmp_path, capsys):
    """The tiny physics sweep: `--json` keeps its counts and adds each point's results, the store's."""
    points = tmp_path / "points.yaml"
    points.write_text("- {reader.gap: 0.0012}\n- {reader.gap: 0.0016}\n", encoding="utf-8")
    out = tmp_path / "physics"
    code = cli_main(["sweep", "--exp", "1", "--condition", "neither", "--points", str(points), "--trials", "2",
                     "--out", str(out), "--workers", "2", "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert {"trials_stored", "trials_new", "units", "units_run", "wall_time_s", "engine", "report", "store",
            "duplicates_dropped"} <= summary.keys()  # what scripts read before
    assert summary["trials_stored"] == 4 and summary["units"] == 2
    assert_results_are_the_stores(summary["results"], out)
    assert [entry["label"] for entry in summary["results"]] == ["reader.gap=0.0012", "reader.gap=0.0016"]
    assert [entry["conditions"]["exp1/neither"]["errors"] for entry in summary["results"]] == [0, 0]


def make_runner_failing_at_trial_1(scenario_yaml, options):
    """A scripted stand-in (test_experiments' FakeReaderRunner) whose trial 1 of every condition raises."""
    return test_experiments.make_fake_runner(scenario_yaml, {**options, "fail_at": [["exp1/neither", 1]]})


def test_a_sweep_whose_trials_raised_says_so_and_exits_3(tmp_path, capsys, monkeypatch):
    """One trial per point raises (a scripted stand-in for a diverging simulation): the batch goes on, `--json`
    counts the errors per point, and the sweep ends with exit status 3 and a message, as `experiment` does."""
    monkeypatch.setattr(sweep_command, "PHYSICS_RUNNER", f"{__name__}:make_runner_failing_at_trial_1")
    out = tmp_path / "failing"
    code = cli_main(["sweep", "--exp", "1", "--condition", "neither", "--grid", "reader.gap=[0.0012,0.0016]",
                     "--trials", "3", "--out", str(out), "--workers", "1", "--json"])
    captured = capsys.readouterr()
    assert code == 3, captured.err
    assert "2 trial(s) raised an error" in captured.err and "exit status 3" in captured.err
    summary = json.loads(captured.out)
    assert summary["trials_stored"] == 6
    assert [entry["conditions"]["exp1/neither"]["errors"] for entry in summary["results"]] == [1, 1]
