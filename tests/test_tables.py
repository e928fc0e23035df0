"""Radius to feed in microseconds (issue 27): the tables of forming/springback.py against the exact solves."""

import math
import random

import pytest

from rbcnc.forming import springback
from rbcnc.forming.forces import forces
from rbcnc.forming.materials import material
from rbcnc.forming.prior import Prior
from rbcnc.forming.sections import parse_section
from rbcnc.forming.springback import bend, loaded_for_finished, solve_loaded, table_for
from rbcnc.machine.profile import load_profile

ROLLS = load_profile().rolls
CASES = [("Z H=40 B=20 T=2", "6063-T5"), ("RECT H=10 B=50", "S355"), ("TUBE D=40 T=2", "6061-T6"),
         ("ANGLE H=40 B=40 T=4", "S355")]


def warm(section, mat):
    assert table_for(section, mat) is table_for(section, mat)  # built once, kept


@pytest.mark.parametrize("section_text, material_name", CASES)
def test_the_table_gives_the_loaded_curvature_of_the_root_solve(section_text, material_name):
    section, mat = parse_section(section_text), material(material_name)
    warm(section, mat)
    rng = random.Random(3)
    k_e = springback.elastic_limit_curvature(section, mat)
    worst = 0.0
    for _ in range(300):
        finished = bend(section, mat, k_e * math.exp(rng.uniform(0.01, math.log(300)))).finished_curvature
        if finished <= 0:
            continue
        exact, fast = solve_loaded(section, mat, finished), loaded_for_finished(section, mat, finished)
        worst = max(worst, abs(fast - exact) / exact)
        assert bend(section, mat, fast).finished_curvature == pytest.approx(finished, rel=1e-7)
    assert worst < 1e-6  # the documented bound on the feed is 1e-4; the secant step makes it far smaller


def _work(section, mat, kappa, steps=4000):
    """The plastic work of bending to ``kappa`` per mm, by a fine trapezoid (the reference)."""
    total, last_k, last_m = 0.0, 0.0, 0.0
    for i in range(1, steps + 1):
        k = kappa * i / steps
        m = bend(section, mat, k).moment
        total += (m + last_m) / 2 * (k - last_k)
        last_k, last_m = k, m
    return max(total - last_m**2 / (2 * mat.modulus * section.inertia), 0.0)


@pytest.mark.parametrize("section_text, material_name", CASES[:2])
def test_forces_from_the_table_match_the_integral(section_text, material_name):
    from rbcnc.forming.geometry import contact_distance, loaded_radius

    section, mat = parse_section(section_text), material(material_name)
    prior = Prior(ROLLS, section, mat)
    for share in (0.2, 0.4, 0.6, 0.9):
        feed = prior.max_feed() * share
        kappa = 1 / loaded_radius(feed, section.depth, ROLLS)
        found = forces(prior, feed)
        moment = bend(section, mat, kappa).moment
        assert found.side_roll_force == pytest.approx(moment / contact_distance(feed, ROLLS), rel=1e-12)
        assert found.drive_torque == pytest.approx(_work(section, mat, kappa) * ROLLS.upper_diameter / 2000,
                                                   rel=2e-3)


def test_a_fit_trying_many_materials_builds_no_table_and_answers_do_not_depend_on_history():
    from rbcnc.forming.bends import Trial
    from rbcnc.forming.physics_fit import fit

    section, base = parse_section("Z H=40 B=20 T=2"), material("6063-T5")
    prior = Prior(ROLLS, section, base)
    first = prior.feed_for(1234.5)
    before = set(springback._tables)
    fitted = fit([Trial(19.0, 1010.0), Trial(12.1, 1850.0), Trial(8.4, 3100.0)], prior)
    assert set(springback._tables) - before == set()  # every step of the fit solved without a table
    fitted.feed_for(1500.0)  # the fitted material, for many radii: its own table
    assert len(set(springback._tables) - before) == 1
    springback._tables.clear()
    assert prior.feed_for(1234.5) == first  # bit for bit, whichever call built the table


def test_verify_plot_svg_is_drawn_without_matplotlib(tmp_path):
    """An SVG plot is written directly (svgchart.py): parseable, both panels' lines, the verdict; no matplotlib."""
    import subprocess
    import sys
    import xml.etree.ElementTree as ET

    out = tmp_path / "part.svg"
    code = ("import sys; from rbcnc.jobs import runs; o = runs.simulate('programs/z-frame.rbp'); "
            f"runs.plot_part(o, {str(out)!r}); print('matplotlib' in sys.modules)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "False"
    root = ET.parse(out).getroot()
    lines = [e for e in root.iter() if e.tag.endswith("polyline")]
    assert len(lines) == 5 and all(len(e.get("points").split()) > 100 for e in lines)
    texts = " ".join(e.text or "" for e in root.iter() if e.tag.endswith("text"))
    assert "z-frame.rbp" in texts and "formed part (simulated)" in texts and "R972.6" in texts
    png = tmp_path / "part.png"
    proc = subprocess.run([sys.executable, "-m", "rbcnc.cli", "verify", "programs/z-frame.rbp", "--plot", str(png)],
                          capture_output=True, text=True, timeout=120)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_canon_is_the_same_whatever_this_process_compiled_before(tmp_path):
    """A resume compares the canon's digest with the journal's: the tables and caches must never make a program
    compile differently after other programs (a fresh process against one that compiled others first)."""
    import subprocess
    import sys

    from rbcnc.interp.compile import compile_file, compile_source
    from rbcnc.machine.link.journal import canon_digest

    many = "".join(f"G72 R{900 + 7 * i:.1f} A0.05\n" for i in range(300))
    compile_source('MATERIAL "6063-T5"\nSECTION Z H=40 B=20 T=2\nSTOCK LENGTH=4000\nG70\nG0 Z100\n' + many + "M30\n")
    here = canon_digest(compile_file("programs/three-radius-frame.rbp").ops)
    code = ("from rbcnc.interp.compile import compile_file; from rbcnc.machine.link.journal import canon_digest; "
            "print(canon_digest(compile_file('programs/three-radius-frame.rbp').ops))")
    fresh = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert fresh.returncode == 0, fresh.stderr
    assert fresh.stdout.strip() == here
