#!/usr/bin/env python3
"""Measured comparison of constraint detectors on the simulated WAM (issue 3, section 4).

Every detector is judged on the SAME simulated runs, recorded once (and cached with --cache):
  calibration  mid-air moves of the sequencer's own kind (calibration.calibration_moves, the reader removed),
               the scenario's seed, both torque signals logged; a shorter n is a prefix of the same run;
  held-out     more mid-air moves of the same kind with other seeds, never used to calibrate: the false-positive
               rate in % of samples, and the % of moves that a latched detector would have stopped;
  wall cases   motions that run the card into the reader: the press-wall, Cartesian slides veering 15 mm across
               the gap or aimed 8 mm beside the slot, the sequencer's joint-space slide aimed across the gap or
               dipping into the floor. Each gives: detected (a firing after the contact force first exceeded
               ONSET_FORCE; an earlier one is a false alarm), the latency from the first contact (total contact
               force > 0.5 N, as the run summary defines it; negative while the force is still below 0.5 N),
               and the card's largest bend at the detecting sample;
  clear cases  motions a detector must let run: well-aimed slides (the stripe rubs the head with up to 1.4 N,
               which a reader needs) and the same slide in mid-air (a Cartesian motion: a kind absent from the
               calibration moves).
The detectors classify the logged 500 Hz torques offline. `in_diagram` then reruns every case with the
scenario's default detector wired into the station, where a firing stops the move, and reports whether its
first firing is the first sample `BackgroundModel.classify` flags offline. With --sample-mid-period every
station of the run holds the reported torques half a period after the 500 Hz events (the sensing fix proposed
in detector_results.md, see sampling_mid_period); without it, the package's sampling as it is.

Detectors:
  pca-grid   the paper's §IV model, BackgroundModel(delta, components) on "measured" or "residual" torque;
  envelope   a static per-joint limit: |tau_j - M_j| > k * max_i |T_ij - M_j| over the calibration data;
  fixed      fixed absolute per-joint thresholds: the WAM model's motor limits on |measured torque| (what the
             paper says the WAM's own limits could not do), franka_ros's collision thresholds on |residual|.

    python scripts/compare_detectors.py --cache runs.npz --markdown out.md --json out.json   # n = 37790, ~2 min
    python scripts/compare_detectors.py --n 8000 --held-out 2x4000 --quick --no-in-diagram    # ~30 s
    python scripts/compare_detectors.py --sample-mid-period ...  # with the proposed sensing fix
    python scripts/compare_detectors.py --as-planned ...   # Cartesian trajectories as the package plans them
The default detector (swept over n and calibrations, run in the diagram) is the scenario's DetectorConfig;
choose another with --set detector.delta=... --set detector.signal=... --set detector.components=...
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses as dc
import json
import os
import platform
import sys
import time
from typing import List, Optional, Sequence

import numpy as np

from cardswipe_drake.detection.calibration import PAUSE, PAPER_SAMPLES, calibration_moves, record_free_space, start_move
from cardswipe_drake.world.card import bend_angles_deg
from cardswipe_drake.detection.background_model import BackgroundModel
from cardswipe_drake.world.poses import card_pose_in_world, solve_card_pose, straight_line_trajectory
from cardswipe_drake.world.robot import WAM_HOME
from cardswipe_drake.scenario import Scenario, load_scenario, with_station
from cardswipe_drake.station.sensing import SIGNAL_PORTS
from cardswipe_drake.tasks import CARD_SWIPE
from cardswipe_drake.runs.simulation import (SEATED_HEIGHT, SETTLE_TIME, MotionPlan, SwipeRequest,
                                        make_simulator, plan_motion, plan_swipe, slot_path)
from cardswipe_drake.station.build import build_station
from cardswipe_drake.detection.comparison import (
    LATENCY_BUDGET_MS, ONSET_FORCE, Case, DetectorSpec, FreeSpace, Score, Trace, evaluate, score_case)
from pydrake.trajectories import PiecewisePolynomial



# ---------------------------------------------------------------------------------------------------------------
# Recording: free space (both signals at once) and traced cases (torques plus the card's bend every 2 ms).


INSERT_HOVER = 1.0e-3  # m: the slide starts from the card's edge 1 mm above the floor


def record_free_space_signals(scenario: Scenario, samples: int, seed: int) -> FreeSpace:
    """calibration.record_free_space's run (same moves, noise and pauses for the same seed), keeping both
    signals, so one simulation serves the measured and the residual detector. `check_recorder` proves the
    equivalence on a short run."""
    scenario = CARD_SWIPE.mid_air(scenario)
    station = build_station(with_station(scenario, oracle=False))
    rng = np.random.default_rng(seed)
    needed_time = samples * scenario.time_step
    moves = calibration_moves(station, rng, count=max(3, int(np.ceil(needed_time / 0.4)) + 3))
    simulator = make_simulator(station, moves[0][0], seed=seed)
    context = simulator.get_mutable_context()
    source = station.move_source
    source_context = source.GetMyMutableContextFromRoot(context)
    starts = []
    for destination, duration, straight in moves[1:]:
        if context.get_time() >= needed_time:
            break
        starts.append(context.get_time())
        start_move(station, context, destination, duration, straight)
        simulator.AdvanceTo(context.get_time() + duration + PAUSE)
    logs = station.logs(context)
    if len(logs["time"]) < samples:
        raise RuntimeError(f"free space: logged {len(logs['time'])} samples, fewer than the {samples} asked for")
    return FreeSpace(seed=seed, time=logs["time"][:samples],
                     torques={s: logs[port][:samples] for s, port in SIGNAL_PORTS.items()}, move_starts=np.array(starts))


def check_recorder(scenario: Scenario, samples: int = 400, seed: int = 3) -> None:
    """Raises if record_free_space_signals and the package's record_free_space disagree on any sample."""
    mine = record_free_space_signals(scenario, samples, seed)
    for signal in SIGNAL_PORTS:
        package = record_free_space(scenario, samples, signal, progress=False, seed=seed).torques
        if not np.array_equal(mine.torques[signal], package):
            raise RuntimeError(f"record_free_space_signals no longer reproduces calibration.record_free_space "
                               f"({signal}); update this script")


def with_resting_ends(trajectory: PiecewisePolynomial) -> PiecewisePolynomial:
    """`trajectory` with constant segments before (from t = 0) and after it.

    JointMoveSource samples a trajectory's derivatives at the clamped time outside [start, end], and the cubic
    splines of poses.polyline_trajectory end with a non-zero acceleration (0.3-1.2 rad/s^2 on the slides): the
    controller then holds the arm still against a planned acceleration it never gets, and the residual torque
    (measured - expected) sits 0.7-1.3 N m off zero on J2 before and after every scripted Cartesian motion.
    Holding with zero acceleration is the fix proposed for motion.JointMoveSource (see
    /work/brief/detector_results.md); `--as-planned` measures the trajectories as the package makes them."""
    start, end = trajectory.start_time(), trajectory.end_time()
    q_start, q_end = trajectory.value(start), trajectory.value(end)
    held = PiecewisePolynomial.ZeroOrderHold([0.0, start], np.hstack([q_start, q_start]))
    held.ConcatenateInTime(trajectory)
    held.ConcatenateInTime(PiecewisePolynomial.ZeroOrderHold([end, end + 3600.0], np.hstack([q_end, q_end])))
    return held


def _plan_of(case: Case, station, resting_ends: bool):
    made = case.make(station)
    if isinstance(made, MotionPlan):
        if resting_ends and made.trajectory is not None:
            made = dc.replace(made, trajectory=with_resting_ends(made.trajectory))
        return made.q_initial, made, made.duration
    q_initial, moves = made
    return q_initial, moves, SETTLE_TIME + sum(d for _, d in moves) + 0.3


@contextlib.contextmanager
def sampling_mid_period():
    """While active, the stations built sample the reported torques half a period after the 500 Hz events
    (sensing's ZeroOrderHolds get offset_sec = period / 2): the fix proposed in detector_results.md, tried
    here without touching the package.

    Why: at the update events of t_k the discrete MultibodyPlant has already stepped to x_{k+1} (other systems'
    updates see its new state) while JointMoveSource still shows its desired sample of t_k. A hold sampling at
    t_k records controller(x_{k+1}, desired_k): a torque no one commands, off the commanded one by
    M(q) (kp dq_d + kd dv_d) -- up to 6.5 N m on J2 during the calibration moves. Half a period later both have
    stepped, and the hold records controller(x_{k+1}, desired_{k+1}), the torque applied over the next step."""
    import cardswipe_drake.station.sensing as sensing
    if not hasattr(sensing, "ZeroOrderHold"):
        raise RuntimeError("cardswipe_drake.station.sensing no longer samples with ZeroOrderHold: update sampling_mid_period")
    original = sensing.ZeroOrderHold

    def hold_mid_period(period_sec, vector_size, offset_sec=0.0):
        return original(period_sec, vector_size, offset_sec=offset_sec + period_sec / 2)

    sensing.ZeroOrderHold = hold_mid_period
    try:
        yield
    finally:
        sensing.ZeroOrderHold = original


def _station(scenario: Scenario, model: Optional[BackgroundModel]):
    return build_station(with_station(scenario, oracle=False), detector=model)


def trace_case(scenario: Scenario, case: Case, model: Optional[BackgroundModel] = None,
               resting_ends: bool = True) -> Trace:
    """Runs `case` 2 ms at a time, recording the bend and the contact force per sample; with `model`, the
    station's detector is wired in (and stops the move when it fires)."""
    if case.mid_air:
        scenario = CARD_SWIPE.mid_air(scenario)
    station = _station(scenario, model)
    q_initial, motion, duration = _plan_of(case, station, resting_ends)
    simulator = make_simulator(station, q_initial)
    context = simulator.get_mutable_context()
    source = station.move_source
    source_context = source.GetMyMutableContextFromRoot(context)
    plant_context = station.plant.GetMyContextFromRoot(context)
    step = scenario.time_step
    moves = [] if isinstance(motion, MotionPlan) else list(motion)
    if isinstance(motion, MotionPlan) and motion.trajectory is not None:
        source.SetTrajectory(source_context, motion.trajectory)
    next_move_time = SETTLE_TIME
    bends, left, forces = [], [], []
    damage_port = station.diagram.GetOutputPort("damage")
    contact_port = station.diagram.GetOutputPort("contact_stats")
    for k in range(int(round(duration / step)) + 1):
        t = k * step
        if moves and t >= next_move_time - 1e-9:
            destination, move_duration = moves.pop(0)
            source.SetMove(source_context, destination, move_duration)
            next_move_time = t + move_duration
        simulator.AdvanceTo(t)
        bends.append(max(bend_angles_deg(station.plant, plant_context, station.card)))
        left.append(bool(damage_port.Eval(context)[3]))
        forces.append(contact_port.Eval(context)[3])
    if not np.all(np.isfinite(station.plant.GetPositionsAndVelocities(plant_context))):
        raise RuntimeError(f"case {case.name}: the simulation diverged")
    logs = station.logs(context)
    contact = station.diagram.GetOutputPort("contact_stats").Eval(context)
    trace = Trace(case=case.name, time=logs["time"], torques={s: logs[p] for s, p in SIGNAL_PORTS.items()},
                  bend_deg=np.array(bends)[:len(logs["time"])], left_gap=np.array(left)[:len(logs["time"])],
                  # contact_stats holds the force of the previous 2 ms sample: shift it onto its own sample
                  force_n=np.append(np.array(forces)[1:], forces[-1])[:len(logs["time"])],
                  first_contact_s=None if np.isnan(contact[2]) else float(contact[2]))
    if model is not None:
        detector = station.detector
        fired = float(detector.GetOutputPort("first_detection_time").Eval(detector.GetMyContextFromRoot(context))[0])
        trace.detector_time_s = None if np.isnan(fired) else fired
        trace.move_stopped = bool(station.diagram.GetOutputPort("move_status").Eval(context)[3])
    return trace


# ---------------------------------------------------------------------------------------------------------------
# The cases.


def press(across_mm: float):
    """The card seated in the slot's middle, the hand driven across the gap by `across_mm` at the edge over 1 s
    (plan_motion's press-wall is +8 mm toward the head's wall)."""
    def make(station):
        if across_mm == 8.0 * station.scenario.reader.head_wall:
            return plan_motion(station, "press-wall")
        start = np.array([0.0, 0.0, SEATED_HEIGHT])
        q0 = solve_card_pose(station, card_pose_in_world(station, start), WAM_HOME)
        trajectory = straight_line_trajectory(station, start, start + [0.0, across_mm * 1e-3, 0.0], 1.0,
                                              SETTLE_TIME, q0)
        return MotionPlan("press", q0, trajectory, SETTLE_TIME + 1.5)
    return make


def cartesian_slide(across_mm: float = 0.0, direction: str = "down", speed: float = 0.3):
    """A straight slide of the card's edge from plan_swipe's seated in-gap start (well aimed) to its end point
    moved `across_mm` across the gap: with across_mm != 0 the slot holds the edge while the hand drifts sideways
    (the paper's Fig. 7 failure). Unlike plan_swipe it starts seated, without the 0.1 s lowering leg whose IK
    waypoints jitter (see with_resting_ends' note in detector_results.md)."""
    def make(station):
        start, end = slot_path(station.scenario, SwipeRequest(direction=direction, speed=speed))
        end = end + [0.0, across_mm * 1e-3, 0.0]
        q0 = solve_card_pose(station, card_pose_in_world(station, start), WAM_HOME)
        slide = float(np.linalg.norm(end - start) / speed)
        trajectory = straight_line_trajectory(station, start, end, slide, SETTLE_TIME, q0)
        return MotionPlan("slide", q0, trajectory, SETTLE_TIME + slide + 0.3)
    return make


def swipe_request(**request):
    return lambda station: plan_swipe(station, SwipeRequest(**request))


def joint_slide(across_mm: float, direction: str = "down", height_mm: float = 0.0):
    """The sequencer's kind of slide: ONE minimum-jerk joint-space move of the slide duration from an insert
    pose (the card's edge 1 mm deep in the gap at the entry end) to a slide pose beyond the exit end,
    `across_mm` across the gap and `height_mm` above the floor."""
    def make(station):
        s = station.scenario
        start, end = slot_path(s, SwipeRequest(direction=direction))
        insert = start + [0.0, 0.0, INSERT_HOVER - start[2]]
        end = end + [0.0, across_mm * 1e-3, height_mm * 1e-3]
        q_insert = solve_card_pose(station, card_pose_in_world(station, insert), WAM_HOME)
        q_slide = solve_card_pose(station, card_pose_in_world(station, end), q_insert)
        return q_insert, [(q_slide, s.sequencer.move_duration.slide)]
    return make


def default_cases(quick: bool = False) -> List[Case]:
    head = "toward the head's wall"
    cases = [
        Case("press-wall +8 mm", "wall", press(8.0), f"plan_motion('press-wall'): seated, the hand 8 mm {head} in 1 s"),
        Case("press-wall -8 mm", "wall", press(-8.0), "the same toward the other wall"),
        Case("slide veering +15 mm", "wall", cartesian_slide(15.0), f"seated slide whose end is 15 mm {head}"),
        Case("slide veering -15 mm", "wall", cartesian_slide(-15.0), "the same toward the other wall"),
        Case("slide up veering +15 mm", "wall", cartesian_slide(15.0, "up"), "bottom-up"),
        Case("slide from outside, 8 mm beside the slot", "wall",
             swipe_request(offset_mm=(8.0, 0.0), start="outside"),
             "SwipeRequest(offset_mm=(8, 0), start='outside'): the leading edge runs into the reader's end face"),
        Case("joint-space slide +8 mm", "wall", joint_slide(8.0), "the sequencer's 0.4 s slide move, 8 mm across"),
        Case("joint-space slide -8 mm", "wall", joint_slide(-8.0), "the same toward the other wall"),
        Case("joint-space slide +15 mm", "wall", joint_slide(15.0), "15 mm across: the card is forced out"),
        Case("joint-space slide up -15 mm", "wall", joint_slide(-15.0, "up"), "bottom-up, 15 mm across"),
        Case("joint-space slide, centred", "wall", joint_slide(0.0),
             "the sequencer's slide move on the centre line: its joint-space arc drives the edge into the floor"),
        Case("swipe offset (8, 0), in-gap start", "wall", swipe_request(offset_mm=(8.0, 0.0)),
             "SwipeRequest(offset_mm=(8, 0)): STARTS with the card 4.8 mm inside the wall (contact from t = 0)",
             scored=False),
        Case("well-aimed slide down", "clear", cartesian_slide(0.0), "seated, the stripe on the head"),
        Case("well-aimed slide up", "clear", cartesian_slide(0.0, "up"), "bottom-up"),
        Case("well-aimed plan_swipe down", "clear", swipe_request(),
             "plan_swipe(SwipeRequest()): with its 0.1 s lowering leg (IK jitter)", scored=False),
        Case("slide in mid-air", "clear", cartesian_slide(0.0), "the well-aimed slide with the reader removed",
             mid_air=True),
    ]
    if quick:
        keep = {"press-wall +8 mm", "slide veering +15 mm", "joint-space slide +15 mm", "well-aimed slide down",
                "slide in mid-air", "slide from outside, 8 mm beside the slot"}
        cases = [c for c in cases if c.name in keep]
    return cases


# ---------------------------------------------------------------------------------------------------------------
# The runs, simulated once (and cached).


@dc.dataclass
class Dataset:
    calibration: FreeSpace
    held_out: List[FreeSpace]
    cases: List[Case]
    traces: List[Trace]
    meta: dict


def _options_meta(n: int, held_out: Sequence[tuple], cases: Sequence[Case], resting_ends: bool,
                  scenario: Scenario) -> dict:
    # The runs do not depend on the detector's settings: a cache serves every choice of them.
    physics = {k: v for k, v in dc.asdict(scenario).items() if k != "detector"}
    return dict(n=n, held_out=[list(h) for h in held_out], cases=[c.name for c in cases],
                resting_ends=resting_ends, scenario=json.dumps(physics, sort_keys=True, default=str))


def simulate(scenario: Scenario, n: int, held_out: Sequence[tuple], cases: Sequence[Case], resting_ends: bool,
             log=print) -> Dataset:
    t0 = time.perf_counter()
    check_recorder(scenario)
    log(f"  recorder matches calibration.record_free_space ({time.perf_counter() - t0:.1f} s)")
    t0 = time.perf_counter()
    calibration = record_free_space_signals(scenario, n, scenario.seed)
    log(f"  calibration: {n} samples, seed {scenario.seed} ({time.perf_counter() - t0:.1f} s)")
    runs = []
    for seed, samples in held_out:
        t0 = time.perf_counter()
        runs.append(record_free_space_signals(scenario, samples, seed))
        log(f"  held-out: {samples} samples, seed {seed} ({time.perf_counter() - t0:.1f} s)")
    traces = []
    for case in cases:
        t0 = time.perf_counter()
        traces.append(trace_case(scenario, case, resting_ends=resting_ends))
        log(f"  case {case.name}: first contact {traces[-1].first_contact_s} s, largest bend "
            f"{traces[-1].bend_deg.max():.1f} deg ({time.perf_counter() - t0:.1f} s)")
    return Dataset(calibration, runs, list(cases), traces, _options_meta(n, held_out, cases, resting_ends, scenario))


def save_dataset(data: Dataset, path: str) -> None:
    arrays = {"meta": np.array(json.dumps(data.meta))}
    for prefix, run in [("cal", data.calibration)] + [(f"held{i}", r) for i, r in enumerate(data.held_out)]:
        arrays.update({f"{prefix}/time": run.time, f"{prefix}/move_starts": run.move_starts,
                       f"{prefix}/seed": np.array(run.seed)})
        arrays.update({f"{prefix}/{s}": run.torques[s] for s in SIGNAL_PORTS})
    for i, trace in enumerate(data.traces):
        arrays.update({f"trace{i}/time": trace.time, f"trace{i}/bend_deg": trace.bend_deg,
                       f"trace{i}/left_gap": trace.left_gap, f"trace{i}/force_n": trace.force_n,
                       f"trace{i}/first_contact_s": np.array(np.nan if trace.first_contact_s is None
                                                             else trace.first_contact_s)})
        arrays.update({f"trace{i}/{s}": trace.torques[s] for s in SIGNAL_PORTS})
    np.savez_compressed(path, **arrays)


def load_dataset(path: str, meta: dict, cases: Sequence[Case]) -> Optional[Dataset]:
    """The cached runs, or None if there are none for these options."""
    if not os.path.exists(path):
        return None
    with np.load(path, allow_pickle=False) as f:
        if json.loads(str(f["meta"])) != meta:
            return None

        def free(prefix):
            return FreeSpace(seed=int(f[f"{prefix}/seed"]), time=f[f"{prefix}/time"],
                             torques={s: f[f"{prefix}/{s}"] for s in SIGNAL_PORTS}, move_starts=f[f"{prefix}/move_starts"])

        traces = []
        for i, case in enumerate(cases):
            contact = float(f[f"trace{i}/first_contact_s"])
            traces.append(Trace(case=case.name, time=f[f"trace{i}/time"],
                                torques={s: f[f"trace{i}/{s}"] for s in SIGNAL_PORTS},
                                bend_deg=f[f"trace{i}/bend_deg"], left_gap=f[f"trace{i}/left_gap"],
                                force_n=f[f"trace{i}/force_n"], first_contact_s=None if np.isnan(contact) else contact))
        return Dataset(free("cal"), [free(f"held{i}") for i in range(len(meta["held_out"]))], list(cases), traces, meta)


# ---------------------------------------------------------------------------------------------------------------
# What is compared.

PAPER = DetectorSpec("pca-grid", "measured", 0.25, 2)
DELTAS = {"measured": [0.125, 0.25, 0.5, 1.0, 2.0, 4.0],
          "residual": [0.5, 0.75, 0.9, 1.0, 1.25, 1.5, 2.0, 3.0, 5.0, 10.0, 20.0]}
ROBUSTNESS_DELTAS = [0.6, 0.75, 0.9, 1.0, 1.1, 1.25]
ROBUSTNESS_N = [4000, 15000]
COMPONENTS = [1, 2, 3, 7]
N_SWEEP = [2000, 4000, 8000, 15000, PAPER_SAMPLES]
FREE_SPACE_MOVES = 12  # in-diagram held-out moves per variant (about 8 s simulated)


def default_spec(scenario: Scenario) -> DetectorSpec:
    d = scenario.detector
    return DetectorSpec("pca-grid", d.signal, d.delta, d.components)


def headline_specs(default: DetectorSpec) -> List[DetectorSpec]:
    specs = [PAPER, DetectorSpec("pca-grid", "measured", 0.25, 7), DetectorSpec("pca-grid", "residual", 20.0, 2),
             DetectorSpec("pca-grid", "residual", 1.0, 2), default,
             DetectorSpec("envelope", "measured", k=2.0), DetectorSpec("envelope", "residual", k=6.0),
             DetectorSpec("fixed", "measured"), DetectorSpec("fixed", "residual")]
    unique = []
    for spec in specs:
        if spec not in unique:
            unique.append(spec)
    return unique


def sweep_specs(default: DetectorSpec) -> List[DetectorSpec]:
    specs = []
    for signal, deltas in DELTAS.items():
        for components in sorted({2, default.components}):
            specs += [DetectorSpec("pca-grid", signal, delta, components) for delta in deltas]
    return specs


def robustness(data: Dataset, default: DetectorSpec, cases: Sequence[Case]) -> List[dict]:
    """Every free-space recording in turn calibrates (its first n samples) and the others are held out: the
    worst case over calibrations of each delta near the default."""
    runs = [data.calibration] + data.held_out
    rows = []
    for delta in sorted(set(ROBUSTNESS_DELTAS) | {default.delta}):
        spec = dc.replace(default, delta=delta)
        summaries = []
        for i, calibration in enumerate(runs):
            for n in ROBUSTNESS_N:
                if n <= len(calibration.time):
                    held = [r for j, r in enumerate(runs) if j != i]
                    summaries.append(evaluate(spec, calibration, n, held, data.traces, cases).summary())
        if not summaries:
            return []  # no recording is long enough for ROBUSTNESS_N
        rows.append(dict(delta=delta, calibrations=len(summaries),
                         fp_samples_pct=max(s["fp_samples_pct"] for s in summaries),
                         clear_fired=max(s["clear_fired"] for s in summaries), clear=summaries[0]["clear"],
                         in_time=min(s["in_time"] for s in summaries), walls=summaries[0]["walls"],
                         false_alarms=max(s["false_alarms"] for s in summaries),
                         latency_ms_max=max((s["latency_ms_max"] for s in summaries if s["latency_ms_max"] is not None),
                                            default=None),
                         bend_deg_max=max((s["bend_deg_max"] for s in summaries if s["bend_deg_max"] is not None),
                                          default=None)))
    return rows


def robustness_table(rows: Sequence[dict]) -> str:
    return _table(["δ", "calibrations", "worst FP held-out, % samples", "most clear runs stopped",
                   f"fewest walls ≤ {LATENCY_BUDGET_MS:g} ms", "most false alarms on walls", "worst latency ms",
                   "worst bend at detection °"],
                  [[f"{r['delta']:g}", str(r["calibrations"]), f"{r['fp_samples_pct']:.3f}",
                    f"{r['clear_fired']}/{r['clear']}", f"{r['in_time']}/{r['walls']}", str(r["false_alarms"]),
                    _f(r["latency_ms_max"], 0), _f(r["bend_deg_max"])] for r in rows])


# ---------------------------------------------------------------------------------------------------------------
# In the diagram: the detector wired into the station stops the move.


def in_diagram(scenario: Scenario, data: Dataset, spec: DetectorSpec, n: int, resting_ends: bool,
               log=print) -> List[dict]:
    """Reruns every case with `spec`'s BackgroundModel in the station; compares with the detector-off run and
    with offline classification of its logs."""
    model = BackgroundModel.fit(data.calibration.torques[spec.signal][:n], delta=spec.delta,
                                components=spec.components, signal=spec.signal)
    rows = []
    for case, off in zip(data.cases, data.traces):
        t0 = time.perf_counter()
        offline = score_case(off, case, model.classify(off.torques[spec.signal]))
        on = trace_case(scenario, case, model=model, resting_ends=resting_ends)
        rows.append(dict(
            case=case.name, kind=case.kind, scored=case.scored, first_contact_s=off.first_contact_s,
            off_max_bend_deg=float(off.bend_deg.max()), off_left_gap=bool(off.left_gap.any()),
            offline_fired_s=offline.fired_s, fired_s=on.detector_time_s, stopped=on.move_stopped,
            latency_ms=None if on.detector_time_s is None or off.first_contact_s is None
            else 1e3 * (on.detector_time_s - off.first_contact_s),
            max_bend_deg=float(on.bend_deg.max()), left_gap=bool(on.left_gap.any()),
            agrees=(on.detector_time_s is None) == (offline.fired_s is None) and (
                on.detector_time_s is None or abs(on.detector_time_s - offline.fired_s) < 1e-9)))
        log(f"  in-diagram {case.name}: fired {on.detector_time_s}, largest bend {rows[-1]['max_bend_deg']:.1f} deg "
            f"(off: {rows[-1]['off_max_bend_deg']:.1f}) ({time.perf_counter() - t0:.1f} s)")
    return rows


def in_diagram_free_space(scenario: Scenario, model: BackgroundModel, seed: int, moves: int) -> dict:
    """Calibration-kind moves in mid-air (another seed) with the detector in the station: how many it stops."""
    station = _station(CARD_SWIPE.mid_air(scenario), model)
    plan = calibration_moves(station, np.random.default_rng(seed), count=moves + 1)
    simulator = make_simulator(station, plan[0][0], seed=seed)
    context = simulator.get_mutable_context()
    source = station.move_source
    source_context = source.GetMyMutableContextFromRoot(context)
    latch = station.detector.GetOutputPort("constrained")
    detector_context = station.detector.GetMyContextFromRoot(context)
    stopped = 0
    for destination, duration, straight in plan[1:]:
        start_move(station, context, destination, duration, straight)
        simulator.AdvanceTo(context.get_time() + duration + PAUSE)
        stopped += bool(latch.Eval(detector_context)[0])
    return dict(moves=moves, stopped=stopped, seed=seed)


def in_diagram_table(rows: Sequence[dict]) -> str:
    return _table(["case", "first contact s", "off: largest bend °", "off: forced out", "on: fired s",
                   "on: latency ms", "on: stopped", "on: largest bend °", "on: forced out",
                   "first firing = offline"],
                  [[r["case"] + ("" if r["scored"] else " *"), _f(r["first_contact_s"], 3),
                    f"{r['off_max_bend_deg']:.1f}", _f(r["off_left_gap"]), _f(r["fired_s"], 3), _f(r["latency_ms"], 0),
                    _f(r["stopped"]), f"{r['max_bend_deg']:.1f}", _f(r["left_gap"]), _f(r["agrees"])] for r in rows])


# ---------------------------------------------------------------------------------------------------------------
# Tables.


def _f(value, digits: int = 1, unit: str = "") -> str:
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.{digits}f}{unit}"
    return f"{value}{unit}"


def _table(headers: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def summary_table(scores: Sequence[Score], first: str = "detector") -> str:
    rows = []
    for score in scores:
        s = score.summary()
        name = {"detector": s["detector"], "delta": f"{score.spec.signal}, k={score.spec.components}, "
                f"δ={score.spec.delta:g}", "n": str(score.n), "components": str(score.spec.components)}[first]
        rows.append([name, _f(s["cells"]), f"{s['fp_samples_pct']:.3f}", f"{s['fp_moves_pct']:.1f}",
                     f"{s['clear_fired']}/{s['clear']}", f"{s['detected']}/{s['walls']}",
                     f"{s['in_time']}/{s['walls']}",
                     str(s["false_alarms"]), f"{_f(s['latency_ms_median'], 0)} [{_f(s['latency_ms_max'], 0)}]",
                     f"{_f(s['bend_deg_median'])} [{_f(s['bend_deg_max'])}]"])
    return _table([first, "cells", "FP held-out, % samples", "held-out moves stopped, %", "clear runs stopped",
                   "walls detected", f"≤ {LATENCY_BUDGET_MS:g} ms", "false alarms on walls",
                   "latency ms, median [max]", "bend at detection °, median [max]"], rows)


def case_table(scores: Sequence[Score]) -> str:
    """Per case: latency (ms from first contact) / bend at detection (deg); FA = false alarm before contact."""
    headers = ["case", "first contact s", "largest bend, no detector °"] + [f"({i + 1})" for i in range(len(scores))]
    rows = []
    for j, case in enumerate(scores[0].cases):
        row = [case.case + ("" if case.scored else " *"), "", ""]
        for score in scores:
            c = score.cases[j]
            if c.fired_s is None:
                row.append("–")
            elif c.false_alarm:
                row.append(f"FA @ {c.fired_s:.3f} s")
            elif c.latency_ms is None:
                row.append(f"fired @ {c.fired_s:.3f} s ({100 * c.fired_fraction:.0f}%)")
            else:
                row.append(f"{c.latency_ms:+.0f} ms / {c.bend_deg:.1f}°")
        rows.append(row)
    return headers, rows


def report_markdown(data: Dataset, headline: List[Score], sweep: List[Score], n_sweep: List[Score],
                    component_sweep: List[Score], robust: List[dict], diagram: Optional[List[dict]],
                    default: DetectorSpec,
                    command: str, machine: str, wall_s: float) -> str:
    n = data.meta["n"]
    held = ", ".join(f"seed {s}: {k}" for s, k in data.meta["held_out"])
    out = [f"Command: `{command}`  ", f"Machine: {machine}; wall time {wall_s:.0f} s.  ",
           f"Calibration: n = {n} samples (seed {data.calibration.seed}); held-out free space (same kind of moves, "
           f"other seeds): {held} samples; Cartesian trajectories "
           + ("with resting ends (see the note)" if data.meta["resting_ends"] else "as planned by the package")
           + "; reported torques " + ("held half a period after the 500 Hz events (the proposed sensing fix)."
                                      if data.meta.get("sample_mid_period") else "sampled as the package does."), ""]
    out += ["### Detectors on the same runs", "", summary_table(headline), ""]
    headers, rows = case_table(headline)
    for trace, row in zip(data.traces, rows):
        row[1] = _f(trace.first_contact_s, 3)
        row[2] = f"{trace.bend_deg.max():.1f}" + (" (forced out)" if trace.left_gap.any() else "")
    out += ["### Per case: latency from first contact / bend at detection", "",
            "Columns: " + "; ".join(f"({i + 1}) {s.spec.label()}" for i, s in enumerate(headline)) + ".", "",
            _table(headers, rows), "", "`*` not counted in the rates. FA: false alarm (fired before the contact "
            f"force ever exceeded {ONSET_FORCE} N).", ""]
    out += ["### Sweep of δ (PCA grid)", "", summary_table(sweep, "delta"), ""]
    out += [f"### Sweep of calibration length n ({default.label()})", "", summary_table(n_sweep, "n"), ""]
    out += [f"### Sweep of components k ({default.signal}, δ={default.delta:g})", "",
            summary_table(component_sweep, "components"), ""]
    out += [f"### Robustness: each free-space recording calibrates in turn (n = {', '.join(map(str, ROBUSTNESS_N))}), "
            f"the others are held out ({default.signal}, k={default.components})", "",
            robustness_table(robust) if robust else "(no recording long enough)", ""]
    if diagram:
        rows, free = diagram
        out += [f"### In the diagram ({default.label()}, n = {n})", "",
                "The detector wired into the station, where a firing stops the move (JointMoveSource holds the "
                "measured position). 'first firing = offline': it is the first sample BackgroundModel.classify "
                "flags on the detector-off run's logs.", "", in_diagram_table(rows), "",
                f"Held-out free-space moves (calibration kind, mid-air, seed {free['seed']}) stopped by the detector "
                f"in the diagram: {free['stopped']}/{free['moves']}.", ""]
    return "\n".join(out)


# ---------------------------------------------------------------------------------------------------------------


def machine_description() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    return (f"{cpu}, {os.cpu_count()} cores (shared; load average {load} at the end), "
            f"{platform.python_implementation()} {platform.python_version()}")


def _held_out(text: str) -> List[tuple]:
    """"2x15000" -> [(1, 15000), (2, 15000)]; "1:8000,4:8000" -> [(1, 8000), (4, 8000)]."""
    try:
        if "x" in text:
            count, samples = (int(v) for v in text.split("x"))
            return [(seed, samples) for seed in range(1, count + 1)]
        return [tuple(int(v) for v in item.split(":")) for item in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--held-out {text!r}: expected COUNTxSAMPLES or SEED:SAMPLES,...") from None


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=PAPER_SAMPLES, help="calibration samples (default: the paper's)")
    parser.add_argument("--held-out", type=_held_out, default=_held_out("2x15000"),
                        help="held-out free space: COUNTxSAMPLES (seeds 1..COUNT) or SEED:SAMPLES,...")
    parser.add_argument("--quick", action="store_true", help="six cases instead of all")
    parser.add_argument("--as-planned", action="store_true",
                        help="the package's Cartesian trajectories as planned (non-zero acceleration at rest)")
    parser.add_argument("--no-in-diagram", action="store_true", help="skip the in-diagram reruns")
    parser.add_argument("--sample-mid-period", action="store_true",
                        help="the proposed sensing fix: hold the reported torques half a period after the events")
    parser.add_argument("--cache", help="npz of the simulated runs: reused when the options match")
    parser.add_argument("--markdown", help="write the tables here")
    parser.add_argument("--json", help="write every score here")
    parser.add_argument("--set", action="append", default=[], help="scenario override key=value (repeatable)")
    args = parser.parse_args(argv)
    if args.n < 10 or any(samples < 10 for _, samples in args.held_out):
        parser.error("--n and every held-out run need at least 10 samples")
    if any(seed == load_scenario(overrides=args.set).seed for seed, _ in args.held_out):
        parser.error("--held-out: a held-out seed equals the calibration seed")

    with sampling_mid_period() if args.sample_mid_period else contextlib.nullcontext():
        return _run(args, argv)


def _run(args, argv) -> int:
    wall_start = time.perf_counter()
    scenario = load_scenario(overrides=args.set)
    cases = default_cases(args.quick)
    resting_ends = not args.as_planned
    meta = _options_meta(args.n, args.held_out, cases, resting_ends, scenario)
    meta["sample_mid_period"] = args.sample_mid_period
    data = load_dataset(args.cache, meta, cases) if args.cache else None
    if data is None:
        print("simulating ...", flush=True)
        data = simulate(scenario, args.n, args.held_out, cases, resting_ends)
        data.meta = meta
        if args.cache:
            save_dataset(data, args.cache)
    else:
        print(f"reusing the runs in {args.cache}")

    default = default_spec(scenario)
    run = lambda spec, n=args.n: evaluate(spec, data.calibration, n, data.held_out, data.traces, cases)  # noqa: E731
    headline = [run(spec) for spec in headline_specs(default)]
    sweep = [run(spec) for spec in sweep_specs(default)]
    n_sweep = [run(default, n) for n in N_SWEEP if n <= args.n]
    component_sweep = [run(dc.replace(default, components=k)) for k in COMPONENTS]
    robust = robustness(data, default, cases)
    diagram = None
    if not args.no_in_diagram:
        rows = in_diagram(scenario, data, default, args.n, resting_ends)
        model = default.fit(data.calibration.torques[default.signal][:args.n]).model
        seed = max(seed for seed, _ in args.held_out) + 1
        diagram = (rows, in_diagram_free_space(scenario, model, seed, FREE_SPACE_MOVES))

    command = "python scripts/compare_detectors.py " + " ".join(argv if argv is not None else sys.argv[1:])
    markdown = report_markdown(data, headline, sweep, n_sweep, component_sweep, robust, diagram, default,
                               command.strip(),
                               machine_description(), time.perf_counter() - wall_start)
    print(markdown)
    if args.markdown:
        with open(args.markdown, "w") as f:
            f.write(markdown + "\n")
    if args.json:
        everything = dict(meta={k: v for k, v in data.meta.items() if k != "scenario"},
                          scores=[dict(spec=dc.asdict(s.spec), summary=s.summary(),
                                       cases=[dc.asdict(c) for c in s.cases])
                                  for s in headline + sweep + n_sweep + component_sweep],
                          robustness=robust, in_diagram=None if diagram is None else dict(
                              cases=diagram[0], free_space=diagram[1]))
        with open(args.json, "w") as f:
            json.dump(everything, f, indent=1, default=lambda v: v.item() if isinstance(v, np.generic) else str(v))
    return 0


if __name__ == "__main__":
    sys.exit(main())
