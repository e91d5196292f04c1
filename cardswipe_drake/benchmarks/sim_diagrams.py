"""The diagrams bench_sim times (benchmarks/sim_benchmark.py): the station's physics with a chosen set of systems,
and the plant variants, each with one change to the default slot diagram.

Every diagram is built as station.build.build_station builds its parts: add_models (the robot, then the task's
object and target), the same collision filter and held-object joints, make_control_plant, the task's oracle and
damage monitor (Task.add_oracle, Task.add_damage_monitor), JointMoveSource, add_torque_sensing and the
ConstraintDetector, with only the systems a case asks for. What build_station cannot leave out (the Python
systems, the sensing) or change (the controller, the geometry's resolution hints, the board's collision) is why
this module composes the diagram itself.
"""

from __future__ import annotations

import contextlib
import dataclasses as dc
import time
import cProfile
from typing import Dict, Optional, Tuple

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.geometry import CollisionFilterDeclaration, GeometrySet
from pydrake.multibody.plant import AddMultibodyPlant
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (Demultiplexer, LogVectorOutput, MatrixGain, Saturation,
                                        TrajectorySource)

import cardswipe_drake.world.card as card_module
import cardswipe_drake.world.workcell as workcell_module
from cardswipe_drake.detection.background_model import BackgroundModel
from cardswipe_drake.detection.detector import ConstraintDetector
from cardswipe_drake.runs.simulation import SimulationDiverged
from cardswipe_drake.scenario import Scenario, apply_override, with_station
from cardswipe_drake.station.build import (add_models, build_station, exclude_robot_object_collisions,
                                           hold_object_joints, make_control_plant)
from cardswipe_drake.station.controller import add_wam_controller
from cardswipe_drake.station.monitors import ContactMonitor
from cardswipe_drake.station.motion import JointMoveSource
from cardswipe_drake.station.sensing import add_torque_sensing
from cardswipe_drake.tasks import get_task
from cardswipe_drake.tasks.base import DamageHandles, OracleHandles, StationParts
from cardswipe_drake.world.robot import set_joint_damping


@dc.dataclass(frozen=True)
class Variant:
    """One change to the default slot diagram. `overrides`: scenario --set strings; the other fields change
    what cannot be set from the scenario (geometry is patched at build time, no module is edited)."""

    name: str
    overrides: Tuple[str, ...] = ()
    board_collision: bool = True
    robot_collision: bool = True  # False: the arm's and hand's geometry filtered against the whole world
    card_resolution_hint: Optional[float] = None  # m; world/card.py uses 1.0
    reader_resolution_hint: Optional[float] = None  # m; world/workcell.py uses 1.0
    controller: str = "station"  # station.controller's; or "idc_euler" / "idc_rk3": the InverseDynamicsController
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
    Variant("no arm/hand collision", robot_collision=False,
            note="the arm's and hand's geometry filtered against everything: they never touch the reader here"),
    Variant("controller IDC + Euler (before)", controller="idc_euler",
            note="the InverseDynamicsController: its unused integral is continuous state (main before this)"),
    Variant("controller IDC + RK3 (Simulator default)", controller="idc_rk3"),
    Variant("approximation=lagged", ("discrete_contact_approximation=lagged",)),
    Variant("approximation=similar", ("discrete_contact_approximation=similar",)),
    Variant("point contact", ("contact_model=point",), note="not hydroelastic"),
    Variant("combined: unsampled ports + no board", ("plant.use_sampled_output_ports=false",),
            board_collision=False, note="with the station's discrete controller: the three physics-neutral changes"),
)
FREE_VARIANTS = ("default", "length_elements_per_side=0", "controller IDC + Euler (before)",
                 "controller IDC + RK3 (Simulator default)", "use_sampled_output_ports=false",
                 "combined: unsampled ports + no board")


# --------------------------------------------------------------------------------------------- building
@dc.dataclass
class BenchDiagram:
    diagram: object
    plant: object
    models: object  # the task's models (tasks.card_swipe.CardSwipeModels: .card, .workcell)
    wam: object
    scenario: Scenario
    variant: Variant
    control_plant: object  # InverseDynamics keeps only a C++ pointer to it: it must outlive the diagram
    move_source: Optional[JointMoveSource] = None
    loggers: Dict[str, object] = dc.field(default_factory=dict)
    contact_monitor: Optional[ContactMonitor] = None
    damage: Optional[DamageHandles] = None
    oracle: Optional[OracleHandles] = None
    detector: Optional[ConstraintDetector] = None

    @property
    def has_continuous_state(self) -> bool:
        return self.variant.controller != "station"


def variant_scenario(base: Scenario, variant: Variant, free: bool) -> Scenario:
    scenario = base
    for override in variant.overrides + (("reader.present=false",) if free else ()):
        scenario = apply_override(scenario, override)
    return scenario


@contextlib.contextmanager
def geometry_patches(variant: Variant):
    """Builds the card and the workcell with the variant's resolution hints and board collision, by wrapping
    Drake's AddCompliantHydroelasticProperties and the workcell's box helper (as world/card.py and
    world/workcell.py call them) for the duration of the build: these are not scenario keys, and a benchmark
    variant should not add one."""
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


def _exclude_robot_from_world(plant, scene_graph, robot):
    robot_ids = [geometry for instance in (robot.wam, robot.hand) for body in plant.GetBodyIndices(instance)
                 for geometry in plant.GetCollisionGeometriesForBody(plant.get_body(body))]
    everything = scene_graph.model_inspector().GetAllGeometryIds()
    scene_graph.collision_filter_manager().Apply(
        CollisionFilterDeclaration().ExcludeBetween(GeometrySet(robot_ids), GeometrySet(everything)))


def _add_controller(builder, scenario: Scenario, control_plant, variant: Variant):
    """(estimated_state input, desired_state input, desired_acceleration input or None, torque output)."""
    k = scenario.controller.computed_torque  # the IDC variants time the computed-torque law
    if variant.controller in ("idc_euler", "idc_rk3"):
        idc = builder.AddNamedSystem("wam_controller", InverseDynamicsController(
            control_plant, kp=np.array(k.kp), ki=np.array(k.ki), kd=np.array(k.kd), has_reference_acceleration=True))
        return (idc.get_input_port_estimated_state(), idc.get_input_port_desired_state(),
                idc.get_input_port_desired_acceleration(), idc.get_output_port_control())
    controller = add_wam_controller(builder, control_plant, scenario.controller, scenario.time_step)
    return controller.estimated_state, controller.desired_state, controller.desired_acceleration, controller.torque


PYTHON_SYSTEMS = ("move_source", "contact_monitor", "damage_monitor", "reader", "detector")


def build_bench_diagram(scenario: Scenario, plan, variant: Variant = DEFAULT, free: bool = False,
                        cpp_extras: bool = False, python: Tuple[str, ...] = (), monitors: bool = False,
                        background: Optional[BackgroundModel] = None, log_torque: bool = False) -> BenchDiagram:
    """The station's physics with a chosen set of systems (see the module docstring). `python`: which of
    PYTHON_SYSTEMS to add, wired as build_station wires them (the detector needs `background`; it adds the
    torque sensing it watches). `monitors`: the contact and damage monitors, for the physics checks."""
    unknown = set(python) - set(PYTHON_SYSTEMS)
    if unknown:
        raise ValueError(f"python: expected names from {PYTHON_SYSTEMS}, got {sorted(unknown)}")
    if "detector" in python and background is None:
        raise ValueError("python: the detector needs a background model")
    scenario = variant_scenario(scenario, variant, free)
    task = get_task(scenario.task)
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(scenario.plant, builder)
    with geometry_patches(variant):
        robot, models = add_models(plant, scenario)
    set_joint_damping(plant, robot.wam, scenario.robot.joint_damping)
    plant.Finalize()
    exclude_robot_object_collisions(plant, scene_graph, robot, models.object)
    if not variant.robot_collision:
        _exclude_robot_from_world(plant, scene_graph, robot)
    hold_object_joints(builder, plant, models.object)
    parts = StationParts(plant=plant, scene_graph=scene_graph, scenario=scenario, wam=robot.wam, hand=robot.hand,
                         models=models)

    control_plant = get_task(scenario.task).make_control_plant(scenario) or make_control_plant(scenario)
    estimated_in, desired_in, accel_in, torque_out = _add_controller(builder, scenario, control_plant, variant)
    limits = np.array([plant.get_joint_actuator(i).effort_limit() for i in plant.GetJointActuatorIndices(robot.wam)])
    motors = builder.AddNamedSystem("wam_torque_limits", Saturation(-limits, limits))
    builder.Connect(torque_out, motors.get_input_port())
    commanded = motors.get_output_port()
    builder.Connect(commanded, plant.get_actuation_input_port(robot.wam))
    wam_state = plant.get_state_output_port(robot.wam)
    builder.Connect(wam_state, estimated_in)

    bench = BenchDiagram(None, plant, models, robot.wam, scenario, variant, control_plant)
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
    if accel_in is not None:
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
        bench.damage = task.add_damage_monitor(builder, parts)
    if "reader" in python:
        bench.oracle = task.add_oracle(builder, parts)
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


def station_bench(scenario: Scenario, background: BackgroundModel) -> BenchDiagram:
    """The real build_station as runs.trials.PhysicsTrialRunner builds it (the detector on, no contact monitor),
    but without the 50 Hz sequencer (it needs a planner), wrapped so that timed_run starts it like
    make_simulator."""
    station = build_station(with_station(scenario, contact_monitor=False), detector=background)
    return BenchDiagram(station.diagram, station.plant, station.models, station.wam, station.scenario, DEFAULT,
                        station.control_plant, move_source=station.move_source, oracle=station.oracle,
                        detector=station.detector, damage=station.damage)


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
        raise SimulationDiverged(f"{bench.variant.name}: the state became non-finite")
    return wall, cpu, simulator
