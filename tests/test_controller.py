"""station.controller: libbarrett's joint PID + gravity compensation (the default) against an independent gravity
and the PID law written out, on the real station; and the computed-torque kind, whose purely discrete PD +
InverseDynamics is the InverseDynamicsController's control law (ki = 0) to the last bit."""

from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import DiagramBuilder

from cardswipe_drake.runs.simulation import make_simulator
from cardswipe_drake.scenario import ControllerConfig, load_scenario, scenario_from_yaml
from cardswipe_drake.station.build import build_station
from cardswipe_drake.tasks.card_swipe import make_card_control_plant
from cardswipe_drake.station.controller import add_computed_torque, add_wam_controller
from cardswipe_drake.world.poses import card_edge_in_reader
from cardswipe_drake.world.robot import CARD_GRIP_FRAME, WAM_HOME

COMPUTED_TORQUE = Path(__file__).resolve().parents[1] / "scenarios" / "computed-torque.yaml"
BARRETT_PID = Path(__file__).resolve().parents[1] / "scenarios" / "barrett-pid.yaml"
STEP = 0.002
# wam7w.conf joint_position_control, typed here from the file (not read from scenario.py).
BARRETT_KP = np.array([900, 2500, 600, 500, 50, 50, 8], dtype=float)
BARRETT_KI = np.array([2.5, 5, 2, 0.5, 0.5, 0.5, 0.1])
BARRETT_KD = np.array([10, 20, 5, 2, 0.5, 0.5, 0.05])
BARRETT_LIMIT = np.array([25, 20, 15, 15, 5, 5, 5], dtype=float)


def _torque(system_ports, diagram, x, x_d, vd):
    context = diagram.CreateDefaultContext()
    estimated, desired, acceleration = system_ports
    estimated.FixValue(context, x)
    desired.FixValue(context, x_d)
    acceleration.FixValue(context, vd)
    return diagram.GetOutputPort("torque").Eval(context)


def _diagram(gains, reference: bool):
    plant = make_card_control_plant(load_scenario())
    builder = DiagramBuilder()
    if reference:
        idc = builder.AddSystem(InverseDynamicsController(plant, kp=np.array(gains.kp), ki=np.array(gains.ki),
                                                          kd=np.array(gains.kd), has_reference_acceleration=True))
        ports = (idc.get_input_port_estimated_state(), idc.get_input_port_desired_state(),
                 idc.get_input_port_desired_acceleration())
        builder.ExportOutput(idc.get_output_port_control(), "torque")
    else:
        controller = add_computed_torque(builder, plant, gains)
        assert not controller.has_integral
        ports = (controller.estimated_state, controller.desired_state, controller.desired_acceleration)
        builder.ExportOutput(controller.torque, "torque")
    names = [builder.ExportInput(port, name) for port, name in zip(ports, ("x", "x_d", "vd"))]
    diagram = builder.Build()
    diagram.control_plant = plant  # both controllers keep a reference to the plant: keep it alive as long
    return diagram, tuple(diagram.get_input_port(i) for i in names)


def test_the_computed_torque_scenario_commands_the_inverse_dynamics_controllers_torque_to_the_bit():
    scenario = load_scenario(COMPUTED_TORQUE)
    assert scenario.controller.kind == "computed_torque" and scenario.robot.joint_damping == [0.0] * 7
    gains = scenario.controller.computed_torque
    assert gains.kp == [2500.0] * 4 + [1e4] * 3 and gains.kd == [100.0] * 4 + [200.0] * 3  # the gains it had
    ours, ours_ports = _diagram(gains, reference=False)
    drake, drake_ports = _diagram(gains, reference=True)
    rng = np.random.default_rng(7)
    for _ in range(50):
        q, v = rng.uniform(-1.5, 1.5, 7), rng.uniform(-2.0, 2.0, 7)
        x, x_d = np.concatenate([q, v]), np.concatenate([q + rng.normal(0, 0.05, 7), v + rng.normal(0, 0.2, 7)])
        vd = rng.normal(0, 3.0, 7)
        expected = _torque(drake_ports, drake, x, x_d, vd)
        got = _torque(ours_ports, ours, x, x_d, vd)
        np.testing.assert_array_equal(got, expected)
        assert np.linalg.norm(expected) > 1.0  # a real torque, not two zeros agreeing


def test_the_pid_station_is_purely_discrete_and_a_nonzero_computed_torque_ki_keeps_the_integral():
    scenario = load_scenario(BARRETT_PID)
    assert scenario.controller.kind == "barrett_pid"
    station = build_station(scenario)
    assert station.diagram.CreateDefaultContext().num_continuous_states() == 0
    with_integral = load_scenario(COMPUTED_TORQUE, overrides=["controller.computed_torque.ki=[1, 1, 1, 1, 1, 1, 1]"])
    context = build_station(with_integral).diagram.CreateDefaultContext()
    assert context.num_continuous_states() == 7


class _Pid:
    """The Barrett controller alone on the control plant: fixed inputs, its discrete state settable."""

    def __init__(self, config: ControllerConfig = None):
        self.plant = make_card_control_plant(load_scenario())
        builder = DiagramBuilder()
        controller = add_wam_controller(builder, self.plant, config or load_scenario(BARRETT_PID).controller, STEP)
        assert controller.desired_acceleration is None  # libbarrett has no feed-forward
        builder.ExportInput(controller.estimated_state, "x")
        builder.ExportInput(controller.desired_state, "x_d")
        builder.ExportOutput(controller.torque, "torque")
        self.diagram = builder.Build()
        self.pid = self.diagram.GetSubsystemByName("wam_controller_pid")

    def context(self, q, q_d, v=None, e_prev=None, integral=None):
        context = self.diagram.CreateDefaultContext()
        v = np.zeros(7) if v is None else v
        self.diagram.get_input_port(0).FixValue(context, np.concatenate([q, v]))
        self.diagram.get_input_port(1).FixValue(context, np.concatenate([q_d, np.zeros(7)]))
        state = np.concatenate([np.zeros(7) if e_prev is None else e_prev,
                                np.zeros(7) if integral is None else integral])
        self.pid.GetMyMutableContextFromRoot(context).SetDiscreteState(state)
        return context

    def torque(self, context):
        return self.diagram.GetOutputPort("torque").Eval(context)

    def gravity_hold(self, q):
        """-tau_g(q): the torque that holds the arm against gravity, from MultibodyPlant directly."""
        context = self.plant.CreateDefaultContext()
        self.plant.SetPositions(context, q)
        return -self.plant.CalcGravityGeneralizedForces(context)


def test_a_steady_error_on_one_joint_commands_kp_times_it_plus_gravity_compensation():
    pid, q = _Pid(), np.array([0.3, 0.5, -0.2, 1.8, 0.4, -0.7, 1.2])
    hold = pid.gravity_hold(q)
    assert np.abs(hold).max() > 5.0  # gravity is really there (J2 carries the arm)
    np.testing.assert_allclose(pid.torque(pid.context(q, q)), hold, rtol=0, atol=1e-9)
    for i in range(7):
        e = np.zeros(7)
        e[i] = 0.5 * BARRETT_LIMIT[i] / BARRETT_KP[i]  # half the clamp: unsaturated
        # A steady error: the previous error equals the current one, so the difference term is zero.
        got = pid.torque(pid.context(q, q + e, e_prev=e))
        expected = hold.copy()
        expected[i] += BARRETT_KP[i] * e[i]
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)


def test_the_derivative_is_the_error_difference_and_the_integral_adds_ki_dt_times_the_previous_error():
    pid, q = _Pid(), np.array(WAM_HOME)
    hold = pid.gravity_hold(q)
    e, e_prev = np.full(7, 1e-3), np.full(7, 0.4e-3)
    integral = np.array([1.0, -2.0, 0.5, 0.3, -0.1, 0.2, 0.05])
    # The measured velocity does not enter: libbarrett differentiates the position error.
    context = pid.context(q, q + e, v=np.full(7, 3.0), e_prev=e_prev, integral=integral)
    expected = np.clip(BARRETT_KP * e + integral + BARRETT_KD * (e - e_prev) / STEP, -BARRETT_LIMIT, BARRETT_LIMIT)
    np.testing.assert_allclose(pid.torque(context), expected + hold, rtol=0, atol=1e-9)
    # One 2 ms update: the state becomes [e, I + ki T_s e] (pid_controller-inl.h lines 156, 168).
    values = _pid_state_after_update(pid, context)
    np.testing.assert_allclose(values[:7], e, rtol=0, atol=1e-15)
    np.testing.assert_allclose(values[7:], integral + BARRETT_KI * STEP * e, rtol=0, atol=1e-12)


def _pid_state_after_update(pid, context):
    """The PID's discrete state after one periodic update of the whole diagram from `context`."""
    simulator = Simulator(pid.diagram, context)
    simulator.Initialize()
    simulator.AdvanceTo(STEP * 0.5)  # the t = 0 update has happened, the next has not
    return pid.pid.GetMyContextFromRoot(simulator.get_context()).get_discrete_state_vector().CopyToVector()


def test_the_pid_saturates_at_the_control_signal_limit_and_gravity_is_added_on_top():
    pid, q = _Pid(), np.array(WAM_HOME)
    hold = pid.gravity_hold(q)
    for sign in (1.0, -1.0):
        e = sign * 10.0 * BARRETT_LIMIT / BARRETT_KP  # ten times the clamp on every joint
        got = pid.torque(pid.context(q, q + e, e_prev=e))
        np.testing.assert_allclose(got, sign * BARRETT_LIMIT + hold, rtol=0, atol=1e-9)
    assert abs(hold[1]) > 10.0  # J2's gravity alone is more than half its 20 N m clamp: it is added after


def _grip_position(station, context):
    plant = station.plant
    return plant.GetFrameByName(CARD_GRIP_FRAME, station.hand).CalcPoseInWorld(
        station.plant_context(context)).translation()


def test_the_station_holds_the_card_still_at_wam_home_for_a_second():
    # Gravity compensation is the control plant's, whose rigid card has the flexible card's mass: at rest the
    # PID sees no error and nothing moves. 0.1 mm allows the flexible card's hinges settling under gravity.
    station = build_station(load_scenario(BARRETT_PID, overrides=["reader.present=false"]))
    simulator = make_simulator(station, WAM_HOME)
    start = _grip_position(station, simulator.get_context())
    drift = 0.0
    for t in np.arange(0.1, 1.0001, 0.1):
        simulator.AdvanceTo(t)
        drift = max(drift, np.linalg.norm(_grip_position(station, simulator.get_context()) - start))
    assert drift < 1e-4, f"the card's grip frame drifted {drift * 1e3:.3f} mm"


def test_the_pid_tracks_a_scripted_joint_move_within_its_stiffness_bound():
    """A 0.7 s minimum-jerk move of every joint by 0.1 rad from WAM_HOME, in mid-air. The bound: the PID's error is
    about the torque the move needs over its stiffness, I_i a_i / kp_i; the wrist (kp 8-50 N m/rad, hand inertia
    ~0.01 kg m^2 about J5/J6, peak min-jerk acceleration 5.77 * 0.1 / 0.7^2 = 1.18 rad/s^2) lags by ~1e-3-1e-2
    rad, measured 1.0e-2 at J6 (studies/fidelity/controller_stiffness.py's 0.7 s start move lags 5e-3). 0.02 rad is that
    with a margin; a wrong sign or a broken derivative diverges. After the move the arm does NOT settle to zero
    under the default plant (use_sampled_output_ports = true): a ~2e-3 rad oscillation of J1/J3/J5 persists for
    seconds (docs/controller.md); with sampled ports off it decays to 0 by 3 s. So the test asks only that the
    error after the move stays below 5e-3 rad and below the error during it (nothing grows)."""
    scenario = load_scenario(BARRETT_PID, overrides=["reader.present=false"])
    station = build_station(scenario)
    simulator = make_simulator(station, WAM_HOME)
    context = simulator.get_mutable_context()
    destination = np.array(WAM_HOME) + 0.1
    station.move_source.SetMove(station.move_source.GetMyMutableContextFromRoot(context), destination, 0.7)
    simulator.AdvanceTo(1.5)
    logs = station.logs(context)
    time, q, q_d = logs["time"], logs["wam_state"][:, :7], logs["desired_state"][:, :7]
    during = np.abs(q_d - q)[time <= 0.7].max(axis=0)
    after = np.abs(destination - q[time > 0.7]).max(axis=0)
    assert during.max() < 0.02, during
    assert during.max() > 1e-3  # it does lag: a PID, not a computed-torque law (which lags 1e-4)
    assert after.max() < min(5e-3, during.max()), (after, during)
    edge = [np.linalg.norm(card_edge_in_reader(station, a) - card_edge_in_reader(station, b))
            for a, b in zip(q[time <= 0.7], q_d[time <= 0.7])]
    assert max(edge) < 0.01  # m: the card edge within 1 cm of its plan through the whole move


def test_a_scenario_stored_before_the_pid_loads_as_it_ran():
    stored = ("controller:\n  kp: [2500.0, 2500.0, 2500.0, 2500.0, 10000.0, 10000.0, 10000.0]\n"
              "  kd: [100.0, 100.0, 100.0, 100.0, 200.0, 200.0, 200.0]\n  ki: [0, 0, 0, 0, 0, 0, 0]\n")
    scenario = scenario_from_yaml(stored)
    assert scenario.controller.kind == "computed_torque"
    assert scenario.controller.computed_torque.kp[4] == 1e4 and scenario.robot.joint_damping == [0.0] * 7


def test_the_default_plant_carries_the_motors_reflected_viscous_friction_and_the_control_plant_none():
    # j2mp and the motor friction (N m/rpm) of wam-parameters.md 4.3, computed here from the matrix.
    j2mp = np.zeros((7, 7))
    j2mp[0, 0], j2mp[3, 3], j2mp[6, 6] = -42.0, -18.0, -14.93
    j2mp[1:3, 1:3] = [[28.25, -16.8155], [-28.25, -16.8155]]
    j2mp[4:6, 4:6] = [[9.7, -9.7], [9.7, 9.7]]
    b_motor = np.array([7.549e-5] * 4 + [8.899e-6] * 2 + [1.259e-6]) * 60 / (2 * np.pi)
    b_joint = j2mp.T @ np.diag(b_motor) @ j2mp
    np.testing.assert_allclose(b_joint, np.diag(np.diag(b_joint)), atol=1e-15)  # the coupled pairs: diagonal
    station = build_station(load_scenario(overrides=["reader.present=false"]))
    plant, control = station.plant, station.control_plant
    damping = [plant.GetJointByName(f"wam_joint{i}", station.wam).default_damping() for i in range(1, 8)]
    np.testing.assert_allclose(damping, np.diag(b_joint), rtol=1e-3)
    assert all(control.GetJointByName(f"wam_joint{i}").default_damping() == 0.0 for i in range(1, 8))
    off = build_station(load_scenario(COMPUTED_TORQUE, overrides=["reader.present=false"]))
    assert all(off.plant.GetJointByName(f"wam_joint{i}", off.wam).default_damping() == 0.0 for i in range(1, 8))
