"""Properties of the forming model over sections, materials and feeds it was not tuned on."""

import math

from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from rbcnc.forming.curve import Curve, Model, Trial
from rbcnc.forming.materials import library
from rbcnc.forming.prior import Prior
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
        if model_name == "powerlaw" and any(a.d <= b.d for a, b in zip(ordered, ordered[1:])):
            return
        assert feeds == sorted(feeds, reverse=True)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(sections(), materials, st.lists(st.tuples(st.floats(0.05, 0.95), st.floats(0.93, 1.07)), min_size=1, max_size=5))
def test_the_physics_model_fits_any_section_and_inverts(sec, mat, trials):
    """Bends of sections and materials the widths were not chosen on: the fit stays finite, passes near
    its trials and its radius-for-feed inverts its feed-for-radius."""
    prior = Prior(ROLLS, sec, mat)
    low_feed, high_feed = prior.elastic_feed(), prior.max_feed()
    assume(high_feed > low_feed * 1.5)
    recorded = []
    for share, k in trials:
        radius = prior.finished_radius(low_feed + (0.2 + 0.7 * share) * (high_feed - low_feed))
        assume(radius is not None and radius < 1e5)
        recorded.append(Trial(prior.feed_for(radius) * k, radius))
    model = Model(Curve("jing2023", mat.name, sec.to_json(), "physics", recorded), prior)
    for trial in model.trials:
        found = model.feed_for(trial.R)
        assert math.isfinite(found.value) and found.value > 0
        assert math.isclose(model.radius_for(found.value).value, trial.R, rel_tol=1e-6)
    if len({t.R for t in model.trials}) == len(model.trials) == 1:
        assert math.isclose(model.feed_for(model.trials[0].R).value, model.trials[0].d, rel_tol=1e-9)
