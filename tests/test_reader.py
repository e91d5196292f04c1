"""Tests of the card reader (cardswipe_drake/reader.py).

ReadModel tests are kinematic: the stripe's trajectory past the head is scripted (no arm, no plant), so each
reason can be produced on purpose. Expected values come from the scripts (the speeds and positions we put in),
never from the model's own output.

CardReaderOracle tests run the real LeafSystem in a Simulator. The card's body poses come from a small scripted
source system (a stand-in for MultibodyPlant's body_poses port: a rigid card moved kinematically along the slot),
so these test the geometry and the wiring, not contact physics.
"""

import math

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from cardswipe_drake.reader.oracle import CardReaderOracle, ReaderSegment
from cardswipe_drake.reader.read_model import (INCOMPLETE, LOST_CONTACT, MISSED_SLOT, REVERSED, STOPPED, TOO_FAST, TOO_SLOW,
                                               WRONG_ORIENTATION, ATTEMPT_SIZE, ReadModel)
from cardswipe_drake.reader.stripe import ReaderSpec, ReaderSpecError, StripeSpec
from cardswipe_drake.scenario import load_scenario, with_station
from cardswipe_drake.station.build import build_station
from cardswipe_drake.tasks.card_swipe import oracle_capacity

DT = 0.002
STRIPE = StripeSpec()
# The oracle tests below put the head in the -y_R wall (the default scenario's is +1; ReadModel has no walls).
SPEC = ReaderSpec(head_wall=-1)
A, B = STRIPE.region_start_x, STRIPE.region_end_x  # the encoded region along x_C
GOOD_GAP = 0.05e-3  # m: the stripe pressed lightly against the head
OUTSIDE = 40e-3  # m: |u| beyond the encoded region at either end, still on the card (|x_C| < 42.8 mm)


# ----------------------------------------------------------------------------------------------- scripting
def path(u0, *legs):
    """u values every DT from u0 through legs of (target, speed > 0): each leg moves at exactly its speed
    and ends on the first step at or past its target (so the speed never has a short step)."""
    us = [u0]
    for target, speed in legs:
        d = 1.0 if target > us[-1] else -1.0
        while d * (target - us[-1]) > 0:
            us.append(us[-1] + d * speed * DT)
    return us


def dwell(u, duration):
    return [u] * int(round(duration / DT))


def feed(model, us, t0=0.0, gap=GOOD_GAP, offset=0.0, facing=True, in_slot=True, x_up=-1.0):
    """Steps the model through u values; gap/offset/facing/in_slot are scalars or same-length sequences.
    Returns the time after the last step."""
    n = len(us)

    def at(value, i):
        return value[i] if isinstance(value, (list, tuple, np.ndarray)) else value

    for i in range(n):
        model.step(t0 + i * DT, us[i], at(gap, i), at(offset, i), at(facing, i), at(in_slot, i), x_up)
    return t0 + n * DT


def full_pass(direction, speed):
    """A card parked on its leading zeros, swiped at constant speed over the whole region, then parked."""
    start, end = (-OUTSIDE, OUTSIDE) if direction > 0 else (OUTSIDE, -OUTSIDE)
    us = path(start, (end, speed))
    return dwell(start, 0.05) + us + dwell(us[-1], 0.05)


def only_attempt(model):
    attempts = model.attempts
    assert len(attempts) == 1, attempts
    return attempts[0]


# ------------------------------------------------------------------------------------------- reads
def test_top_down_pass_reads_and_releases_the_message():
    model = ReadModel(STRIPE, SPEC)
    # x_up = -1: x_C points down the slot, so u decreasing means the card moves down (top-down).
    feed(model, full_pass(-1, 0.3), x_up=-1.0)
    assert model.read and model.message == STRIPE.message
    attempt = only_attempt(model)
    assert attempt.reason is None and attempt.direction == -1 and attempt.slide == "top_down"
    assert attempt.speed_min == pytest.approx(0.3, rel=0.02)
    assert attempt.speed_max == pytest.approx(0.3, rel=0.02)
    assert attempt.speed_mean == pytest.approx(0.3, rel=0.02)
    assert model.last_reason is None


def test_bottom_up_pass_reads():
    model = ReadModel(STRIPE, SPEC)
    feed(model, full_pass(+1, 0.3), x_up=-1.0)
    assert model.read and model.message == STRIPE.message
    attempt = only_attempt(model)
    assert attempt.direction == +1 and attempt.slide == "bottom_up"


def test_message_is_released_only_when_the_whole_region_has_passed():
    model = ReadModel(STRIPE, SPEC)
    us = full_pass(+1, 0.3)
    last_inside = max(i for i, u in enumerate(us) if u <= B)
    feed(model, us[:last_inside + 1])
    assert not model.read and model.message is None and model.attempts == []
    feed(model, us[last_inside + 1:], t0=(last_inside + 1) * DT)
    assert model.read and model.message == STRIPE.message


def test_slow_but_valid_pass_reads():
    model = ReadModel(STRIPE, SPEC)
    feed(model, full_pass(+1, 1.1 * SPEC.speed_min))
    assert model.read, model.attempts


def test_fast_but_valid_pass_reads():
    model = ReadModel(STRIPE, SPEC)
    feed(model, full_pass(-1, 0.95 * SPEC.speed_max))
    assert model.read, model.attempts


def test_noise_on_u_and_a_card_parked_before_the_pass_are_tolerated():
    rng = np.random.default_rng(7)
    model = ReadModel(STRIPE, SPEC)
    # Parked 3 mm before the region for 0.3 s, then swiped; 20 um of position noise throughout.
    us = dwell(A - 3e-3, 0.3) + path(A - 3e-3, (OUTSIDE, 0.25))
    us += dwell(us[-1], 0.05)
    noisy = list(np.asarray(us) + rng.normal(0.0, 20e-6, len(us)))
    feed(model, noisy)
    assert model.read
    assert len(model.attempts) == 1


def test_card_parked_on_the_first_millimetre_of_the_region_then_swiped_reads():
    rng = np.random.default_rng(11)
    model = ReadModel(STRIPE, SPEC)
    # It slid in from its leading zeros and stopped 0.4 mm into the region (before start_travel).
    us = path(-OUTSIDE, (A + 0.4e-3, 0.1))
    us += dwell(us[-1], 0.3)
    swipe_starts = len(us) * DT
    us += path(us[-1], (OUTSIDE, 0.3))
    us += dwell(us[-1], 0.05)
    feed(model, list(np.asarray(us) + rng.normal(0.0, 20e-6, len(us))))
    attempt = only_attempt(model)
    assert attempt.reason is None, attempt
    # The attempt is the swipe: the time parked is not part of it.
    assert swipe_starts - 2 * DT <= attempt.t_start <= swipe_starts + 2 * DT
    assert attempt.speed_max == pytest.approx(0.3, rel=0.05)


def test_dithering_at_the_region_edge_is_not_an_attempt():
    rng = np.random.default_rng(3)
    model = ReadModel(STRIPE, SPEC)
    # The card sits right on the region's start (noise takes it in and out), is pulled back, then swiped.
    us = dwell(A, 0.4)
    us = list(np.asarray(us) + rng.normal(0.0, 50e-6, len(us)))
    us += path(us[-1], (-OUTSIDE, 0.05))
    us += dwell(us[-1], 0.05) + path(us[-1], (OUTSIDE, 0.4))
    feed(model, us)
    assert model.read
    assert len(model.attempts) == 1


def test_speed_profile_is_measured_for_a_two_speed_pass():
    model = ReadModel(STRIPE, SPEC)
    mid = 0.0
    us = dwell(-OUTSIDE, 0.05) + path(-OUTSIDE, (mid, 0.2), (OUTSIDE, 0.5))
    us += dwell(us[-1], 0.05)
    feed(model, us)
    attempt = only_attempt(model)
    assert attempt.reason is None
    assert attempt.speed_min == pytest.approx(0.2, rel=0.03)
    assert attempt.speed_max == pytest.approx(0.5, rel=0.03)
    # Net speed over the pass: the pass runs from the region's start to just past its end.
    expected_mean = (B - A) / ((mid - A) / 0.2 + (B - mid) / 0.5)
    assert attempt.speed_mean == pytest.approx(expected_mean, rel=0.05)


def test_read_is_latched_through_later_failures_until_reset():
    model = ReadModel(STRIPE, SPEC)
    t = feed(model, full_pass(+1, 0.3))
    feed(model, path(OUTSIDE, (-OUTSIDE, 2.5 * SPEC.speed_max)), t0=t)  # a second, too-fast pass
    assert model.read and model.message == STRIPE.message
    assert [a.reason for a in model.attempts] == [None, TOO_FAST]
    model.reset()
    assert not model.read and model.message is None and model.attempts == []


# ------------------------------------------------------------------------------------------- reasons
def test_too_slow():
    model = ReadModel(STRIPE, SPEC)
    feed(model, full_pass(+1, 0.8 * SPEC.speed_min))
    attempt = only_attempt(model)
    assert attempt.reason == TOO_SLOW and not model.read and model.message is None
    assert attempt.speed_max == pytest.approx(0.8 * SPEC.speed_min, rel=0.03)


def test_too_slow_for_a_stretch_in_mid_pass():
    model = ReadModel(STRIPE, SPEC)
    slow = 0.6 * SPEC.speed_min
    us = dwell(-OUTSIDE, 0.05) + path(-OUTSIDE, (-10e-3, 0.3), (0.0, slow), (OUTSIDE, 0.3))
    feed(model, us)
    attempt = only_attempt(model)
    assert attempt.reason == TOO_SLOW and not model.read
    assert attempt.speed_min == pytest.approx(slow, rel=0.05)


def test_too_fast():
    model = ReadModel(STRIPE, SPEC)
    feed(model, full_pass(-1, 1.1 * SPEC.speed_max))
    attempt = only_attempt(model)
    assert attempt.reason == TOO_FAST and not model.read and model.message is None
    assert attempt.speed_max == pytest.approx(1.1 * SPEC.speed_max, rel=0.03)


def test_stopped_mid_pass_and_the_rest_of_that_pass_is_no_new_attempt():
    model = ReadModel(STRIPE, SPEC)
    us = dwell(-OUTSIDE, 0.05) + path(-OUTSIDE, (0.0, 0.3))
    us += dwell(us[-1], 0.1) + path(us[-1], (OUTSIDE, 0.3))
    feed(model, us)
    assert only_attempt(model).reason == STOPPED and not model.read


def test_reversed_mid_pass():
    model = ReadModel(STRIPE, SPEC)
    us = dwell(-OUTSIDE, 0.05) + path(-OUTSIDE, (5e-3, 0.3), (-OUTSIDE, 0.3))
    feed(model, us)
    assert only_attempt(model).reason == REVERSED and not model.read


def test_lost_contact_when_the_stripe_lifts_off_the_head():
    model = ReadModel(STRIPE, SPEC)
    us = full_pass(+1, 0.3)
    gaps = [2 * SPEC.max_stripe_gap if abs(u) < 1.5e-3 else GOOD_GAP for u in us]  # ~10 ms off the head
    feed(model, us, gap=gaps)
    assert only_attempt(model).reason == LOST_CONTACT and not model.read


def test_lost_contact_when_the_card_rides_up_off_the_track_and_back():
    model = ReadModel(STRIPE, SPEC)
    us = full_pass(-1, 0.3)
    offsets = [-2 * SPEC.head_window if abs(u) < 3e-3 else 0.0 for u in us]
    feed(model, us, offset=offsets)
    assert only_attempt(model).reason == LOST_CONTACT and not model.read


def test_wrong_orientation():
    model = ReadModel(STRIPE, SPEC)
    # Flipped, the stripe is on the far face: a card's thickness (0.76 mm) from the head.
    feed(model, full_pass(+1, 0.3), gap=0.81e-3, facing=False)
    assert only_attempt(model).reason == WRONG_ORIENTATION and not model.read


def test_incomplete_when_the_card_is_withdrawn_mid_pass():
    model = ReadModel(STRIPE, SPEC)
    # Half-way along, the card is pulled up out of the slot at 0.3 m/s (0.6 mm a step) while still sliding:
    # off the track, then (its bottom edge above the head, 9.855 mm up) no longer over the head at all.
    us = dwell(-OUTSIDE, 0.05) + path(-OUTSIDE, (OUTSIDE, 0.3))
    i_pull = next(i for i, u in enumerate(us) if u >= 0.0)
    lift = [max(0.0, 0.6e-3 * (i - i_pull)) for i in range(len(us))]
    us = [u if h < 9.855e-3 else math.nan for u, h in zip(us, lift)]
    feed(model, us, offset=[-h for h in lift], in_slot=[h < SPEC.slot_depth for h in lift])
    assert only_attempt(model).reason == INCOMPLETE and not model.read


def test_incomplete_when_the_episode_ends_mid_pass():
    model = ReadModel(STRIPE, SPEC)
    t = feed(model, dwell(-OUTSIDE, 0.05) + path(-OUTSIDE, (0.0, 0.3)))
    assert model.attempts == [] and model.in_pass
    model.finish(t)
    assert only_attempt(model).reason == INCOMPLETE


def test_incomplete_when_the_pass_begins_inside_the_region():
    model = ReadModel(STRIPE, SPEC)
    # Inserted into the slot with the head already half-way along the stripe, then slid out.
    us = [math.nan] * 10 + dwell(0.0, 0.1) + path(0.0, (OUTSIDE, 0.3))
    feed(model, us, in_slot=[not math.isnan(u) for u in us])
    attempt = only_attempt(model)
    assert attempt.reason == INCOMPLETE and attempt.partial and not model.read


def test_missed_slot_when_the_card_never_enters_the_slot():
    model = ReadModel(STRIPE, SPEC)
    t = feed(model, full_pass(+1, 0.3), in_slot=False)
    assert model.attempts == []
    model.finish(t)
    model.finish(t + DT)  # idempotent
    assert only_attempt(model).reason == MISSED_SLOT and model.last_reason == MISSED_SLOT


def test_finish_after_a_card_that_sat_in_the_slot_without_a_pass_is_incomplete():
    model = ReadModel(STRIPE, SPEC)
    t = feed(model, dwell(-OUTSIDE, 0.2))
    model.finish(t)
    assert only_attempt(model).reason == INCOMPLETE


# ------------------------------------------------------------------------------------------- validation
@pytest.mark.parametrize("kwargs, field", [
    (dict(head_wall=0), "reader.head_wall"),
    (dict(speed_min=2.0), "reader.speed_min"),
    (dict(stop_time=-0.01), "reader.stop_time"),
    (dict(max_stripe_gap=float("nan")), "reader.max_stripe_gap"),
    (dict(head_height=0.02), "reader.head_height"),
    (dict(stop_speed=0.1), "reader.stop_speed"),
    (dict(reverse_distance=2e-3), "reader.reverse_distance"),
    (dict(speed_window=0.001), "reader.speed_window"),
])
def test_reader_spec_rejects_bad_fields_by_name(kwargs, field):
    with pytest.raises(ReaderSpecError, match=field):
        ReaderSpec(**kwargs)


@pytest.mark.parametrize("kwargs, field", [
    (dict(message=""), "stripe.message"),
    (dict(region_start_x=0.04), "stripe.region_start_x"),
    (dict(track_width=0.0), "stripe.track_width"),
])
def test_stripe_spec_rejects_bad_fields_by_name(kwargs, field):
    with pytest.raises(ReaderSpecError, match=field):
        StripeSpec(**kwargs)


def test_oracle_rejects_segments_without_the_track():
    upper_only = ReaderSegment(body_index=1, x_range=(-0.0428, 0.0428), z_range=(0.02, 0.054), p_CBo=(0, 0, 0.02))
    with pytest.raises(ReaderSpecError, match="segments"):
        CardReaderOracle(STRIPE, SPEC, RigidTransform(), [upper_only])


# ------------------------------------------------------------------------------------------- the LeafSystem
GAP = SPEC.slot_gap
# The reader as the workcell mounts it: x_R up, z_R toward the robot (-x world), turned 20 degrees about z.
X_WR = RigidTransform(RotationMatrix.MakeZRotation(np.radians(20.0))
                      @ RotationMatrix(np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])),
                      [0.7, 0.1, 0.4])
# Head in the -y_R wall (y_H = +y_R). Stripe facing it: C turned by pi about z_R (x_C = -x_R, y_C = -y_R).
R_RC_GOOD = RotationMatrix.MakeZRotation(np.pi)
R_RC_FLIPPED = RotationMatrix()
# Card centre across the gap: its head-side face 0.05 mm off the head wall.
Y_CARD = -GAP / 2 + GOOD_GAP + 0.38e-3
RIGID_CARD = [ReaderSegment(body_index=1, x_range=(-42.8e-3, 42.8e-3), z_range=(0.0, 53.98e-3), p_CBo=(0, 0, 0))]


class ScriptedCardPoses(LeafSystem):
    """Scripted stand-in for MultibodyPlant's body_poses output: body 0 is the world, bodies 1.. the card's
    segments; the card frame C slides along x_R at `speed` (m/s, signed) from x_R = x0 with orientation R_RC."""

    def __init__(self, R_RC, x0, speed, z_R=0.0, segments=RIGID_CARD):
        super().__init__()
        self._R_RC, self._x0, self._speed, self._z = R_RC, x0, speed, z_R
        self._X_CB = [RigidTransform(np.asarray(s.p_CBo, dtype=float)) for s in segments]
        self.DeclareAbstractOutputPort("body_poses", lambda: AbstractValue.Make([RigidTransform()]), self._Calc)

    def X_WC(self, t):
        return X_WR @ RigidTransform(self._R_RC, [self._x0 + self._speed * t, Y_CARD, self._z])

    def _Calc(self, context, output):
        X_WC = self.X_WC(context.get_time())
        output.set_value([RigidTransform()] + [X_WC @ X_CB for X_CB in self._X_CB])


def simulate(source, segments=RIGID_CARD, duration=0.5):
    builder = DiagramBuilder()
    builder.AddSystem(source)
    oracle = builder.AddSystem(CardReaderOracle(STRIPE, SPEC, X_WR, segments))
    builder.Connect(source.get_output_port(), oracle.GetInputPort("body_poses"))
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(duration)
    context = oracle.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    return oracle, context


def test_oracle_reads_a_rigid_card_swiped_top_down_at_0_3_m_per_s():
    oracle, context = simulate(ScriptedCardPoses(R_RC_GOOD, x0=0.075, speed=-0.3))
    assert oracle.GetOutputPort("read").Eval(context)[0] == 1.0
    assert oracle.GetOutputPort("message").Eval(context) == STRIPE.message
    status = oracle.GetOutputPort("status").Eval(context)
    assert len(status.attempts) == 1
    attempt = status.attempts[0]
    assert attempt.reason is None and attempt.slide == "top_down"
    assert attempt.speed_mean == pytest.approx(0.3, rel=0.01)
    oracle.Reset(context)
    assert oracle.GetOutputPort("read").Eval(context)[0] == 0.0
    assert oracle.GetStatus(context).attempts == ()


def test_oracle_reads_bottom_up_on_a_two_segment_card():
    # The card split at x_C = 0 into two bodies (origins at different points of C): u must stay continuous.
    two = [ReaderSegment(1, (-42.8e-3, 0.0), (0.0, 53.98e-3), (-10e-3, 0.0, 0.0)),
           ReaderSegment(2, (0.0, 42.8e-3), (0.0, 53.98e-3), (10e-3, 0.0, 2e-3))]
    oracle, context = simulate(ScriptedCardPoses(R_RC_GOOD, x0=-0.075, speed=0.3, segments=two), segments=two)
    status = oracle.GetStatus(context)
    assert status.read, status.attempts
    assert status.attempts[0].slide == "bottom_up"


def test_oracle_flipped_card_does_not_read():
    oracle, context = simulate(ScriptedCardPoses(R_RC_FLIPPED, x0=0.075, speed=-0.3))
    assert oracle.GetOutputPort("read").Eval(context)[0] == 0.0
    assert oracle.GetOutputPort("message").Eval(context) == ""
    status = oracle.GetStatus(context)
    assert [a.reason for a in status.attempts] == [WRONG_ORIENTATION]


def test_oracle_card_above_the_slot_is_missed_slot():
    # Swiped 2 mm above the reader's top face: never in the slot, the head never under the card.
    oracle, context = simulate(ScriptedCardPoses(R_RC_GOOD, x0=0.075, speed=-0.3, z_R=SPEC.slot_depth + 2e-3))
    oracle.Finish(context)
    assert [a.reason for a in oracle.GetStatus(context).attempts] == [MISSED_SLOT]


def test_oracle_observation_geometry():
    oracle = CardReaderOracle(STRIPE, SPEC, X_WR, RIGID_CARD)
    # Good orientation, card 10 mm along +x_R and lifted 1 mm: the head is at x_C = +10 mm (x_C = -x_R) and
    # 1 mm below the track's centre line.
    X_WC = X_WR @ RigidTransform(R_RC_GOOD, [10e-3, Y_CARD, 1e-3])
    obs = oracle.Observe([RigidTransform(), X_WC])
    assert obs.u == pytest.approx(10e-3, abs=1e-9)
    assert obs.track_offset == pytest.approx(-1e-3, abs=1e-9)
    assert obs.stripe_gap == pytest.approx(GOOD_GAP, abs=1e-9)
    assert obs.facing and obs.in_slot and obs.x_up == pytest.approx(-1.0)
    # Flipped: the stripe is on the far face, a card's thickness farther away.
    X_WC = X_WR @ RigidTransform(R_RC_FLIPPED, [10e-3, Y_CARD, 0.0])
    obs = oracle.Observe([RigidTransform(), X_WC])
    assert obs.u == pytest.approx(-10e-3, abs=1e-9)
    assert obs.stripe_gap == pytest.approx(GOOD_GAP + 0.76e-3, abs=1e-9)
    assert not obs.facing
    # The card held beside the reader (3 mm outside the -y_R wall's gap edge) is not in the slot.
    X_WC = X_WR @ RigidTransform(R_RC_GOOD, [10e-3, -GAP / 2 - 3e-3, 0.0])
    assert not oracle.Observe([RigidTransform(), X_WC]).in_slot


def test_oracle_connects_to_a_multibody_plants_body_poses():
    # A real plant: one card-sized body welded in the slot at the head; the oracle sees it under the head.
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.multibody.tree import SpatialInertia

    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=DT)
    body = plant.AddRigidBody("card_bottom", SpatialInertia.SolidBoxWithMass(1e-3, 0.0856, 0.00076, 0.054))
    plant.WeldFrames(plant.world_frame(), body.body_frame(), X_WR @ RigidTransform(R_RC_GOOD, [5e-3, Y_CARD, 0.0]))
    plant.Finalize()
    segments = [ReaderSegment(int(body.index()), (-42.8e-3, 42.8e-3), (0.0, 53.98e-3), (0.0, 0.0, 0.0))]
    oracle = builder.AddSystem(CardReaderOracle(STRIPE, SPEC, X_WR, segments))
    builder.Connect(plant.get_body_poses_output_port(), oracle.GetInputPort("body_poses"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    poses = plant.get_body_poses_output_port().Eval(plant.GetMyContextFromRoot(context))
    obs = oracle.Observe(poses)
    assert obs.u == pytest.approx(5e-3, abs=1e-9) and obs.in_slot and obs.facing


def test_oracle_task_ports_report_a_read_and_why_a_pass_failed():
    """The Task interface's ports (tasks.base.OracleHandles): success and successes rise with a read, reason is
    empty; a pass with the stripe facing away leaves success at 0 and says why."""
    oracle, context = simulate(ScriptedCardPoses(R_RC_GOOD, x0=0.075, speed=-0.3))
    assert oracle.GetOutputPort("success").Eval(context)[0] == 1.0
    assert oracle.GetOutputPort("successes").Eval(context)[0] == 1.0
    assert oracle.GetOutputPort("reason").Eval(context) == ""
    oracle, context = simulate(ScriptedCardPoses(R_RC_FLIPPED, x0=0.075, speed=-0.3))
    assert oracle.GetOutputPort("success").Eval(context)[0] == 0.0
    assert oracle.GetOutputPort("successes").Eval(context)[0] == 0.0
    assert oracle.GetOutputPort("reason").Eval(context) == WRONG_ORIENTATION


def test_specs_take_their_defaults_from_the_scenario():
    """One source of truth: the stripe's and the reader's defaults are the default scenario's, and from_config
    follows a changed scenario (a thicker card, another wall, another period)."""
    from cardswipe_drake.scenario import CardConfig, ReaderConfig
    assert ReaderSpec().head_wall == ReaderConfig().head_wall
    assert ReaderSpec().head_height == ReaderConfig().head_height == StripeSpec().track_z
    assert StripeSpec().message == CardConfig().track_data
    card = CardConfig(thickness=1.0e-3, length=0.1)
    stripe = StripeSpec.from_config(card)
    assert stripe.face_y == pytest.approx(0.5e-3) and stripe.region_end_x == pytest.approx(0.05 - 6.9e-3)
    spec = ReaderSpec.from_config(ReaderConfig(head_wall=-1), period=0.001)
    assert spec.head_wall == -1 and spec.period == 0.001


def test_the_read_models_thresholds_come_from_the_scenario():
    """One source of truth: the ReaderSpec the task builds carries the scenario's reader thresholds, so a
    `--set reader.stop_speed=...` reaches the read model."""
    scenario = load_scenario(overrides=["reader.stop_speed=0.03", "reader.speed_window=0.012",
                                        "reader.reverse_distance=0.0004", "reader.start_travel=0.0015"])
    spec = ReaderSpec.from_config(scenario.reader, period=scenario.time_step)
    assert (spec.stop_speed, spec.speed_window, spec.reverse_distance, spec.start_travel) == \
        (0.03, 0.012, 0.0004, 0.0015)
    assert spec.window_steps == 6  # 12 ms at 2 ms


# ------------------------------------------------------------------------------- the model as floats
def test_a_model_rebuilt_from_its_floats_at_every_step_decides_as_one_that_never_was():
    """The oracle keeps the ReadModel in discrete state and rebuilds it each step: across a read, a too-slow
    pass, a reversal, a lost contact and the card leaving the slot, the rebuilt one must end with the same
    attempts (every field) and the same state as a model stepped directly."""
    script = (full_pass(+1, 0.3) + full_pass(-1, 0.03) + path(-OUTSIDE, (0.0, 0.3), (-5e-3, 0.3))
              + dwell(-OUTSIDE, 0.05) + path(-OUTSIDE, (OUTSIDE, 0.3)))
    gaps = [GOOD_GAP] * len(script)
    lost = len(script) - 40
    gaps[lost:lost + 10] = [1e-3] * 10  # a lift off the head late in the last pass
    in_slot = [True] * len(script)
    in_slot[len(script) // 2:len(script) // 2 + 5] = [False] * 5
    direct = ReadModel(STRIPE, SPEC)
    rebuilt = ReadModel(STRIPE, SPEC)
    for i, u in enumerate(script):
        direct.step(i * DT, u, gaps[i], 0.0, True, in_slot[i], -1.0)
        rebuilt = ReadModel.from_values(STRIPE, SPEC, [float(v) for v in rebuilt.state_values()], rebuilt.attempts)
        rebuilt.step(i * DT, u, gaps[i], 0.0, True, in_slot[i], -1.0)
    reasons = [a.reason for a in direct.attempts]
    assert reasons[0] is None and TOO_SLOW in reasons and REVERSED in reasons and LOST_CONTACT in reasons
    assert rebuilt.attempts == direct.attempts
    assert str(rebuilt.state_values()) == str(direct.state_values())  # NaN == NaN as text
    assert rebuilt.read and rebuilt.message == STRIPE.message


class DownAndBack(ScriptedCardPoses):
    """The card swiped down the slot at `speed`, then straight back up over the same stretch: two passes."""

    def X_WC(self, t):
        turn = 0.5
        x = self._x0 + self._speed * (t if t < turn else 2 * turn - t)
        return X_WR @ RigidTransform(self._R_RC, [x, Y_CARD, self._z])


def test_the_oracle_says_when_an_episode_has_more_passes_than_it_holds():
    for max_attempts, passes in ((2, 2), (1, None)):
        builder = DiagramBuilder()
        source = builder.AddSystem(DownAndBack(R_RC_GOOD, x0=0.075, speed=-0.3))
        oracle = builder.AddSystem(CardReaderOracle(STRIPE, SPEC, X_WR, RIGID_CARD, max_attempts=max_attempts))
        builder.Connect(source.get_output_port(), oracle.GetInputPort("body_poses"))
        simulator = Simulator(builder.Build())
        if passes is None:
            with pytest.raises(RuntimeError, match="2 passes in one episode, more than max_attempts = 1"):
                simulator.AdvanceTo(1.0)
        else:
            simulator.AdvanceTo(1.0)
            context = oracle.GetMyContextFromRoot(simulator.get_context())
            assert len(oracle.GetStatus(context).attempts) == passes
            assert oracle.GetOutputPort("successes").Eval(context)[0] == passes  # both directions read
    with pytest.raises(ReaderSpecError, match="max_attempts"):
        CardReaderOracle(STRIPE, SPEC, X_WR, RIGID_CARD, max_attempts=0)


class DownAndBackRepeatedly(ScriptedCardPoses):
    """DownAndBack over and over, one round trip a second: two passes a second."""

    def X_WC(self, t):
        phase = t % 1.0
        x = self._x0 + self._speed * (phase if phase < 0.5 else 1.0 - phase)
        return X_WR @ RigidTransform(self._R_RC, [x, Y_CARD, self._z])


def test_the_card_tasks_oracle_holds_a_pass_on_every_move_of_the_longest_sequence():
    # A sequence of max_moves phase moves has at most three moves per attempt (the attempt and two returns); here
    # each of them is a full pass, which is more than any trial makes, and the task's oracle holds them all.
    max_moves = 30
    builder = DiagramBuilder()
    source = builder.AddSystem(DownAndBackRepeatedly(R_RC_GOOD, x0=0.075, speed=-0.3))
    oracle = builder.AddSystem(CardReaderOracle(STRIPE, SPEC, X_WR, RIGID_CARD,
                                                max_attempts=oracle_capacity(max_moves)))
    builder.Connect(source.get_output_port(), oracle.GetInputPort("body_poses"))
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(3 * max_moves / 2 + 0.25)
    context = oracle.GetMyContextFromRoot(simulator.get_context())
    assert len(oracle.GetStatus(context).attempts) >= 3 * max_moves


def test_the_card_tasks_oracle_grows_with_the_sequencers_bound():
    # The station's oracle takes its capacity from sequencer.max_moves: its attempts table (the second discrete
    # group, 2 + ATTEMPT_SIZE floats per pass) holds at least three passes per phase move.
    for max_moves in (12, 200):
        station = build_station(with_station(load_scenario(overrides=[f"sequencer.max_moves={max_moves}"]),
                                             contact_monitor=False, inspection=False))
        context = station.oracle.system.CreateDefaultContext()
        assert context.get_discrete_state(1).size() >= 2 + ATTEMPT_SIZE * 3 * max_moves
