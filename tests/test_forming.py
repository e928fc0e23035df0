import math

import pytest

from rbcnc.forming.bends import FIT, ONE_TRIAL, PRIOR, Trial
from rbcnc.forming.curve import Curve, Model, fit_powerlaw
from rbcnc.forming.geometry import RollGeometry, feed_for_loaded_radius, loaded_radius, min_loaded_radius
from rbcnc.forming.materials import FormingError, material
from rbcnc.forming.prior import Prior
from rbcnc.forming.reach import reachable
from rbcnc.forming.sections import parse_section, section
from rbcnc.forming.springback import bend, elastic_limit_curvature
from rbcnc.machine.profile import load_profile

ROLLS = load_profile().rolls
Z = section("Z", {"H": 40, "B": 20, "T": 2})
AL = material("6063-T5")
PRIOR_Z = Prior(ROLLS, Z, AL)


@pytest.mark.parametrize("feed", [0.5, 2, 8.5, 18.4, 30, 59])
def test_loaded_radius_is_the_contact_of_side_roll_and_bent_profile(feed):
    radius = loaded_radius(feed, 40, ROLLS)
    a = ROLLS.alpha
    c = 20 + ROLLS.side_diameter / 2
    roll_centre = (ROLLS.x0 - feed * math.sin(a), -c + feed * math.cos(a))
    # the centre of curvature is on the roll-centre line, R above the neutral axis at the pinch
    distance = math.hypot(roll_centre[0], roll_centre[1] - radius)
    assert distance == pytest.approx(radius + c, rel=1e-12)
    assert feed_for_loaded_radius(radius, 40, ROLLS) == pytest.approx(feed, rel=1e-12)


def test_large_radius_limit_of_the_geometry():
    radius = 1e6
    c = 20 + ROLLS.side_diameter / 2
    d = feed_for_loaded_radius(radius, 40, ROLLS)
    assert d == pytest.approx(ROLLS.x0**2 / (2 * math.cos(ROLLS.alpha) * (radius + c)), rel=1e-3)


def test_upper_roll_limits_the_smallest_radius():
    small = RollGeometry(upper_diameter=2000.0)
    assert min_loaded_radius(40, small) == pytest.approx(1000 + 20)
    assert min_loaded_radius(40, ROLLS) == pytest.approx(loaded_radius(60, 40, ROLLS))


@pytest.mark.parametrize("hardening", [0.0, 350.0, 2000.0])
@pytest.mark.parametrize("radius", [80.0, 150.0, 400.0, 900.0, 1700.0, 2300.0])
def test_rectangle_reproduces_gardiner(radius, hardening):
    mat = material("6063-T5", hardening=hardening)
    rect = section("RECT", {"H": 10, "B": 50})
    x = radius * mat.yield_stress / (mat.modulus * 10)
    expected = (1 - mat.hardening / mat.modulus) * (1 - 3 * x + 4 * x**3)
    got = bend(rect, mat, 1 / radius).finished_curvature * radius
    assert got == pytest.approx(expected, rel=1e-6)


def test_below_the_elastic_limit_it_springs_back_straight():
    rect = section("RECT", {"H": 10, "B": 50})
    x_half = 0.5 * AL.modulus * 10 / AL.yield_stress  # x = 1/2
    assert bend(rect, AL, 1 / x_half).springs_back_straight
    assert bend(rect, AL, 1 / (x_half * 1.5)).springs_back_straight
    assert not bend(rect, AL, 1 / (x_half * 0.9)).springs_back_straight
    assert elastic_limit_curvature(rect, AL) == pytest.approx(1 / x_half)


def test_section_properties():
    rect = section("RECT", {"H": 10, "B": 50})
    assert (rect.area, rect.centroid, rect.inertia) == (500, 5, pytest.approx(50 * 1000 / 12))
    expected_z = 2 * (20 * 2**3 / 12 + 20 * 2 * 19**2) + 2 * 36**3 / 12
    assert Z.inertia == pytest.approx(expected_z) and Z.centroid == 20 and Z.area == 152
    tube = section("TUBE", {"D": 40, "T": 2})
    assert tube.area == pytest.approx(math.pi * (20**2 - 18**2), rel=1e-12)
    assert tube.inertia == pytest.approx(math.pi / 64 * (40**4 - 36**4), rel=1e-4)
    box = section("BOX", {"H": 40, "B": 30, "T": 3})
    assert box.inertia == pytest.approx((30 * 40**3 - 24 * 34**3) / 12)


def test_unsymmetric_section_neutral_axis_moves_under_plastic_load():
    tee = section("TEE", {"H": 40, "B": 40, "T": 4})
    elastic = bend(tee, AL, elastic_limit_curvature(tee, AL) * 0.99)
    plastic = bend(tee, AL, 1 / 200)
    assert elastic.neutral_axis == pytest.approx(tee.centroid)
    assert tee.centroid < plastic.neutral_axis < tee.plastic_axis + 0.5
    assert plastic.neutral_axis - tee.centroid > 3  # a real shift toward the plastic axis
    channel = section("CHANNEL", {"H": 40, "B": 20, "T": 2})
    assert bend(channel, AL, 1 / 200).neutral_axis == pytest.approx(channel.centroid)


def test_section_errors_name_the_problem():
    with pytest.raises(FormingError, match="needs T="):
        section("Z", {"H": 40, "B": 20})
    with pytest.raises(FormingError, match="unknown section kind 'HEX'"):
        parse_section("HEX D=40")
    with pytest.raises(FormingError, match="positive"):
        section("RECT", {"H": -1, "B": 2})
    with pytest.raises(FormingError, match="half of H"):
        section("Z", {"H": 4, "B": 20, "T": 2})


def test_material_library_and_overrides():
    for name in ("6063-T5", "6061-T6", "2024-T3", "7075-T6", "Q235", "S355", "304"):
        found = material(name)
        assert found.modulus > 60_000 and found.yield_stress > 100 and 0 < found.poisson < 0.5
    tuned = material("6063-t5", yield_stress=160, modulus_gpa=70, hardening=500)
    assert (tuned.yield_stress, tuned.modulus, tuned.hardening) == (160, 70_000, 500)
    with pytest.raises(FormingError, match="unknown material"):
        material("unobtainium")
    with pytest.raises(FormingError):
        material("6063-T5", yield_stress=-5)


def test_prior_inverts_itself_and_knows_its_range():
    low, high = reachable(PRIOR_Z)
    assert 150 < low < 300 and 5_000 < high < 100_000
    # the upper end: where ± the side rolls' accuracy moves the radius by the TOLERANCE
    accuracy = PRIOR_Z.rolls.accuracy
    feed = PRIOR_Z.feed_for(high)
    spread = (PRIOR_Z.finished_radius(feed - accuracy) - PRIOR_Z.finished_radius(feed + accuracy)) / 2 / high
    assert spread == pytest.approx(0.01, rel=1e-3)
    assert reachable(PRIOR_Z, 0.5)[1] < high < reachable(PRIOR_Z, 2.0)[1]
    for radius in (low * 1.01, 900, 1000, 3000, 20_000):
        assert PRIOR_Z.finished_radius(PRIOR_Z.feed_for(radius)) == pytest.approx(radius, rel=1e-9)
    assert PRIOR_Z.finished_radius(1.0) is None  # elastic: springs back straight
    with pytest.raises(FormingError):
        PRIOR_Z.result(61)
    with pytest.raises(FormingError):
        PRIOR_Z.feed_for(-5)


def test_the_prior_of_the_z_profile_is_its_geometry_and_springback():
    """No measured pair is available as text from the paper (docs/forming.md, "Provenance"):
    the reference is the closed forms themselves — the loaded radius from the roll geometry,
    and unloading by M/EI of the section's moment at that curvature."""
    from rbcnc.forming.geometry import loaded_radius

    feed = 18.4  # an assumed feed in the middle of the travel
    loaded = loaded_radius(feed, Z.depth, PRIOR_Z.rolls)
    state = bend(Z, PRIOR_Z.material, 1 / loaded)
    expected = 1 / (1 / loaded - state.moment / (PRIOR_Z.material.modulus * Z.inertia))
    assert PRIOR_Z.finished_radius(feed) == pytest.approx(expected, rel=1e-12)
    assert loaded < expected < 2 * loaded  # springback opens the bend, it does not undo it


def _curve(model="physics", trials=()):
    return Curve("jing2023", "6063-T5", Z.to_json(), model, list(trials))


def test_powerlaw_fit_recovers_a_power_law():
    trials = [Trial(4830.0 * r**-0.805, r) for r in (800, 1000, 1500, 2400)]
    fit = fit_powerlaw(trials)
    assert fit.a == pytest.approx(4830.0) and fit.b == pytest.approx(-0.805)
    assert fit.r2 == pytest.approx(1.0) and fit.n == 4
    model = Model(_curve("powerlaw", trials), PRIOR_Z)
    assert model.feed_for(1200).value == pytest.approx(4830 * 1200**-0.805)
    assert model.radius_for(4830 * 1200**-0.805).value == pytest.approx(1200)


def test_regimes_in_order():
    assert Model(_curve(), PRIOR_Z).feed_for(1000).regime == PRIOR
    one = Model(_curve(trials=[Trial(18.4, 1012.4)]), PRIOR_Z)
    found = one.feed_for(1012.4)
    assert one.curve.model == "physics"  # the default
    assert found.regime == ONE_TRIAL and found.value == pytest.approx(18.4, rel=1e-12)
    # the local model's scaled prior keeps the prior's shape; the physics model's, the fitted prior's
    local = Model(_curve("local", trials=[Trial(18.4, 1012.4)]), PRIOR_Z)
    assert local.feed_for(1012.4).value == pytest.approx(18.4, rel=1e-12)
    assert local.feed_for(2000).value / PRIOR_Z.feed_for(2000) == pytest.approx(18.4 / PRIOR_Z.feed_for(1012.4))
    assert one.feed_for(2000).value / one.physics.feed_for(2000) == pytest.approx(18.4 / one.physics.feed_for(1012.4))
    two = Model(_curve(trials=[Trial(18.4, 1012.4), Trial(22.1, 806.0)]), PRIOR_Z)
    assert two.feed_for(900).regime == FIT
    for model in ("physics", "local", "powerlaw"):
        prediction = Model(_curve(model, [Trial(18.4, 1012.4), Trial(22.1, 806.0)]), PRIOR_Z).feed_for(1012.4)
        assert prediction.value == pytest.approx(18.4, rel=0.01)


def test_radius_for_feed_inverts_feed_for_radius():
    model = Model(_curve(trials=[Trial(18.4, 1012.4), Trial(22.1, 806.0), Trial(9.0, 2600.0)]), PRIOR_Z)
    for radius in (700, 1000, 2000, 2900):
        assert model.radius_for(model.feed_for(radius).value).value == pytest.approx(radius, rel=1e-8)
    with pytest.raises(FormingError):
        model.radius_for(0)
    with pytest.raises(FormingError):
        model.radius_for(70)


@pytest.mark.slow
def test_adaptive_loop_converges_on_a_plant_with_other_physics():
    import random

    from .plant import Plant

    late = {"physics": [], "local": [], "powerlaw": []}
    for model_name in late:
        for seed in (11, 12):
            rng = random.Random(seed)
            plant = Plant(seed)
            curve = _curve(model_name)
            for trial in range(8):
                target = rng.uniform(900, 3000)
                feed = Model(curve, PRIOR_Z).feed_for(target).value
                radius = plant.bend(feed)
                if trial >= 3:
                    late[model_name].append(abs(radius - target) / target)
                curve.trials.append(Trial(feed, radius))
    means = {name: sum(errors) / len(errors) for name, errors in late.items()}
    assert means["physics"] <= 0.005 and means["local"] <= 0.005
    assert means["physics"] < means["powerlaw"] and means["local"] < means["powerlaw"]
