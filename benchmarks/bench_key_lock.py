"""The key-lock world's oracle choice, measured (docs/key_lock.md): stability at 2 ms and cost per step.

For the right key (insert, turn 90 deg), the wrong key and a turned-over key, at time steps of 2, 1 and 0.5 ms:
the outcome, the plug's final and largest angle, the key's roll against the plug and the blade's largest loads,
so the 2 ms results can be compared with the finer steps'. Then, at 2 ms, the CPU time per step of the whole
station and, from cProfile, the Python time of the lock oracle and the key damage monitor per step. With
--margin, the detector's margin instead: the largest cell coordinate |delta (tau - M) P| of the residual during
the right key's insert and turn, aimed on the keyway's axis and 0.1 mm off it (the detector, calibrated in mid-air
with 5000 samples, fires past 0.5).

    python benchmarks/bench_key_lock.py            # about a minute
    python benchmarks/bench_key_lock.py --margin   # about 15 s
"""

import argparse
import cProfile
import json
import pstats
import time

import numpy as np

from cardswipe_drake.scenario import Scenario, apply_override
from cardswipe_drake.station.build import build_station
from cardswipe_drake.tasks.key_lock.calibration import calibrate
from cardswipe_drake.tasks.key_lock.config import load_key_lock_scenario, with_held_key
from cardswipe_drake.tasks.key_lock.scripted import SETTLE, InsertTurn, run_insert_turn

CASES = {"right key, turn 90": ("key_a", InsertTurn(depth=0.028, turn_deg=90.0)),
         "wrong key, turn 90": ("key_b", InsertTurn(depth=0.028, turn_deg=90.0)),
         "turned over, insert": ("key_a", InsertTurn(depth=0.028, turn_deg=0.0, held_turn_deg=180.0))}
KEEP = ("success", "reason", "depth_after_insert", "plug_angle_deg", "max_plug_angle_deg", "key_roll_deg",
        "max_twist", "max_bend_thin", "damage_reason")


def scenario_at(time_step: float) -> Scenario:
    return apply_override(load_key_lock_scenario("scenarios/key-lock.yaml"), f"time_step={time_step}")


def outcomes(steps):
    rows = []
    for dt in steps:
        s = scenario_at(dt)
        for name, (key, request) in CASES.items():
            r = run_insert_turn(build_station(with_held_key(s, key)), request)
            rows.append(dict(case=name, time_step=dt, **{k: (round(r[k], 4) if isinstance(r[k], float) else r[k])
                                                         for k in KEEP}))
    return rows


def cost(repeats: int):
    station = build_station(with_held_key(scenario_at(0.002), "key_a"))
    request = InsertTurn(depth=0.028, turn_deg=90.0)
    best = None
    for _ in range(repeats):
        cpu = time.process_time()
        r = run_insert_turn(station, request)
        cpu = time.process_time() - cpu
        best = cpu / r["steps"] if best is None else min(best, cpu / r["steps"])
    profiler = cProfile.Profile()
    profiler.enable()
    r = run_insert_turn(station, request)
    profiler.disable()
    stats = pstats.Stats(profiler).stats
    python = {}
    for (path, _, func), (_, _, _, cumulative, _) in stats.items():
        for module, label in (("oracle.py", "lock_oracle"), ("damage.py", "key_damage_monitor")):
            if path.endswith(module) and func in ("_Update", "_CalcDesired", "_CalcSuccess", "_CalcReason",
                                                  "_CalcDamaged"):
                python[label] = python.get(label, 0.0) + cumulative
    return dict(us_per_step_whole_station=round(1e6 * best, 1), steps=r["steps"],
                **{f"us_per_step_{k}_python": round(1e6 * v / r["steps"], 1) for k, v in python.items()})


def margin():
    scenario = scenario_at(0.002)
    model = calibrate(scenario, samples=5000)
    station = build_station(with_held_key(scenario, "key_a"))
    rows = []
    for offset in ((0.0, 0.0), (1e-4, 0.0), (0.0, 1e-4)):
        request = InsertTurn(depth=0.028, turn_deg=90.0, offset=offset)
        simulators = []
        r = run_insert_turn(station, request, simulators=simulators)
        logs = station.logs(simulators[0].get_context())
        t = logs["time"]
        cells = np.abs(model.project(logs["external_torque_estimate"]) * model.delta).max(axis=1)
        turn_start = SETTLE + request.insert_duration + request.hold
        rows.append(dict(offset_mm=[1e3 * v for v in offset], success=r["success"],
                         insert=round(float(cells[(t > SETTLE) & (t < turn_start)].max()), 3),
                         turn=round(float(cells[t >= turn_start].max()), 3)))
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", default="0.002,0.001,0.0005", help="time steps, s")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--margin", action="store_true", help="the detector's margin instead (see above)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    if args.margin:
        rows = margin()
        print(json.dumps(rows, indent=1) if args.json else "\n".join(str(r) for r in rows))
        return
    result = dict(outcomes=outcomes([float(s) for s in args.steps.split(",")]), cost=cost(args.repeats))
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        for row in result["outcomes"]:
            print(row)
        print(result["cost"])


if __name__ == "__main__":
    main()
