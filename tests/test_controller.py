"""station.controller: the purely discrete PD + InverseDynamics is the InverseDynamicsController's control law
(ki = 0) to the last bit, and makes the station purely discrete."""

import numpy as np
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import DiagramBuilder

from cardswipe_drake.scenario import ControllerConfig, load_scenario
from cardswipe_drake.station.build import build_station, make_control_plant
from cardswipe_drake.station.controller import add_wam_controller


def _torque(system_ports, diagram, x, x_d, vd):
    context = diagram.CreateDefaultContext()
    estimated, desired, acceleration = system_ports
    estimated.FixValue(context, x)
    desired.FixValue(context, x_d)
    acceleration.FixValue(context, vd)
    return diagram.GetOutputPort("torque").Eval(context)


def _diagram(gains, reference: bool):
    plant = make_control_plant(load_scenario())
    builder = DiagramBuilder()
    if reference:
        idc = builder.AddSystem(InverseDynamicsController(plant, kp=np.array(gains.kp), ki=np.array(gains.ki),
                                                          kd=np.array(gains.kd), has_reference_acceleration=True))
        ports = (idc.get_input_port_estimated_state(), idc.get_input_port_desired_state(),
                 idc.get_input_port_desired_acceleration())
        builder.ExportOutput(idc.get_output_port_control(), "torque")
    else:
        controller = add_wam_controller(builder, plant, gains)
        assert not controller.has_integral
        ports = (controller.estimated_state, controller.desired_state, controller.desired_acceleration)
        builder.ExportOutput(controller.torque, "torque")
    names = [builder.ExportInput(port, name) for port, name in zip(ports, ("x", "x_d", "vd"))]
    diagram = builder.Build()
    diagram.control_plant = plant  # both controllers keep a reference to the plant: keep it alive as long
    return diagram, tuple(diagram.get_input_port(i) for i in names)


def test_the_discrete_controller_commands_the_inverse_dynamics_controllers_torque_to_the_bit():
    gains = ControllerConfig()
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


def test_the_default_station_is_purely_discrete_and_a_nonzero_ki_keeps_the_integral():
    scenario = load_scenario()
    station = build_station(scenario)
    assert station.diagram.CreateDefaultContext().num_continuous_states() == 0
    with_integral = load_scenario(overrides=["controller.ki=[1, 1, 1, 1, 1, 1, 1]"])
    context = build_station(with_integral).diagram.CreateDefaultContext()
    assert context.num_continuous_states() == 7
