"""Scripted slides through the full diagram (real plant, hydroelastic contact, the reader oracle)."""

import pytest

from cardswipe_drake.scenario import load_scenario
from cardswipe_drake.runs.simulation import SwipeRequest
from cardswipe_drake.station.build import build_station
from cardswipe_drake.runs.swipe import swipe

MESSAGE = load_scenario().card.track_data


def _swipe(overrides=(), **request):
    return swipe(build_station(load_scenario(overrides=list(overrides))), SwipeRequest(**request))


@pytest.mark.parametrize("direction", ["down", "up"])
def test_a_well_aimed_slide_reads_the_exact_message(direction):
    result = _swipe(direction=direction)
    assert result["read"] and result["message"] == MESSAGE and result["reason"] is None
    assert result["hydroelastic_contact_steps"] > 0, "the stripe rubs the head"
    assert 0.076 < result["pass_speed_m_s"]["min"] <= result["pass_speed_m_s"]["max"] < 1.52
    assert not result["damaged"]


def test_entering_the_slot_end_on_from_outside_reads():
    result = _swipe(start="outside")
    assert result["read"] and result["message"] == MESSAGE


def test_too_slow_does_not_read():
    result = _swipe(speed=0.04)
    assert not result["read"] and result["message"] is None
    assert result["reason"] == "too_slow"
    assert result["pass_speed_m_s"]["min"] < 0.076


def test_too_fast_does_not_read():
    # A reader that accepts up to 0.4 m/s, swiped at 0.3 m/s mean (about 0.56 m/s past the head): in this
    # simulation a card faster than ~0.8 m/s mean bounces off the head first (lost_contact), see README.
    result = _swipe(["reader.speed_max=0.4"])
    assert not result["read"] and result["reason"] == "too_fast"
    assert result["pass_speed_m_s"]["max"] > 0.4


def test_a_slide_that_starts_outside_and_misses_the_slot_does_not_read():
    result = _swipe(start="outside", offset_mm=(0.0, 25.0))  # 25 mm high: over the reader's top face
    assert not result["read"] and result["reason"] == "missed_slot"
    assert result["hydroelastic_contact_steps"] == 0


def test_a_card_held_the_wrong_way_round_does_not_read():
    result = _swipe(["card.held_flipped=true"])
    assert not result["read"] and result["reason"] == "wrong_orientation"


def test_a_slide_aimed_into_a_wall_without_the_detector_is_flagged_by_the_damage_monitor():
    result = _swipe(offset_mm=(15.0, 0.0))  # the slide starts seated and ends 15 mm across the gap
    assert not result["read"]
    assert result["damaged"], result["max_bend_deg"]
    assert max(result["max_bend_deg"].values()) > 10.0 or result["card_left_gap"]
    assert result["constrained"] is None  # no detector in this station
