"""The C++ box test (box_detector.BoxConstraintDetector) against the Python ConstraintDetector, sample by sample.

Both run in one diagram on the same torque stream (a piecewise-constant TrajectorySource at the detector's
period) with a move index that changes now and then; their latched outputs and detection times must agree at
every sample, including torques exactly on the cells' edges (round-half-to-even ties).
"""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (ConstantVectorSource, Demultiplexer, Integrator, LogVectorOutput,
                                        TrajectorySource)
from pydrake.trajectories import PiecewisePolynomial

from cardswipe_drake.box_detector import BoxConstraintDetector, for_model, is_box
from cardswipe_drake.detector import BackgroundModel, ConstraintDetector

PERIOD = 0.002


def _box_model(delta=1.0):
    """k = 2 on joints 1 and 2 (c = τ_1, τ_2 exactly), S = {-1, 0, 1} x {0, 1, 2}: a box."""
    components = np.zeros((2, 7))
    components[0, 0] = components[1, 1] = 1.0
    cells = [(i, j) for i in (-1, 0, 1) for j in (0, 1, 2)]
    return BackgroundModel(mean=np.zeros(7), components=components, cells=cells, delta=delta, signal="residual")


def _run_both(model, torques, moves):
    """(python constrained, C++ constrained, python first time, C++ first time) logged every sample."""
    n = len(torques)
    times = PERIOD * np.arange(n + 1)
    values = np.vstack([np.asarray(torques, float).T, np.asarray(moves, float)[None, :]])
    values = np.hstack([values, values[:, -1:]])
    source_trajectory = PiecewisePolynomial.ZeroOrderHold(times, values)
    builder = DiagramBuilder()
    source = builder.AddSystem(TrajectorySource(source_trajectory))
    split = builder.AddSystem(Demultiplexer([7, 1]))
    builder.Connect(source.get_output_port(), split.get_input_port())
    python = builder.AddSystem(ConstraintDetector(model, PERIOD))
    cpp = builder.AddSystem(BoxConstraintDetector(model, PERIOD))
    logs = []
    for detector in (python, cpp):
        builder.Connect(split.get_output_port(0), detector.GetInputPort("torque"))
        builder.Connect(split.get_output_port(1), detector.GetInputPort("move_index"))
        logs.append(LogVectorOutput(detector.GetOutputPort("constrained"), builder, PERIOD))
        logs.append(LogVectorOutput(detector.GetOutputPort("first_detection_time"), builder, PERIOD))
    # Continuous state beside it, as the station's InverseDynamicsController has: then Drake evaluates every
    # subsystem's time derivatives each step.
    integrator = builder.AddSystem(Integrator(1))
    builder.Connect(builder.AddSystem(ConstantVectorSource([1.0])).get_output_port(), integrator.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(PERIOD * n)
    context = simulator.get_context()
    return [log.FindLog(context).data().ravel() for log in logs]


def test_box_detector_matches_the_python_detector_sample_by_sample():
    rng = np.random.default_rng(4)
    n = 600
    torques = rng.normal(0.0, 0.8, (n, 7)) + np.array([0.0, 1.0, 0, 0, 0, 0, 0])
    # Edges and ties: δc exactly on +-0.5, 1.5, 2.5, -1.5 (round-half-to-even decides), and next to them.
    edges = [-1.5, -0.5, 0.5, 1.5, 2.5, -1.5000000000000002, 1.4999999999999998, 2.5000000000000004]
    for i, value in enumerate(edges * 6):
        torques[10 * i + 3, i % 2] = value
        torques[10 * i + 3, 1 - i % 2] = 1.0
    moves = np.repeat(np.arange(n // 10), 10)
    py_latch, py_first, cpp_latch, cpp_first = _run_both(_box_model(), torques, moves)
    assert 0.05 < py_latch.mean() < 0.95, "the stream must both fire and clear the latch"
    np.testing.assert_array_equal(cpp_latch, py_latch)
    np.testing.assert_array_equal(cpp_first, py_first)  # NaN until each move's first firing, in both


def test_with_a_scaled_model_of_seven_components():
    rng = np.random.default_rng(5)
    basis, _ = np.linalg.qr(rng.normal(size=(7, 7)))
    model = BackgroundModel(mean=rng.normal(0, 0.5, 7), components=basis.T, delta=0.75,
                            cells=[tuple([0] * 7)], signal="residual")
    torques = model.mean + rng.normal(0.0, 0.3, (400, 7))
    moves = np.repeat(np.arange(80), 5)
    py_latch, py_first, cpp_latch, cpp_first = _run_both(model, torques, moves)
    assert 0.05 < py_latch.mean() < 0.95
    np.testing.assert_array_equal(cpp_latch, py_latch)
    np.testing.assert_array_equal(cpp_first, py_first)


def test_only_a_box_gets_the_cpp_test():
    box = _box_model()
    assert is_box(box) and isinstance(for_model(box), BoxConstraintDetector)
    holed = BackgroundModel(mean=np.zeros(7), components=box.components, delta=1.0,
                            cells=[(0, 0), (1, 1)], signal="residual")
    assert not is_box(holed) and isinstance(for_model(holed), ConstraintDetector)
    assert isinstance(for_model(box, in_cpp=False), ConstraintDetector)
    with pytest.raises(ValueError, match="not a box"):
        BoxConstraintDetector(holed)
