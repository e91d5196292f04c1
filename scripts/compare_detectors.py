#!/usr/bin/env python3
"""Measured comparison of constraint detectors on the simulated WAM (issue 3, section 4).

Every detector is judged on the SAME simulated runs, recorded once:
  calibration  mid-air swipes of the sequencer's own kind (calibration.calibration_moves, reader removed),
               seed 0, both torque signals logged (the first n samples calibrate; shorter n are prefixes);
  held-out     more mid-air swipes of the same kind with other seeds (never used to calibrate): the false-
               positive rate, in % of samples;
  wall cases   motions that run the card into the reader: press-wall, Cartesian slides that veer into a wall
               or are aimed beside the slot, the sequencer's joint-space slide aimed across the gap; each gives
               detected (fired at or after the first total contact force > 0.5 N), the latency from that
               first contact, and the card's largest bend at the detecting sample;
  clear cases  motions a detector should let run: well-aimed slides (the stripe rubbing the head), the
               slot-swipe path in mid-air (a Cartesian motion, i.e. a kind absent from calibration).
The detectors classify the logged 500 Hz torques offline; `BackgroundModel.classify` gives, sample for
sample, the in-diagram ConstraintDetector's verdict up to the moment its stop would take effect (checked
below: `in_diagram` reruns the wall cases with the detector wired into the station, where a firing stops
the move, and compares the firing times and the card's fate with the detector off).

Detectors:
  pca-grid   the paper's §IV model, BackgroundModel(delta, components) on "measured" or "residual" torque;
  envelope   a static per-joint limit: |tau_j - M_j| > k * max_i |T_ij - M_j| on the calibration data;
  fixed      fixed absolute per-joint thresholds: the WAM model's motor limits on |measured torque| (what the
             paper says the WAM's own limits could not do), franka_ros's collision thresholds on |residual|.

    python scripts/compare_detectors.py                       # full run: n = 37790 (the paper's), ~5 min
    python scripts/compare_detectors.py --n 8000 --held-out 2x5000 --quick   # a short run, ~1.5 min
    python scripts/compare_detectors.py --markdown out.md --json out.json --cache runs.npz
--cache stores the simulated runs (plain arrays, no pickle) and reuses them when they match the options.
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import json
import os
import platform
import sys
import time
from typing import Callable, Dict, List, Optional, Sequence

import numpy as np

from cardswipe_drake.calibration import PAUSE, PAPER_SAMPLES, calibration_moves, mid_air, record_free_space
from cardswipe_drake.card import bend_angles_deg
from cardswipe_drake.detector import BackgroundModel
from cardswipe_drake.poses import card_pose_in_world, polyline_trajectory, solve_card_pose, straight_line_trajectory
from cardswipe_drake.robot import WAM_HOME
from cardswipe_drake.scenario import Scenario, load_scenario
from cardswipe_drake.simulation import (HOVER_HEIGHT, PRESS_TIME, SEATED_HEIGHT, SETTLE_TIME, MotionPlan,
                                        SwipeRequest, make_simulator, plan_motion, plan_swipe, slot_path)
from cardswipe_drake.station import build_station
from pydrake.trajectories import PiecewisePolynomial

SIGNALS = {"measured": "measured_torque", "residual": "external_torque_estimate"}
CONTACT_FORCE = 0.5  # N, "first contact" (monitors.CONTACT_FORCE_THRESHOLD)
# The WAM model's motor peak torques (models/wam7.sdf, OpenRAVE maxtorque) and franka_ros's default collision
# thresholds on the external-torque estimate (reference/card-and-reader.md), N m per joint.
WAM_MOTOR_LIMITS = np.array([77.3, 160.6, 95.6, 29.4, 11.6, 11.6, 2.7])
FRANKA_COLLISION_THRESHOLDS = np.array([20.0, 20.0, 18.0, 18.0, 16.0, 14.0, 12.0])


# ---------------------------------------------------------------------------------------------------------------
# Recording: free space (both signals at once) and traced cases (torques plus the card's bend every 2 ms).


@dc.dataclass
class FreeSpace:
    """Mid-air swipes: sample times (n,) s and each signal's torques (n, 7) N m."""

    seed: int
    time: np.ndarray
    torques: Dict[str, np.ndarray]


def record_free_space_signals(scenario: Scenario, samples: int, seed: int) -> FreeSpace:
    """calibration.record_free_space's run (same moves, noise and pauses for the same seed), keeping both
    signals, so one simulation serves the measured and the residual detector. `check_recorder` proves the
    equivalence on a short run."""
    scenario = mid_air(scenario)
    station = build_station(scenario, with_reader_oracle=False)
    rng = np.random.default_rng(seed)
    needed_time = samples * scenario.time_step
    moves = calibration_moves(station, rng, count=max(3, int(np.ceil(needed_time / 0.4)) + 3))
    simulator = make_simulator(station, moves[0][0], seed=seed)
    context = simulator.get_mutable_context()
    source = station.systems["move_source"]
    source_context = source.GetMyMutableContextFromRoot(context)
    for destination, duration in moves[1:]:
        if context.get_time() >= needed_time:
            break
        source.SetMove(source_context, destination, duration)
        simulator.AdvanceTo(context.get_time() + duration + PAUSE)
    logs = station.logs(context)
    if len(logs["time"]) < samples:
        raise RuntimeError(f"free space: logged {len(logs['time'])} samples, fewer than the {samples} asked for")
    return FreeSpace(seed=seed, time=logs["time"][:samples],
                     torques={s: logs[port][:samples] for s, port in SIGNALS.items()})


def check_recorder(scenario: Scenario, samples: int = 400, seed: int = 3) -> None:
    """Raises if record_free_space_signals and the package's record_free_space disagree on any sample."""
    mine = record_free_space_signals(scenario, samples, seed)
    for signal in SIGNALS:
        package = record_free_space(scenario, samples, signal, progress=False, seed=seed).torques
        if not np.array_equal(mine.torques[signal], package):
            raise RuntimeError(f"record_free_space_signals no longer reproduces calibration.record_free_space "
                               f"({signal}); update this script")


@dc.dataclass
class Case:
    """A motion run with the reader present. kind: "wall" (should be detected) or "clear" (should not).
    make(station) -> MotionPlan, or a list of (destination q, duration) joint moves after q_initial."""

    name: str
    kind: str
    make: Callable
    note: str = ""
    scored: bool = True  # counted in the detection rate (False: reported only)
    mid_air: bool = False


@dc.dataclass
class Trace:
    """One case's run: sample times, torques of both signals, the card's largest bend (deg, height- or
    length-wise) and the total contact force at every sample, and the summary of the station."""

    case: str
    time: np.ndarray
    torques: Dict[str, np.ndarray]
    bend_deg: np.ndarray
    left_gap: np.ndarray  # bool per sample: the damage monitor's latched "forced out of the gap" (100 Hz)
    force_n: np.ndarray  # total contact force per sample, N
    first_contact_s: Optional[float]
    detector_time_s: Optional[float] = None  # the in-diagram detector's first firing, if one was wired
    move_stopped: Optional[bool] = None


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


def trace_case(scenario: Scenario, case: Case, model: Optional[BackgroundModel] = None,
               resting_ends: bool = True) -> Trace:
    """Runs `case` 2 ms at a time, recording the bend and the contact force per sample; with `model`, the
    station's detector is wired in (and stops the move when it fires)."""
    if case.mid_air:
        scenario = mid_air(scenario)
    station = build_station(scenario, with_reader_oracle=False, detector=model,
                            detector_signal=model.signal if model is not None else "measured")
    q_initial, motion, duration = _plan_of(case, station, resting_ends)
    simulator = make_simulator(station, q_initial)
    context = simulator.get_mutable_context()
    source = station.systems["move_source"]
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
    trace = Trace(case=case.name, time=logs["time"], torques={s: logs[p] for s, p in SIGNALS.items()},
                  bend_deg=np.array(bends)[:len(logs["time"])], left_gap=np.array(left)[:len(logs["time"])],
                  # contact_stats holds the force of the previous 2 ms sample: shift it onto its own sample
                  force_n=np.append(np.array(forces)[1:], forces[-1])[:len(logs["time"])],
                  first_contact_s=None if np.isnan(contact[2]) else float(contact[2]))
    if model is not None:
        detector = station.systems["detector"]
        fired = float(detector.GetOutputPort("first_detection_time").Eval(detector.GetMyContextFromRoot(context))[0])
        trace.detector_time_s = None if np.isnan(fired) else fired
        trace.move_stopped = bool(station.diagram.GetOutputPort("move_status").Eval(context)[3])
    return trace


# ---------------------------------------------------------------------------------------------------------------
# The cases.


def _seated_start(station, across: float = 0.0):
    start, _ = slot_path(station.scenario, SwipeRequest())
    return start + [0.0, across, 0.0]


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


def veering_slide(across_mm: float, direction: str = "down", speed: float = 0.3):
    """plan_swipe's well-aimed in-gap slide whose end point is `across_mm` across the gap: the slot holds the
    edge while the hand drifts sideways (the paper's Fig. 7 failure)."""
    def make(station):
        request = SwipeRequest(direction=direction, speed=speed)
        start, end = slot_path(station.scenario, request)
        hover = start + [0.0, 0.0, max(0.0, HOVER_HEIGHT - start[2])]
        end = end + [0.0, across_mm * 1e-3, 0.0]
        q0 = solve_card_pose(station, card_pose_in_world(station, hover), WAM_HOME)
        slide = float(np.linalg.norm(end - start) / speed)
        trajectory = polyline_trajectory(station, [hover, start, end], [PRESS_TIME, slide], SETTLE_TIME, q0)
        return MotionPlan("veer", q0, trajectory, SETTLE_TIME + PRESS_TIME + slide + 0.3)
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
        insert = start + [0.0, 0.0, HOVER_HEIGHT - start[2]]
        end = end + [0.0, across_mm * 1e-3, height_mm * 1e-3]
        q_insert = solve_card_pose(station, card_pose_in_world(station, insert), WAM_HOME)
        q_slide = solve_card_pose(station, card_pose_in_world(station, end), q_insert)
        return q_insert, [(q_slide, s.sequencer.move_duration.slide)]
    return make


def default_cases(quick: bool = False) -> List[Case]:
    head = "toward the head's wall"
    cases = [
        Case("press-wall +8 mm", "wall", press(8.0), f"plan_motion('press-wall'): seated, hand 8 mm {head}, 1 s"),
        Case("press-wall -8 mm", "wall", press(-8.0), "the same toward the other wall"),
        Case("slide veering +15 mm", "wall", veering_slide(15.0), f"in-gap slide, end 15 mm {head}"),
        Case("slide veering -15 mm", "wall", veering_slide(-15.0), "in-gap slide, end 15 mm toward the other wall"),
        Case("slide up veering +15 mm", "wall", veering_slide(15.0, "up"), "bottom-up, end 15 mm across"),
        Case("slide from outside, 8 mm beside the slot", "wall", swipe_request(offset_mm=(8.0, 0.0), start="outside"),
             "SwipeRequest(offset_mm=(8, 0), start='outside'): the leading edge hits the reader's end face"),
        Case("joint-space slide +8 mm", "wall", joint_slide(8.0), "the sequencer's 0.4 s slide move, 8 mm across"),
        Case("joint-space slide -8 mm", "wall", joint_slide(-8.0), "the same toward the other wall"),
        Case("joint-space slide into the floor", "wall", joint_slide(0.0, height_mm=-3.0),
             "the sequencer's slide move, its end 3 mm below the floor"),
        Case("swipe offset (8, 0) in-gap", "wall", swipe_request(offset_mm=(8.0, 0.0)),
             "SwipeRequest(offset_mm=(8, 0)): STARTS with the card 4.8 mm inside the wall (contact at t = 0)",
             scored=False),
        Case("well-aimed slide down", "clear", swipe_request(), "plan_swipe(SwipeRequest()): the stripe on the head"),
        Case("well-aimed slide up", "clear", swipe_request(direction="up"), "bottom-up"),
        Case("joint-space slide, centred", "clear", joint_slide(0.0), "the sequencer's slide move on the centre line"),
        Case("free-swipe (mid-air)", "clear", swipe_request(), "the slot-swipe path with the reader removed",
             mid_air=True),
    ]
    if quick:
        keep = {"press-wall +8 mm", "slide veering +15 mm", "joint-space slide +8 mm", "well-aimed slide down",
                "free-swipe (mid-air)", "slide from outside, 8 mm beside the slot"}
        cases = [c for c in cases if c.name in keep]
    return cases
