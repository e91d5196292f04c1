"""JointMoveSource on its own: the detector's stop acts on phase moves and not on the sequencer's returns."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from cardswipe_drake.station.motion import JointMoveSource

N = 7
PERIOD = 0.002
DESTINATION = np.full(N, 0.3)


def _run(stoppable: float, stop: float):
    """A 0.2 s move from zero, commanded through move_command, with the stop input held at `stop`;
    returns (status after 0.3 s, desired q)."""
    builder = DiagramBuilder()
    source = builder.AddSystem(JointMoveSource(np.zeros(N), period=PERIOD))
    command = builder.AddSystem(ConstantVectorSource(np.concatenate([[1.0, 0.2, stoppable], DESTINATION])))
    measured = builder.AddSystem(ConstantVectorSource(np.zeros(2 * N)))  # the arm's state is not simulated
    stop_signal = builder.AddSystem(ConstantVectorSource([stop]))
    builder.Connect(command.get_output_port(), source.GetInputPort("move_command"))
    builder.Connect(measured.get_output_port(), source.GetInputPort("measured_state"))
    builder.Connect(stop_signal.get_output_port(), source.GetInputPort("stop"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.3)
    context = source.GetMyContextFromRoot(simulator.get_context())
    return source.GetStatus(context), source.GetOutputPort("desired_state").Eval(context)[:N]


def test_a_stoppable_move_holds_the_measured_position_when_the_stop_fires():
    status, q = _run(stoppable=1.0, stop=1.0)
    assert status["stopped"] and status["move_id"] == 1
    np.testing.assert_allclose(q, 0.0)  # the measured q it held


@pytest.mark.parametrize("stop", [0.0, 1.0])
def test_a_move_commanded_not_stoppable_ends_at_its_destination_whatever_the_stop_says(stop):
    status, q = _run(stoppable=0.0, stop=stop)
    assert status["done"] and not status["stopped"]
    np.testing.assert_allclose(q, DESTINATION)
