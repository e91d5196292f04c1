"""The lock's oracle: the pin stacks and the lock's verdict, as one LeafSystem (the card reader's analogue).

The pins are not modelled as bodies (docs/key_lock.md has the measurement behind that choice): the plug's
revolute joint carries a stiff SAP implicit PD actuator (models.py), and this system drives its set point.

  * Locked: set point 0 (the plug's locked angle). The plug then turns only as far as `hold_stiffness` lets a
    torque push it (2.5 N m: 1 deg), as a plug turns within the play of its pins before they bind.
  * Released, once the right key sits fully inserted with the plug at its locked angle (the pins at the shear
    line): the set point follows the plug, q_d = q + h v, v_d = v (h the plant's step), so the implicit PD's
    torque, -Kp (q_next - q_d) - Kd (v_next - v_d), is -(Kp h + Kd)(v_next - v): no spring, no drag, only an
    added inertia of (Kp h + Kd) h = 6e-4 kg m^2 on the plug: 9 mN m at the 14 rad/s^2 peak of a 90 deg, 0.8 s
    turn. (The blade's twist on the right key's turn peaks at 0.12 N m, which is the key taking up the keyway's
    play; tests/test_key_lock_physics.py bounds it at 0.25 N m.) The desired state is an output computed from
    the plug's state at the start of each step, so it is exact at every step; a lag of one step would turn it
    into a drag.
  * Locked again when the plug is back within `release_angle_deg` of locked and the key is no longer fully in.

The verdict and the pins' state update at 100 Hz (`period`), the experimenter's rate of the damage monitors: a
release 10 ms after the key reaches full depth is one the turn, which starts later, never sees; the set point
itself is an output, exact at every 2 ms step. At 500 Hz the update cost 97-123 us a step (bench_key_lock.py).

"Fully inserted": the key's tip within `insert_tolerance` of full depth (the shoulder on the face) and inside
the keyway's section. "The right key": its bitting equals the lock's pinning (config.fits). Success (latched for
the episode): released, turned at least `success_angle_deg` in the opening direction, the key still fully in
and not rolled against the plug by more than `jam_roll_deg` (not jammed).

Input ports:  body_poses (abstract vector<RigidTransform>), lock_state (2: plug angle rad, rate rad/s).
Output ports: plug_desired_state (2), success (1: 0/1 latched), reason (abstract str), status (8, below).
  status: [released (0/1), success (0/1), insertion depth in the keyway [m] (0 when the tip is not in the
  keyway's section or is in front of the face), fully inserted (0/1), plug angle toward open
  [deg], largest angle toward open [deg], key roll relative to the plug [deg], reason code (REASONS index)].
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, LeafSystem

from cardswipe_drake.tasks.key_lock.config import KeyLockConfig

OPEN = "open"
MISSED_KEYWAY = "missed_keyway"
NOT_INSERTED = "not_inserted"
WRONG_KEY = "wrong_key"
JAMMED = "jammed"
NOT_TURNED = "not_turned"
REASONS = (OPEN, MISSED_KEYWAY, NOT_INSERTED, WRONG_KEY, JAMMED, NOT_TURNED)
STATUS_SIZE = 8
_KEYWAY_SLACK = 0.5e-3  # m beyond the keyway's section that still counts as "in the keyway" (the walls' give)


def key_in_plug(X_PY: RigidTransform, config: KeyLockConfig):
    """(insertion depth [m], in the keyway's section, fully inserted, roll of the key about z_P [rad]) for the
    key frame Y in the plug frame P."""
    lock, blank = config.lock, config.blank
    x, y, z = X_PY.translation()
    depth = -z
    R = X_PY.rotation().matrix()
    roll = math.atan2(R[1, 0], R[0, 0])
    in_section = (abs(x) < blank.blade_height / 2 + lock.keyway_clearance + _KEYWAY_SLACK
                  and abs(y) < blank.blade_thickness / 2 + lock.keyway_clearance + _KEYWAY_SLACK)
    in_keyway = depth > 0 and in_section
    fully = in_keyway and depth >= blank.blade_length - lock.insert_tolerance
    return depth, in_keyway, fully, roll


def next_released(released: bool, fully: bool, right_key: bool, plug_angle: float, config: KeyLockConfig) -> bool:
    """The pins: release on the right key fully in with the plug at its locked angle; relock back there
    once the key is out."""
    at_locked_angle = abs(plug_angle) < math.radians(config.lock.release_angle_deg)
    if released:
        return not (at_locked_angle and not fully)
    return fully and right_key and at_locked_angle


def verdict(released: bool, in_keyway: bool, fully: bool, right_key: bool, open_angle: float, roll: float,
            config: KeyLockConfig) -> str:
    """The reason for the current state: OPEN when the lock opens, else the first thing missing."""
    lock = config.lock
    jammed = abs(roll) >= math.radians(lock.jam_roll_deg)
    if released and fully and not jammed and open_angle >= math.radians(lock.success_angle_deg):
        return OPEN
    if not in_keyway:
        return MISSED_KEYWAY
    if not fully:
        return NOT_INSERTED
    if not right_key:
        return WRONG_KEY
    if jammed:
        return JAMMED
    return NOT_TURNED


class LockOracle(LeafSystem):
    def __init__(self, config: KeyLockConfig, blade_body_index: int, plug_body_index: int,
                 X_BladeKey: RigidTransform, plant_step: float = 0.002, period: float = 0.01):
        super().__init__()
        self._config = config
        self._blade, self._plug = int(blade_body_index), int(plug_body_index)
        self._X_BY = X_BladeKey
        self._right_key = config.fits()
        self._open_sign = float(config.lock.open_direction)
        self._plant_step = plant_step  # h of the released set point, q + h v: the plant's step, whatever `period`
        self._poses = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self._lock_state = self.DeclareVectorInputPort("lock_state", 2)
        initial = np.zeros(STATUS_SIZE)
        initial[7] = REASONS.index(MISSED_KEYWAY)
        self._status = self.DeclareDiscreteState(initial)
        self.DeclareStateOutputPort("status", self._status)
        self.DeclareVectorOutputPort("plug_desired_state", 2, self._CalcDesired,
                                     prerequisites_of_calc={self.xd_ticket(), self._lock_state.ticket()})
        self.DeclareVectorOutputPort("success", 1, self._CalcSuccess, prerequisites_of_calc={self.xd_ticket()})
        self.DeclareAbstractOutputPort("reason", lambda: AbstractValue.Make(""), self._CalcReason,
                                       prerequisites_of_calc={self.xd_ticket()})
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._Update)

    @property
    def right_key(self) -> bool:
        return self._right_key

    def _CalcDesired(self, context, output: BasicVector):
        released = context.get_discrete_state(self._status).get_value()[0] > 0.5
        if released:
            q, v = self._lock_state.Eval(context)
            output.SetFromVector([q + self._plant_step * v, v])
        else:
            output.SetFromVector([0.0, 0.0])

    def _CalcSuccess(self, context, output: BasicVector):
        output.SetAtIndex(0, context.get_discrete_state(self._status).get_value()[1])

    def _CalcReason(self, context, output):
        output.set_value(REASONS[int(context.get_discrete_state(self._status).get_value()[7])])

    def _Update(self, context, discrete_state):
        poses = self._poses.Eval(context)
        X_PY = poses[self._plug].InvertAndCompose(poses[self._blade] @ self._X_BY)
        depth, in_keyway, fully, roll = key_in_plug(X_PY, self._config)
        q = self._lock_state.Eval(context)[0]
        old = context.get_discrete_state(self._status).get_value()
        released = next_released(old[0] > 0.5, fully, self._right_key, q, self._config)
        open_angle = self._open_sign * q
        reason = verdict(released, in_keyway, fully, self._right_key, open_angle, roll, self._config)
        success = old[1] > 0.5 or reason == OPEN
        if old[1] > 0.5:
            reason = OPEN  # latched for the episode
        discrete_state.get_mutable_vector(self._status).set_value(np.array([
            float(released), float(success), depth if in_keyway else 0.0, float(fully), math.degrees(open_angle),
            max(old[5], math.degrees(open_angle)), math.degrees(roll), float(REASONS.index(reason))]))
