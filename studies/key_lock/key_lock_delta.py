"""The key-lock detector's delta, by a stated rule (docs/key_lock.md, "The detector's delta for this task").

Without a detector in the station (so nothing stops a move), this script logs the residual of scripted moves
that must pass (the right key fully in and turned 90 deg, aimed on the keyway's axis and half the keyway's
0.2 mm clearance off it, up, down and to either side) and of moves that must be stopped (an insert aimed 3 mm off
at the face, a key turned over, a wrong-key turn, a turn with the key half in). For each delta of a grid it fits
the background model on the same mid-air calibration torques (BackgroundModel.fit, as the runs do) and asks
its classify whether any sample of the move's phase leaves the calibrated cells (the detector's test).

The rule: the passing range is the deltas that pass every must-pass move and stop every must-stop move; take its
middle on a log scale (the geometric mean of its ends), so the margin against a false stop of a good key is the
same factor as against a missed bad one.

With --closed-loop the detector sits in the station (as in the runs) and a must-stop move counts as stopped
only when the detector stopped it before the key damage monitor flagged anything: the open-loop test above says
whether the residual ever leaves the cells, not whether it does so in time (a coarse delta fires late, when a
wrong-key turn may already have twisted the blade past its rating).

    python studies/key_lock/key_lock_delta.py                 # about 40 s (calibration 5000 samples, 9 scripted moves)
    python studies/key_lock/key_lock_delta.py --closed-loop   # the same moves once per delta, with the detector in the loop
    python studies/key_lock/key_lock_delta.py --json
"""

import argparse
import json
import math

import numpy as np

from cardswipe_drake.detection.background_model import BackgroundModel
from cardswipe_drake.tasks.key_lock.calibration import record_free_space
from cardswipe_drake.tasks.key_lock.config import load_key_lock_scenario, with_held_key
from cardswipe_drake.tasks.key_lock.scripted import SETTLE, InsertTurn, run_insert_turn
from cardswipe_drake.station.build import build_station

FULL = 0.028
HALF_CLEARANCE = 1e-4  # m
MUST_PASS = {f"right key, aim ({1e3 * x:.1f}, {1e3 * y:.1f}) mm": ("key_a", InsertTurn(FULL, 90.0, offset=(x, y)))
             for x, y in ((0.0, 0.0), (HALF_CLEARANCE, 0.0), (0.0, HALF_CLEARANCE), (-HALF_CLEARANCE, 0.0),
                          (0.0, -HALF_CLEARANCE))}
MUST_STOP = {"insert at the face (3 mm across)": ("key_a", InsertTurn(FULL, 0.0, offset=(0.0, 3e-3)), "insert"),
             "key turned over": ("key_a", InsertTurn(FULL, 0.0, held_turn_deg=180.0), "insert"),
             "wrong key, turn": ("key_b", InsertTurn(FULL, 90.0), "turn"),
             "half inserted, turn": ("key_a", InsertTurn(FULL / 2, 90.0), "turn")}


DELTAS = np.round(np.geomspace(0.01, 2.0, 24), 3)  # log-spaced, 0.01 to 2


def phase_torques(station, request):
    """The residual logged during the insert and during the turn (n x 7 each)."""
    simulators = []
    run_insert_turn(station, request, simulators=simulators)
    logs = station.logs(simulators[0].get_context())
    t, tau = logs["time"], logs["external_torque_estimate"]
    turn_start = SETTLE + request.insert_duration + request.hold
    return dict(insert=tau[(t > SETTLE) & (t < turn_start)], turn=tau[t >= turn_start])


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--samples", type=int, default=5000)
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--closed-loop", action="store_true", help="the detector in the station (see above)")
    args = parser.parse_args()
    scenario = load_key_lock_scenario("scenarios/key-lock.yaml")
    d = scenario.detector
    free = record_free_space(scenario, args.samples, d.signal)
    models = {delta: BackgroundModel.fit(free, delta=delta, components=d.components, signal=d.signal)
              for delta in DELTAS}
    stations = {}

    def station(key):
        if key not in stations:
            stations[key] = build_station(with_held_key(scenario, key))
        return stations[key]

    def fires(torques, delta):
        return bool(len(torques)) and bool(np.any(models[delta].classify(torques)))

    rows = []
    if args.closed_loop:
        for name, (key, request) in MUST_PASS.items():
            outcome = [run_insert_turn(build_station(with_held_key(scenario, key), detector=models[x]),
                                       request) for x in DELTAS]
            rows.append(dict(move=name, kind="must pass", fires=[not (r["success"] and not r["constrained"])
                                                                 for r in outcome]))
        for name, (key, request, phase) in MUST_STOP.items():
            outcome = [run_insert_turn(build_station(with_held_key(scenario, key), detector=models[x]),
                                       request) for x in DELTAS]
            rows.append(dict(move=name, kind=f"must stop ({phase}) before damage", fires=[
                r[f"{phase}_stopped"] and not r["damaged"] for r in outcome]))
    for name, (key, request) in ({} if args.closed_loop else MUST_PASS).items():
        tau = phase_torques(station(key), request)
        rows.append(dict(move=name, kind="must pass", fires=[fires(tau["insert"], x) or fires(tau["turn"], x)
                                                              for x in DELTAS]))
    for name, (key, request, phase) in ({} if args.closed_loop else MUST_STOP).items():
        tau = phase_torques(station(key), request)
        rows.append(dict(move=name, kind=f"must stop ({phase})", fires=[fires(tau[phase], x) for x in DELTAS]))
    good = [i for i in range(len(DELTAS)) if all(r["fires"][i] != (r["kind"] == "must pass") for r in rows)]
    # The range is the contiguous run of good deltas (a gap would mean the grid is too coarse to say).
    ends = (float(DELTAS[good[0]]), float(DELTAS[good[-1]])) if good else None
    result = dict(deltas=DELTAS.tolist(), rows=rows, passing_range=ends, samples=args.samples,
                  chosen=round(math.sqrt(ends[0] * ends[1]), 3) if ends else None)
    if args.json:
        print(json.dumps(result, indent=1))
        return
    print("| move | kind | " + " | ".join(f"{x:g}" for x in DELTAS) + " |")
    print("|---|---|" + "---|" * len(DELTAS))
    for r in rows:
        print(f"| {r['move']} | {r['kind']} | " + " | ".join("stop" if f else "." for f in r["fires"]) + " |")
    print(f"deltas passing every good move and stopping every bad one: {ends}; chosen (geometric mean of its "
          f"ends): {result['chosen']}")


if __name__ == "__main__":
    main()
