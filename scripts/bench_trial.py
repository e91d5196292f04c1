#!/usr/bin/env python3
"""What one experiment trial costs: real trials of the paper's conditions on the physics runner, per variant.

A variant is a runner option or scenario overrides. Every variant runs the same trials (same condition, index
and seed, fresh memory each time, so they repeat the same first moves), round-robin, in one process, so the
machine's load hits them alike; compare the ratios. CPU time is the process's (time.process_time).

    python scripts/bench_trial.py                                   # the default variants, 3 trials each
    python scripts/bench_trial.py --conditions exp1/detector --trials 5 --json
    python scripts/bench_trial.py --variant "fast returns=sequencer.move_duration.back=0.3"
    python scripts/bench_trial.py --profile 2    # where a trial's CPU goes (cProfile, Exp. 2 no learning)

Needs a background model: --detector model.npz, or one is calibrated (n = --calibration-samples) first.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time

import numpy as np
from tqdm import tqdm

from cardswipe_drake.detection.calibration import calibrate
from cardswipe_drake.experiments.conditions import condition_by_key
from cardswipe_drake.experiments.memory import make_models, trial_seed
from cardswipe_drake.scenario import load_scenario, scenario_to_yaml
from cardswipe_drake.runs.trials import make_runner

DEFAULT_CONDITIONS = ("exp1/detector", "exp2/top-down-no-learning")


def parse_variant(text: str):
    """"name=key=value;key=value" -> (name, overrides); "name" alone is the default scenario."""
    name, _, rest = text.partition("=")
    return name.strip(), [o for o in rest.split(";") if o.strip()]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--conditions", nargs="+", default=list(DEFAULT_CONDITIONS))
    p.add_argument("--trials", type=int, default=3, help="trials per condition and variant")
    p.add_argument("--detector", metavar="model.npz")
    p.add_argument("--calibration-samples", type=int, default=8000)
    p.add_argument("--variant", action="append", default=[], metavar="NAME[=KEY=VALUE;...]",
                   help="scenario overrides to time beside the default (repeatable)")
    p.add_argument("--no-contact-monitor-variant", action="store_true",
                   help="skip the variant that adds the station's contact monitor back")
    p.add_argument("--profile", type=int, metavar="N",
                   help="instead: cProfile N Exp. 2 no-learning trials (after one warm-up) and print the top 25")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)

    base = load_scenario()
    detector = args.detector
    if detector is None:
        detector = os.path.join(tempfile.mkdtemp(prefix="bench_trial_"), "model.npz")
        model, _ = calibrate(base, samples=args.calibration_samples, progress=not args.json)
        model.save(detector)
    variants = [("default", [], {})]
    if not args.no_contact_monitor_variant:
        variants.append(("with contact monitor", [], {"contact_monitor": True}))
    variants += [(*parse_variant(v), {}) for v in args.variant]
    if args.profile:
        return profile_trials(detector, args.profile)
    runners = {name: make_runner(scenario_to_yaml(load_scenario(overrides=overrides)),
                                 {"detector_model": detector, **options})
               for name, overrides, options in variants}

    totals = {name: {"cpu_s": 0.0, "sim_s": 0.0, "trials": 0} for name, _, _ in variants}
    work = [(key, i) for key in args.conditions for i in range(args.trials)]
    for key, i in tqdm(work, desc="trials", disable=args.json):
        condition = condition_by_key(key)
        seed = trial_seed(base.seed, key, i)
        for name, runner in runners.items():
            start = time.process_time()
            record = runner(condition, i, seed, make_models(condition), None)
            totals[name]["cpu_s"] += time.process_time() - start
            totals[name]["sim_s"] += record.sim_time_s
            totals[name]["trials"] += 1

    reference = totals["default"]["cpu_s"]
    rows = [dict(variant=name, trials=t["trials"], cpu_s=round(t["cpu_s"], 2), sim_s=round(t["sim_s"], 2),
                 cpu_per_trial_s=round(t["cpu_s"] / t["trials"], 3), realtime_factor=round(t["sim_s"] / t["cpu_s"], 3),
                 cpu_vs_default=round(t["cpu_s"] / reference, 3))
            for name, t in totals.items()]
    out = dict(machine=platform.processor() or platform.machine(), python=platform.python_version(),
               conditions=args.conditions, trials_per_condition=args.trials, variants=rows)
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"{'variant':<28} {'trials':>6} {'CPU s':>8} {'sim s':>8} {'CPU/trial':>10} {'RTF':>6} {'vs default':>10}")
        for r in rows:
            print(f"{r['variant']:<28} {r['trials']:>6} {r['cpu_s']:>8} {r['sim_s']:>8} {r['cpu_per_trial_s']:>10} "
                  f"{r['realtime_factor']:>6} {r['cpu_vs_default']:>10}")
    return 0


def profile_trials(detector: str, n: int) -> int:
    import cProfile
    import pstats
    runner = make_runner(scenario_to_yaml(load_scenario()), {"detector_model": detector})
    condition = condition_by_key("exp2/top-down-no-learning")
    run = lambda i: runner(condition, i, trial_seed(0, condition.key, i), make_models(condition), None)  # noqa
    run(0)  # builds the station
    profiler, start = cProfile.Profile(), time.process_time()
    profiler.enable()
    simulated = sum(run(i).sim_time_s for i in range(1, n + 1))
    profiler.disable()
    print(f"{n} trials: {simulated:.1f} s simulated in {time.process_time() - start:.1f} s of CPU")
    pstats.Stats(profiler).sort_stats("tottime").print_stats(25)
    return 0


if __name__ == "__main__":
    sys.exit(main())
