"""The card's bending against Euler-Bernoulli beam theory, on the real MultibodyPlant (SAP, 2 ms).

The card is clamped by welding its top to the world, gravity is off, and a small static tip load is applied;
the simulated tip deflection must be within 15% of F L^3 / (3 E I) in both bending directions.
"""

import numpy as np
import pytest
from pydrake.all import (AbstractValue, AddMultibodyPlant, BodyIndex, ConstantValueSource, ConstantVectorSource,
                         DiagramBuilder, ExternallyAppliedSpatialForce, MultibodyPlantConfig, Simulator,
                         SpatialForce)

from cardswipe_drake.world.card import X_GripCard, add_card, card_mass, layout_segments
from cardswipe_drake.scenario import load_scenario

TIP_LOAD = 2e-3  # N: small, so that the deflection stays linear


def _cantilever_deflection(config, direction):
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.002, discrete_contact_approximation="sap"),
                                 builder)
    card = add_card(plant, config, plant.world_frame())
    plant.mutable_gravity_field().set_gravity_vector([0, 0, 0])
    plant.Finalize()
    n = plant.num_actuated_dofs(card.instance)
    flat = builder.AddSystem(ConstantVectorSource(np.zeros(2 * n)))
    builder.Connect(flat.get_output_port(), plant.get_desired_state_input_port(card.instance))
    zero = builder.AddSystem(ConstantVectorSource(np.zeros(n)))
    builder.Connect(zero.get_output_port(), plant.get_actuation_input_port(card.instance))
    X_WC = X_GripCard(config)
    if direction == "height":  # the bottom edge's midpoint pushed along the card normal
        seg, p_C = card.segment("bottom"), np.zeros(3)
    else:  # the end of the card's bottom strip pushed along the card normal
        seg = card.segment(f"flap_right{config.length_elements_per_side}")
        p_C = np.array([config.length / 2, 0.0, seg.z_range[1] / 2])
    force = ExternallyAppliedSpatialForce()
    force.body_index = BodyIndex(seg.body_index)
    force.p_BoBq_B = p_C - np.array(seg.p_CBo)
    force.F_Bq_W = SpatialForce(np.zeros(3), X_WC.rotation() @ np.array([0.0, TIP_LOAD, 0.0]))
    source = builder.AddSystem(ConstantValueSource(AbstractValue.Make([force])))
    builder.Connect(source.get_output_port(), plant.get_applied_spatial_force_input_port())
    simulator = Simulator(builder.Build())
    plant_context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    if direction == "length":  # isolate the length-wise bend: the height-wise hinges held straight
        for name in card.height_hinges:
            plant.GetJointByName(name, card.instance).Lock(plant_context)
    simulator.AdvanceTo(1.5)
    body = plant.get_body(BodyIndex(seg.body_index))
    p_W = plant.CalcPointsPositions(plant_context, body.body_frame(), force.p_BoBq_B.reshape(3, 1),
                                    plant.world_frame()).ravel()
    deflection_C = X_WC.rotation().inverse() @ (p_W - X_WC @ p_C)
    return deflection_C, seg


@pytest.mark.parametrize("direction", ["height", "length"])
def test_cantilever_tip_deflection_matches_euler_bernoulli(direction):
    config = load_scenario().card
    deflection, seg = _cantilever_deflection(config, direction)
    if direction == "height":
        free_length, width = config.height - config.grip_band, config.length
    else:
        free_length, width = config.length / 2, seg.z_range[1]
    second_moment = width * config.thickness ** 3 / 12
    expected = TIP_LOAD * free_length ** 3 / (3 * config.youngs_modulus * second_moment)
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
