"""The WAM's proprioception: the torque it reports, the torque its model expects, and their difference.

A real WAM has no joint torque sensors: the torque it reports is the torque its controller commands. So
`measured_torque` = the InverseDynamicsController's output plus Gaussian sensor noise. `expected_torque` is
Drake's InverseDynamics of the control model for the measured state and the PLANNED acceleration, i.e. the
torque free-space motion along the plan needs; `external_torque_estimate` = measured - expected. All of it is
built from Drake's C++ primitives, so it costs no Python time inside the 2 ms loop.
"""

import dataclasses as dc

from pydrake.common import RandomDistribution
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import DiagramBuilder, OutputPort
from pydrake.systems.primitives import Adder, Gain, RandomSource, ZeroOrderHold


# The detector's signals by name (scenario detector.signal, BackgroundModel.signal) -> the station's port and log.
SIGNAL_PORTS = {"measured": "measured_torque", "residual": "external_torque_estimate"}


@dc.dataclass(frozen=True)
class TorqueSignals:
    measured: OutputPort
    expected: OutputPort
    external: OutputPort


def add_torque_sensing(builder: DiagramBuilder, control_plant, commanded_torque: OutputPort,
                       estimated_state: OutputPort, planned_acceleration: OutputPort, noise_std: float,
                       period: float) -> TorqueSignals:
    n = control_plant.num_actuators()
    measured = commanded_torque
    if noise_std > 0:
        noise = builder.AddNamedSystem("torque_noise", RandomSource(RandomDistribution.kGaussian, n, period))
        scale = builder.AddNamedSystem("torque_noise_std", Gain(noise_std, n))
        add = builder.AddNamedSystem("commanded_plus_noise", Adder(2, n))
        builder.Connect(noise.get_output_port(0), scale.get_input_port())
        builder.Connect(commanded_torque, add.get_input_port(0))
        builder.Connect(scale.get_output_port(), add.get_input_port(1))
        measured = add.get_output_port()
    model = builder.AddNamedSystem("inverse_dynamics", InverseDynamics(control_plant))
    builder.Connect(estimated_state, model.get_input_port_estimated_state())
    builder.Connect(planned_acceleration, model.get_input_port_desired_acceleration())
    # The WAM reports one torque sample per 2 ms heartbeat: hold each signal, so that the detector (which reads
    # during its update) and the loggers (which read when they publish) see the very same samples. The hold
    # samples half a period after the 2 ms events, when the plant and the move source have both stepped: at
    # the events themselves one of them has and the other has not, a torque nobody commands.
    measured = _sampled(builder, "measured_torque_500hz", measured, n, period)
    expected = _sampled(builder, "expected_torque", model.get_output_port(), n, period)
    negate = builder.AddNamedSystem("negate_expected", Gain(-1.0, n))
    residual = builder.AddNamedSystem("external_torque_estimate", Adder(2, n))
    builder.Connect(expected, negate.get_input_port())
    builder.Connect(measured, residual.get_input_port(0))
    builder.Connect(negate.get_output_port(), residual.get_input_port(1))
    return TorqueSignals(measured=measured, expected=expected, external=residual.get_output_port())


def _sampled(builder, name, port, n, period):
    hold = builder.AddNamedSystem(name, ZeroOrderHold(period, n, offset_sec=period / 2))
    builder.Connect(port, hold.get_input_port())
    return hold.get_output_port()
