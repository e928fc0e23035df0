"""The formed part as a shop checks it: measures, the sweep angle, units, reach, forces, capability."""

import json
import math
import subprocess
import sys

import pytest

from rbcnc.jobs.runs import simulate

from .golden import HERE

PROGRAMS = HERE.parent.parent / "programs"
HEAD = 'MATERIAL "6061-T6"\nSECTION CHANNEL H=30 B=15 T=2\nSTOCK LENGTH=1600\nTOLERANCE 0.5\n'


def rbcnc(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "rbcnc.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=120, cwd=cwd)


def test_a_sweep_angle_bends_the_arc_a_drawing_gives(tmp_path):
    program = tmp_path / "arc.rbp"
    program.write_text(HEAD + "G70\nG0 Z80\nG72 R900 A60 Q2\nM11\nG28\n")
    outcome = simulate(str(program), physics="prior")
    (arc,) = [s for s in outcome.segments if s.kind == "G72"]
    assert arc.end - arc.start == pytest.approx(900 * math.radians(60))
    assert arc.sweep_deg == pytest.approx(60, abs=0.2)
    assert arc.chord == pytest.approx(2 * 900 * math.sin(math.radians(30)), rel=2e-3)
    assert arc.rise == pytest.approx(900 * (1 - math.cos(math.radians(30))), rel=5e-3)
    part = outcome.sim.part.measures()
    assert part["developed_length"] == pytest.approx(1600) and part["ring_gap"] is None


def test_a_ring_reports_its_gap_and_json_carries_the_measures():
    data = json.loads(rbcnc("verify", "--json", "--physics", "prior", PROGRAMS / "ring.rbp").stdout)
    part = data["part"]
    if part["sweep_deg"] <= 360:
        assert part["sweep_deg"] > 330 and part["ring_gap"] == pytest.approx(part["chord"])
    else:  # its ends run past each other: an overlap (negative), the length beyond one full turn
        developed = part["developed_length"]
        assert -developed * (part["sweep_deg"] - 360) / part["sweep_deg"] == pytest.approx(part["ring_gap"], rel=0.2)
    assert data["unit"] == "mm" and {"sweep_deg", "chord", "rise", "from", "to"} <= set(data["segments"][1])


def test_an_inch_program_reports_in_inches(tmp_path):
    inch = tmp_path / "in.rbp"
    inch.write_text('G20\nMATERIAL "6063-T5"\nSECTION Z H=[40/25.4] B=[20/25.4] T=[2/25.4]\nSTOCK LENGTH=[1300/25.4]\n'
                    "TOLERANCE 0.5\nG70\nG71 E1 R40\nG72 R40 Q2\nG71 E2 R40\nM11\nG28\n")
    data = json.loads(rbcnc("verify", "--json", "--physics", "prior", inch).stdout)
    assert data["unit"] == "in" and data["segments"][1]["unit"] == "in"
    assert data["segments"][1]["target_radius"] == pytest.approx(40) and data["segments"][1]["radius"] == pytest.approx(40, rel=1e-4)
    assert data["part"]["developed_length"] == pytest.approx(1300 / 25.4)
    text = rbcnc("verify", "--physics", "prior", inch).stdout
    assert "target R (in)" in text and "-0.000" not in text


def test_reach_is_one_rule_in_shop_numbers(tmp_path):
    curve = tmp_path / "c.yaml"
    assert rbcnc("curve", "new", curve, "--material", "6063-T5", "--section", "Z H=40 B=20 T=2").returncode == 0
    for radius in ("150", "10", "30000"):
        proc = rbcnc("curve", "predict", curve, "--radius", radius)
        assert proc.returncode == 1 and "out of reach" in proc.stderr and "R211 … R20 476" in proc.stderr, proc.stderr
        assert "e+" not in proc.stderr
    physical = rbcnc("forming", "feed", "--radius", "150", "--material", "6063-T5", "--section", "Z H=40 B=20 T=2")
    assert physical.returncode == 1 and "R211 … R20 476" in physical.stderr
    above = rbcnc("curve", "predict", curve, "--radius", "30000").stderr
    assert "±0.01 mm" in above and "TOLERANCE" in above
    program = tmp_path / "far.rbp"
    program.write_text('MATERIAL "6063-T5"\nSECTION Z H=40 B=20 T=2\nSTOCK LENGTH=1300\nTOLERANCE 0.5\nG70\nG72 R15000 L100\n')
    check = json.loads(rbcnc("check", "--format", "json", program).stdout)
    (e510,) = [d for d in check["files"][0]["diagnostics"] if d["code"] == "E510"]
    assert "R211 … R9 620" in e510["message"]  # TOLERANCE 0.5: the side rolls hold less far


def test_forces_follow_the_closed_forms_and_a_heavy_bend_is_over_capacity(tmp_path):
    from rbcnc.forming.forces import forces
    from rbcnc.forming.geometry import contact_distance, loaded_radius
    from rbcnc.forming.materials import material
    from rbcnc.forming.prior import Prior
    from rbcnc.forming.sections import section
    from rbcnc.machine.profile import load_profile

    rolls = load_profile().rolls
    bar = Prior(rolls, section("RECT", {"H": 50, "B": 10}), material("S355"))
    elastic = bar.elastic_feed() * 0.5  # below first yield: M = E·I·κ, and no plastic work
    load = forces(bar, elastic)
    kappa = 1 / loaded_radius(elastic, 50, rolls)
    assert load.moment == pytest.approx(210_000 * 10 * 50**3 / 12 * kappa, rel=1e-9)
    assert load.side_roll_force == pytest.approx(load.moment / contact_distance(elastic, rolls), rel=1e-12)
    assert load.drive_torque == pytest.approx(0, abs=1e-6)
    # far into the plastic range the moment approaches the plastic moment σy·B·H²/4 (bilinear: a little more)
    deep = forces(bar, bar.max_feed())
    assert 1.0 < deep.moment / (355 * 10 * 50**2 / 4) < 1.2 and deep.drive_torque > 0
    # S355 50 x 10 flat bar bent the hard way to R300: more than jing2023's side rolls push
    program = tmp_path / "bar.rbp"
    program.write_text('MATERIAL "S355"\nSECTION RECT H=50 B=10\nSTOCK LENGTH=2000\nG70\nG72 R300 L300\n')
    check = json.loads(rbcnc("check", "--format", "json", program).stdout)
    (e516,) = [d for d in check["files"][0]["diagnostics"] if d["code"] == "E516"]
    assert (e516["line"], e516["column"]) == (5, 5) and "kN" in e516["message"] and "10 kN" in e516["message"]
    explain = rbcnc("compile", "--explain", PROGRAMS / "z-frame.rbp").stdout
    assert "side roll" in explain and "kN" in explain and "N·m" in explain


def test_many_parts_agree_with_one_part_at_a_time():
    """The vectorised N-part simulation gives each piece the radius a single run of that
    piece (the same program, the same yield factor) gives."""
    from rbcnc.interp.compile import compile_file
    from rbcnc.jobs import capability, runs

    compiled = compile_file(str(PROGRAMS / "z-frame.rbp"))
    nominal = runs.execute(compiled)
    pieces = [runs.execute(compiled, scatter_pct=2.0, seed=seed) for seed in (4, 5)]
    factors = [1.0] + [piece.yield_factor for piece in pieces]
    found = capability.simulate_parts(compiled, 0, factors=factors)
    g72 = next(s for s in found.segments if s.kind == "G72")
    assert g72.errors[0] == pytest.approx(nominal.segments[1].error_pct, abs=1e-6)
    for error, piece in zip(g72.errors[1:], pieces):
        assert error == pytest.approx(piece.segments[1].error_pct, abs=0.01)  # between the tabulated yields
    order = sorted(range(3), key=lambda i: factors[i])
    assert [g72.errors[i] for i in order] == sorted(g72.errors)  # more yield: more springback, a larger radius


@pytest.mark.slow
def test_capability_statistics_and_the_cli(tmp_path):
    import numpy as np

    from rbcnc.jobs.capability import SegmentCapability

    errors = np.array([0.1, -0.1, 0.2, 0.0, -0.2])
    summary = SegmentCapability(14, "G72", 1000.0, errors, np.abs(errors) <= 0.15).summary(0.5)
    sd = float(np.std(errors, ddof=1))
    assert summary["mean_error_pct"] == pytest.approx(0.0) and summary["sd_error_pct"] == pytest.approx(sd)
    assert summary["cpk"] == pytest.approx(0.5 / (3 * sd)) and summary["within_pct"] == pytest.approx(60.0)
    plot = tmp_path / "parts.svg"
    proc = rbcnc("verify", "--parts", "200", "--seed", "3", "--physics", "prior", "--json", "--plot", plot,
                 PROGRAMS / "z-frame.rbp")
    data = json.loads(proc.stdout)
    assert data["parts"] == 200 and data["scatter_pct"] == 1.0 and 0 <= data["part_yield_pct"] <= 100
    assert proc.returncode == (0 if data["ok"] else 1) and plot.read_text().lstrip().startswith("<?xml")
    again = json.loads(rbcnc("verify", "--parts", "200", "--seed", "3", "--physics", "prior", "--json",
                             PROGRAMS / "z-frame.rbp").stdout)
    assert again["segments"] == data["segments"]  # --seed: the same parts
    plant = rbcnc("verify", "--parts", "50", "--seed", "3", PROGRAMS / "z-frame.rbp")
    assert plant.returncode == 1 and "NOT capable" in plant.stdout and "Cpk" in plant.stdout


def test_a_ring_whose_ends_run_past_each_other_is_an_overlap_as_long_as_it_runs_on():
    import numpy as np

    from rbcnc.forming.geometry import contour
    from rbcnc.machine.sim import FormedPart

    radius = 600.0
    s = np.linspace(0.0, 2 * math.pi * radius + 200.0, 20001)  # one full turn and 200 mm more
    curvature = np.full_like(s, 1 / radius)
    x, y = contour(s, curvature)
    measured = FormedPart(s, curvature, curvature, x, y).measures()
    assert measured["sweep_deg"] > 360 and measured["ring_gap"] == pytest.approx(-200.0, abs=0.5)
