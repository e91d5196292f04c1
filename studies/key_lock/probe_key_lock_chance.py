"""How often a random key-lock sequence opens the lock: the no-learning chance rate that stage 2's experiments
start from (docs/key_lock.md). Each trial draws one start, one insert and one turn destination from the anchors
(learner.sample_candidates, as the k-NN's uniform pick does without learning) and runs them once, start in joint
space, insert and turn along their tool paths (anchors.STRAIGHT_PHASES), with the detector (calibrated in mid-air
on this task's moves) or without it; a stopped move ends the trial. No retries, no learning: a scripted
stand-in for one sequence of the planner.

    python studies/key_lock/probe_key_lock_chance.py --trials 20     # about a minute per 20 trials and condition
    python studies/key_lock/probe_key_lock_chance.py --set key_anchors.start_half_width=0.001 \
        --set key_anchors.insert_half_width=0.0003
"""

import argparse
import collections
import json

import numpy as np

from cardswipe_drake.sequencing.learner import sample_candidates
from cardswipe_drake.runs.simulation import make_simulator
from cardswipe_drake.station.build import build_station
from cardswipe_drake.tasks.key_lock.anchors import (STRAIGHT_PHASES, compute_key_anchors, start_configuration,
                                                  straight_tip_path, view)
from cardswipe_drake.tasks.key_lock.calibration import calibrate
from cardswipe_drake.tasks.key_lock.config import load_key_lock_scenario, with_held_key
from cardswipe_drake.world.poses import IkError

PHASES = ("start", "insert", "turn")


def one_trial(station, anchors, home, rng, settle: float = 0.1) -> dict:
    destinations = {p: sample_candidates(anchors.phases[p], n=1, rng=rng)[0] for p in PHASES}
    simulator = make_simulator(station, home, seed=int(rng.integers(1 << 31)))
    context = simulator.get_mutable_context()
    source = station.move_source
    source_context = source.GetMyMutableContextFromRoot(context)
    simulator.AdvanceTo(settle)
    key_lock = view(station)
    durations = key_lock.task.key_moves
    stopped_in = None
    for phase in PHASES:
        duration = getattr(durations, phase)
        if phase in STRAIGHT_PHASES:
            q_now = station.plant.GetPositions(station.plant_context(context), station.wam)
            try:
                path = straight_tip_path(key_lock, q_now, destinations[phase], duration)
            except IkError:  # no path on the arm's IK branch (the waypoint bound): the sequencer would not send it
                return dict(success=False, reason="no_path", stopped_in=phase, damaged=False, damage_reason="")
            path.shiftRight(context.get_time())
            source.SetTrajectory(source_context, path)
        else:
            source.SetMove(source_context, destinations[phase], duration)
        simulator.AdvanceTo(context.get_time() + duration + 0.1)
        if station.diagram.GetOutputPort("move_status").Eval(context)[3] > 0.5:
            stopped_in = phase
            break
    return dict(success=bool(station.diagram.GetOutputPort("success").Eval(context)[0] > 0.5),
                reason=station.diagram.GetOutputPort("reason").Eval(context), stopped_in=stopped_in,
                damaged=bool(station.diagram.GetOutputPort("damaged").Eval(context)[0] > 0.5),
                damage_reason=station.diagram.GetOutputPort("damage_reason").Eval(context))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--key", default="key_a")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="a key-lock override, e.g. key_anchors.insert_half_width=0.0003 (repeatable)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    if args.trials < 1:
        parser.error("--trials: expected an integer >= 1")
    scenario = with_held_key(load_key_lock_scenario("scenarios/key-lock.yaml", task_overrides=args.set), args.key)
    model = calibrate(scenario, samples=5000)
    summary = {}
    for condition, detector in (("detector", model), ("no detector", None)):
        station = build_station(scenario, detector=detector)
        anchors = compute_key_anchors(view(station))
        home = start_configuration(view(station), anchors)
        rng = np.random.default_rng(args.seed)
        trials = [one_trial(station, anchors, home, rng) for _ in range(args.trials)]
        summary[condition] = dict(
            trials=len(trials), opened=sum(t["success"] for t in trials),
            damaged=sum(t["damaged"] for t in trials),
            reasons=dict(collections.Counter(t["reason"] for t in trials)),
            stopped_in=dict(collections.Counter(str(t["stopped_in"]) for t in trials)),
            damage_reasons=dict(collections.Counter(t["damage_reason"] for t in trials if t["damaged"])))
    print(json.dumps(summary, indent=None if not args.json else 1))


if __name__ == "__main__":
    main()
