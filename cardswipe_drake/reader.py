"""The card reader: the magnetic stripe's geometry, the read model and its Drake system (paper §III-B, §V).

The reader is the robot's only success signal: "a slide was considered successful only if the entire message
encoded on the magnetic strip was read" (§III-B), and a sequence fails if "the card was inserted outside of the
card reader, or [...] the magnetic strip did not traverse the reading head at a relatively constant speed, or
[...] the magnetic strip disconnected from the reading head at some point" (§V).

`ReadModel` is that rule as a small state machine over one observation per 2 ms step: where the head is along
the stripe (u, along x_C), how far the stripe is from the head, how far the head is off the track's centre
line, which way the stripe faces and whether the card's bottom edge is in the slot. A read needs one
continuous pass in which

  * the whole encoded region goes past the head, entering at one end and leaving at the other (either
    direction: the reader is bi-directional),
  * the stripe faces the head (one orientation only),
  * the stripe stays within `max_stripe_gap` of the head and the head within `head_window` of the track's
    centre line the whole time (the card pressed into the gap, its bottom edge near the slot floor),
  * the stripe's speed past the head, measured over `speed_window`, stays in [speed_min, speed_max], and the
    stripe neither pauses for longer than `stop_time` nor moves back more than `reverse_distance`.

A card sitting still before a pass is ignored: a pass only counts as started once the stripe has moved
`start_travel` into the encoded region without pausing, so a card parked on its leading clocking zeros, or on
the region's first millimetre, or dithering at its edge under noise, is waiting, not passing. A pass must
enter the region at one of its ends; one that begins inside it (the card put into the slot with the head
already along the stripe) is marked partial and can never read. Every pass that does not read gets one
reason, the first thing that went wrong in time: too_slow, too_fast, stopped, reversed, lost_contact,
wrong_orientation, incomplete; `finish` adds missed_slot (or incomplete) for an episode in which no pass happened at all.

`CardReaderOracle` computes those observations from the card's segment body poses and runs the ReadModel at
500 Hz. Frames are those of the README's Geometry section: card frame C, reader frame R, head frame H.
"""

from __future__ import annotations

import dataclasses as dc
import math
from typing import List, Optional, Sequence, Tuple

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, Context, EventStatus, LeafSystem, State

_ISO_CARD_HALF_LENGTH = 42.80e-3  # m, ISO/IEC 7810 ID-1: 85.60 mm long
_ISO_CARD_HALF_THICKNESS = 0.38e-3  # m, ISO/IEC 7813: 0.76 mm thick

TOO_SLOW = "too_slow"
TOO_FAST = "too_fast"
STOPPED = "stopped"
REVERSED = "reversed"
LOST_CONTACT = "lost_contact"
WRONG_ORIENTATION = "wrong_orientation"
INCOMPLETE = "incomplete"
MISSED_SLOT = "missed_slot"
REASONS = (TOO_SLOW, TOO_FAST, STOPPED, REVERSED, LOST_CONTACT, WRONG_ORIENTATION, INCOMPLETE, MISSED_SLOT)


class ReaderSpecError(ValueError):
    """A StripeSpec, ReaderSpec or card segment is invalid; the message names the field."""


def _check(ok: bool, field: str, expected: str, value) -> None:
    if not ok:
        raise ReaderSpecError(f"{field} = {value!r}: expected {expected}")


def _finite(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


@dc.dataclass(frozen=True)
class StripeSpec:
    """Where the magnetic stripe's track 2 lies on the card, in the card frame C (m), and what it holds.

    Defaults are ISO/IEC 7811 on an ID-1 card: the stripe on the back face (y_C = +0.38 mm, its normal +y_C),
    track 2's centre line 5.664 + 1.5 * 2.794 = 9.855 mm above the bottom edge, the encoded region from 7.4 mm
    after one short edge to 6.9 mm before the other.
    """

    face_y: float = _ISO_CARD_HALF_THICKNESS  # m, y_C of the stripe's surface; the stripe's normal is +y_C
    track_z: float = 9.855e-3  # m, z_C of track 2's centre line
    track_width: float = 2.794e-3  # m, ISO 7811 track pitch (0.110 in)
    region_start_x: float = -_ISO_CARD_HALF_LENGTH + 7.4e-3  # m, x_C where the encoded region begins
    region_end_x: float = _ISO_CARD_HALF_LENGTH - 6.9e-3  # m, x_C where it ends
    message: str = ";1234567890123456=30121010000000000000?"  # the track data, released on a full read

    def __post_init__(self):
        for name in ("face_y", "track_z", "region_start_x", "region_end_x"):
            _check(_finite(getattr(self, name)), f"stripe.{name}", "a finite number (m)", getattr(self, name))
        _check(self.face_y > 0, "stripe.face_y", "> 0 (the stripe is on the +y_C face)", self.face_y)
        _check(self.track_z > 0, "stripe.track_z", "> 0 (above the card's bottom edge)", self.track_z)
        _check(_finite(self.track_width) and self.track_width > 0, "stripe.track_width", "a finite number > 0 (m)",
               self.track_width)
        _check(self.region_start_x < self.region_end_x, "stripe.region_start_x",
               f"< stripe.region_end_x = {self.region_end_x}", self.region_start_x)
        _check(isinstance(self.message, str) and len(self.message) > 0, "stripe.message", "a non-empty string",
               self.message)

    @property
    def region_length(self) -> float:
        return self.region_end_x - self.region_start_x


@dc.dataclass(frozen=True)
class ReaderSpec:
    """The reader's geometry (in the reader frame R) and its acceptance thresholds. SI units.

    Defaults and why:
      head_wall = -1: the head sits in the wall at y_R = -gap/2 (the scenario's default; +1 for the other wall).
      head_height = 9.855 mm: track 2's centre line when the card's bottom edge is on the slot floor.
      head_window = 1.4 mm: about half a track (2.794 mm); farther off the centre line the head's centre lies
        over track 1 or 3 and reads the wrong data (or none).
      max_stripe_gap = 0.35 mm: a magnetic head reads through a few tenths of a millimetre at most; a stripe
        farther away has been lifted off the head or has left the gap. (The slot's free play is
        slot_gap - 0.76 mm = 0.44 mm, so a card lying against the far wall does not read either.)
      speed_min, speed_max = 0.076, 1.52 m/s: 3-60 in/s, the accepted swipe speed of a generic reader (ID TECH
        MiniMag manual), either direction.
      stop_speed = 0.02 m/s: below this windowed speed the stripe counts as standing still; a quarter of
        speed_min, so "stopped" and "too_slow" stay distinct, and about seven times the ~3 mm/s that 20 um of
        position noise gives over speed_window.
      stop_time = 0.02 s: a pause longer than this mid-pass counts as stopped; about four bit periods of
        track 2 (75 bpi, 0.34 mm a bit) at speed_min, beyond which a self-clocking F2F decoder loses its clock.
      speed_window = 0.01 s: the speed is the distance travelled over the last 10 ms (5 samples at 500 Hz):
        long enough to average position noise, short enough to see a stop well within stop_time.
      reverse_distance = 0.5 mm: moving back by more than this from the farthest point reached is a reversal
        (about 1.5 bits of track 2, and far above position noise).
      start_travel = 1.0 mm: a pass counts as started once the stripe has moved this far into the encoded region
        without pausing; before that, a card that sits still or dithers at the region's edge is not an attempt.
        Must exceed reverse_distance. Slowness is judged from there on, and since 1 mm > speed_min *
        speed_window (0.76 mm) an abrupt start from rest on the region's first millimetre never looks slow.
      slot_gap, slot_depth, slot_length = 1.2, 18, 90 mm: the slot (the scenario's reader.gap, reader.depth,
        reader.body_length), used to decide whether the card's bottom edge is in the slot.
      period = 0.002 s: the WAM's 500 Hz; the ReadModel expects one observation per period.
    """

    head_wall: int = -1
    head_height: float = 9.855e-3
    head_window: float = 1.4e-3
    max_stripe_gap: float = 0.35e-3
    speed_min: float = 0.076
    speed_max: float = 1.52
    stop_speed: float = 0.02
    stop_time: float = 0.02
    speed_window: float = 0.01
    reverse_distance: float = 0.5e-3
    start_travel: float = 1.0e-3
    slot_gap: float = 1.2e-3
    slot_depth: float = 18.0e-3
    slot_length: float = 90.0e-3
    period: float = 0.002

    def __post_init__(self):
        _check(self.head_wall in (-1, 1) and not isinstance(self.head_wall, bool), "reader.head_wall", "-1 or +1",
               self.head_wall)
        for f in dc.fields(self):
            if f.name != "head_wall":
                value = getattr(self, f.name)
                _check(_finite(value) and value > 0, f"reader.{f.name}", "a finite number > 0", value)
        _check(self.head_height < self.slot_depth, "reader.head_height",
               f"< reader.slot_depth = {self.slot_depth} (the head is inside the slot)", self.head_height)
        _check(self.speed_min < self.speed_max, "reader.speed_min", f"< reader.speed_max = {self.speed_max}",
               self.speed_min)
        _check(self.stop_speed < self.speed_min, "reader.stop_speed", f"< reader.speed_min = {self.speed_min}",
               self.stop_speed)
        _check(self.speed_window >= self.period, "reader.speed_window", f">= reader.period = {self.period}",
               self.speed_window)
        _check(self.reverse_distance < self.start_travel, "reader.reverse_distance",
               f"< reader.start_travel = {self.start_travel}", self.reverse_distance)

    @classmethod
    def from_config(cls, config, **overrides) -> "ReaderSpec":
        """From a scenario ReaderConfig (duck-typed: head_wall, head_height, head_window, max_stripe_gap,
        speed_min, speed_max, stop_time, gap, depth, body_length); `overrides` set any other field."""
        values = dict(head_wall=config.head_wall, head_height=config.head_height, head_window=config.head_window,
                      max_stripe_gap=config.max_stripe_gap, speed_min=config.speed_min, speed_max=config.speed_max,
                      stop_time=config.stop_time, slot_gap=config.gap, slot_depth=config.depth,
                      slot_length=config.body_length)
        values.update(overrides)
        return cls(**values)

    @property
    def window_steps(self) -> int:
        return max(1, int(round(self.speed_window / self.period)))


@dc.dataclass(frozen=True)
class Attempt:
    """One pass of the stripe over the head (or, from `finish`, the lack of one).

    direction: +1 if the head moved toward +x_C along the stripe (u increasing), -1 if toward -x_C, 0 if no pass.
    slide: "top_down" / "bottom_up" (the card's motion along the slot, x_R up), None if unknown or no pass.
    reason: None for a read, otherwise one of REASONS.
    speed_min, speed_max: extremes of the windowed speed along `direction` (m/s; NaN if never measured).
    speed_mean: net distance along `direction` over the pass's duration (m/s).
    t_start, t_end: s. partial: the pass began inside the encoded region (it could never read).
    """

    direction: int
    reason: Optional[str]
    speed_min: float
    speed_mean: float
    speed_max: float
    t_start: float
    t_end: float
    slide: Optional[str] = None
    partial: bool = False

    @property
    def read(self) -> bool:
        return self.reason is None


@dc.dataclass(frozen=True)
class ReaderStatus:
    """A snapshot of the ReadModel: what the `status` port carries."""

    read: bool
    message: Optional[str]
    attempts: Tuple[Attempt, ...]
    last_reason: Optional[str]
    in_pass: bool
    speed: float  # m/s, the latest windowed speed of the stripe past the head (NaN if not measured)


_IDLE, _TENTATIVE, _PASS, _WAIT_EXIT = range(4)
_NAN = float("nan")


class ReadModel:
    """The swipe reader's decision, fed one observation per `reader.period` (see the module docstring).

    step(t, u, stripe_gap, track_offset, facing, in_slot, x_up=nan):
      u: x_C (m) of the stripe point under the head; NaN if the head is not over the card.
      stripe_gap: distance from the head surface to the stripe surface (m).
      track_offset: z offset of the head centre from the track's centre line (m).
      facing: the stripe faces the head. in_slot: the card's bottom edge is in the slot.
      x_up: x_C . x_R (the card's length axis against the slot's up axis), used only to label the slide
        "top_down" or "bottom_up"; NaN leaves it unlabelled.
    finish(t): the episode ended; closes a pass in progress and, if no pass happened at all, records
      missed_slot (the card never covered the head inside the slot) or incomplete (it did, but no pass began).
    reset(): forget everything (the read latch too).

    Per-step work is a handful of float operations; the speed window is a preallocated ring of floats.
    """

    def __init__(self, stripe: StripeSpec = StripeSpec(), reader: ReaderSpec = ReaderSpec()):
        if not isinstance(stripe, StripeSpec):
            raise ReaderSpecError(f"stripe = {stripe!r}: expected a StripeSpec")
        if not isinstance(reader, ReaderSpec):
            raise ReaderSpecError(f"reader = {reader!r}: expected a ReaderSpec")
        self.stripe = stripe
        self.spec = reader
        self._a = stripe.region_start_x
        self._b = stripe.region_end_x
        self._n = reader.window_steps + 1
        self.reset()

    # ------------------------------------------------------------------ public
    def reset(self) -> None:
        self._read = False
        self._message: Optional[str] = None
        self._attempts: List[Attempt] = []
        self._ever_at_head = False
        self._finished = False
        self._phase = _IDLE
        self._armed = 0
        self._buf_t = [0.0] * self._n
        self._buf_u = [0.0] * self._n
        self._buf_count = 0
        self._buf_next = 0
        self._speed = _NAN
        self._last_t = _NAN
        self._last_u = _NAN
        self._clear_pass(0, _NAN, _NAN, partial=False)

    @property
    def read(self) -> bool:
        return self._read

    @property
    def message(self) -> Optional[str]:
        return self._message

    @property
    def attempts(self) -> List[Attempt]:
        return list(self._attempts)

    @property
    def last_reason(self) -> Optional[str]:
        return self._attempts[-1].reason if self._attempts else None

    @property
    def in_pass(self) -> bool:
        return self._phase == _PASS

    @property
    def speed(self) -> float:
        return self._speed

    def status(self) -> ReaderStatus:
        return ReaderStatus(read=self._read, message=self._message, attempts=tuple(self._attempts),
                            last_reason=self.last_reason, in_pass=self.in_pass, speed=self._speed)

    def step(self, t: float, u: float, stripe_gap: float, track_offset: float, facing: bool, in_slot: bool,
             x_up: float = _NAN) -> None:
        u, stripe_gap, track_offset = float(u), float(stripe_gap), float(track_offset)
        at_head = bool(in_slot) and math.isfinite(u)
        if not at_head:
            self._speed = _NAN
            self._buf_count = 0
            if self._phase == _PASS:
                self._end_pass(t, "left")
            self._phase, self._armed = _IDLE, 0
            return
        self._ever_at_head = True
        self._last_t, self._last_u = t, u
        v = self._push_speed(t, u)
        in_region = self._a <= u <= self._b
        if self._phase == _WAIT_EXIT:
            if in_region:
                return
            self._phase = _IDLE
        if self._phase == _IDLE:
            if not in_region:
                self._armed = 1 if u < self._a else -1
                return
            near_end = self._a if self._armed > 0 else self._b
            self._clear_pass(self._armed, near_end if self._armed else u, t, partial=self._armed == 0)
            self._phase = _TENTATIVE
        if self._phase == _TENTATIVE:
            self._step_tentative(t, u, v, stripe_gap, track_offset, facing, in_region, x_up)
        elif self._phase == _PASS:
            self._step_pass(t, u, v, stripe_gap, track_offset, facing)

    def finish(self, t: float) -> None:
        if self._finished:
            return
        self._finished = True
        if self._phase == _PASS:
            self._end_pass(t, "finished")
        self._phase, self._armed = _IDLE, 0
        if not self._attempts:
            reason = INCOMPLETE if self._ever_at_head else MISSED_SLOT
            self._attempts.append(Attempt(direction=0, reason=reason, speed_min=_NAN, speed_mean=_NAN,
                                          speed_max=_NAN, t_start=t, t_end=t))

    # Abstract state values are cloned by Drake every update; keep that to a few list copies.
    def __copy__(self) -> "ReadModel":
        other = object.__new__(ReadModel)
        values = self.__dict__.copy()  # one dict copy is faster than an update and three attribute writes
        values["_buf_t"] = self._buf_t[:]
        values["_buf_u"] = self._buf_u[:]
        values["_attempts"] = self._attempts[:]
        other.__dict__ = values
        return other

    def __deepcopy__(self, memo) -> "ReadModel":
        return self.__copy__()

    # ----------------------------------------------------------------- private
    def _push_speed(self, t: float, u: float) -> float:
        """Distance over the last speed_window divided by the time it took; NaN until the window is full."""
        i = self._buf_next
        self._buf_t[i], self._buf_u[i] = t, u
        self._buf_next = (i + 1) % self._n
        if self._buf_count < self._n:
            self._buf_count += 1
        if self._buf_count < self._n:
            self._speed = _NAN
        else:
            oldest = self._buf_next  # the slot just after the newest is the oldest
            dt = t - self._buf_t[oldest]
            self._speed = (u - self._buf_u[oldest]) / dt if dt > 0 else _NAN
        return self._speed

    def _clear_pass(self, direction: int, anchor_u: float, anchor_t: float, partial: bool) -> None:
        self._dir = direction
        self._partial = partial
        self._anchor_u = anchor_u
        self._anchor_t = anchor_t
        self._progress_max = 0.0
        self._vmin = math.inf
        self._vmax = -math.inf
        self._still_since = _NAN
        self._slow_since = _NAN
        self._offset_lost_since = _NAN
        self._fail_t = math.inf
        self._fail_reason: Optional[str] = None
        self._x_up = _NAN

    def _fail(self, reason: str, t: float) -> None:
        if t < self._fail_t:
            self._fail_t, self._fail_reason = t, reason

    def _step_tentative(self, t, u, v, stripe_gap, track_offset, facing, in_region, x_up) -> None:
        if not in_region:  # dithered back out (or never really entered): not an attempt
            self._phase = _IDLE
            self._armed = 1 if u < self._a else -1
            return
        if self._dir == 0 and math.isfinite(v) and abs(v) >= self.spec.stop_speed:
            self._dir = 1 if v > 0 else -1
        if self._dir == 0 or not math.isfinite(v) or self._dir * v < self.spec.stop_speed:
            self._reanchor(t, u)
            return
        self._check(t, v, stripe_gap, track_offset, facing, committed=False)
        if self._dir * (u - self._anchor_u) >= self.spec.start_travel:
            self._x_up = x_up
            self._phase = _PASS
            self._progress_max = self._dir * (u - self._anchor_u)

    def _reanchor(self, t: float, u: float) -> None:
        """The stripe is not moving into the region: the pass has not begun yet, start it again from here."""
        partial = self._partial
        if not partial:
            near_end = self._a if self._dir > 0 else self._b
            # Parked deeper than start_travel: the head has seen part of the region, a full pass is impossible.
            partial = self._dir * (u - near_end) > self.spec.start_travel
        self._clear_pass(0 if partial else self._dir, u, t, partial)

    def _step_pass(self, t, u, v, stripe_gap, track_offset, facing) -> None:
        self._check(t, v, stripe_gap, track_offset, facing, committed=True)
        progress = self._dir * (u - self._anchor_u)
        self._progress_max = max(self._progress_max, progress)
        if self._progress_max - progress > self.spec.reverse_distance:
            self._end_pass(t, "reversed")
            self._phase = _WAIT_EXIT
        elif math.isfinite(self._still_since) and t - self._still_since > self.spec.stop_time:
            self._end_pass(t, "stopped")
            self._phase = _WAIT_EXIT
        elif (u > self._b) if self._dir > 0 else (u < self._a):
            self._end_pass(t, "completed")
            self._phase, self._armed = _IDLE, -self._dir

    def _check(self, t, v, stripe_gap, track_offset, facing, committed: bool) -> None:
        """One step of the pass's conditions; failures are kept by time, the first one is the reason.

        Before the pass is committed (its first start_travel), the windowed speed still holds samples from
        before the stripe started moving, so slowness and the speed profile are judged from the commit on;
        start_travel >= speed_min * speed_window makes an abrupt start from rest never look slow."""
        s = self.spec
        if not facing:
            self._fail(WRONG_ORIENTATION, t)
        else:
            if not stripe_gap <= s.max_stripe_gap:  # NaN fails too
                self._fail(LOST_CONTACT, t)
            # Off the track: the card may be on its way out of the slot (decided when the pass ends).
            if not abs(track_offset) < s.head_window:
                if not math.isfinite(self._offset_lost_since):
                    self._offset_lost_since = t
            elif math.isfinite(self._offset_lost_since):
                self._fail(LOST_CONTACT, self._offset_lost_since)
                self._offset_lost_since = _NAN
        if not math.isfinite(v):
            return
        vd = self._dir * v
        if vd > s.speed_max:
            self._fail(TOO_FAST, t)
        if not committed:
            return
        self._vmin = min(self._vmin, vd)
        self._vmax = max(self._vmax, vd)
        if vd < s.stop_speed:
            if not math.isfinite(self._still_since):
                self._still_since = t
            return
        self._still_since = _NAN
        # Too slow is decided when the slow stretch ends: slowing down into a stop is a stop.
        if vd < s.speed_min:
            if not math.isfinite(self._slow_since):
                self._slow_since = t
        elif math.isfinite(self._slow_since):
            self._fail(TOO_SLOW, self._slow_since)
            self._slow_since = _NAN

    def _end_pass(self, t: float, cause: str) -> None:
        """cause: completed, reversed, stopped, left (the card no longer covers the head in the slot), finished."""
        if cause in ("stopped", "reversed"):
            # Slowing down into a stop or a turn is that stop or turn, not a too-slow pass.
            began = t
            for since in (self._still_since, self._slow_since):
                if math.isfinite(since):
                    began = min(began, since)
            self._fail(STOPPED if cause == "stopped" else REVERSED, began)
            self._slow_since = _NAN
        if math.isfinite(self._slow_since):
            self._fail(TOO_SLOW, self._slow_since)
        if math.isfinite(self._offset_lost_since):
            # Off the track and then gone: the card was pulled out of the slot mid-pass.
            self._fail(INCOMPLETE if cause == "left" else LOST_CONTACT, self._offset_lost_since)
        if cause in ("left", "finished"):
            self._fail(INCOMPLETE, t)
        reason = INCOMPLETE if self._partial else self._fail_reason
        end_t = float(self._last_t)  # the last step the card covered the head
        duration = end_t - self._anchor_t
        mean = float(self._dir * (self._last_u - self._anchor_u) / duration) if duration > 0 else _NAN
        slide = None
        if math.isfinite(self._x_up) and self._x_up != 0:
            slide = "top_down" if self._dir * self._x_up > 0 else "bottom_up"
        self._attempts.append(Attempt(
            direction=self._dir, reason=reason,
            speed_min=float(self._vmin) if self._vmin <= self._vmax else _NAN, speed_mean=mean,
            speed_max=float(self._vmax) if self._vmin <= self._vmax else _NAN,
            t_start=float(self._anchor_t), t_end=end_t, slide=slide, partial=self._partial))
        if reason is None:
            self._read = True
            self._message = self.stripe.message


# --------------------------------------------------------------------------------------------- the Drake system
@dc.dataclass(frozen=True)
class ReaderSegment:
    """A card segment as the oracle needs it (card.CardSegment has these fields too)."""

    body_index: int
    x_range: Tuple[float, float]  # m, in C
    z_range: Tuple[float, float]  # m, in C
    p_CBo: Tuple[float, float, float]  # m, the body origin in C (axes parallel to C at zero bend)


@dc.dataclass(frozen=True)
class HeadObservation:
    """What the head sees at one instant (the ReadModel.step arguments, less time)."""

    u: float
    stripe_gap: float
    track_offset: float
    facing: bool
    in_slot: bool
    x_up: float


@dc.dataclass(frozen=True)
class _TrackPiece:
    body_index: int
    x_lo: float  # m, the segment's x-extent in its body frame B
    x_hi: float
    y_stripe: float  # m, the stripe surface's y in B
    z_track: float  # m, the track centre line's z in B
    x_CBo: float  # m, to turn x_B back into x_C
    z_CBo: float


_HINGE_SLACK = 1.0e-3  # m: a bent card opens wedges between segments; the head in one still reads a neighbour


class CardReaderOracle(LeafSystem):
    """The swipe reader as a 500 Hz system: observes the card's segment poses, runs a ReadModel.

    Input ports:
      body_poses: abstract std::vector<RigidTransform> indexed by BodyIndex (MultibodyPlant's body_poses).
    Output ports:
      read: 1-vector, 1.0 once a full pass has read (latched until Reset), else 0.0.
      message: abstract str, the decoded track data once read, "" before.
      status: abstract ReaderStatus (read, message, attempts with reason and speed min/mean/max, last_reason,
        in_pass, speed).
    State: one abstract ReadModel, updated by a periodic unrestricted update every `reader.period` s. The
    outputs depend on the state only (no direct feedthrough), so `read` can feed back to the sequencer.

    Construction: stripe (StripeSpec), reader (ReaderSpec), X_WR (the reader frame in world), segments (objects
    with body_index, x_range, z_range, p_CBo in C, m; e.g. card.CardSegment after add_card).
    The head point is H = (0, head_wall * slot_gap / 2, head_height) in R, y_H = -head_wall * y_R.

    Cost per update: the geometry is plain-float arithmetic on the few bodies that carry the track or the bottom
    edge (never numpy on the whole pose list). The in-slot test runs first, and a card whose bottom edge is not
    in the slot skips the head geometry (the ReadModel ignores it then); a card far from the slot is rejected
    from one body's position and a bound on the card's extent.
    """

    def __init__(self, stripe: StripeSpec, reader: ReaderSpec, X_WR: RigidTransform, segments: Sequence):
        super().__init__()
        self._model_prototype = ReadModel(stripe, reader)
        self._stripe = stripe
        self._reader = reader
        pieces, bottoms, z_lo, z_hi = _precompute_segments(stripe, segments)
        self._card_z_lo, self._card_z_hi = z_lo, z_hi
        # Track pieces as float tuples: (body, x_lo, x_hi, y_stripe, z_track, x_CBo, z_CBo).
        self._pieces = [(p.body_index, float(p.x_lo), float(p.x_hi), float(p.y_stripe), float(p.z_track),
                         float(p.x_CBo), float(p.z_CBo)) for p in pieces]
        # Bottom edges: every sample point of a body lies on one line of its frame B, (x, y_B, z_B).
        self._bottom_edges = [(body, [float(x) for x in P_B[0]], float(P_B[1, 0]), float(P_B[2, 0]))
                              for body, P_B in bottoms]
        self._bodies = sorted({p[0] for p in self._pieces} | {b[0] for b in self._bottom_edges})
        self._anchor, self._anchor_reach = _far_rejection_bound(segments, self._bottom_edges[0][0])
        X_WR = RigidTransform(X_WR)
        self._X_RW = _rows(X_WR.inverse())
        R_WR = X_WR.rotation().matrix()
        self._p_WH = tuple(X_WR.multiply(np.array([0.0, reader.head_wall * reader.slot_gap / 2,
                                                   reader.head_height])).tolist())
        self._y_WH = tuple((R_WR[:, 1] * -reader.head_wall).tolist())
        self._x_WR = tuple(R_WR[:, 0].tolist())
        self._slot_half_length = reader.slot_length / 2
        self._slot_half_gap = reader.slot_gap / 2
        self._slot_depth = reader.slot_depth

        self._poses_port = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self._model_index = self.DeclareAbstractState(AbstractValue.Make(ReadModel(stripe, reader)))
        self.DeclarePeriodicUnrestrictedUpdateEvent(reader.period, 0.0, self._UpdateModel)
        state_only = {self.abstract_state_ticket(self._model_index)}
        self.DeclareVectorOutputPort("read", BasicVector(1), self._CalcRead, prerequisites_of_calc=state_only)
        self.DeclareAbstractOutputPort("message", lambda: AbstractValue.Make(""), self._CalcMessage,
                                       prerequisites_of_calc=state_only)
        self.DeclareAbstractOutputPort("status", lambda: AbstractValue.Make(self._model_prototype.status()),
                                       self._CalcStatus, prerequisites_of_calc=state_only)

    # ------------------------------------------------------------------ public
    def Reset(self, context: Context) -> None:
        """Clears the read latch and the attempts (context: this system's context)."""
        context.get_mutable_abstract_state(self._model_index).set_value(ReadModel(self._stripe, self._reader))

    def Finish(self, context: Context) -> None:
        """The episode ended at context's time: records missed_slot / incomplete (see ReadModel.finish)."""
        model = _copy_model(context.get_abstract_state(self._model_index).get_value())
        model.finish(context.get_time())
        context.get_mutable_abstract_state(self._model_index).set_value(model)

    def GetStatus(self, context: Context) -> ReaderStatus:
        return self._model(context).status()

    def GetReadModel(self, context: Context) -> ReadModel:
        """A copy of the ReadModel in `context` (changing it does not change the context)."""
        return _copy_model(self._model(context))

    def Observe(self, body_poses: Sequence[RigidTransform]) -> HeadObservation:
        """The head's view of the card for these body poses (what the periodic update feeds the model; the
        update skips u, stripe_gap, track_offset, facing and x_up when in_slot is False, as the model does)."""
        rows = self._body_rows(body_poses)
        u, gap, offset, facing, x_up = self._observe_stripe(rows)
        return HeadObservation(u=u, stripe_gap=gap, track_offset=offset, facing=facing,
                               in_slot=self._card_in_slot(rows), x_up=x_up)

    # ---------------------------------------------------------------- private
    def _model(self, context: Context) -> ReadModel:
        return context.get_abstract_state(self._model_index).get_value()

    def _UpdateModel(self, context: Context, state: State) -> EventStatus:
        u, gap, offset, facing, in_slot, x_up = self.ModelInputs(self._poses_port.Eval(context))
        # `state` holds Drake's own copy of the model, so stepping it in place leaves `context` untouched.
        model = state.get_mutable_abstract_state(self._model_index).get_mutable_value()
        model.step(context.get_time(), u, gap, offset, facing, in_slot, x_up)
        return EventStatus.Succeeded()

    def ModelInputs(self, body_poses) -> Tuple[float, float, float, bool, bool, float]:
        """(u, stripe_gap, track_offset, facing, in_slot, x_up): what one periodic update feeds ReadModel.step
        for these body poses (reader_batch.BatchedReaderOracle feeds the same, sample by sample)."""
        rows = self._body_rows_if_near(body_poses)
        in_slot = rows is not None and self._card_in_slot(rows)
        # Out of the slot the model only notes that the head is not covered: the head geometry is not needed.
        u, gap, offset, facing, x_up = self._observe_stripe(rows) if in_slot else _NO_OBSERVATION
        return u, gap, offset, facing, in_slot, x_up

    def _body_rows(self, poses) -> dict:
        """{body index: its pose X_WB as three float rows [R | p]} for the bodies the oracle looks at."""
        return {body: poses[body].GetAsMatrix34().tolist() for body in self._bodies}

    def _body_rows_if_near(self, poses) -> Optional[dict]:
        """_body_rows, or None when the anchor body is so far from the slot that no point of the card can be in
        it (the in-slot test would be False)."""
        m = poses[self._anchor].GetAsMatrix34().tolist()
        x, y, z = _transform_point(self._X_RW, m[0][3], m[1][3], m[2][3])
        dx = max(abs(x) - self._slot_half_length, 0.0)
        dy = max(abs(y) - self._slot_half_gap, 0.0)
        dz = max(z - self._slot_depth, 0.0)
        if dx * dx + dy * dy + dz * dz > self._anchor_reach * self._anchor_reach:
            return None
        rows = {body: poses[body].GetAsMatrix34().tolist() for body in self._bodies if body != self._anchor}
        rows[self._anchor] = m
        return rows

    def _observe_stripe(self, rows) -> Tuple[float, float, float, bool, float]:
        """(u, stripe_gap, track_offset, facing, x_up) from the piece of track nearest the head along x."""
        hx, hy, hz = self._p_WH
        best = None
        best_outside = best_gap = math.inf
        for piece in self._pieces:
            m = rows[piece[0]]
            dx, dy, dz = hx - m[0][3], hy - m[1][3], hz - m[2][3]
            x = m[0][0] * dx + m[1][0] * dy + m[2][0] * dz  # p_BH = R_WB^T (p_WH - p_WB)
            outside = max(piece[1] - x, x - piece[2], 0.0)
            if outside > _HINGE_SLACK:
                continue
            y = m[0][1] * dx + m[1][1] * dy + m[2][1] * dz
            gap = abs(y - piece[3])
            if outside < best_outside or (outside == best_outside and gap < best_gap):
                z = m[0][2] * dx + m[1][2] * dy + m[2][2] * dz
                best, best_outside, best_gap = (piece, m, x, z), outside, gap
        if best is None:
            return _NO_OBSERVATION
        piece, m, x, z = best
        if not self._card_z_lo <= z + piece[6] <= self._card_z_hi:
            return _NO_OBSERVATION
        yh, xr = self._y_WH, self._x_WR
        facing = m[0][1] * yh[0] + m[1][1] * yh[1] + m[2][1] * yh[2] < 0.0
        x_up = m[0][0] * xr[0] + m[1][0] * xr[1] + m[2][0] * xr[2]
        return x + piece[5], best_gap, z - piece[4], facing, x_up

    def _card_in_slot(self, rows) -> bool:
        """Some point of the card's bottom edge lies in the slot: within its length, between the walls,
        below the top face."""
        half_length, half_gap, depth = self._slot_half_length, self._slot_half_gap, self._slot_depth
        for body, xs, y_B, z_B in self._bottom_edges:
            (ax, ay, az), (bx, by, bz) = _edge_line_in_reader(self._X_RW, rows[body], y_B, z_B)
            # The samples lie on the segment between the end samples: reject a body whose two ends are both
            # beyond the same face of the slot, without looking at the samples in between.
            x0, x1 = ax + bx * xs[0], ax + bx * xs[-1]
            y0, y1 = ay + by * xs[0], ay + by * xs[-1]
            z0, z1 = az + bz * xs[0], az + bz * xs[-1]
            if (z0 >= depth and z1 >= depth) or (y0 >= half_gap and y1 >= half_gap) or \
                    (y0 <= -half_gap and y1 <= -half_gap) or (x0 > half_length and x1 > half_length) or \
                    (x0 < -half_length and x1 < -half_length):
                continue
            for x in xs:
                if abs(ax + bx * x) <= half_length and abs(ay + by * x) < half_gap and az + bz * x < depth:
                    return True
        return False

    def _CalcRead(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, 1.0 if self._model(context).read else 0.0)

    def _CalcMessage(self, context: Context, output: AbstractValue) -> None:
        output.set_value(self._model(context).message or "")

    def _CalcStatus(self, context: Context, output: AbstractValue) -> None:
        output.set_value(self._model(context).status())


_NO_OBSERVATION = (_NAN, _NAN, _NAN, False, _NAN)


def _rows(X: RigidTransform) -> list:
    return X.GetAsMatrix34().tolist()


def _transform_point(m, x, y, z) -> Tuple[float, float, float]:
    return (m[0][0] * x + m[0][1] * y + m[0][2] * z + m[0][3],
            m[1][0] * x + m[1][1] * y + m[1][2] * z + m[1][3],
            m[2][0] * x + m[2][1] * y + m[2][2] * z + m[2][3])


def _edge_line_in_reader(m_RW, m_WB, y_B, z_B):
    """The line {(x, y_B, z_B) in B} in R as (point at x = 0, direction per unit x): P_R(x) = a + b x."""
    # Column x of R_WB, and the point (0, y_B, z_B) of B, in W; then both in R.
    bw = (m_WB[0][0], m_WB[1][0], m_WB[2][0])
    aw = (m_WB[0][1] * y_B + m_WB[0][2] * z_B + m_WB[0][3],
          m_WB[1][1] * y_B + m_WB[1][2] * z_B + m_WB[1][3],
          m_WB[2][1] * y_B + m_WB[2][2] * z_B + m_WB[2][3])
    a = _transform_point(m_RW, *aw)
    b = (m_RW[0][0] * bw[0] + m_RW[0][1] * bw[1] + m_RW[0][2] * bw[2],
         m_RW[1][0] * bw[0] + m_RW[1][1] * bw[1] + m_RW[1][2] * bw[2],
         m_RW[2][0] * bw[0] + m_RW[2][1] * bw[1] + m_RW[2][2] * bw[2])
    return a, b


def _far_rejection_bound(segments, anchor_body: int) -> Tuple[int, float]:
    """(anchor body, reach): every point of the card lies within `reach` of the anchor body's origin, however
    the card bends. card.py's hinges keep each segment rigid and join neighbours along their shared edges, so a
    path along the card between two of its points keeps its flat length, at most the card's length plus its
    height; the anchor's origin is within its farthest corner of its own segment. Doubled: segments whose
    hinges are not on their edges, and margin; the bound only matters for a card tens of cm from the slot."""
    segments = list(segments)
    x_lo = min(s.x_range[0] for s in segments)
    x_hi = max(s.x_range[1] for s in segments)
    z_lo = min(s.z_range[0] for s in segments)
    z_hi = max(s.z_range[1] for s in segments)
    anchor = next(s for s in segments if int(s.body_index) == anchor_body)
    p = np.asarray(anchor.p_CBo, dtype=float)
    corners = [np.array([x, 0.0, z]) for x in anchor.x_range for z in anchor.z_range]
    to_own_material = max(float(np.linalg.norm(c - p)) for c in corners)
    return anchor_body, 2.0 * ((x_hi - x_lo) + (z_hi - z_lo) + to_own_material)


def _copy_model(model: ReadModel) -> ReadModel:
    return model.__copy__()


_EDGE_SAMPLE_SPACING = 2.0e-3  # m along the bottom edge for the in-slot test; finer than the slot's ends matter


def _precompute_segments(stripe: StripeSpec, segments: Sequence):
    """Track pieces (segments whose height range holds the track centre line) and bottom-edge sample points,
    both in each segment's body frame; and the card's height range in C."""
    segments = list(segments)
    _check(len(segments) > 0, "segments", "at least one card segment", segments)
    for i, seg in enumerate(segments):
        for name in ("body_index", "x_range", "z_range", "p_CBo"):
            _check(hasattr(seg, name), f"segments[{i}]", f"an object with {name}", seg)
        try:
            body_index = int(seg.body_index)
        except (TypeError, ValueError):
            body_index = -1
        _check(body_index >= 0, f"segments[{i}].body_index",
               "a BodyIndex >= 0 (filled in when the card was added to the plant)", seg.body_index)
        _check(len(seg.x_range) == 2 and seg.x_range[0] < seg.x_range[1], f"segments[{i}].x_range",
               "(xmin, xmax) with xmin < xmax (m, in C)", seg.x_range)
        _check(len(seg.z_range) == 2 and seg.z_range[0] < seg.z_range[1], f"segments[{i}].z_range",
               "(zmin, zmax) with zmin < zmax (m, in C)", seg.z_range)
        _check(np.shape(seg.p_CBo) == (3,) and np.all(np.isfinite(seg.p_CBo)), f"segments[{i}].p_CBo",
               "3 finite numbers (m, in C)", seg.p_CBo)
    z_lo = min(s.z_range[0] for s in segments)
    z_hi = max(s.z_range[1] for s in segments)
    pieces, bottoms = [], []
    for seg in segments:
        p = np.asarray(seg.p_CBo, dtype=float)
        if seg.z_range[0] <= stripe.track_z <= seg.z_range[1]:
            pieces.append(_TrackPiece(body_index=int(seg.body_index), x_lo=seg.x_range[0] - p[0],
                                      x_hi=seg.x_range[1] - p[0], y_stripe=stripe.face_y - p[1],
                                      z_track=stripe.track_z - p[2], x_CBo=float(p[0]), z_CBo=float(p[2])))
        if seg.z_range[0] <= z_lo + 1e-9:
            n = max(2, int(math.ceil((seg.x_range[1] - seg.x_range[0]) / _EDGE_SAMPLE_SPACING)) + 1)
            x = np.linspace(seg.x_range[0], seg.x_range[1], n)
            P_C = np.vstack([x, np.zeros(n), np.full(n, z_lo)])
            bottoms.append((int(seg.body_index), P_C - p[:, None]))
    _check(len(pieces) > 0, "segments", f"a segment whose z_range holds the track (z_C = {stripe.track_z} m)",
           [s.z_range for s in segments])
    return pieces, bottoms, z_lo, z_hi


def segments_on_plant(plant, card_segments: Sequence, model_instance=None) -> List[ReaderSegment]:
    """ReaderSegments for card segments given by body_name (body indices looked up in `plant`)."""
    out = []
    for seg in card_segments:
        body = (plant.GetBodyByName(seg.body_name) if model_instance is None
                else plant.GetBodyByName(seg.body_name, model_instance))
        out.append(ReaderSegment(body_index=int(body.index()), x_range=tuple(seg.x_range),
                                 z_range=tuple(seg.z_range), p_CBo=tuple(float(v) for v in seg.p_CBo)))
    return out
