"""The station's cost, case by case, and what each plant setting changes: the machinery of scripts/bench_sim.py.

Three cases, on one trajectory (the default slot-swipe, planned once with simulation.plan_motion):
  free         plant + controller, the swipe in mid-air (reader.present=false); C++ systems only: a
               TrajectorySource feeds the InverseDynamicsController, no monitors, no sensing.
  slot         the same slide in the slot, hydroelastic contact (the default slot-swipe): the issue's case (b).
  slot_python  `slot` plus what the station adds: torque sensing and 500 Hz loggers (C++), the JointMoveSource
               instead of the TrajectorySource, the contact and damage monitors, the CardReaderOracle and the
               ConstraintDetector with a BackgroundModel fitted on `free`'s torque (all Python).
  station      the real build_station as the experiments build it (detector on, no contact monitor), without
               the 50 Hz sequencer, which needs a planner; also with its opt-in batched observers and C++ detector.
(`slot_cpp_extras` is `slot` with the sensing and the loggers only, to separate C++ from Python cost.)

Each case runs `repeats` times on a fresh Simulator (explicit Euler at the plant's step, as
simulation.make_simulator), round-robin. `run_variants` also times `slot` (and `free` where it matters) with one
change each and checks the physics each keeps: the gentle slide's peak contact force and bends (from an untimed
run with the monitors) and, for card-layout changes, beam_theory's Euler-Bernoulli cantilever check.
"""

from __future__ import annotations

import contextlib
import cProfile
import dataclasses as dc
import importlib.metadata
import importlib.util
import io
import math
import os
import platform
import pstats
import statistics
import sys
import time
from pathlib import Path
from typing import Dict, List, Optional, Tuple

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
from pydrake.systems.controllers import InverseDynamics, InverseDynamicsController
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import (Adder, ConstantValueSource, Demultiplexer, LogVectorOutput, MatrixGain,
                                        Multiplexer, Saturation, TrajectorySource)

from . import card as card_module
from . import reader as reader_module
from . import simulation
from . import workcell as workcell_module
from .beam_theory import DIRECTIONS, tip_deflection_error
from .card import add_card
from .detector import BackgroundModel, ConstraintDetector
from .monitors import ContactMonitor, DamageMonitor
from .motion import JointMoveSource
from .reader import CardReaderOracle
from .robot import add_wam_and_hand
from .scenario import Scenario, apply_override
from .sensing import add_torque_sensing
from .station import (DAMAGE_PERIOD, _exclude_robot_card_collisions, _set_card_desired_state, build_station,
                      make_control_plant)
from .workcell import add_workcell

CASES = ("free", "slot", "slot_cpp_extras", "slot_python", "station")
# Issue 10's goals, as ratios measured in one run: (b) (`slot`) at most half the cost of (b) at
# GOAL_REFERENCE_REVISION (with --against), and the station the experiments use at most 1.3x the cost of (b).
GOAL_REFERENCE_REVISION = "5f7005d"
GOAL_SLOT_COST_RATIO = 0.5
GOAL_STATION_COST_RATIO = 1.30
# The gentle slide should press with a few newtons (scripts/contact_sweep.py); a variant whose peak differs from
# the default's by more than this fraction, or whose bends differ by more than BEND_TOLERANCE_DEG, changed the
# contact physics.
PEAK_FORCE_TOLERANCE = 0.25
BEND_TOLERANCE_DEG = 0.5
EULER_BERNOULLI_TOLERANCE = 0.15
CONTROLLERS = ("idc_euler", "idc_rk3", "discrete_pd")


@dc.dataclass(frozen=True)
class Variant:
    """One change to the default slot diagram. `overrides`: scenario --set strings; the other fields change
    what cannot be set from the scenario (geometry is patched at build time, no module is edited)."""

    name: str
    overrides: Tuple[str, ...] = ()
    board_collision: bool = True
    card_resolution_hint: Optional[float] = None  # m; card.py uses 1.0
    reader_resolution_hint: Optional[float] = None  # m; workcell.py uses 1.0
    controller: str = "idc_euler"
    changes_card_layout: bool = False  # run the Euler-Bernoulli check
    note: str = ""


DEFAULT = Variant("default")
VARIANTS = (
    DEFAULT,
    Variant("length_elements_per_side=1", ("card.length_elements_per_side=1",), changes_card_layout=True,
            note="5 card bodies instead of 7"),
    Variant("length_elements_per_side=0", ("card.length_elements_per_side=0",), changes_card_layout=True,
            note="3 card bodies: no length-wise bend at all"),
    Variant("one height element", ("card.height_element_lengths=[0.03998]",), changes_card_layout=True,
            note="6 card bodies (no strip1)"),
    Variant("one height element + length 1/side",
            ("card.height_element_lengths=[0.03998]", "card.length_elements_per_side=1"),
            changes_card_layout=True, note="4 card bodies"),
    Variant("surface=triangle", ("plant.contact_surface_representation=triangle",)),
    Variant("use_sampled_output_ports=false", ("plant.use_sampled_output_ports=false",)),
    Variant("card modulus 5e5", ("card.hydroelastic_modulus=5e5",)),
    Variant("card modulus 2e6", ("card.hydroelastic_modulus=2e6",)),
    Variant("reader rigid (modulus 0)", ("reader.hydroelastic_modulus=0",),
            note="the card (1e6 Pa) against rigid walls instead of 3e8 Pa ones"),
    Variant("reader modulus 3e7", ("reader.hydroelastic_modulus=3e7",)),
    Variant("card resolution_hint 0.5 mm", card_resolution_hint=0.5e-3),
    Variant("reader resolution_hint 2 mm", reader_resolution_hint=2e-3),
    Variant("sap_near_rigid_threshold=0", ("sap_near_rigid_threshold=0",)),
    Variant("sap_near_rigid_threshold=0.1", ("sap_near_rigid_threshold=0.1",)),
    Variant("no board collision", board_collision=False, note="the board is 9 mm behind the slot floor"),
    Variant("controller RK3 (Simulator default)", controller="idc_rk3"),
    Variant("controller discrete PD (no state)", controller="discrete_pd",
            note="InverseDynamics + C++ gains: the diagram has no continuous state"),
    Variant("approximation=lagged", ("discrete_contact_approximation=lagged",)),
    Variant("approximation=similar", ("discrete_contact_approximation=similar",)),
    Variant("point contact", ("contact_model=point",), note="not hydroelastic"),
    Variant("combined: discrete PD + unsampled ports + no board", ("plant.use_sampled_output_ports=false",),
            controller="discrete_pd", board_collision=False, note="the three physics-neutral changes"),
)
FREE_VARIANTS = ("default", "length_elements_per_side=0", "controller discrete PD (no state)",
                 "controller RK3 (Simulator default)", "use_sampled_output_ports=false",
                 "combined: discrete PD + unsampled ports + no board")


# --------------------------------------------------------------------------------------------- building
@dc.dataclass
class BenchDiagram:
    diagram: object
    plant: object
    card: object
    workcell: object
    wam: object
    scenario: Scenario
    variant: Variant
    control_plant: object  # InverseDynamics keeps only a C++ pointer to it: it must outlive the diagram
    move_source: Optional[JointMoveSource] = None
    loggers: Dict[str, object] = dc.field(default_factory=dict)
    contact_monitor: Optional[ContactMonitor] = None
    damage_monitor: Optional[DamageMonitor] = None
    oracle: Optional[CardReaderOracle] = None
    detector: Optional[ConstraintDetector] = None

    @property
    def has_continuous_state(self) -> bool:
        return self.variant.controller != "discrete_pd"


def variant_scenario(base: Scenario, variant: Variant, free: bool) -> Scenario:
    scenario = base
    for override in variant.overrides + (("reader.present=false",) if free else ()):
        scenario = apply_override(scenario, override)
    return scenario


@contextlib.contextmanager
def geometry_patches(variant: Variant):
    """Builds the card and the workcell with the variant's resolution hints and board collision, by wrapping
    Drake's AddCompliantHydroelasticProperties and the workcell's box helper for the duration of the build."""
    saved = (card_module.AddCompliantHydroelasticProperties, workcell_module.AddCompliantHydroelasticProperties,
             workcell_module._add_box)

    def with_hint(hint):
        original = saved[0]
        if hint is None:
            return original
        return lambda resolution_hint, hydroelastic_modulus, properties: original(
            resolution_hint=hint, hydroelastic_modulus=hydroelastic_modulus, properties=properties)

    def add_box(plant, body, name, size, centre, colour, config):
        if name == "board" and not variant.board_collision:
            config = dc.replace(config, present=False)  # visual only
        saved[2](plant, body, name, size, centre, colour, config)

    card_module.AddCompliantHydroelasticProperties = with_hint(variant.card_resolution_hint)
    workcell_module.AddCompliantHydroelasticProperties = with_hint(variant.reader_resolution_hint)
    workcell_module._add_box = add_box
    try:
        yield
    finally:
        (card_module.AddCompliantHydroelasticProperties, workcell_module.AddCompliantHydroelasticProperties,
         workcell_module._add_box) = saved


def _add_controller(builder, scenario: Scenario, control_plant, variant: Variant):
    """(estimated_state input, desired_state input, desired_acceleration input, torque output)."""
    k = scenario.controller
    if variant.controller in ("idc_euler", "idc_rk3"):
        idc = builder.AddNamedSystem("wam_controller", InverseDynamicsController(
            control_plant, kp=np.array(k.kp), ki=np.array(k.ki), kd=np.array(k.kd), has_reference_acceleration=True))
        return (idc.get_input_port_estimated_state(), idc.get_input_port_desired_state(),
                idc.get_input_port_desired_acceleration(), idc.get_output_port_control())
    if any(k.ki):
        raise ValueError("controller discrete_pd: expected controller.ki all zero (it has no integral state)")
    # vd_cmd = vd_d + kp (q_d - q) + kd (v_d - v): what the InverseDynamicsController computes when ki = 0.
    n = len(k.kp)
    kp, kd = np.diag(k.kp), np.diag(k.kd)
    states = builder.AddNamedSystem("pd_states", Multiplexer([2 * n, 2 * n]))
    pd = builder.AddNamedSystem("pd_gains", MatrixGain(np.hstack([kp, kd, -kp, -kd])))
    add = builder.AddNamedSystem("pd_plus_reference", Adder(2, n))
    inverse = builder.AddNamedSystem("wam_controller", InverseDynamics(control_plant))
    builder.Connect(states.get_output_port(), pd.get_input_port())
    builder.Connect(pd.get_output_port(), add.get_input_port(0))
    builder.Connect(add.get_output_port(), inverse.get_input_port_desired_acceleration())
    estimated = _fan_out(builder, "estimated_state", 2 * n, [states.get_input_port(1),
                                                              inverse.get_input_port_estimated_state()])
    return estimated, states.get_input_port(0), add.get_input_port(1), inverse.get_output_port()


def _fan_out(builder, name, size, inputs):
    """One input port feeding several: a unit MatrixGain (C++, direct feedthrough)."""
    gain = builder.AddNamedSystem(name, MatrixGain(np.eye(size)))
    for port in inputs:
        builder.Connect(gain.get_output_port(), port)
    return gain.get_input_port()


PYTHON_SYSTEMS = ("move_source", "contact_monitor", "damage_monitor", "reader", "detector")


def build_bench_diagram(scenario: Scenario, plan, variant: Variant = DEFAULT, free: bool = False,
                        cpp_extras: bool = False, python: Tuple[str, ...] = (), monitors: bool = False,
                        background: Optional[BackgroundModel] = None, log_torque: bool = False,
                        reader_module_=reader_module) -> BenchDiagram:
    """The station's physics with a chosen set of systems (see the module docstring). `python`: which of
    PYTHON_SYSTEMS to add, wired as build_station wires them (the detector needs `background`; it adds the
    torque sensing it watches). `monitors`: the contact and damage monitors, for the physics checks."""
    unknown = set(python) - set(PYTHON_SYSTEMS)
    if unknown:
        raise ValueError(f"python: expected names from {PYTHON_SYSTEMS}, got {sorted(unknown)}")
    if "detector" in python and background is None:
        raise ValueError("python: the detector needs a background model")
    scenario = variant_scenario(scenario, variant, free)
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(scenario.plant, builder)
    with geometry_patches(variant):
        robot = add_wam_and_hand(plant, Parser(plant))
        card = add_card(plant, scenario.card, plant.GetFrameByName("card_grip", robot.hand))
        workcell = add_workcell(plant, scenario.reader)
    plant.Finalize()
    _exclude_robot_card_collisions(plant, scene_graph, robot, card)
    _set_card_desired_state(builder, plant, card)

    control_plant = make_control_plant(scenario)
    estimated_in, desired_in, accel_in, torque_out = _add_controller(builder, scenario, control_plant, variant)
    limits = np.array([plant.get_joint_actuator(i).effort_limit() for i in plant.GetJointActuatorIndices(robot.wam)])
    motors = builder.AddNamedSystem("wam_torque_limits", Saturation(-limits, limits))
    builder.Connect(torque_out, motors.get_input_port())
    commanded = motors.get_output_port()
    builder.Connect(commanded, plant.get_actuation_input_port(robot.wam))
    wam_state = plant.get_state_output_port(robot.wam)
    builder.Connect(wam_state, estimated_in)

    bench = BenchDiagram(None, plant, card, workcell, robot.wam, scenario, variant, control_plant)
    if "move_source" in python:
        moves = builder.AddNamedSystem("move_source", JointMoveSource(plan.q_initial, period=scenario.time_step))
        builder.Connect(wam_state, moves.GetInputPort("measured_state"))
        desired, accel = moves.GetOutputPort("desired_state"), moves.GetOutputPort("desired_acceleration")
        bench.move_source = moves
    else:
        source = builder.AddNamedSystem("trajectory", TrajectorySource(plan.trajectory, output_derivative_order=2))
        split = builder.AddNamedSystem("split_reference", Demultiplexer([14, 7]))
        builder.Connect(source.get_output_port(), split.get_input_port())
        desired, accel = split.get_output_port(0), split.get_output_port(1)
    builder.Connect(desired, desired_in)
    builder.Connect(accel, accel_in)
    if log_torque:
        bench.loggers["commanded_torque"] = LogVectorOutput(commanded, builder, scenario.time_step)

    if cpp_extras or "detector" in python:
        torques = add_torque_sensing(builder, control_plant, commanded, wam_state, accel,
                                     scenario.sensing.torque_noise_std, scenario.time_step)
        bench.loggers.update({name: LogVectorOutput(port, builder, scenario.time_step) for name, port in (
            ("measured_torque", torques.measured), ("expected_torque", torques.expected),
            ("external_torque_estimate", torques.external), ("wam_state", wam_state), ("desired_state", desired))})
    if "contact_monitor" in python or monitors:
        bench.contact_monitor = builder.AddNamedSystem("contact_monitor", ContactMonitor(scenario.time_step))
        builder.Connect(plant.get_contact_results_output_port(), bench.contact_monitor.GetInputPort("contact_results"))
    if "damage_monitor" in python or monitors:
        bench.damage_monitor = builder.AddNamedSystem("damage_monitor", DamageMonitor(
            card, scenario, workcell.X_WR, plant, DAMAGE_PERIOD))
        builder.Connect(plant.get_state_output_port(card.instance), bench.damage_monitor.GetInputPort("card_state"))
        builder.Connect(plant.get_body_poses_output_port(), bench.damage_monitor.GetInputPort("body_poses"))
    if "reader" in python:
        bench.oracle = builder.AddNamedSystem("card_reader", make_oracle(scenario, workcell, card, reader_module_))
        builder.Connect(plant.get_body_poses_output_port(), bench.oracle.GetInputPort("body_poses"))
    if "detector" in python:
        bench.detector = builder.AddNamedSystem("constraint_detector",
                                                ConstraintDetector(background, period=scenario.time_step))
        builder.Connect(torques.measured, bench.detector.GetInputPort("torque"))
        if bench.move_source is not None:
            builder.Connect(bench.detector.GetOutputPort("constrained"), bench.move_source.GetInputPort("stop"))
            select = builder.AddNamedSystem("move_id", MatrixGain(np.array([[1.0, 0.0, 0.0, 0.0]])))
            builder.Connect(bench.move_source.GetOutputPort("move_status"), select.get_input_port())
            builder.Connect(select.get_output_port(), bench.detector.GetInputPort("move_index"))
    bench.diagram = builder.Build()
    return bench


def make_oracle(scenario: Scenario, workcell, card, module=reader_module):
    """The station's reader: the card's track data, the scenario's reader, the card's segments."""
    stripe = module.StripeSpec(message=scenario.card.track_data)
    return module.CardReaderOracle(stripe, module.ReaderSpec.from_config(scenario.reader), workcell.X_WR,
                                   card.segments)


def new_simulator(bench: BenchDiagram, plan) -> Simulator:
    """At rest at the plan's start, noise seeded, explicit Euler at the plant's step (simulation.make_simulator)
    unless the variant asks for the Simulator's default error-controlled RK3."""
    simulator = Simulator(bench.diagram)
    context = simulator.get_mutable_context()
    bench.diagram.SetRandomContext(context, RandomGenerator(bench.scenario.seed))
    plant_context = bench.plant.GetMyMutableContextFromRoot(context)
    bench.plant.SetPositions(plant_context, bench.wam, plan.q_initial)
    bench.plant.SetVelocities(plant_context, bench.wam, np.zeros(7))
    if bench.move_source is not None:
        moves_context = bench.move_source.GetMyMutableContextFromRoot(context)
        bench.move_source.ResetTo(moves_context, plan.q_initial)
        bench.move_source.SetTrajectory(moves_context, plan.trajectory)
    if bench.variant.controller == "idc_euler":
        ResetIntegratorFromFlags(simulator, "explicit_euler", bench.scenario.time_step)
    simulator.Initialize()
    return simulator


def timed_run(bench: BenchDiagram, plan, profile: Optional[cProfile.Profile] = None
              ) -> Tuple[float, float, Simulator]:
    """(wall s, this thread's CPU s, simulator) of one AdvanceTo(plan.duration) on a fresh simulator. The CPU
    time is what one core spends, whatever else runs on the machine."""
    simulator = new_simulator(bench, plan)
    if profile is not None:
        profile.enable()
    start, start_cpu = time.perf_counter(), time.thread_time()
    simulator.AdvanceTo(plan.duration)
    wall, cpu = time.perf_counter() - start, time.thread_time() - start_cpu
    if profile is not None:
        profile.disable()
    if not np.all(np.isfinite(bench.plant.GetPositionsAndVelocities(
            bench.plant.GetMyContextFromRoot(simulator.get_context())))):
        raise simulation.SimulationDiverged(f"{bench.variant.name}: the state became non-finite")
    return wall, cpu, simulator


def measure_interleaved(benches: Dict[str, BenchDiagram], plan, repeats: int) -> Dict[str, Dict]:
    """Times every diagram `repeats` times, round-robin, so that a change of the machine's load during the run
    touches all of them alike. RTF = simulated s / CPU s of this thread (`rtf`) and / wall s (`wall_rtf`)."""
    runs = {name: [] for name in benches}
    errors = {}
    for _ in range(repeats):
        for name, bench in benches.items():
            if name in errors:
                continue
            try:
                runs[name].append(timed_run(bench, plan)[:2])
            except Exception as e:  # a variant that diverges is a finding, not a crash
                errors[name] = f"{type(e).__name__}: {e}"
    out = {}
    for name, bench in benches.items():
        if name in errors:
            out[name] = dict(error=errors[name])
            continue
        walls, cpus = zip(*runs[name])
        rtf = [plan.duration / c for c in cpus]
        wall_rtf = [plan.duration / w for w in walls]
        out[name] = dict(best_rtf=max(rtf), median_rtf=statistics.median(rtf), best_wall_rtf=max(wall_rtf),
                         median_wall_rtf=statistics.median(wall_rtf), cpu_s=list(cpus), wall_s=list(walls),
                         sim_time_s=plan.duration, steps=int(round(plan.duration / bench.scenario.time_step)),
                         us_per_step=1e6 * statistics.median(cpus) / (plan.duration / bench.scenario.time_step))
    return out


# --------------------------------------------------------------------------------------------- physics checks
def gentle_physics(scenario: Scenario, plan, variant: Variant) -> Dict:
    """An untimed slot run of the variant with the monitors: peak contact force, bends, penetrations."""
    bench = build_bench_diagram(scenario, plan, variant, monitors=True)
    simulator = timed_run(bench, plan)[2]
    context = simulator.get_context()
    contact = bench.contact_monitor.GetOutputPort("contact_stats").Eval(
        bench.contact_monitor.GetMyContextFromRoot(context))
    damage = bench.damage_monitor.GetOutputPort("damage").Eval(bench.damage_monitor.GetMyContextFromRoot(context))
    return dict(peak_force_n=float(contact[1]), hydro_steps=int(contact[0]), point_steps=int(contact[4]),
                bend_height_deg=float(damage[1]), bend_length_deg=float(damage[2]),
                wall_penetration_mm=1e3 * float(damage[5]), floor_penetration_mm=1e3 * float(damage[6]),
                damaged=bool(damage[0]))


def euler_bernoulli(scenario: Scenario, variant: Variant) -> Dict:
    """beam_theory's cantilever check (tests/test_card.py asserts the same) on the variant's card:
    deflection / theory - 1 per direction (None: the card cannot bend that way)."""
    config = variant_scenario(scenario, variant, free=False).card
    return {direction: tip_deflection_error(config, direction) for direction in DIRECTIONS}


def physics_verdict(physics: Dict, reference: Dict, eb: Optional[Dict]) -> Tuple[bool, str]:
    problems = []
    force_ratio = physics["peak_force_n"] / reference["peak_force_n"] if reference["peak_force_n"] > 0 else math.nan
    if not abs(force_ratio - 1) <= PEAK_FORCE_TOLERANCE:
        problems.append(f"peak force x{force_ratio:.2f}")
    for key in ("bend_height_deg", "bend_length_deg"):
        if abs(physics[key] - reference[key]) > BEND_TOLERANCE_DEG:
            problems.append(f"{key} {physics[key]:.2f} vs {reference[key]:.2f}")
    if physics["damaged"]:
        problems.append("damaged")
    if eb is not None:
        for direction, error in eb.items():
            if error is None:
                problems.append(f"no {direction}-wise bend")
            elif abs(error) >= EULER_BERNOULLI_TOLERANCE:
                problems.append(f"E-B {direction} {100 * error:+.0f}%")
    return not problems, "; ".join(problems) or "ok"


# --------------------------------------------------------------------------------------------- the oracle alone
def oracle_update_us(scenario: Scenario, plan, repeats: int, reader_before=None, steps: int = 2000) -> Dict:
    """Microseconds per CardReaderOracle update, the card at the head (mid-swipe) and far from it (the arm
    turned away): (1) the Python work of Observe + ReadModel.step, (2) the whole 500 Hz update in a Simulator
    fed by a C++ source of the plant's body poses, minus the same Simulator with an empty 500 Hz Python update
    (Drake's dispatch). For this tree's reader.py and, if given, another version (`reader_before`)."""
    station = build_station(scenario)
    q_mid = plan.trajectory.value(plan.trajectory.start_time() + 0.6 * (
        plan.trajectory.end_time() - plan.trajectory.start_time())).ravel()
    poses = {}
    for where, q in (("at_head", q_mid), ("far", plan.q_initial + np.array([0.3, -0.3, 0, 0, 0, 0, 0]))):
        context = station.plant.CreateDefaultContext()
        station.plant.SetPositions(context, station.wam, q)
        poses[where] = station.plant.get_body_poses_output_port().Eval(context)
    modules = {"current": reader_module}
    if reader_before is not None:
        modules["before"] = reader_before
    results = {}
    for label, module in modules.items():
        oracle = make_oracle(station.scenario, station.workcell, station.card, module)
        for where, body_poses in poses.items():
            obs = oracle.Observe(body_poses)
            model = module.ReadModel(oracle._stripe, oracle._reader)

            def python_work(n=steps):
                for i in range(n):
                    o = oracle.Observe(body_poses)
                    model.step(i * 0.002, o.u, o.stripe_gap, o.track_offset, o.facing, o.in_slot, o.x_up)

            python_us = 1e6 * min(_wall(python_work) for _ in range(repeats)) / steps
            in_sim_us = _in_simulator_us(oracle_factory=lambda: make_oracle(station.scenario, station.workcell,
                                                                             station.card, module),
                                         body_poses=body_poses, repeats=repeats, steps=steps)
            results[f"{label}/{where}"] = dict(python_us=python_us, in_simulator_us=in_sim_us,
                                               observation=dc.asdict(obs))
    return results


class _EmptyPeriodic(LeafSystem):
    """A 500 Hz Python update that does nothing (Drake's dispatch cost)."""

    def __init__(self):
        super().__init__()
        self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self.DeclarePeriodicUnrestrictedUpdateEvent(0.002, 0.0, lambda context, state: None)


def _in_simulator_us(oracle_factory, body_poses, repeats, steps) -> float:
    def per_step(system_factory):
        best = math.inf
        for _ in range(repeats):
            builder = DiagramBuilder()
            source = builder.AddSystem(ConstantValueSource(AbstractValue.Make(list(body_poses))))
            system = builder.AddSystem(system_factory())
            builder.Connect(source.get_output_port(), system.get_input_port(0))
            simulator = Simulator(builder.Build())
            simulator.Initialize()
            start = time.perf_counter()
            simulator.AdvanceTo(steps * 0.002)
            best = min(best, time.perf_counter() - start)
        return 1e6 * best / steps
    return per_step(oracle_factory) - per_step(_EmptyPeriodic)


def _wall(function) -> float:
    start = time.perf_counter()
    function()
    return time.perf_counter() - start


# --------------------------------------------------------------------------------------------- profile
def profile_python(scenario: Scenario, plan, background: BackgroundModel, top: int = 25) -> Dict:
    """cProfile of one slot_python run: the Python callbacks' total and per-call times."""
    bench = build_bench_diagram(scenario, plan, python=PYTHON_SYSTEMS, background=background)
    profile = cProfile.Profile()
    wall = timed_run(bench, plan, profile)[0]
    stats = pstats.Stats(profile)
    steps = int(round(plan.duration / scenario.time_step))
    callbacks = {}
    for (filename, _, function), (calls, _, tottime, cumtime, _) in stats.stats.items():
        if function.startswith(("_Update", "_Calc")) and "cardswipe_drake" in filename:
            callbacks[f"{Path(filename).stem}.{function}"] = dict(
                calls=calls, total_s=cumtime, us_per_call=1e6 * cumtime / max(calls, 1))
    text = io.StringIO()
    pstats.Stats(profile, stream=text).sort_stats("tottime").print_stats(top)
    return dict(wall_s=wall, steps=steps, callbacks=callbacks, text=text.getvalue())


CALLBACKS = ((JointMoveSource, "_UpdateSample"), (ContactMonitor, "_UpdateStats"), (DamageMonitor, "_UpdateDamage"),
             (CardReaderOracle, "_UpdateModel"), (ConstraintDetector, "_UpdateDetection"))


@contextlib.contextmanager
def timed_callbacks(totals: Dict[str, List[float]]):
    """Wraps the Python systems' update callbacks (before the systems are built, which bind them) with a
    perf_counter: totals[name] = [calls, seconds]."""
    saved = [(cls, name, getattr(cls, name)) for cls, name in CALLBACKS]

    def wrap(label, function):
        def timed(self, *args):
            start = time.perf_counter()
            try:
                return function(self, *args)
            finally:
                entry = totals.setdefault(label, [0, 0.0])
                entry[0] += 1
                entry[1] += time.perf_counter() - start
        return timed

    for cls, name, function in saved:
        setattr(cls, name, wrap(f"{cls.__name__}.{name}", function))
    try:
        yield
    finally:
        for cls, name, function in saved:
            setattr(cls, name, function)


def callbacks_in_situ(scenario: Scenario, plan, background: BackgroundModel, repeats: int) -> Dict:
    """Each Python callback's own time per call inside slot_python (no profiler), and what is left of the
    Python systems' cost for Drake's dispatch, state copies and port conversions."""
    totals: Dict[str, List[float]] = {}
    with timed_callbacks(totals):
        bench = build_bench_diagram(scenario, plan, python=PYTHON_SYSTEMS, background=background)
        best = None
        for _ in range(repeats):
            totals.clear()
            cpu = timed_run(bench, plan)[1]
            if best is None or cpu < best[0]:
                best = (cpu, {k: list(v) for k, v in totals.items()})
    steps = int(round(plan.duration / scenario.time_step))
    cpu, calls = best
    out = {name: dict(calls=n, us_per_call=1e6 * t / n, us_per_step=1e6 * t / steps) for name, (n, t) in calls.items()}
    return dict(callbacks=out, step_us=1e6 * cpu / steps,
                callbacks_us_per_step=sum(v["us_per_step"] for v in out.values()))


# --------------------------------------------------------------------------------------------- main
def machine() -> Dict:
    """Platform, CPU (from /proc/cpuinfo's first processor), core count, load, Drake version."""
    info = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().split("\n\n")[0].splitlines():
            key, _, value = line.partition(":")
            info[key.strip()] = value.strip()
    except OSError:
        pass
    cpu = info.get("model name", platform.processor() or "unknown")
    details = ", ".join(f"{k} {info[k]}" for k in ("cpu family", "model", "stepping", "cpu MHz") if k in info)
    virtual = "hypervisor" in info.get("flags", "").split()
    load = os.getloadavg() if hasattr(os, "getloadavg") else (math.nan,) * 3
    try:
        drake = importlib.metadata.version("drake")
    except importlib.metadata.PackageNotFoundError:
        drake = "unknown"
    return dict(platform=platform.platform(), python=platform.python_version(), cpu=cpu, cpu_details=details,
                virtual_machine=virtual, cores=os.cpu_count(), load_average=[round(v, 2) for v in load], drake=drake)


def fit_background(scenario: Scenario, plan) -> BackgroundModel:
    """The detector's model from the free case's torque plus the scenario's sensor noise (seeded)."""
    bench = build_bench_diagram(scenario, plan, free=True, log_torque=True)
    simulator = timed_run(bench, plan)[2]
    log = bench.loggers["commanded_torque"].FindLog(simulator.get_context())
    rng = np.random.default_rng(scenario.seed)
    T = log.data().T
    return BackgroundModel.fit(T + rng.normal(0.0, scenario.sensing.torque_noise_std, T.shape),
                               scenario_name="bench_sim free", signal="measured")


def load_reader_module(path: Optional[Path]):
    """Another version of reader.py (e.g. `git show REV:cardswipe_drake/reader.py > F`) as a module, or None."""
    if path is None:
        return None
    if not Path(path).is_file():
        raise FileNotFoundError(f"--reader-before {path}: no such file")
    spec = importlib.util.spec_from_file_location("_reader_before", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def station_bench(scenario: Scenario, background: BackgroundModel, **options) -> BenchDiagram:
    """The real build_station as trials.PhysicsTrialRunner builds it (the detector on, no contact monitor; with
    `options`, e.g. batched_reader=True), but without the 50 Hz sequencer (it needs a planner), wrapped so that
    timed_run starts it like make_simulator."""
    station = build_station(scenario, detector=background, with_contact_monitor=False, **options)
    bench = BenchDiagram(station.diagram, station.plant, station.card, station.workcell, station.wam, scenario,
                         DEFAULT, station.control_plant, move_source=station.systems["move_source"])
    bench.oracle, bench.detector = station.systems.get("reader"), station.systems.get("detector")
    return bench


def case_builds(background, breakdown: bool, reader_before=None) -> Dict[str, Dict]:
    builds = {"free": dict(free=True), "slot": {}, "slot_cpp_extras": dict(cpp_extras=True),
              "slot_python": dict(python=PYTHON_SYSTEMS, background=background)}
    if breakdown:
        for name in PYTHON_SYSTEMS:
            base = "slot_cpp_extras" if name == "detector" else "slot"
            builds[f"{base} + {name}"] = dict(python=(name,), background=background, cpp_extras=base != "slot")
        original = reader_before
        if original is not None:
            builds["slot_python, reader.py before"] = dict(python=PYTHON_SYSTEMS, background=background,
                                                           reader_module_=original)
            builds["slot + reader, reader.py before"] = dict(python=("reader",), reader_module_=original)
        builds["slot_python, use_sampled_output_ports=false"] = dict(
            python=PYTHON_SYSTEMS, background=background, variant=Variant("unsampled", ("plant.use_sampled_output_ports=false",)))
    return builds


def run_cases(scenario, plan, background, repeats, breakdown: bool = False, reader_before=None) -> Dict:
    builds = case_builds(background, breakdown, reader_before)
    benches = {name: build_bench_diagram(scenario, plan, **kwargs) for name, kwargs in builds.items()}
    benches["station"] = station_bench(scenario, background)
    benches["station, batched observers"] = station_bench(scenario, background, batched_reader=True)
    benches["station, C++ detector"] = station_bench(scenario, background, detector_in_cpp=True)
    cases = measure_interleaved(benches, plan, repeats)
    for name in ("slot_python", "station"):
        bench = benches[name]
        simulator = timed_run(bench, plan)[2]
        context = simulator.get_context()
        cases[name]["reader_read"] = bool(bench.oracle.GetStatus(bench.oracle.GetMyContextFromRoot(context)).read)
        cases[name]["detector_fired"] = bool(bench.detector.GetOutputPort("constrained").Eval(
            bench.detector.GetMyContextFromRoot(context))[0])
    for name, case in cases.items():
        _progress(f"  {name:46s} RTF best {case['best_rtf']:6.2f}x median {case['median_rtf']:6.2f}x "
                  f"({case['us_per_step']:5.0f} us/step)   wall RTF median {case['median_wall_rtf']:6.2f}x")
    return cases


def run_variants(scenario, plan, repeats, check_physics=True) -> List[Dict]:
    benches = {}
    for variant in VARIANTS:
        for case, free in (("slot", False), ("free", True)):
            if free and variant.name not in FREE_VARIANTS:
                continue
            try:
                benches[(variant.name, case)] = build_bench_diagram(scenario, plan, variant, free=free)
            except Exception as e:
                _progress(f"  {variant.name} {case}: cannot build: {e}")
    timings = measure_interleaved(benches, plan, repeats)
    rows = []
    reference = None
    for variant in VARIANTS:
        row = dict(name=variant.name, note=variant.note)
        for case in ("slot", "free"):
            if (variant.name, case) in timings:
                row[case] = timings[(variant.name, case)]
                ref = timings.get((DEFAULT.name, case), {})
                if "median_rtf" in row[case] and "median_rtf" in ref:
                    row[case]["ratio_vs_default"] = row[case]["median_rtf"] / ref["median_rtf"]
        if check_physics:
            try:
                row["physics"] = gentle_physics(scenario, plan, variant)
            except Exception as e:
                row["physics"] = dict(error=f"{type(e).__name__}: {e}")
            if variant is DEFAULT:
                reference = row["physics"]
            row["euler_bernoulli"] = euler_bernoulli(scenario, variant) if variant.changes_card_layout else None
            if "error" not in row["physics"]:
                row["physics_ok"], row["physics_verdict"] = physics_verdict(row["physics"], reference,
                                                                            row["euler_bernoulli"])
            else:
                row["physics_ok"], row["physics_verdict"] = False, row["physics"]["error"]
        slot = row.get("slot", {})
        free = row.get("free", {})
        _progress(f"  {variant.name:42s} slot {slot.get('median_rtf', math.nan):6.2f}x (x{slot.get('ratio_vs_default', math.nan):.2f})"
              + (f"  free {free.get('median_rtf', math.nan):6.2f}x (x{free.get('ratio_vs_default', math.nan):.2f})"
                 if free else "")
              + (f"  F {row['physics'].get('peak_force_n', math.nan):5.2f} N  {row.get('physics_verdict', '')}"
                 if check_physics else ""))
        rows.append(row)
    return rows


def _progress(text: str) -> None:
    """Progress goes to stderr, so that --json leaves stdout to the JSON."""
    print(text, file=sys.stderr, flush=True)


def case_ratios(cases: Dict) -> Dict:
    """Cost ratios (CPU per simulated second, medians) of one run's cases."""
    cost = {name: 1.0 / case["median_rtf"] for name, case in cases.items() if "median_rtf" in case}
    return dict(slot_over_free=cost["slot"] / cost["free"], python_slowdown=cost["slot_python"] / cost["slot"],
                cpp_extras_slowdown=cost["slot_cpp_extras"] / cost["slot"],
                station_over_slot=cost["station"] / cost["slot"])


def goals(result: Dict) -> List[Dict]:
    """Issue 10's benchmark goals, each with the measured ratio and met / not met (None: not measured here)."""
    ratios = result["ratios"]
    rows = []
    reference = next((a for a in result.get("against", []) if a["revision"].startswith(GOAL_REFERENCE_REVISION)),
                     None)
    slot = reference["slot_cost_ratio"] if reference else None
    rows.append(dict(goal=f"(b) slot at <= {GOAL_SLOT_COST_RATIO}x the cost of (b) at {GOAL_REFERENCE_REVISION}",
                     value=slot, met=None if slot is None else slot <= GOAL_SLOT_COST_RATIO,
                     how=f"--against {GOAL_REFERENCE_REVISION}" if slot is None else "same run"))
    station = ratios["station_over_slot"]
    rows.append(dict(goal=f"the station the experiments use at <= {GOAL_STATION_COST_RATIO}x the cost of (b)",
                     value=station, met=station <= GOAL_STATION_COST_RATIO, how="same run"))
    rows.append(dict(goal="`cardswipe reproduce --trials 100 --workers 2` in <= 10 min", value=None, met=None,
                     how="scripts/bench_trial.py --conditions all"))
    rows.append(dict(goal="every physics check passes", value=None, met=None,
                     how="the tests: pytest tests/test_card.py tests/test_station.py tests/test_detection_physics.py"))
    return rows


def print_table(result: Dict) -> None:
    m = result["machine"]
    print(f"\nmachine: {m['cpu']} ({m['cpu_details']}{', virtual machine' if m['virtual_machine'] else ''}), "
          f"{m['cores']} cores, {m['platform']}, Drake {m['drake']}, load average {m['load_average']}")
    print(f"trajectory: slot-swipe, {result['sim_time_s']:.3f} s simulated, {result['repeats']} repeats, round-robin")
    print("RTF = simulated s / CPU s of the simulating thread (one core); wall RTF = simulated s / wall s\n")
    print("| case | best RTF | median RTF | us/step | median wall RTF | cost vs slot |")
    print("|---|---|---|---|---|---|")
    slot = result["cases"]["slot"]["median_rtf"]
    for name, case in result["cases"].items():
        print(f"| {name} | {case['best_rtf']:.2f} | {case['median_rtf']:.2f} | {case['us_per_step']:.0f} | "
              f"{case['median_wall_rtf']:.2f} | {slot / case['median_rtf']:.2f} |")
    for other in result.get("against", []):
        print(f"\nagainst {other['revision']} (its own scripts/bench_sim.py, same run): cost of this revision / "
              f"its cost per case:")
        for name, ratio in other["cost_ratios"].items():
            print(f"  {name:24s} {ratio:.2f}  ({other['us_per_step'][name]:.0f} us/step there)")
    r = result["ratios"]
    print(f"\nslot / free = {r['slot_over_free']:.2f};  slot_python costs {r['python_slowdown']:.2f}x slot (C++ sensing "
          f"+ loggers alone: {r['cpp_extras_slowdown']:.2f}x);  the station {r['station_over_slot']:.2f}x slot")
    print("\ngoals (issue 10):")
    for goal in result["goals"]:
        verdict = "not measured" if goal["met"] is None else ("met" if goal["met"] else "NOT MET")
        value = "" if goal["value"] is None else f"{goal['value']:.2f}: "
        print(f"  {goal['goal']}: {value}{verdict} ({goal['how']})")
