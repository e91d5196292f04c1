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

    def _stepped(self, context: Context):
        committed = context.get_discrete_state(self._committed).get_value()
        damage, last = committed[:7].copy(), committed[7]
        samples = self._samples.Eval(context).reshape(self._rows, _HEADER + self._nq)
        now = context.get_time()
        for j in range(self._rows - 1 - self._lag, -1, -1):  # oldest first
            row = samples[j]
            t = float(row[0])
            if row[1] < 0.5 or t <= last or t >= now or int(round(t / self._sample_period)) % self._every:
                continue
            older = samples[j + self._lag]
            q_poses = older[_HEADER:] if older[1] > 0.5 else row[_HEADER:]  # the first sample has no predecessor
            self._plant.SetPositions(self._scratch, q_poses)
            q_card = self._plant.GetPositionsFromArray(self._card, row[_HEADER:])
            poses = {b: self._plant.EvalBodyPoseInWorld(self._scratch, body) for b, body in self._bodies.items()}
            damage = self._geometry.NextDamage(damage, q_card, poses)
            last = t
        return damage, last

    def _CalcDamage(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._stepped(context)[0])

    def _Commit(self, context: Context, state: State) -> EventStatus:
        damage, last = self._stepped(context)
        state.get_mutable_discrete_state(self._committed).SetFromVector(np.concatenate([damage, [last]]))
        return EventStatus.Succeeded()
