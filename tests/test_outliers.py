"""A bad measurement is flagged, kept in the file and left out of the fit (issue 16, part 3)."""

import json
import math
import pathlib
import subprocess
import sys

import pytest

from rbcnc.forming.bends import Trial
from rbcnc.forming.curve import Curve, Model
from rbcnc.forming.materials import material
from rbcnc.forming.prior import Prior
from rbcnc.forming.sections import section
from rbcnc.machine.profile import load_profile

Z = section("Z", {"H": 40, "B": 20, "T": 2})
PRIOR = Prior(load_profile().rolls, Z, material("6063-T5"))


def good(radius, bias=-0.02):
    """A plausible bend: the machine needed a little less feed than the prior says."""
    return Trial(PRIOR.feed_for(radius) * (1 + bias), radius)


def model(trials):
    return Model(Curve("jing2023", "6063-T5", Z.to_json(), "default", trials), PRIOR)


@pytest.mark.parametrize("bad, why", [
    (Trial(PRIOR.feed_for(1200), 12000.0), "off what the other trials say"),  # the radius 10x off
    (Trial(19.0, 1000.0 / 1.9 * 1.9 + 900), "off what the other trials say"),  # a typo: 1900 for 1000
    (Trial(1000.0 / 60, 19.2), "not a radius this section bends"),  # feed and radius swapped
])
def test_a_bad_trial_is_left_out_of_the_fit(bad, why):
    trials = [good(900), good(1400), good(2400, -0.03), bad]
    found = model(trials)
    assert list(found.outliers) == [3] and why in found.outliers[3]
    clean = model(trials[:3])
    assert found.feed_for(1200).value == pytest.approx(clean.feed_for(1200).value, rel=1e-12)
    forced = model(trials[:3] + [Trial(bad.d, bad.R, force=True)])
    assert forced.outliers == {} or 3 not in forced.outliers


def test_good_scattered_trials_are_all_kept():
    trials = [good(r, b) for r, b in ((900, -0.02), (1000, -0.025), (1400, -0.03), (2000, -0.04), (2400, -0.05))]
    assert model(trials).outliers == {}


def rbcnc(*args):
    return subprocess.run([sys.executable, "-m", "rbcnc.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=60)


@pytest.mark.slow
def test_record_warns_keeps_the_bend_and_force_keeps_it_in(tmp_path):
    curve = tmp_path / "z.yaml"
    rbcnc("curve", "new", curve, "--material", "6063-T5", "--section", "Z H=40 B=20 T=2")
    for radius in (900, 1400, 2400):
        assert rbcnc("curve", "record", curve, "--feed", f"{good(radius).d:.4f}", "--radius", radius).returncode == 0
    typo = rbcnc("curve", "record", curve, "--feed", f"{PRIOR.feed_for(1200):.4f}", "--radius", "12000")
    assert typo.returncode == 0 and "looks wrong" in typo.stderr and "--force" in typo.stderr
    shown = json.loads(rbcnc("curve", "show", "--json", curve).stdout)
    assert len(shown["trials"]) == 4 and shown["trials"][3]["left_out"] and shown["fit"]["n"] == 3
    forced = rbcnc("curve", "record", curve, "--feed", f"{PRIOR.feed_for(1300):.4f}", "--radius", "13000", "--force")
    assert "looks wrong" not in forced.stderr
    shown = json.loads(rbcnc("curve", "show", "--json", curve).stdout)
    assert shown["trials"][4]["force"] is True and not shown["trials"][4]["left_out"]
    program = tmp_path / "p.rbp"
    program.write_text(f'MATERIAL "6063-T5"\nSECTION Z H=40 B=20 T=2\nSTOCK LENGTH=1300\nCURVE "{curve.name}"\n'
                       "G70\nG72 R1200 L300\n")
    (tmp_path / "pyproject.toml").write_text("")
    check = json.loads(rbcnc("check", "--format", "json", program).stdout)
    assert "W506" in [d["code"] for d in check["files"][0]["diagnostics"]]


def test_the_physics_model_learns_a_stronger_batch_from_one_bend_and_knows_its_uncertainty():
    from rbcnc.forming.physics_fit import fit

    # a batch 12 % stronger than the library says, and nothing else: one bend at R1000
    strong = Prior(PRIOR.rolls, Z, material("6063-T5", yield_stress=145 * 1.12))
    bend = [Trial(strong.feed_for(1000), 1000.0)]
    one = fit(bend, PRIOR)
    described = one.describe()
    assert described["yield_sd_pct"] < 10.0 and described["pinch_sd"] < 0.2  # it taught something: narrower than the priors
    # far from the bend, the fitted material and machine extrapolate better than the prior scaled through the bend
    scaled = Model(Curve("jing2023", "6063-T5", Z.to_json(), "local", bend), PRIOR)
    for radius in (2500, 4000):
        assert abs(one.feed_for(radius) / strong.feed_for(radius) - 1) < abs(
            scaled.feed_for(radius).value / strong.feed_for(radius) - 1)
    # the physics model's one-trial regime passes exactly through its trial (forming.md's fallback order)
    physics = Model(Curve("jing2023", "6063-T5", Z.to_json(), "physics", bend), PRIOR)
    assert physics.feed_for(1000).value == pytest.approx(bend[0].d, rel=1e-12)
    # bends at several radii of that batch: the yield moves the right way, and the feeds come right
    many = fit([Trial(strong.feed_for(r), float(r)) for r in (900, 1300, 1800, 2600)], PRIOR)
    assert math.exp(many.params[0]) > 1.01
    for radius in (1000, 2000):
        assert many.feed_for(radius) == pytest.approx(strong.feed_for(radius), rel=0.001)
    assert many.sd_ln_feed(1500) < one.sd_ln_feed(1500) / 5


def test_the_physics_model_finds_a_loaded_shape_the_prior_does_not_have():
    """The project's plant bends with the clamped-cantilever loaded shape (pinch share 1/3) and a compliant
    frame: a few bends identify the pinch, and the feeds extrapolate within the yield scatter."""
    from rbcnc.forming.physics_fit import fit
    from rbcnc.forming.plant import Plant

    plant = Plant(PRIOR.rolls, Z, material("6063-T5"), 20000.0)

    def feed_for(radius):
        from scipy.optimize import brentq

        return brentq(lambda d: plant.state(d).finished_curvature - 1 / radius, 3.0, 50.0, xtol=1e-9)

    trials = [Trial(feed_for(r), float(r)) for r in (900, 1400, 2400)]
    found = fit(trials, PRIOR)
    assert 0.2 < found.describe()["pinch"] < 0.6  # the cantilever's 1/3 and the frame's give
    local = Model(Curve("jing2023", "6063-T5", Z.to_json(), "local", trials), PRIOR)
    for radius in (1100, 3000):
        truth = feed_for(radius)
        assert abs(found.feed_for(radius) / truth - 1) < 0.002
        assert abs(found.feed_for(radius) / truth - 1) < abs(local.feed_for(radius).value / truth - 1)


def test_curve_predict_gives_the_radius_spread(tmp_path):
    curve = tmp_path / "p.yaml"
    rbcnc("curve", "new", curve, "--material", "6063-T5", "--section", "Z H=40 B=20 T=2", "--model", "physics")
    first = json.loads(rbcnc("curve", "predict", curve, "--radius", "1000", "--json").stdout)
    assert first["regime"] == "prior" and first["spread_mm"] == pytest.approx(50, rel=0.05)
    rbcnc("curve", "record", curve, "--feed", f"{PRIOR.feed_for(1000) * 0.985:.4f}", "--radius", "1000")
    after = json.loads(rbcnc("curve", "predict", curve, "--radius", "1000", "--json").stdout)
    assert after["spread_mm"] < first["spread_mm"] / 3 and after["spread"]["material_mm"] > 0
    text = rbcnc("curve", "predict", curve, "--radius", "1000").stdout
    assert "expect R1000 ±" in text and "yield ×" in text


def test_compile_explain_gives_the_radius_spread_to_expect(tmp_path):
    """Issue 16, part 2: every feed from a radius comes with its prediction interval."""
    program = tmp_path / "z.rbp"
    program.write_text(open(pathlib.Path(__file__).parent.parent / "programs" / "z-frame.rbp").read())
    cli = [sys.executable, "-m", "rbcnc.cli"]
    bare = subprocess.run([*cli, "compile", "--explain", str(program)], capture_output=True, text=True)
    curves = tmp_path / "curves"
    curves.mkdir()
    curve = curves / "z40.yaml"
    subprocess.run([*cli, "curve", "new", str(curve), "--material", "6063-T5", "--section", "Z H=40 B=20 T=2"],
                   check=True, capture_output=True)
    for radius in (900, 1400, 2400):
        trial = good(radius)
        subprocess.run([*cli, "curve", "record", str(curve), "--feed", f"{trial.d:.4f}", "--radius", str(radius)],
                       check=True, capture_output=True)
    fitted = subprocess.run([*cli, "compile", "--explain", str(program)], capture_output=True, text=True)
    data = json.loads(subprocess.run([*cli, "compile", "--explain", "--format", "json", str(program)],
                                     capture_output=True, text=True).stdout)
    assert "expect R1000 ± 50.0 mm (1 σ: the prior alone" in bare.stdout
    line = next(x for x in fitted.stdout.splitlines() if "pass 3/3" in x)
    spread = float(line.split("expect R1000 ± ")[1].split(" mm")[0])
    # the fit knows far better than the prior (the physics model, the default: from its parameters' covariance)
    assert 0.5 < spread < 10 and "the fitted parameters' uncertainty" in line
    explained = [m["explain"] for m in data["moves"] if "explain" in m]
    assert explained and all(e["spread_mm"] > 0 and e["spread"]["material_scatter_pct"] > 0 for e in explained)
