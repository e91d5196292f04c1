"""The damage monitor off the 2 ms loop: monitors.DamageMonitor's check, fed its 100 Hz samples in batches.

The experimenter's check runs every DAMAGE_PERIOD (10 ms) on the card's hinge angles and the plant's body
poses; its verdict is read by the sequencer every 20 ms and by the run's summary at the end. BatchedDamageMonitor
reads reader_batch's sample window (the last samples of [t, valid, q] at 500 Hz, kept in C++) and computes, on
demand, the damage vector stepped through the 100 Hz samples newer than its state, exactly as DamageMonitor
would have (the hinge angles of the sample itself, the body poses of the sample before it when the plant's
output ports are sampled, as DamageMonitor's body_poses input then is); once per batch it commits that.
tests/test_reader_batch.py checks the damage vector every 10 ms against DamageMonitor's.
"""

import math

import numpy as np
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import BasicVector, Context, EventStatus, LeafSystem, State

from .monitors import DamageMonitor
from .reader_batch import _HEADER


class BatchedDamageMonitor(LeafSystem):
    """DamageMonitor's output `damage` (7) from `samples` (rows * (2 + nq), newest first; see reader_batch)."""

    def __init__(self, geometry: DamageMonitor, plant, card_instance, rows: int, sample_period: float,
                 damage_period: float, commit_period: float, poses_lag_one_step: bool):
        super().__init__()
        self._geometry = geometry
        self._plant = plant
        self._card = card_instance
        self._scratch = plant.CreateDefaultContext()
        # Only the bodies the check looks at (the plant's pose port would convert every body's pose).
        self._bodies = {b: plant.get_body(BodyIndex(b)) for b, _ in geometry._edge_points}
        self._nq = plant.num_positions()
        self._rows = rows
        self._lag = 1 if poses_lag_one_step else 0
        self._every = int(round(damage_period / sample_period))  # the damage samples: every n-th 2 ms sample
        self._sample_period = sample_period
        self._samples = self.DeclareVectorInputPort("samples", rows * (_HEADER + self._nq))
        # [the damage vector (7), the time of the last sample in it]
        self._committed = self.DeclareDiscreteState(np.concatenate([np.zeros(7), [-math.inf]]))
        self._damage_port = self.DeclareVectorOutputPort("damage", 7, self._CalcDamage)
        self.DeclarePeriodicUnrestrictedUpdateEvent(commit_period, 0.0, self._Commit)

    def _pending(self, context: Context):
        """(the committed damage vector, the window's rows, the indices of the damage samples not yet in it,
        oldest first)."""
        committed = context.get_discrete_state(self._committed).get_value()
        samples = self._samples.Eval(context).reshape(self._rows, _HEADER + self._nq)
        now, last = context.get_time(), committed[7]
        pending = [j for j in range(self._rows - 1 - self._lag, -1, -1)
                   if samples[j][1] > 0.5 and last < samples[j][0] < now
                   and int(round(samples[j][0] / self._sample_period)) % self._every == 0]
        return committed, samples, pending

    def _CalcDamage(self, context: Context, output: BasicVector) -> None:
        committed, samples, pending = self._pending(context)
        damage = committed[:7].copy()
        for j in pending:
            row = samples[j]
            older = samples[j + self._lag]
            q_poses = older[_HEADER:] if older[1] > 0.5 else row[_HEADER:]  # the first sample has no predecessor
            self._plant.SetPositions(self._scratch, q_poses)
            q_card = self._plant.GetPositionsFromArray(self._card, row[_HEADER:])
            poses = {b: self._plant.EvalBodyPoseInWorld(self._scratch, body) for b, body in self._bodies.items()}
            damage = self._geometry.NextDamage(damage, q_card, poses)
        output.SetFromVector(damage)

    def _Commit(self, context: Context, state: State) -> EventStatus:
        # The output port's cached value: the sequencer's read at this tick has usually computed it already.
        committed, samples, pending = self._pending(context)
        last = float(samples[pending[-1]][0]) if pending else committed[7]
        state.get_mutable_discrete_state(self._committed).SetFromVector(
            np.concatenate([self._damage_port.Eval(context), [last]]))
        return EventStatus.Succeeded()
