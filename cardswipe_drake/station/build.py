"""build_station: the whole simulated setup of the paper as one Drake Diagram.

Built in Drake's order: plant and scene graph, models, finalize, controller, sensing, the paper's systems,
visualisation, build. The returned Station keeps handles to everything a script or test needs.

Exported ports of the diagram:
  inputs:  move_command (10: [move_id, duration s, stoppable, q (7)])   -- see motion.JointMoveSource
  outputs: measured_torque (7, N m)        -- what the WAM reports: commanded torque + sensor noise
           expected_torque (7, N m)        -- InverseDynamics(measured state, planned acceleration)
           external_torque_estimate (7)    -- measured - expected
           wam_state (14: q rad, v rad/s), desired_state (14), move_status (4),
           contact_stats (5; with the contact monitor, the default), damage (7), body_poses (abstract),
           contact_results (abstract), success (1), reason (abstract str)  -- with the task's oracle
           the task's own (Task.oracle_exports; the card's read (1), message, reader_status; Task.damage_export)
           constrained (1)                                                   -- with a detector
"""

import dataclasses as dc
from typing import Dict, Optional

import numpy as np
from pydrake.geometry import (CollisionFilterDeclaration, GeometrySet, Meshcat, MeshcatVisualizer,
                              MeshcatVisualizerParams, Role, SceneGraph)
from pydrake.multibody.meshcat import ContactVisualizer, ContactVisualizerParams
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, MatrixGain, Saturation, VectorLogSink

from cardswipe_drake.detection.background_model import BackgroundModel
from cardswipe_drake.detection.detector import ConstraintDetector
from cardswipe_drake.scenario import Scenario, ScenarioError
from cardswipe_drake.sequencing.sequencer import KnnSequencer
from cardswipe_drake.station.controller import add_wam_controller
from cardswipe_drake.station.monitors import ContactMonitor
from cardswipe_drake.station.motion import JointMoveSource
from cardswipe_drake.station.sensing import SIGNAL_PORTS, add_torque_sensing
from cardswipe_drake.tasks import get_task
from cardswipe_drake.tasks.base import DamageHandles, OracleHandles, StationParts, Task, TaskModels
from cardswipe_drake.world.robot import WAM_HOME, add_wam_and_hand, make_arm_model, set_joint_damping


@dc.dataclass
class Station:
    """The built station: the diagram, its plants, the task's models and a typed handle on every system in it
    (None where the scenario's `station` section, or the absence of a detector, left it out)."""

    diagram: Diagram
    plant: MultibodyPlant
    scene_graph: SceneGraph
    control_plant: MultibodyPlant
    # The expected torque's model (sensing.expected_model_friction): the control plant, or its copy with the
    # arm's joint friction. Held here because the diagram's InverseDynamics refers to it without owning it.
    expected_model: MultibodyPlant
    scenario: Scenario
    task: Task
    models: TaskModels
    wam: ModelInstanceIndex
    hand: ModelInstanceIndex
    move_source: JointMoveSource
    damage: DamageHandles
    loggers: Dict[str, VectorLogSink]  # signal name -> its 500 Hz log (LOGGED_SIGNALS, contact_stats)
    oracle: Optional[OracleHandles] = None
    detector: Optional[ConstraintDetector] = None
    contact_monitor: Optional[ContactMonitor] = None
    sequencer: Optional[KnnSequencer] = None
    inspector: Optional[object] = None  # the task's (Task.add_inspector; the card's station.inspection.TrialInspector)
    meshcat: Optional[Meshcat] = None

    def __getattr__(self, name):
        # The task's own handles (e.g. the card task's `card` and `workcell`) read through, as StationParts'.
        if name == "models":
            raise AttributeError(name)
        return getattr(self.models, name)

    def plant_context(self, root_context):
        return self.plant.GetMyContextFromRoot(root_context)

    def logs(self, root_context) -> Dict[str, np.ndarray]:
        """The 500 Hz logs so far: "time" (n,) and each logged signal as (n, size)."""
        out = {}
        for name, logger in self.loggers.items():
            log = logger.FindLog(root_context)
            out.setdefault("time", log.sample_times().copy())
            out[name] = log.data().T.copy()
        return out


def add_models(plant: MultibodyPlant, scenario: Scenario, parser: Optional[Parser] = None):
    """The world's models in one place, for the station, the slider viewer and the benchmarks: the WAM and hand,
    then the task's object and target. Returns (RobotInstances, TaskModels); the plant is not finalized."""
    parser = Parser(plant) if parser is None else parser
    robot = add_wam_and_hand(plant, parser)
    return robot, get_task(scenario.task).add_models(plant, parser, scenario)


def build_station(scenario: Scenario, meshcat: Optional[Meshcat] = None, q_initial=None,
                  detector: Optional[BackgroundModel] = None) -> Station:
    """The paper's setup as a Diagram; the scenario's `station` section says which systems are in it.
    `detector`: an optional detection.detector.BackgroundModel; when given, a ConstraintDetector watches the
    signal the model was calibrated on (SIGNAL_PORTS) and stops moves it finds constrained. With a `meshcat`,
    the contact forces (station.contact_visualization) and the task's inspector (station.inspection; the card's
    is station.inspection.TrialInspector, framed from station.view) are drawn too; both only publish, so the
    physics is that of the same station without them."""
    config = scenario.station
    task = get_task(scenario.task)
    if config.sequencer and not config.oracle:
        raise ScenarioError("scenario field station.sequencer = true: expected station.oracle = true too (the "
                            "sequencer's only success signal)")
    builder = DiagramBuilder()

    # Plant and scene graph: the scenario's plant section (2 ms, the WAM's 500 Hz; SAP; hydroelastic with
    # point-contact fallback), Drake's MultibodyPlantConfig as in hardware_sim.
    plant, scene_graph = AddMultibodyPlant(scenario.plant, builder)

    # Models: the robot, then the task's object (welded in the grasp) and target.
    robot, models = add_models(plant, scenario)
    set_joint_damping(plant, robot.wam, scenario.robot.joint_damping)
    plant.Finalize()
    exclude_robot_object_collisions(plant, scene_graph, robot, models.object)
    task.exclude_collisions(plant, scene_graph, models)
    hold_object_joints(builder, plant, models.object)
    parts = StationParts(plant=plant, scene_graph=scene_graph, scenario=scenario, wam=robot.wam, hand=robot.hand,
                         models=models)

    # Controller (station.controller, scenario controller.kind): computed torque by default, or libbarrett's joint
    # PID + gravity compensation of the arm, hand and held object (scenarios/barrett-pid.yaml), on the task's model
    # of them (the card task's: the card as one rigid body). It has no joint damping: the controller does not know it.
    control_plant = task.make_control_plant(scenario) or make_control_plant(scenario)
    controller = add_wam_controller(builder, control_plant, scenario.controller, scenario.time_step)
    wam_state = plant.get_state_output_port(robot.wam)
    # The motors cannot exceed their peak torques (Drake does not clamp plain actuation itself).
    limits = np.array([plant.get_joint_actuator(i).effort_limit() for i in plant.GetJointActuatorIndices(robot.wam)])
    motors = builder.AddNamedSystem("wam_torque_limits", Saturation(-limits, limits))
    builder.Connect(controller.torque, motors.get_input_port())
    commanded = motors.get_output_port()
    builder.Connect(commanded, plant.get_actuation_input_port(robot.wam))
    builder.Connect(wam_state, controller.estimated_state)
    q0 = np.array(WAM_HOME if q_initial is None else q_initial, dtype=float)
    moves = builder.AddNamedSystem("move_source", JointMoveSource(q0, period=scenario.time_step))
    builder.Connect(wam_state, moves.GetInputPort("measured_state"))
    builder.Connect(moves.GetOutputPort("desired_state"), controller.desired_state)
    if controller.desired_acceleration is not None:
        builder.Connect(moves.GetOutputPort("desired_acceleration"), controller.desired_acceleration)

    # Sensing: the torque the WAM reports, the torque its model expects, their difference.
    # The expected torque's model is the controller's plus the arm's joint friction (sensing.expected_model_friction),
    # so that the residual is what the plan's free-space motion does not explain.
    expected_model = control_plant
    if scenario.sensing.expected_model_friction and any(scenario.robot.joint_damping):
        damping = scenario.robot.joint_damping
        expected_model = (task.make_control_plant(scenario, joint_damping=damping)
                          or make_control_plant(scenario, joint_damping=damping))
    torques = add_torque_sensing(builder, expected_model, commanded, wam_state,
                                 moves.GetOutputPort("desired_acceleration"), scenario.sensing.torque_noise_std,
                                 scenario.time_step)
    signals = {"measured_torque": torques.measured, "expected_torque": torques.expected,
               "external_torque_estimate": torques.external}

    # The paper's systems: the detector, the task's oracle and damage monitor, the sequencer.
    det = oracle = contacts = sequencer = inspector = None
    if detector is not None:
        det = builder.AddNamedSystem("constraint_detector", ConstraintDetector(detector, period=scenario.time_step))
        builder.Connect(signals[SIGNAL_PORTS[detector.signal]], det.GetInputPort("torque"))
        builder.Connect(det.GetOutputPort("constrained"), moves.GetInputPort("stop"))
        # The latch clears at every new move: the detector watches the move id (move_status[0]).
        move_id = builder.AddNamedSystem("move_id", MatrixGain(np.array([[1.0, 0.0, 0.0, 0.0]])))
        builder.Connect(moves.GetOutputPort("move_status"), move_id.get_input_port())
        builder.Connect(move_id.get_output_port(), det.GetInputPort("move_index"))
    if config.oracle:
        oracle = task.add_oracle(builder, parts)
    if config.contact_monitor:
        contacts = builder.AddNamedSystem("contact_monitor", ContactMonitor(scenario.time_step))
        builder.Connect(plant.get_contact_results_output_port(), contacts.GetInputPort("contact_results"))
    damage = task.add_damage_monitor(builder, parts)
    if config.sequencer:
        sequencer = builder.AddNamedSystem("knn_sequencer", KnnSequencer(
            task.move_durations(scenario), straight_phases=task.straight_phases(),
            straight_path=lambda q_from, q_to, duration: task.straight_path(parts, q_from, q_to, duration)))
        builder.Connect(moves.GetOutputPort("move_status"), sequencer.GetInputPort("move_status"))
        builder.Connect(wam_state, sequencer.GetInputPort("wam_state"))
        builder.Connect(oracle.successes if oracle.successes is not None else oracle.success,
                        sequencer.GetInputPort("successes"))
        builder.Connect(damage.damaged, sequencer.GetInputPort("damaged"))
        if det is not None:
            builder.Connect(det.GetOutputPort("constrained"), sequencer.GetInputPort("constrained"))
        builder.Connect(sequencer.GetOutputPort("move_command"), moves.GetInputPort("move_command"))
        builder.Connect(sequencer.GetOutputPort("path_command"), moves.GetInputPort("path_command"))

    # Logs at the WAM's 500 Hz (VectorLogSink is C++: almost free).
    logged = dict(signals, wam_state=wam_state, desired_state=moves.GetOutputPort("desired_state"),
                  # [move_id, progress, done, stopped]: where a trial's seconds go (benchmarks/time_budget.py).
                  move_status=moves.GetOutputPort("move_status"))
    if contacts is not None:
        logged["contact_stats"] = contacts.GetOutputPort("contact_stats")
    logged.update(task.logged_ports(parts, oracle, damage))
    loggers = {name: LogVectorOutput(port, builder, scenario.time_step) for name, port in logged.items()}

    # Visualisation.
    if meshcat is not None:
        MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat,
                                       MeshcatVisualizerParams(role=Role.kIllustration, prefix="visual"))
        if config.contact_visualization:
            ContactVisualizer.AddToBuilder(builder, plant, meshcat,
                                           ContactVisualizerParams(newtons_per_meter=200.0, prefix="contact"))
        if config.inspection:  # the task's own drawing of a trial, if it has one
            inspector = task.add_inspector(builder, parts, meshcat, dict(
                constrained=det.GetOutputPort("constrained") if det is not None else None,
                detection_time=det.GetOutputPort("first_detection_time") if det is not None else None,
                oracle_status=(oracle.system.GetOutputPort("status")
                               if oracle is not None and oracle.system.HasOutputPort("status") else None),
                move_command=sequencer.GetOutputPort("move_command") if sequencer is not None else None))

    # Exported ports, then build.
    if sequencer is None:
        builder.ExportInput(moves.GetInputPort("move_command"), "move_command")
    for name, port in signals.items():
        builder.ExportOutput(port, name)
    builder.ExportOutput(wam_state, "wam_state")
    builder.ExportOutput(moves.GetOutputPort("desired_state"), "desired_state")
    builder.ExportOutput(moves.GetOutputPort("move_status"), "move_status")
    if contacts is not None:
        builder.ExportOutput(contacts.GetOutputPort("contact_stats"), "contact_stats")
    if damage.system.HasOutputPort("damage"):
        # The monitor's detail (the card's bends, gap and penetrations; the key's twist, bends and plug torque).
        builder.ExportOutput(damage.system.GetOutputPort("damage"), task.damage_export)
    builder.ExportOutput(damage.damaged, "damaged")
    builder.ExportOutput(damage.damage_reason, "damage_reason")
    builder.ExportOutput(plant.get_body_poses_output_port(), "body_poses")
    builder.ExportOutput(plant.get_contact_results_output_port(), "contact_results")
    if oracle is not None:
        builder.ExportOutput(oracle.success, "success")
        builder.ExportOutput(oracle.reason, "reason")
        for port, name in task.oracle_exports.items():
            builder.ExportOutput(oracle.system.GetOutputPort(port), name)
    if det is not None:
        builder.ExportOutput(det.GetOutputPort("constrained"), "constrained")
    diagram = builder.Build()
    diagram.set_name("cardswipe_station")
    return Station(diagram=diagram, plant=plant, scene_graph=scene_graph, control_plant=control_plant,
                   expected_model=expected_model, scenario=scenario, task=task, models=models, wam=robot.wam, hand=robot.hand, move_source=moves,
                   damage=damage, loggers=loggers, oracle=oracle, detector=det, contact_monitor=contacts,
                   sequencer=sequencer, inspector=inspector, meshcat=meshcat)


def make_control_plant(scenario: Scenario, joint_damping=None) -> MultibodyPlant:
    """The controller's model when the task has none of its own (Task.make_control_plant): the arm and hand.
    `joint_damping` (N m s/rad, J1..J7; None: none, the controller's own model): the joints' viscous friction, for
    the expected-torque model of sensing (scenario sensing.expected_model_friction)."""
    return make_arm_model(joint_damping)


def exclude_robot_object_collisions(plant, scene_graph, robot, object_instance):
    """The arm, hand and held object never collide with each other: the object is welded in the grasp, and self
    collision of the arm is outside this study."""
    ids = []
    for instance in (robot.wam, robot.hand, object_instance):
        for body_index in plant.GetBodyIndices(instance):
            ids.extend(plant.GetCollisionGeometriesForBody(plant.get_body(body_index)))
    geometry_set = GeometrySet(ids)
    scene_graph.collision_filter_manager().Apply(CollisionFilterDeclaration().ExcludeWithin(geometry_set))


def hold_object_joints(builder, plant, object_instance):
    """The held object's actuated joints (the card's hinges, PD-controlled springs) hold its unstressed shape:
    set point zero angle, zero rate, and no feed-forward actuation."""
    n = plant.num_actuated_dofs(object_instance)
    if n == 0:  # a rigid object (the key): nothing to hold
        return
    flat = builder.AddNamedSystem("card_flat_shape", ConstantVectorSource(np.zeros(2 * n)))
    builder.Connect(flat.get_output_port(), plant.get_desired_state_input_port(object_instance))
    zero = builder.AddNamedSystem("card_no_actuation", ConstantVectorSource(np.zeros(n)))
    builder.Connect(zero.get_output_port(), plant.get_actuation_input_port(object_instance))
