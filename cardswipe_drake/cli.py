"""`cardswipe`: a thin command line over the library. Every verb is one or two library calls."""

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from .sweep_cli import add_sweep_parser


def _scenario_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", metavar="F.yaml", help="scenario file layered over the packaged default")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override one scenario value, e.g. --set reader.gap=0.0015 (repeatable)")


def _visual_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--meshcat", action="store_true", help="show the run live in Meshcat (localhost)")
    p.add_argument("--record", metavar="F.html", help="write a self-contained Meshcat HTML replay")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")


def _load(args):
    from .scenario import load_scenario
    return load_scenario(args.scenario, args.overrides)


def _meshcat(args):
    if not (getattr(args, "meshcat", False) or getattr(args, "record", None)):
        return None
    from .visualization import start_meshcat
    meshcat = start_meshcat()
    if args.meshcat:
        print(f"Meshcat: {meshcat.web_url()}", file=sys.stderr)
    return meshcat


def _print(summary: dict, as_json: bool) -> None:
    if as_json:
        print(json.dumps(summary, indent=2, sort_keys=True))
        return
    width = max(len(k) for k in summary)
    for key, value in summary.items():
        if isinstance(value, float):
            value = f"{value:.6g}"
        elif isinstance(value, dict):
            value = ", ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}" for k, v in value.items())
        print(f"{key:<{width}}  {value}")


def cmd_simulate(args) -> int:
    from .simulation import plan_motion, run_plan, scenario_for_motion
    from .station import build_station
    scenario = scenario_for_motion(_load(args), args.motion)
    station = build_station(scenario, meshcat=_meshcat(args), detector=_load_detector(args.detector))
    plan = plan_motion(station, args.motion, duration=args.duration)
    summary = run_plan(station, plan, progress=not args.json, record_html=args.record)
    summary["motion"] = args.motion
    if args.record:
        summary["record"] = str(Path(args.record).resolve())
    _print(summary, args.json)
    return 0


def cmd_swipe(args) -> int:
    from .simulation import SwipeRequest
    from .station import build_station
    from .swipe import swipe
    detector = _load_detector(args.detector)
    try:
        offset = tuple(float(v) for v in args.offset_mm.split(","))
        request = SwipeRequest(direction=args.direction, speed=args.speed, offset_mm=offset, tilt_deg=args.tilt_deg,
                               start=args.start)
    except ValueError as e:
        print(f"cardswipe swipe: {e}", file=sys.stderr)
        return 2
    station = build_station(_load(args), meshcat=_meshcat(args), detector=detector)
    summary = swipe(station, request, progress=not args.json, record_html=args.record)
    if args.record:
        summary["record"] = str(Path(args.record).resolve())
    if args.json:
        _print(summary, True)
    else:
        _print({k: summary[k] for k in ("read", "message", "reason", "pass_speed_m_s", "constrained", "damaged",
                                        "max_bend_deg", "peak_contact_force_n", "sim_time_s", "realtime_factor")},
               False)
    return 0


def cmd_calibrate(args) -> int:
    from .calibration import calibrate, summary
    scenario = _load(args)
    model, run = calibrate(scenario, samples=args.samples, signal=args.signal, delta=args.delta,
                           components=args.components, progress=not args.json)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    out = str(model.save(args.out))
    np.savez_compressed(_torques_path(args.out), torques=run.torques, times=run.times)
    result = summary(model, run, out)
    if args.json:
        _print(result, True)
    else:
        print(f"{result['samples']} samples of {model.signal} torque, |S| = {result['cells']} cells at delta = "
              f"{result['delta']:g}; first two components explain {100 * result['first_two_components']:.1f}% "
              f"of the variance (the paper: 88.6%)\nexplained variance ratio: "
              + " ".join(f"{v:.4f}" for v in result["explained_variance_ratio"]) + f"\nwrote {out}")
    return 0


def _torques_path(model_path: str) -> Path:
    """The calibration torques are kept beside the model (for Fig. 3b/c), in a plain-array npz."""
    path = Path(model_path)
    return path.with_name(path.stem + ".torques.npz")


def cmd_plot(args) -> int:
    from .detector import BackgroundModel
    from .plots import plot_calibration, plot_detection
    model = BackgroundModel.load(args.model)
    torques_file = _torques_path(args.model)
    if not torques_file.exists():
        print(f"cardswipe plot: {torques_file} not found (written by `cardswipe calibrate`)", file=sys.stderr)
        return 2
    with np.load(torques_file, allow_pickle=False) as data:
        T, times = data["torques"], data["times"]
    Path(args.out).mkdir(parents=True, exist_ok=True)
    # Fig. 4(b): the first torque of a press-wall run that the model finds constrained, if any.
    event = _detection_event(model, args) if args.detection else None
    for path in plot_calibration(model, T, times, args.out, detection=event):
        print(path)
    if args.detection:
        if event is None:
            print("cardswipe plot: the model found no constrained sample in a press-wall run: no Fig. 4(b)",
                  file=sys.stderr)
            return 1
        print(plot_detection(model, T, event, Path(args.out) / "fig4b_detection.png"))
    return 0


def _detection_event(model, args):
    from .simulation import plan_motion, run_plan
    from .station import build_station
    station = build_station(_load(args), detector=model, detector_signal=model.signal)
    context = None
    plan = plan_motion(station, "press-wall")
    from .simulation import make_simulator
    simulator = make_simulator(station, plan.q_initial)
    run_plan(station, plan, simulator=simulator)
    logs = station.logs(simulator.get_context())
    signal = logs["measured_torque" if model.signal == "measured" else "external_torque_estimate"]
    flags = model.classify(signal)
    return signal[int(np.argmax(flags))] if flags.any() else None


def cmd_anchors(args) -> int:
    from .anchors import show_anchors
    from .visualization import start_meshcat
    meshcat = _meshcat(args) or start_meshcat()
    anchors = show_anchors(_load(args), args.direction, meshcat, record_html=args.record)
    points = anchors.to_dict()["points_R_mm"]
    _print({"direction": anchors.direction, **{f"{phase}_mm": points[phase] for phase in anchors.phases},
            **({"record": str(Path(args.record).resolve())} if args.record else {})}, args.json)
    if args.meshcat:
        input("Meshcat is showing the anchors; press Enter to end\n")
    return 0


def _experiment_detector(args, scenario, out_dir: Path) -> str:
    """The background model the detector conditions use: --detector, or one calibrated once into the output
    folder (and reused from there on --resume, so a resumed run uses the same model)."""
    if args.detector:
        return str(Path(args.detector).resolve())
    path = out_dir / "background_model.npz"
    if not path.exists():
        from .calibration import calibrate
        print(f"calibrating the background model ({args.calibration_samples} samples, mid-air) -> {path}",
              file=sys.stderr)
        model, _ = calibrate(scenario, samples=args.calibration_samples, progress=not args.json)
        out_dir.mkdir(parents=True, exist_ok=True)
        model.save(path)
    return str(path.resolve())


def _run_experiments(args, conditions) -> int:
    from . import experiments
    from .scenario import scenario_to_yaml
    scenario = _load(args)
    out_dir = Path(args.out)
    options = {}
    if any(c.detector for c in conditions):
        options["detector_model"] = _experiment_detector(args, scenario, out_dir)
    summary = experiments.run_conditions(
        conditions, trials=args.trials, seed=scenario.seed if args.seed is None else args.seed,
        workers=args.workers, out_dir=out_dir, resume=args.resume, runner_factory="cardswipe_drake.trials:make_runner",
        record_every=args.record_every, progress=not args.json, scenario_yaml=scenario_to_yaml(scenario),
        runner_options=options)
    if args.json:
        _print(summary, True)
    else:
        print("| condition | success | rate | 95% CI | paper | damaged | bound | wall s |")
        print("|---|---|---|---|---|---|---|---|")
        for key, row in summary.items():
            low, high = row["ci95"]
            print(f"| {key} | {row['successes']}/{row['trials']} | {row['success_rate']:.2f} | "
                  f"[{low:.2f}, {high:.2f}] | {row['paper_success_rate']:.2f} | {row['damaged']} | "
                  f"{row['bound_hits']} | {row['wall_time_s']:.0f} |")
        print(f"report: {out_dir / 'report.md'}")
    return 0


def cmd_experiment(args) -> int:
    from . import experiments
    return _run_experiments(args, experiments.conditions_for(args.exp, args.condition))


def cmd_reproduce(args) -> int:
    from . import experiments
    args.resume = args.resume or False
    return _run_experiments(args, experiments.all_conditions())


def _experiment_args(p):
    _scenario_args(p)
    p.add_argument("--trials", type=int, default=100, help="trials per condition (the paper: 100)")
    p.add_argument("--seed", type=int, help="base seed (default: the scenario's)")
    p.add_argument("--workers", type=int, help="processes, one condition each (default: the cores)")
    p.add_argument("--out", default="runs/cardswipe", metavar="DIR", help="output folder (SQLite, CSV, report)")
    p.add_argument("--resume", action="store_true", help="continue the conditions the folder already holds")
    p.add_argument("--detector", metavar="model.npz", help="background model (default: calibrate into --out)")
    p.add_argument("--calibration-samples", type=int, default=37790)
    p.add_argument("--record-every", type=int, metavar="N", help="save a Meshcat replay of every N-th trial")
    p.add_argument("--json", action="store_true")


def cmd_sweep(args) -> int:
    from .sweep_command import run_sweep_command
    return run_sweep_command(args)


def _load_detector(path):
    if not path:
        return None
    from .detector import BackgroundModel
    return BackgroundModel.load(path)


def cmd_diagram(args) -> int:
    from .scenario import load_scenario
    from .station import build_station
    from .visualization import write_diagram
    station = build_station(load_scenario(args.scenario, args.overrides))
    print(write_diagram(station.diagram, args.out))
    return 0


def cmd_view(args) -> int:
    from .visualization import view_with_sliders
    view_with_sliders(_load(args))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="cardswipe", description=__doc__)
    verbs = parser.add_subparsers(dest="verb", required=True)

    p = verbs.add_parser("simulate", help="run a scripted motion and print its summary")
    _scenario_args(p)
    p.add_argument("--motion", default="slot-swipe", choices=["hold", "free-swipe", "slot-swipe", "press-wall"])
    p.add_argument("--duration", type=float, help="simulated seconds (default: the motion's own)")
    p.add_argument("--detector", metavar="model.npz", help="stop moves that a background model finds constrained")
    _visual_args(p)
    p.set_defaults(run=cmd_simulate)

    p = verbs.add_parser("swipe", help="one scripted slide through the reader: read or not, and why")
    _scenario_args(p)
    p.add_argument("--direction", default="down", choices=["down", "up"], help="top-down or bottom-up")
    p.add_argument("--speed", type=float, default=0.3, metavar="M_PER_S", help="mean slide speed (default 0.3)")
    p.add_argument("--offset-mm", default="0,0", metavar="DX,DY",
                   help="aim error in mm: across the gap (toward the head +), above the floor (default 0,0)")
    p.add_argument("--tilt-deg", type=float, default=0.0, help="card leaning toward a wall (degrees)")
    p.add_argument("--start", default="in-gap", choices=["in-gap", "outside"],
                   help="in the top of the gap (Exp. 1) or beyond the entry end (enter end-on)")
    p.add_argument("--detector", metavar="model.npz", help="stop the slide when this background model fires")
    _visual_args(p)
    p.set_defaults(run=cmd_swipe)

    p = verbs.add_parser("calibrate", help="the background model: swipe in mid-air, fit the PCA grid (§IV-A)")
    _scenario_args(p)
    p.add_argument("--samples", type=int, default=37790, help="torque vectors at 500 Hz (the paper: 37790)")
    p.add_argument("--signal", choices=["measured", "residual"],
                   help="raw measured torque (the paper) or measured - expected (default: the scenario's)")
    p.add_argument("--components", type=int, help="principal components kept (default: the scenario's)")
    p.add_argument("--delta", type=float, help="discretisation sensitivity (default: the scenario's)")
    p.add_argument("--out", default="background_model.npz", metavar="model.npz")
    p.add_argument("--json", action="store_true")
    p.set_defaults(run=cmd_calibrate)

    p = verbs.add_parser("plot", help="figures: `plot calibration` reproduces the paper's Fig. 3 (and 4b)")
    p.add_argument("what", choices=["calibration"])
    _scenario_args(p)
    p.add_argument("--model", required=True, metavar="model.npz")
    p.add_argument("--out", default="figures", metavar="DIR")
    p.add_argument("--detection", action="store_true", help="also run a press-wall and draw Fig. 4(b)")
    p.set_defaults(run=cmd_plot)

    p = verbs.add_parser("anchors", help="the twelve anchor points of Fig. 5 (IK from the reader's pose)")
    _scenario_args(p)
    p.add_argument("--direction", default="down", choices=["down", "up"])
    _visual_args(p)
    p.set_defaults(run=cmd_anchors)

    p = verbs.add_parser("experiment", help="one of the paper's experiments (§VI): all or one condition")
    p.add_argument("--exp", type=int, required=True, choices=[1, 2])
    p.add_argument("--condition", help="Exp 1: neither, learning, detector, both; Exp 2: top-down, bottom-up, "
                                       "top-down-no-learning, bottom-up-no-learning (default: all)")
    _experiment_args(p)
    p.set_defaults(run=cmd_experiment)

    p = verbs.add_parser("reproduce", help="both experiments, every condition, figures and report.md")
    _experiment_args(p)
    p.set_defaults(run=cmd_reproduce)

    add_sweep_parser(verbs, cmd_sweep)

    p = verbs.add_parser("diagram", help="draw the wired Diagram (GetGraphvizString)")
    _scenario_args(p)
    p.add_argument("--out", default="diagram.svg", metavar="F.svg|F.png")
    p.set_defaults(run=cmd_diagram)

    p = verbs.add_parser("view", help="pose the arm by hand with JointSliders in Meshcat (Ctrl-C ends)")
    _scenario_args(p)
    p.set_defaults(run=cmd_view)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from .detector import BackgroundModelFileError
    from .experiments import ExperimentError
    from .scenario import ScenarioError
    try:
        return args.run(args)
    except (ScenarioError, BackgroundModelFileError, ExperimentError) as e:
        print(f"cardswipe: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
