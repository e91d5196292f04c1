"""The constrained-movement test of paper §IV-B for a background model whose S is a box of cells, in C++.

detector.ConstraintDetector runs eq. 8-10 in Python at 500 Hz: each sample costs a Python call inside the
2 ms loop. When S is every cell of its bounding box (the residual signal's model usually is: its few cells
around the origin fill their box), "the cell round(δ c) is in S" is "every δ c_i rounds into [low_i, high_i]",
which a SymbolicVectorSystem evaluates in C++: the projection c = (τ - M)·P^T, the scaling by δ, the bounds
(with round-half-to-even's ties decided as detector.py decides them) and the latch with its reset at each new
move id. `BoxConstraintDetector` wraps it in a Diagram with the ports and the latch semantics of
ConstraintDetector (`torque`, `move_index`; `constrained`, `first_detection_time`), so the station can use
either. `for_model` picks it when S is a box and the general cell-set test otherwise.

Arithmetic: the symbolic sum may add the 7 terms of c_i in another order than detector.py's loop, so c can
differ in its last bit; the cell then differs only when δ c_i lies within an ulp of a cell edge (about 1e-16 of
the samples). tests/test_box_detector.py checks both on real torques, sample by sample.
Non-finite torque: the symbolic evaluation raises (Drake's symbolic refuses NaN), where ConstraintDetector
would flag it; a simulation with non-finite torque has diverged, which run_sequence reports anyway.
"""

import math

import numpy as np
from pydrake.symbolic import Expression, Variable, if_then_else, logical_and
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Demultiplexer, Multiplexer, SymbolicVectorSystem, ZeroOrderHold

from .detector import NUM_JOINTS, BackgroundModel, ConstraintDetector


def is_box(model: BackgroundModel) -> bool:
    """S holds every cell of its bounding box."""
    cells = model.cell_array()
    extent = cells.max(axis=0) - cells.min(axis=0) + 1
    return int(np.prod(extent.astype(float))) == len(model.cells)


def _rounds_at_least(value: Expression, low: int):
    """round-half-to-even(value) >= low: above low - 1/2, or exactly on it when low is even (the tie goes up)."""
    edge = low - 0.5
    return value >= edge if low % 2 == 0 else value > edge


def _rounds_at_most(value: Expression, high: int):
    """round-half-to-even(value) <= high: below high + 1/2, or exactly on it when high is even."""
    edge = high + 0.5
    return value <= edge if high % 2 == 0 else value < edge


class _NanBeforeFiring(LeafSystem):
    """[latched, time] -> the time, or NaN while the latch is clear (ConstraintDetector's first_detection_time).
    Evaluated only when someone reads it: no event, so no cost in the 2 ms loop."""

    def __init__(self):
        super().__init__()
        self._in = self.DeclareVectorInputPort("latch_and_time", 2)
        self.DeclareVectorOutputPort("first_detection_time", 1, self._Calc)

    def _Calc(self, context, output):
        latched, t = self._in.Eval(context)
        output.SetAtIndex(0, t if latched > 0.5 else math.nan)


class BoxConstraintDetector(Diagram):
    """ConstraintDetector's test and latch for a model whose S is a box, evaluated in C++ every `period` s.

    Input ports: torque (7), move_index (1; connect it: a change clears the latch).
    Output ports: constrained (1, latched), first_detection_time (1; NaN until the detector fires).
    State: [latched, time of the first constrained sample since the reset, the last move index] (a ZeroOrderHold).
    """

    def __init__(self, model: BackgroundModel, period: float = 0.002):
        super().__init__()
        if not isinstance(model, BackgroundModel):
            raise TypeError(f"BoxConstraintDetector: expected a BackgroundModel, got {type(model).__name__}")
        if not is_box(model):
            raise ValueError("BoxConstraintDetector: the model's S is not a box of cells; use ConstraintDetector")
        self._model = model
        t = Variable("t")
        tau = [Variable(f"tau_{j}") for j in range(NUM_JOINTS)]
        move = Variable("move_index")
        latched, first, last_move = Variable("latched"), Variable("first_time"), Variable("last_move")
        low, high = model.cell_array().min(axis=0), model.cell_array().max(axis=0)
        inside = None
        for row, lo, hi in zip(model.components.tolist(), low.tolist(), high.tolist()):
            c = Expression(0.0)
            for j, (m, p) in enumerate(zip(model.mean.tolist(), row)):
                c = c + (tau[j] - m) * p
            scaled = model.delta * c
            bounds = logical_and(_rounds_at_least(scaled, lo), _rounds_at_most(scaled, hi))
            inside = bounds if inside is None else logical_and(inside, bounds)
        now = if_then_else(inside, 0.0, 1.0)
        reset = if_then_else(move == last_move, 0.0, 1.0)
        # As ConstraintDetector: a constrained sample sets the latch (and its time) when the latch was clear or a
        # new move has just cleared it; a new move with an unconstrained sample clears it.
        sets = if_then_else(logical_and(now > 0.5, (reset + (1.0 - latched)) > 0.5), 1.0, 0.0)
        latched_next = if_then_else(sets > 0.5, 1.0, if_then_else(reset > 0.5, 0.0, latched))
        first_next = if_then_else(sets > 0.5, t, if_then_else(reset > 0.5, 0.0, first))
        # Drake 1.51's SymbolicVectorSystem refuses CalcTimeDerivatives when it is discrete or has no dynamics,
        # and a diagram with continuous state (the InverseDynamicsController's integral) calls it on every
        # subsystem. So the update is a continuous SymbolicVectorSystem with one constant dummy state (zero
        # derivative) whose output is x[n+1] = f(t, x[n], u[n]), and a ZeroOrderHold holds x (both C++).
        dummy = Variable("unused_constant")
        update = SymbolicVectorSystem(time=t, state=[dummy], input=tau + [move, latched, first, last_move],
                                      dynamics=[Expression(0.0)],
                                      output=[latched_next, first_next, Expression(move)])
        builder = DiagramBuilder()
        update = builder.AddNamedSystem("box_test", update)
        state = builder.AddNamedSystem("latch", ZeroOrderHold(period, 3))
        inputs = builder.AddNamedSystem("torque_move_and_state", Multiplexer([NUM_JOINTS, 1, 3]))
        builder.Connect(inputs.get_output_port(), update.get_input_port())
        builder.Connect(update.get_output_port(), state.get_input_port())
        builder.Connect(state.get_output_port(), inputs.get_input_port(2))
        split = builder.AddNamedSystem("split", Demultiplexer([1, 1, 1]))
        builder.Connect(state.get_output_port(), split.get_input_port())
        latch_and_time = builder.AddNamedSystem("latch_and_time", Multiplexer([1, 1]))
        builder.Connect(split.get_output_port(0), latch_and_time.get_input_port(0))
        builder.Connect(split.get_output_port(1), latch_and_time.get_input_port(1))
        nan_before = builder.AddNamedSystem("nan_before_firing", _NanBeforeFiring())
        builder.Connect(latch_and_time.get_output_port(), nan_before.get_input_port())
        builder.ExportInput(inputs.get_input_port(0), "torque")
        builder.ExportInput(inputs.get_input_port(1), "move_index")
        builder.ExportOutput(split.get_output_port(0), "constrained")
        builder.ExportOutput(nan_before.get_output_port(), "first_detection_time")
        builder.BuildInto(self)

    @property
    def model(self) -> BackgroundModel:
        return self._model


def for_model(model: BackgroundModel, period: float = 0.002, in_cpp: bool = True):
    """The detector system for `model`: BoxConstraintDetector when S is a box (and `in_cpp`), else the
    general ConstraintDetector (Python, any cell set)."""
    if in_cpp and is_box(model):
        return BoxConstraintDetector(model, period)
    return ConstraintDetector(model, period)
