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
           contact_results (abstract),
           read (1), message (abstract str), reader_status (abstract)   -- with the reader oracle
           constrained (1)                                               -- with a detector
"""

import dataclasses as dc
from typing import Dict, Optional

import numpy as np
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, Role, SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.meshcat import ContactVisualizer, ContactVisualizerParams
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex, SpatialInertia, UnitInertia
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, MatrixGain, Saturation

from .box_detector import for_model as detector_for_model
from .card import CardModel, X_GripCard, add_card, card_mass
from .inspection import TrialInspector
from .monitors import ContactMonitor, DamageMonitor
from .monitors_batch import BatchedDamageMonitor
from .motion import JointMoveSource
from .reader import CardReaderOracle, ReaderSpec, StripeSpec
from .reader_batch import add_batched_reader_oracle, add_sample_window
from .robot import WAM_HOME, add_wam_and_hand
from .scenario import Scenario
from .sensing import add_torque_sensing
from .sequencer import SEQUENCER_PERIOD, KnnSequencer
from .workcell import Workcell, add_workcell


# The experimenter watching the card needs no 500 Hz: 100 Hz is far faster than a person, and keeps the
# monitor's geometry off the critical 2 ms path.
DAMAGE_PERIOD = 0.01


@dc.dataclass
class Station:
    diagram: Diagram
    plant: MultibodyPlant
    scene_graph: SceneGraph
    control_plant: MultibodyPlant
    scenario: Scenario
    wam: ModelInstanceIndex
    hand: ModelInstanceIndex
    card: CardModel
    workcell: Workcell
    systems: Dict[str, object]  # the Python systems by name: move_source, detector, reader, damage, ...
    meshcat: Optional[Meshcat] = None

    def plant_context(self, root_context):
        return self.plant.GetMyContextFromRoot(root_context)

    def logs(self, root_context) -> Dict[str, np.ndarray]:
        """The 500 Hz logs so far: "time" (n,) and each logged signal as (n, size)."""
        out = {}
        for name, logger in self.systems["loggers"].items():
            log = logger.FindLog(root_context)
            out.setdefault("time", log.sample_times().copy())
            out[name] = log.data().T.copy()
        return out


def build_station(scenario: Scenario, meshcat: Optional[Meshcat] = None, q_initial=None,
                  detector=None, detector_signal: Optional[str] = None, with_reader_oracle: bool = True,
                  with_sequencer: bool = False, contact_visualization: bool = True,
                  with_contact_monitor: bool = True, inspection: bool = True, view: str = "reader",
                  detector_in_cpp: bool = False, batched_reader: bool = False) -> Station:
    """The paper's setup as a Diagram. `detector`: an optional detector.BackgroundModel; when given, a
    ConstraintDetector watches `detector_signal` ("measured" or "residual"; default: the signal the model was
    calibrated on) and stops moves it finds constrained. `with_contact_monitor=False` leaves out the contact
    statistics (and their port and log), which only observers read: the experiment runner does, since the
    monitor's Python loop over the contact surfaces costs about an eighth of a step (scripts/bench_trial.py).
    With a `meshcat`, the contact forces (ContactVisualizer, `contact_visualization`) and an
    inspection.TrialInspector (`inspection`, framed on the reader from `view`: "reader" or "slot") are drawn
    too; both only publish, so the physics is that of the same station without them. `detector_in_cpp`: a model
    whose S is a box of cells runs as box_detector.BoxConstraintDetector (C++ symbolic evaluation; ports
    `constrained` and `first_detection_time` only). Off by default: measured, it costs what the Python
    ConstraintDetector costs (scripts/bench_sim.py, README Performance), whose extra outputs (pca_coordinates,
    cell, constrained_now) some tests read. `batched_reader` (opt-in; for a station with the sequencer, which
    reads the verdicts every 20 ms): the reader runs as reader_batch's BatchedReaderOracle and the damage check
    as monitors_batch's BatchedDamageMonitor, the same models on the same samples, stepped off the 2 ms loop
    when read and committed once per sequencer period. Measured, their C++ sample window costs about what
    they save; False keeps the 500 Hz CardReaderOracle and the 100 Hz DamageMonitor."""
    builder = DiagramBuilder()

    # Plant and scene graph: the scenario's plant section (2 ms, the WAM's 500 Hz; SAP; hydroelastic with fallback).
    plant, scene_graph = AddMultibodyPlant(scenario.plant, builder)

    # Models.
    parser = Parser(plant)
    robot = add_wam_and_hand(plant, parser)
    grip = plant.GetFrameByName("card_grip", robot.hand)
    card = add_card(plant, scenario.card, grip)
    workcell = add_workcell(plant, scenario.reader)
    plant.Finalize()
    _exclude_robot_card_collisions(plant, scene_graph, robot, card)
    _set_card_desired_state(builder, plant, card)

    # Controller: inverse dynamics of the arm, hand and (rigid) card, tracking the move source.
    control_plant = make_control_plant(scenario)
    k = scenario.controller
    controller = builder.AddNamedSystem("wam_controller", InverseDynamicsController(
        control_plant, kp=np.array(k.kp), ki=np.array(k.ki), kd=np.array(k.kd), has_reference_acceleration=True))
    wam_state = plant.get_state_output_port(robot.wam)
    # The motors cannot exceed their peak torques (Drake does not clamp plain actuation itself).
    limits = np.array([plant.get_joint_actuator(i).effort_limit() for i in plant.GetJointActuatorIndices(robot.wam)])
    motors = builder.AddNamedSystem("wam_torque_limits", Saturation(-limits, limits))
    builder.Connect(controller.get_output_port_control(), motors.get_input_port())
    commanded = motors.get_output_port()
    builder.Connect(commanded, plant.get_actuation_input_port(robot.wam))
    builder.Connect(wam_state, controller.get_input_port_estimated_state())
    q0 = np.array(WAM_HOME if q_initial is None else q_initial, dtype=float)
    moves = builder.AddNamedSystem("move_source", JointMoveSource(q0, period=scenario.time_step))
    builder.Connect(wam_state, moves.GetInputPort("measured_state"))
    builder.Connect(moves.GetOutputPort("desired_state"), controller.get_input_port_desired_state())
    builder.Connect(moves.GetOutputPort("desired_acceleration"), controller.get_input_port_desired_acceleration())

    # Sensing: the torque the WAM reports, the torque its model expects, their difference.
    torques = add_torque_sensing(builder, control_plant, commanded, wam_state,
                                 moves.GetOutputPort("desired_acceleration"), scenario.sensing.torque_noise_std,
                                 scenario.time_step)
    systems = {"move_source": moves}

    # The paper's systems.
    if detector is not None:
        signal = {"measured": torques.measured, "residual": torques.external}[detector_signal or detector.signal]
        det = builder.AddNamedSystem("constraint_detector", detector_for_model(detector, period=scenario.time_step,
                                                                               in_cpp=detector_in_cpp))
        builder.Connect(signal, det.GetInputPort("torque"))
        builder.Connect(det.GetOutputPort("constrained"), moves.GetInputPort("stop"))
        # The latch clears at every new move: the detector watches the move id (move_status[0]).
        move_id = builder.AddNamedSystem("move_id", MatrixGain(np.array([[1.0, 0.0, 0.0, 0.0]])))
        builder.Connect(moves.GetOutputPort("move_status"), move_id.get_input_port())
        builder.Connect(move_id.get_output_port(), det.GetInputPort("move_index"))
        systems["detector"] = det
    # Opt-in, off the 2 ms loop (reader_batch, monitors_batch): C++ holds keep the last samples of the plant's
    # positions; the reader and the damage monitor step through them when read, and commit once per sequencer tick.
    batched = batched_reader
    batch = int(round(SEQUENCER_PERIOD / scenario.time_step))
    lagged_poses = scenario.plant.use_sampled_output_ports
    window = add_sample_window(builder, plant, scenario.time_step, batch + 1) if batched else None
    if with_reader_oracle:
        stripe, reader_spec = StripeSpec(message=scenario.card.track_data), ReaderSpec.from_config(scenario.reader)
        if batched:
            oracle = add_batched_reader_oracle(builder, plant, stripe, reader_spec, workcell.X_WR, card.segments,
                                               window, batch=batch, poses_lag_one_step=lagged_poses)
        else:
            oracle = builder.AddNamedSystem("card_reader", CardReaderOracle(stripe, reader_spec, workcell.X_WR,
                                                                            card.segments))
            builder.Connect(plant.get_body_poses_output_port(), oracle.GetInputPort("body_poses"))
        systems["reader"] = oracle
    if with_contact_monitor:
        contacts = builder.AddNamedSystem("contact_monitor", ContactMonitor(scenario.time_step))
        builder.Connect(plant.get_contact_results_output_port(), contacts.GetInputPort("contact_results"))
        systems["contact_monitor"] = contacts
    check = DamageMonitor(card, scenario, workcell.X_WR, plant, DAMAGE_PERIOD)
    if batched:
        damage = builder.AddNamedSystem("damage_monitor", BatchedDamageMonitor(
            check, plant, card.instance, batch + 1, scenario.time_step, DAMAGE_PERIOD, SEQUENCER_PERIOD, lagged_poses))
        builder.Connect(window, damage.GetInputPort("samples"))
    else:
        damage = builder.AddNamedSystem("damage_monitor", check)
        builder.Connect(plant.get_state_output_port(card.instance), damage.GetInputPort("card_state"))
        builder.Connect(plant.get_body_poses_output_port(), damage.GetInputPort("body_poses"))
    systems["damage_monitor"] = damage
    if with_sequencer:
        if not with_reader_oracle:
            raise ValueError("build_station: the sequencer needs the reader oracle (its only success signal)")
        sequencer = builder.AddNamedSystem("knn_sequencer", KnnSequencer(scenario.sequencer.move_duration))
        builder.Connect(moves.GetOutputPort("move_status"), sequencer.GetInputPort("move_status"))
        builder.Connect(wam_state, sequencer.GetInputPort("wam_state"))
        builder.Connect(oracle.GetOutputPort("status"), sequencer.GetInputPort("reader_status"))
        builder.Connect(damage.GetOutputPort("damage"), sequencer.GetInputPort("damage"))
        if detector is not None:
            builder.Connect(det.GetOutputPort("constrained"), sequencer.GetInputPort("constrained"))
        builder.Connect(sequencer.GetOutputPort("move_command"), moves.GetInputPort("move_command"))
        builder.Connect(sequencer.GetOutputPort("path_command"), moves.GetInputPort("path_command"))
        systems["sequencer"] = sequencer

    # Logs at the WAM's 500 Hz (VectorLogSink is C++: almost free).
    logged = [("measured_torque", torques.measured), ("expected_torque", torques.expected),
              ("external_torque_estimate", torques.external), ("wam_state", wam_state),
              ("desired_state", moves.GetOutputPort("desired_state")),
              # [move_id, progress, done, stopped]: where a trial's seconds go (time_budget.py).
              ("move_status", moves.GetOutputPort("move_status"))]
    if with_contact_monitor:
        logged.append(("contact_stats", contacts.GetOutputPort("contact_stats")))
    systems["loggers"] = {name: LogVectorOutput(port, builder, scenario.time_step) for name, port in logged}

    # Visualisation.
    if meshcat is not None:
        MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat,
                                       MeshcatVisualizerParams(role=Role.kIllustration, prefix="visual"))
        if contact_visualization:
            ContactVisualizer.AddToBuilder(builder, plant, meshcat,
                                           ContactVisualizerParams(newtons_per_meter=200.0, prefix="contact"))
        if inspection:
            inspector = builder.AddNamedSystem("inspector", TrialInspector(
                meshcat, plant, card, scenario, workcell.X_WR, workcell.X_WH,
                StripeSpec(message=scenario.card.track_data), view=view))
            builder.Connect(plant.get_body_poses_output_port(), inspector.GetInputPort("body_poses"))
            if detector is not None:
                builder.Connect(det.GetOutputPort("constrained"), inspector.GetInputPort("constrained"))
                builder.Connect(det.GetOutputPort("first_detection_time"), inspector.GetInputPort("detection_time"))
            if with_reader_oracle:
                builder.Connect(oracle.GetOutputPort("status"), inspector.GetInputPort("reader_status"))
            if with_sequencer:
                builder.Connect(sequencer.GetOutputPort("move_command"), inspector.GetInputPort("move_command"))
            systems["inspector"] = inspector

    # Exported ports, then build.
    if not with_sequencer:
        builder.ExportInput(moves.GetInputPort("move_command"), "move_command")
    builder.ExportOutput(torques.measured, "measured_torque")
    builder.ExportOutput(torques.expected, "expected_torque")
    builder.ExportOutput(torques.external, "external_torque_estimate")
    builder.ExportOutput(wam_state, "wam_state")
    builder.ExportOutput(moves.GetOutputPort("desired_state"), "desired_state")
    builder.ExportOutput(moves.GetOutputPort("move_status"), "move_status")
    if with_contact_monitor:
        builder.ExportOutput(contacts.GetOutputPort("contact_stats"), "contact_stats")
    builder.ExportOutput(damage.GetOutputPort("damage"), "damage")
    builder.ExportOutput(plant.get_body_poses_output_port(), "body_poses")
    builder.ExportOutput(plant.get_contact_results_output_port(), "contact_results")
    if with_reader_oracle:
        builder.ExportOutput(oracle.GetOutputPort("read"), "read")
        builder.ExportOutput(oracle.GetOutputPort("message"), "message")
        builder.ExportOutput(oracle.GetOutputPort("status"), "reader_status")
    if detector is not None:
        builder.ExportOutput(det.GetOutputPort("constrained"), "constrained")
    diagram = builder.Build()
    diagram.set_name("cardswipe_station")
    station = Station(diagram=diagram, plant=plant, scene_graph=scene_graph, control_plant=control_plant,
                      scenario=scenario, wam=robot.wam, hand=robot.hand, card=card, workcell=workcell,
                      systems=systems, meshcat=meshcat)
    if with_sequencer:
        from .poses import straight_edge_path
        sequencer.SetStraightPath(lambda q_from, q_to, duration: straight_edge_path(station, q_from, q_to, duration))
    return station


def make_control_plant(scenario: Scenario) -> MultibodyPlant:
    """The controller's model: the arm and hand, with the card as one rigid body welded in the grasp (its
    4.7 g matters little, but a controller model should carry what the arm carries)."""
    plant = MultibodyPlant(time_step=0.0)
    robot = add_wam_and_hand(plant, Parser(plant))
    c = scenario.card
    X_GC = X_GripCard(c)
    card = plant.AddRigidBody("card_rigid", robot.hand, SpatialInertia(
        card_mass(c), [0.0, 0.0, c.height / 2], UnitInertia.SolidBox(c.length, c.thickness, c.height)
        .ShiftFromCenterOfMass([0.0, 0.0, -c.height / 2])))
    plant.WeldFrames(plant.GetFrameByName("card_grip", robot.hand), card.body_frame(), X_GC)
    plant.Finalize()
    return plant


def _exclude_robot_card_collisions(plant, scene_graph, robot, card):
    """The arm, hand and card never collide with each other: the card is welded in the grasp, and self
    collision of the arm is outside this study."""
    from pydrake.geometry import CollisionFilterDeclaration, GeometrySet
    ids = []
    inspector = scene_graph.model_inspector()
    for instance in (robot.wam, robot.hand, card.instance):
        for body_index in plant.GetBodyIndices(instance):
            ids.extend(plant.GetCollisionGeometriesForBody(plant.get_body(body_index)))
    geometry_set = GeometrySet(ids)
    scene_graph.collision_filter_manager().Apply(CollisionFilterDeclaration().ExcludeWithin(geometry_set))


def _set_card_desired_state(builder, plant, card: CardModel):
    """The hinges' PD set point is the flat card: zero angle, zero rate."""
    n = plant.num_actuated_dofs(card.instance)
    flat = builder.AddNamedSystem("card_flat_shape", ConstantVectorSource(np.zeros(2 * n)))
    builder.Connect(flat.get_output_port(), plant.get_desired_state_input_port(card.instance))
    zero = builder.AddNamedSystem("card_no_actuation", ConstantVectorSource(np.zeros(n)))
    builder.Connect(zero.get_output_port(), plant.get_actuation_input_port(card.instance))

