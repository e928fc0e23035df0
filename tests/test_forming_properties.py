"""Properties of the forming model over sections, materials and feeds it was not tuned on."""

import math

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from rbcnc.forming.bends import Trial
from rbcnc.forming.curve import Curve, Model
from rbcnc.forming.materials import library
from rbcnc.forming.prior import Prior
from rbcnc.forming.reach import reachable
from rbcnc.forming.sections import section
from rbcnc.machine.profile import load_profile

ROLLS = load_profile().rolls


@st.composite
def sections(draw):
    kind = draw(st.sampled_from(["RECT", "Z", "CHANNEL", "TEE", "ANGLE", "BOX", "TUBE"]))
    if kind == "RECT":
        return section(kind, {"H": draw(st.floats(4, 60)), "B": draw(st.floats(5, 80))})
    if kind == "TUBE":
        d = draw(st.floats(10, 60))
        return section(kind, {"D": d, "T": draw(st.floats(0.5, d / 2 - 0.5))})
    h = draw(st.floats(15, 60))
    b = draw(st.floats(10, 50))
    t = draw(st.floats(1, min(h, b) / 2 - 0.5 if kind in ("Z", "CHANNEL", "BOX") else min(h, b) - 0.5))
    return section(kind, {"H": h, "B": b, "T": t})


materials = st.sampled_from(sorted(library().values(), key=lambda m: m.name))


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(sections(), materials, st.floats(0.05, 0.95))
def test_prior_round_trips_feed_and_radius(sec, mat, share):
    prior = Prior(ROLLS, sec, mat)
    low_feed, high_feed = prior.elastic_feed(), prior.max_feed()
    assume(high_feed > low_feed * 1.05)
    feed = low_feed + share * (high_feed - low_feed)
    radius = prior.finished_radius(feed)
    assume(radius is not None and radius < 1e6)
    assert radius > prior.result(feed).loaded_radius  # it springs back, never forward
    assert math.isclose(prior.feed_for(radius), feed, rel_tol=1e-7)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.lists(st.tuples(st.floats(800, 3200), st.floats(0.9, 1.1)), min_size=0, max_size=6),
    st.sampled_from(["physics", "local", "powerlaw"]),
)
def test_curve_feed_falls_as_the_radius_grows(trials, model_name):
    sec = section("Z", {"H": 40, "B": 20, "T": 2})
    prior = Prior(ROLLS, sec, library()["6063-T5"])
    recorded = [Trial(prior.feed_for(r) * k, r) for r, k in trials]
    model = Model(Curve("jing2023", "6063-T5", sec.to_json(), model_name, recorded), prior)
    feeds = [model.feed_for(r).value for r in (900, 1200, 1600, 2200, 3000)]
    assert all(math.isfinite(f) and f > 0 for f in feeds)
    if model_name != "powerlaw" or len({r for r, _ in trials}) >= 2:
        # the physics and local models keep a prior's shape; a power law through distinct radii has b < 0
        # unless the trials themselves say otherwise
        ordered = sorted(recorded, key=lambda t: t.R)
        contradict = any(a.d <= b.d for a, b in zip(ordered, ordered[1:]) if a.R < b.R)
        if model_name == "powerlaw" and contradict:
            return
        if contradict:
            # trials that say a wider radius took more feed: the curve follows them between them, and keeps
            # the prior's shape beyond them (never a trend carried past the trials)
            low, high = ordered[0].R, ordered[-1].R
            outside = [r for r in (600, 700, 800, 900, 1200, 1600, 2200, 3000, 4000) if r < low or r > high]
            below = [model.feed_for(r).value for r in outside if r < low]
            above = [model.feed_for(r).value for r in outside if r > high]
            assert below == sorted(below, reverse=True) and above == sorted(above, reverse=True)
            return
        assert feeds == sorted(feeds, reverse=True)


@pytest.mark.slow
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(sections(), materials, st.lists(st.tuples(st.floats(0.05, 0.95), st.floats(0.93, 1.07)), min_size=1, max_size=5))
def test_the_physics_model_fits_any_section_as_a_plausible_machine(sec, mat, trials):
    """Bends of sections and materials the widths were not chosen on: the fit stays finite, is a machine
    on which more feed always bends tighter (whatever the trials), and passes through a single trial."""
    prior = Prior(ROLLS, sec, mat)
    smallest, largest = reachable(prior)  # radii a program may ask for on this machine
    assume(largest > smallest * 1.5)
    recorded = []
    for share, k in trials:
        radius = smallest * (largest / smallest) ** (0.1 + 0.8 * share)
        recorded.append(Trial(prior.feed_for(radius) * k, radius))
    model = Model(Curve("jing2023", mat.name, sec.to_json(), "physics", recorded), prior)
    grid = [smallest * (largest / smallest) ** (i / 8) for i in range(9)]
    fitted = [model.physics.feed_for(r) for r in grid]
    assert all(math.isfinite(f) and f > 0 for f in fitted)
    assert fitted == sorted(fitted, reverse=True)
    assert all(math.isfinite(model.feed_for(r).value) and model.feed_for(r).value > 0 for r in grid)
    if len(model.trials) == 1:
        trial = model.trials[0]
        assert math.isclose(model.feed_for(trial.R).value, trial.d, rel_tol=1e-9)
        assert math.isclose(model.radius_for(trial.d).value, trial.R, rel_tol=1e-6)
