"""The card reader's verdict off the 2 ms loop: the same ReadModel, fed the same 500 Hz observations in batches.

reader.CardReaderOracle is a Python system at 500 Hz: every 2 ms step pays a Python call, a copy of its
abstract state and the plant's body-pose output. Its verdict is read only by the sequencer, every 20 ms. So
`add_batched_reader_oracle` lets C++ systems keep the last samples of [t, valid, q] (a chain of ZeroOrderHolds
on a clock, a "valid" flag and the plant's positions: tap j holds the sample j periods ago; the holds start
invalid), and the Python oracle computes, on demand, the ReadModel stepped through the samples newer than its
state (each sample's poses of the bodies it needs, on a scratch plant context: the same q, kinematics and
times as the 500 Hz oracle). Its outputs are that model; its update, once per batch at the sequencer's ticks, commits it (Drake's
cache hands it the value the sequencer's read computed). So whatever time its outputs are read at, they show
every sample before that time, as the 500 Hz oracle's do (tests/test_reader_batch.py checks them every 10 ms
and at the end).

Sampled ports: with MultibodyPlantConfig.use_sampled_output_ports (Drake's default), the plant's body poses at
a 2 ms event are those of the previous step's state (at the first two events, of the initial state), so the
500 Hz oracle's observation at t_k is of q(t_k-1). The batch pairs each sample's time with the positions of the
sample before it (`poses_lag_one_step`), and keeps one more sample for that.
"""

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import BasicVector, Context, DiagramBuilder, EventStatus, LeafSystem, State
from pydrake.systems.primitives import MatrixGain, Multiplexer, TrajectorySource, ZeroOrderHold
from pydrake.trajectories import PiecewisePolynomial

from .reader import CardReaderOracle, ReaderStatus, ReadModel, ReaderSpec, StripeSpec, _copy_model

_CLOCK_HORIZON = 1.0e7  # s: the clock is t itself (a line through the origin) until then
_HEADER = 2  # [t, valid] before q in each sample


class _Committed:
    """The oracle's abstract state: the ReadModel and the time of the last sample it has seen."""

    def __init__(self, model: ReadModel, last_time: float = -math.inf):
        self.model = model
        self.last_time = last_time

    def __copy__(self):
        return _Committed(_copy_model(self.model), self.last_time)

    def __deepcopy__(self, memo):
        return self.__copy__()


class BatchedReaderOracle(LeafSystem):
    """CardReaderOracle's ReadModel stepped in batches (see the module docstring).

    Input ports:
      samples ((batch + 1) * (2 + nq)): [t, valid (1; 0 before the holds have a sample), q] of the last
        batch + 1 samples before now, newest first.
    Output ports: read (1), message (abstract str), status (abstract ReaderStatus), as CardReaderOracle, and
      model (abstract ReadModel): the model through every sample before now.
    """

    def __init__(self, geometry: CardReaderOracle, plant, batch: int, period: float, poses_lag_one_step: bool):
        super().__init__()
        self._geometry = geometry
        self._plant = plant
        self._scratch = plant.CreateDefaultContext()
        # Only the bodies the oracle looks at (the plant's pose port would convert every body's pose).
        self._bodies = {b: plant.get_body(BodyIndex(b)) for b in geometry._bodies}
        self._batch = batch
        self._rows = batch + 1  # one more than the batch: the positions of the oldest sample's predecessor
        self._lag = 1 if poses_lag_one_step else 0
        self._period = period
        self._nq = plant.num_positions()
        self._prototype = ReadModel(geometry._stripe, geometry._reader)
        self._samples = self.DeclareVectorInputPort("samples", self._rows * (_HEADER + self._nq))
        self._committed = self.DeclareAbstractState(AbstractValue.Make(_Committed(self._new_model())))
        self._model_port = self.DeclareAbstractOutputPort("model", lambda: AbstractValue.Make(self._new_model()),
                                                          self._CalcModel)
        self.DeclarePeriodicUnrestrictedUpdateEvent(batch * period, 0.0, self._Commit)
        self.DeclareVectorOutputPort("read", BasicVector(1), self._CalcRead)
        self.DeclareAbstractOutputPort("message", lambda: AbstractValue.Make(""), self._CalcMessage)
        self.DeclareAbstractOutputPort("status", lambda: AbstractValue.Make(self._prototype.status()),
                                       self._CalcStatus)

    def _new_model(self) -> ReadModel:
        return ReadModel(self._geometry._stripe, self._geometry._reader)

    def _CalcModel(self, context: Context, output) -> None:
        committed = context.get_abstract_state(self._committed).get_value()
        model = _copy_model(committed.model)
        samples = self._samples.Eval(context).reshape(self._rows, _HEADER + self._nq)
        for j in range(self._batch - 1, -1, -1):  # oldest first
            row = samples[j]
            t = float(row[0])
            if row[1] < 0.5 or t <= committed.last_time or t >= context.get_time():
                continue  # no sample yet (the holds start empty), or already in the committed model
            older = samples[j + self._lag]
            q = older[_HEADER:] if older[1] > 0.5 else row[_HEADER:]  # the first sample has no predecessor
            self._plant.SetPositions(self._scratch, q)
            poses = {b: self._plant.EvalBodyPoseInWorld(self._scratch, body) for b, body in self._bodies.items()}
            u, gap, offset, facing, in_slot, x_up = self._geometry.ModelInputs(poses)
            model.step(t, u, gap, offset, facing, in_slot, x_up)
        output.set_value(model)

    def _model(self, context: Context) -> ReadModel:
        return self._model_port.Eval(context)

    def _Commit(self, context: Context, state: State) -> EventStatus:
        model = _copy_model(self._model(context))
        last = context.get_abstract_state(self._committed).get_value().last_time
        samples = self._samples.Eval(context).reshape(self._rows, _HEADER + self._nq)[:self._batch]
        newest = [float(row[0]) for row in samples if row[1] > 0.5 and row[0] < context.get_time()]
        state.get_mutable_abstract_state(self._committed).set_value(
            _Committed(model, max([last] + newest)))
        return EventStatus.Succeeded()

    # The same public interface as CardReaderOracle.
    def Reset(self, context: Context) -> None:
        # Forget the samples before now too: the 500 Hz oracle's Reset has already seen them go by.
        context.get_mutable_abstract_state(self._committed).set_value(_Committed(
            self._new_model(), context.get_time() - 0.5 * self._period))

    def Finish(self, context: Context) -> None:
        """The episode ended at context's time: the samples so far, then missed_slot / incomplete."""
        model = _copy_model(self._model(context))
        model.finish(context.get_time())
        context.get_mutable_abstract_state(self._committed).set_value(_Committed(model, context.get_time()))

    def GetStatus(self, context: Context) -> ReaderStatus:
        return self._model(context).status()

    def GetReadModel(self, context: Context) -> ReadModel:
        return _copy_model(self._model(context))

    def _CalcRead(self, context, output):
        output.SetAtIndex(0, 1.0 if self._model(context).read else 0.0)

    def _CalcMessage(self, context, output):
        output.set_value(self._model(context).message or "")

    def _CalcStatus(self, context, output):
        output.set_value(self._model(context).status())


def add_sample_window(builder: DiagramBuilder, plant, period: float, rows: int, name: str = "sample_window"):
    """The C++ buffer: an output port of rows * (2 + nq), [t, valid, q] of the last `rows` samples before now
    (every `period` s), newest first. Tap j is a chain of j ZeroOrderHolds: the sample j periods ago."""
    nq, nv = plant.num_positions(), plant.num_velocities()
    clock = builder.AddNamedSystem(f"{name}_clock", TrajectorySource(PiecewisePolynomial.FirstOrderHold(
        [0.0, _CLOCK_HORIZON], np.array([[0.0, _CLOCK_HORIZON], [1.0, 1.0]]))))  # [t, valid]
    positions = builder.AddNamedSystem(f"{name}_positions", MatrixGain(np.hstack([np.eye(nq), np.zeros((nq, nv))])))
    builder.Connect(plant.get_state_output_port(), positions.get_input_port())
    now = builder.AddNamedSystem(f"{name}_now", Multiplexer([_HEADER, nq]))
    builder.Connect(clock.get_output_port(), now.get_input_port(0))
    builder.Connect(positions.get_output_port(), now.get_input_port(1))
    taps, previous = [], now.get_output_port()
    for j in range(1, rows + 1):
        hold = builder.AddNamedSystem(f"{name}_{j}_ago", ZeroOrderHold(period, _HEADER + nq))
        builder.Connect(previous, hold.get_input_port())
        previous = hold.get_output_port()
        taps.append(previous)
    window = builder.AddNamedSystem(name, Multiplexer([_HEADER + nq] * rows))
    for i, tap in enumerate(taps):  # newest first
        builder.Connect(tap, window.get_input_port(i))
    return window.get_output_port()


def add_batched_reader_oracle(builder: DiagramBuilder, plant, stripe: StripeSpec, reader: ReaderSpec, X_WR,
                              segments, window, batch: int, poses_lag_one_step: bool,
                              name: str = "card_reader") -> BatchedReaderOracle:
    """The batched oracle, reading `window` (add_sample_window's, batch + 1 rows), for `plant` in `builder`.
    `poses_lag_one_step`: the plant's config has use_sampled_output_ports (see the module docstring)."""
    oracle = builder.AddNamedSystem(name, BatchedReaderOracle(
        CardReaderOracle(stripe, reader, X_WR, segments), plant, batch, reader.period, poses_lag_one_step))
    builder.Connect(window, oracle.GetInputPort("samples"))
    return oracle
