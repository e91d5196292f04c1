"""The card's bending against Euler-Bernoulli beam theory, on the real MultibodyPlant (SAP, 2 ms).

The card is clamped by welding its top to the world, gravity is off, and a small static tip load is applied;
the simulated tip deflection must be within 15% of F L^3 / (3 E I) in both bending directions.
"""

import pytest

from cardswipe_drake.world.beam_theory import cantilever_deflection as _cantilever_deflection, expected_deflection
from cardswipe_drake.world.card import card_mass, layout_segments
from cardswipe_drake.scenario import load_scenario


@pytest.mark.parametrize("direction", ["height", "length"])
def test_cantilever_tip_deflection_matches_euler_bernoulli(direction):
    config = load_scenario().card
    deflection, seg = _cantilever_deflection(config, direction)
    expected = expected_deflection(config, direction, seg)
    assert deflection[1] > 0, "the tip must move along the load"
    assert abs(deflection[1] / expected - 1) < 0.15, (deflection[1], expected)
    # A bend, not a translation or a stretch: the in-plane motion is second order.
    assert abs(deflection[0]) < 0.05 * deflection[1] and abs(deflection[2]) < 0.05 * deflection[1]


def test_a_stiffer_card_bends_less():
    config = load_scenario(overrides=["card.youngs_modulus=5.4e9"]).card
    stiff, _ = _cantilever_deflection(config, "height")
    soft, _ = _cantilever_deflection(load_scenario().card, "height")
    assert stiff[1] == pytest.approx(soft[1] / 2, rel=0.05)


def test_segments_tile_the_card_and_keep_the_stripe_on_the_bottom_strip():
    config = load_scenario().card
    segments = layout_segments(config)
    area = sum((s.x_range[1] - s.x_range[0]) * (s.z_range[1] - s.z_range[0]) for s in segments)
    assert area == pytest.approx(config.length * config.height, rel=1e-9)
    bottom = [s for s in segments if s.z_range[0] == 0.0]
    track2 = 9.855e-3
    assert all(s.z_range[1] > track2 + 1.4e-3 for s in bottom), "the head window must lie on one strip"
    assert card_mass(config) == pytest.approx(1350 * 85.6e-3 * 53.98e-3 * 0.76e-3)
