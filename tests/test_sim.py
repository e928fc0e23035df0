"""The simulated machine: kinematics, run-time interlocks, and the formed part."""

import json
import math
import pathlib
import subprocess
import sys

import pytest

from rbcnc import canon
from rbcnc.canon import Op
from rbcnc.forming.geometry import contact_distance
from rbcnc.interp.compile import compile_source
from rbcnc.jobs.runs import simulate
from rbcnc.machine.motion import trapezoid_time
from rbcnc.machine.profile import load_profile
from rbcnc.machine.sim import SimulatedMachine

PROGRAMS = pathlib.Path(__file__).parent.parent / "programs"
PROFILE = load_profile()
HEAD = 'MATERIAL "6063-T5"\nSECTION Z H=40 B=20 T=2\nSTOCK LENGTH=1300\nTOLERANCE 0.5\n'


def test_trapezoid_and_triangle_profiles():
    assert trapezoid_time(100, 100, 200) == pytest.approx(1.5)  # cruise: d/v + v/a
    assert trapezoid_time(10, 100, 200) == pytest.approx(2 * math.sqrt(10 / 200))  # never reaches v
    assert trapezoid_time(0, 1, 1) == 0


def test_cycle_time_of_simple_moves():
    result = compile_source("M10 P5\nG0 Z100\nG1 Z160 F600\nG4 P2\n")
    machine = SimulatedMachine(PROFILE)
    run = machine.run(result.ops)
    clamp = max(trapezoid_time(20, 20, 100), trapezoid_time(5, 10, 50))  # U closes 20 mm, P to 5 kN
    expected = clamp + trapezoid_time(100, 100, 200) + trapezoid_time(60, 10, 200) + 2.0
    assert run.cycle_time == pytest.approx(expected)
    assert run.problem is None and run.completed == len(result.ops)


def test_the_machine_refuses_an_unsafe_operation_and_stops():
    ops = [
        Op(canon.FEED, 1, axes=(("Z", 50.0),), feed=1000.0),  # not clamped
        Op(canon.RAPID, 2, axes=(("X1", 5.0),)),
    ]
    run = SimulatedMachine(PROFILE).run(ops)
    assert run.completed == 0 and run.problem.code == "E514" and run.failed_op is ops[0]
    travel = SimulatedMachine(PROFILE).run([Op(canon.RAPID, 3, axes=(("X2", 61.0),))])
    assert travel.problem.code == "E513" and "X2" in travel.problem.message


def test_z_frame_forms_to_its_radius_with_the_margins_as_straight_edges():
    outcome = simulate(str(PROGRAMS / "z-frame.rbp"), physics="prior")  # what the compiler intends
    assert outcome.ok
    assert [s.kind for s in outcome.segments] == ["G71 E1", "G72", "G71 E2"]
    for segment in outcome.segments:
        assert segment.radius == pytest.approx(1000, rel=1e-5)
    assert outcome.straight_edges() == pytest.approx((60.0, 60.0), abs=1.0)  # the machine's minimum margin
    assert 60 < outcome.sim.cycle_time < 200


def test_without_a_pre_bend_the_starting_end_stays_straight_for_the_rolls_reach():
    source = HEAD + "G70\nG0 Z10\nG72 R1000\nM11\nG28\n"
    result = compile_source(source, "plain.rbp")
    assert result.errors == 0, result.diagnostics
    import tempfile

    with tempfile.NamedTemporaryFile("w", suffix=".rbp", delete=False) as handle:
        handle.write(source)
    outcome = simulate(handle.name)
    leading, trailing = outcome.straight_edges()
    feed = outcome.segments[0].feed
    reach = contact_distance(feed, PROFILE.rolls)
    assert leading == pytest.approx(reach, abs=2)  # the end had to reach the side roll first
    assert trailing == pytest.approx(60, abs=1)  # rolled toward: to the margin


def test_scatter_moves_the_radius_reproducibly():
    path = str(PROGRAMS / "z-frame.rbp")
    a = simulate(path, scatter_pct=3, seed=7)
    b = simulate(path, scatter_pct=3, seed=7)
    c = simulate(path, scatter_pct=3, seed=8)
    assert a.segments[1].radius == b.segments[1].radius != c.segments[1].radius
    assert a.yield_factor != 1.0
    # more yield: more springback, a larger radius
    assert (a.segments[1].radius - 1000) * (a.yield_factor - 1) > 0


@pytest.mark.parametrize("program", sorted(PROGRAMS.glob("*.rbp")), ids=lambda p: p.name)
def test_every_example_program_verifies_on_the_compilers_own_physics(program):
    outcome = simulate(str(program), physics="prior")
    assert outcome.compiled.errors == 0
    assert outcome.ok, [s.to_json() for s in outcome.segments]


def rbcnc(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "rbcnc.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=120, cwd=cwd)


def test_run_json_and_dry_run_agree(tmp_path):
    program = tmp_path / "z-frame.rbp"  # a run writes its run record beside the program
    program.write_text((PROGRAMS / "z-frame.rbp").read_text())
    run = rbcnc("run", "--json", "--curves", tmp_path, program)
    assert run.returncode == 0, run.stderr
    data = json.loads(run.stdout)
    assert set(data) >= {"cycle_time_s", "segments", "straight_edges"}
    assert set(data["segments"][0]) >= {"line", "target_radius", "radius", "error_pct"}
    assert data["straight_edges"] == {"leading": pytest.approx(60, abs=1), "trailing": pytest.approx(60, abs=1)}
    dry = json.loads(rbcnc("dry-run", "--json", "--curves", tmp_path, program).stdout)
    assert dry["cycle_time_s"] == pytest.approx(data["cycle_time_s"])
    assert len(dry["moves"]) == 20 and dry["moves"][1]["origin"].startswith("G70")
    table = rbcnc("dry-run", "--curves", tmp_path, program)
    assert "estimated cycle time" in table.stdout and table.returncode == 0


def test_verify_fails_when_the_curve_is_wrong(tmp_path):
    curve = tmp_path / "wrong.yaml"
    curve.write_text(
        "rbcnc-curve: 1\nmachine: jing2023\nmaterial: 6063-T5\nsection: {kind: Z, H: 40, B: 20, T: 2}\n"
        "trials:\n  - {d: 20.2, R: 1000}\n"  # 5 % more feed than the machine needs
    )
    program = tmp_path / "p.rbp"
    program.write_text(HEAD + 'CURVE "wrong.yaml"\nG70\nG71 E1 R1000\nG72 R1000 Q2\nG71 E2 R1000\nM11\nG28\n')
    proc = rbcnc("verify", "--json", "--physics", "prior", program)
    assert proc.returncode == 1
    data = json.loads(proc.stdout)
    assert data["ok"] is False and all(s["error_pct"] < -0.5 for s in data["segments"])
    plot = tmp_path / "part.png"
    proc = rbcnc("verify", "--physics", "prior", "--plot", plot, program)
    assert proc.returncode == 1 and plot.read_bytes()[:4] == b"\x89PNG"


def test_a_program_that_fails_its_check_does_not_run(tmp_path):
    program = tmp_path / "bad.rbp"
    program.write_text(HEAD + "G70\nG72 R50\n")
    proc = rbcnc("run", "--json", program)
    assert proc.returncode == 1 and proc.stdout == "" and "E510" in proc.stderr


@pytest.mark.slow
def test_learning_loop_on_the_simulator(tmp_path):
    program = tmp_path / "z.rbp"
    program.write_text((PROGRAMS / "z-frame.rbp").read_text())
    for seed in (1, 2, 3):
        proc = rbcnc("run", "--learn", "--json", "--scatter", "1", "--seed", seed, program)
        assert proc.returncode == 0, proc.stderr
        learned = json.loads(proc.stdout)["learned"]
        assert learned["created"] == (seed == 1)
    curve = pathlib.Path(learned["curve"])
    assert curve.parent == tmp_path / "curves"
    shown = json.loads(rbcnc("curve", "show", "--json", curve).stdout)
    assert len(shown["trials"]) == 3 and shown["fit"]["regime"] == "fit"
    explain = rbcnc("compile", "--explain", program).stdout
    assert "[fit]" in explain and str(curve) in explain
    assert rbcnc("verify", program).returncode == 0


@pytest.mark.slow
def test_record_takes_the_feed_from_the_run_record_never_from_a_fresh_compile(tmp_path):
    program = tmp_path / "three.rbp"
    program.write_text((PROGRAMS / "three-radius-frame.rbp").read_text())
    never_run = rbcnc("record", program, "--radius", "1510", "--line", "14")
    assert never_run.returncode == 1 and "no run record" in never_run.stderr and "run it first" in never_run.stderr
    run = rbcnc("run", "--json", program)
    assert run.returncode == 0, run.stderr
    records = (tmp_path / "three.runs.jsonl").read_text().splitlines()
    bent = {s["line"]: s["feed"] for s in json.loads(records[-1])["segments"] if s["kind"] == "G72"}
    ambiguous = rbcnc("record", program, "--radius", "1510")
    assert ambiguous.returncode == 1 and "--line" in ambiguous.stderr
    wrong = rbcnc("record", program, "--radius", "1510", "--line", "3")
    assert wrong.returncode == 1 and "the G72 lines are 13, 14, 15" in wrong.stderr
    # two records in a row: the first changes the curve, the second is still stored against the feed that was bent
    for line, radius in ((14, "1510"), (15, "1505")):
        done = rbcnc("record", program, "--radius", radius, "--line", line, "--note", "tape")
        assert done.returncode == 0, done.stderr
    twice = rbcnc("record", program, "--radius", "1505", "--line", "14")  # the same part's line again
    assert twice.returncode == 1 and "recorded already" in twice.stderr
    curve = next((tmp_path / "curves").glob("*.yaml"))
    trials = json.loads(rbcnc("curve", "show", "--json", curve).stdout)["trials"]
    assert [t["d"] for t in trials] == [pytest.approx(bent[14], abs=1e-6), pytest.approx(bent[15], abs=1e-6)]
    assert trials[0]["note"].endswith(", line 14: tape")
    # the program changed since it was run: its feeds are not the run's
    program.write_text(program.read_text().replace("R1500", "R1450"))
    changed = rbcnc("record", program, "--radius", "1510", "--line", "14")
    assert changed.returncode == 1 and "has changed since its last run" in changed.stderr


def test_inch_programs_bend_the_same_part(tmp_path):
    metric = tmp_path / "mm.rbp"
    metric.write_text(HEAD + "G70\nG71 E1 R1016\nG72 R1016 Q2\nG71 E2 R1016\nM11\nG28\n")
    inch = tmp_path / "in.rbp"
    inch.write_text(
        'G20\nMATERIAL "6063-T5"\nSECTION Z H=[40/25.4] B=[20/25.4] T=[2/25.4]\nSTOCK LENGTH=[1300/25.4]\n'
        "TOLERANCE 0.5\nG70\nG71 E1 R40\nG72 R40 Q2\nG71 E2 R40\nM11\nG28\n"
    )
    a, b = simulate(str(metric), physics="prior"), simulate(str(inch), physics="prior")
    assert a.ok and b.ok
    c, d = simulate(str(metric)), simulate(str(inch))
    assert [s.radius for s in c.segments] == pytest.approx([s.radius for s in d.segments], rel=1e-9)
    assert [s.radius for s in a.segments] == pytest.approx([s.radius for s in b.segments], rel=1e-9)


def test_the_plant_disagrees_with_the_prior_as_a_first_real_part_would():
    """The simulator's plant (Swift hardening, the non-circular loaded shape, frame
    compliance) is not the prior the compiler uses: a program compiled from the prior
    alone errs on it by a few percent, tighter than meant, more so at larger radii
    (where springback is a larger share of the curvature)."""
    errors = {}
    for program in ("z-frame.rbp", "three-radius-frame.rbp"):
        plant = simulate(str(PROGRAMS / program))
        prior = simulate(str(PROGRAMS / program), physics="prior")
        assert all(abs(s.error_pct) < 0.05 for s in prior.segments if s.error_pct is not None)
        for segment in plant.segments:
            if segment.kind == "G72":
                errors[(program, segment.target_radius)] = segment.error_pct
    assert all(-20 < e < -1 for e in errors.values()), errors
    three = [errors[("three-radius-frame.rbp", r)] for r in sorted(r for p, r in errors if p.startswith("three"))]
    assert three == sorted(three, reverse=True)  # the error grows with the radius


def test_the_plant_is_independent_of_the_test_plant_and_close_to_it():
    """tests/plant.py is written apart (scipy, its own fibres and geometry); the product's
    plant with the same assumptions lands within a few percent of it at the Z-frame's feeds."""
    from rbcnc.forming.materials import material
    from rbcnc.forming.plant import Plant
    from rbcnc.forming.prior import Prior
    from rbcnc.forming.sections import section

    from .plant import Plant as TestPlant

    z = section("Z", {"H": 40, "B": 20, "T": 2})
    nominal = material("6063-T5")
    product = Plant(PROFILE.rolls, z, nominal, PROFILE.side_roll_stiffness)
    test = TestPlant(seed=0)
    prior = Prior(PROFILE.rolls, z, nominal)
    for radius in (900, 1400):
        feed = prior.feed_for(radius)
        ours = 1 / product.state(feed).finished_curvature
        theirs = test.true_radius(feed)
        assert ours != pytest.approx(radius, rel=0.01) and theirs != pytest.approx(radius, rel=0.01)
        assert ours == pytest.approx(theirs, rel=0.12)


def test_the_learning_loop_closes_on_the_plant(tmp_path):
    """Parts bent on the plant (with the material's scatter) and learnt: by the 4th the
    three-radius frame verifies within ±0.5 % on every segment (bench/learning_loop.py)."""
    from rbcnc.interp.interpreter import Options
    from rbcnc.jobs import runs

    program = tmp_path / "three.rbp"
    program.write_text((PROGRAMS / "three-radius-frame.rbp").read_text())
    options = Options(curves_dir=str(tmp_path / "curves"))
    first = runs.simulate(str(program), options)
    assert max(abs(s.error_pct) for s in first.segments) > 5  # the prior alone: a first real part is off
    for part in range(4):
        runs.keep_record(runs.simulate(str(program), options, scatter_pct=1.0, seed=1000 + part), options, True)
    after = runs.simulate(str(program), options)
    assert max(abs(s.error_pct) for s in after.segments) <= 0.5, [s.to_json() for s in after.segments]


def test_the_cycle_time_estimate_is_the_sum_of_the_operations_times():
    """motion.cycle_time inlines the common kinds for speed: it must give op_duration's times."""
    from rbcnc.interp.compile import compile_file, compile_source
    from rbcnc.machine.motion import cycle_time, op_duration, start_position

    feeds = "M10 P5\n" + "".join(f"G1 Z{(i * 53) % 700} X1={(i % 3) * 0.5} F{(600, 3000, 6000, 1200, 12000)[i % 5]}\n"
                                  f"G0 Z{(i * 31) % 500}\nG1 Z{(i * 17) % 300 + 1}\n" for i in range(40))
    for program in [*sorted(PROGRAMS.glob("*.rbp")), "feeds"]:  # (and a program of many feeds, past Z's rate too)
        ops = compile_source(feeds, "feeds.rbp").ops if program == "feeds" else compile_file(str(program)).ops
        position, total = start_position(PROFILE), 0.0
        for op in ops:
            total += op_duration(op, position, PROFILE)
            for axis, value in op.axes:
                position[axis] = value
            if op.kind == "end":
                break
        assert cycle_time(ops, PROFILE) == pytest.approx(total, rel=1e-12), program


def test_a_run_record_cut_short_by_a_crash_does_not_swallow_the_next(tmp_path):
    from rbcnc.jobs import run_records, runs

    program = tmp_path / "z.rbp"
    program.write_text((PROGRAMS / "z-frame.rbp").read_text())
    runs.keep_record(runs.simulate(str(program)))
    with open(run_records.path_for(str(program)), "ab") as handle:
        handle.write(b'{"rbcnc_run": 1, "program": "cut')  # the process died mid-line
    runs.keep_record(runs.simulate(str(program)))
    import json as _json

    lines = pathlib.Path(run_records.path_for(str(program))).read_text().splitlines()
    whole = []
    for line in lines:
        try:
            whole.append(_json.loads(line))
        except ValueError:
            pass
    assert len(lines) == 3 and len(whole) == 2  # the second run's record stands on a line of its own
    assert run_records.bent_segments(run_records.latest(str(program)))


@pytest.mark.slow
def test_the_whole_part_a_straight_no_block_asks_for_is_warned_and_listed(tmp_path):
    """A two-radius tube frame written from the language reference: G72 L600 stops 260 mm short of the
    trailing pre-bend, which leaves a straight between two R900 zones."""
    program = tmp_path / "tube.rbp"
    program.write_text('MATERIAL "6063-T5"\nSECTION TUBE D=40 T=2\nSTOCK LENGTH=1400\nN10 G70 P8\nN20 G71 E1 R900\n'
                       "N30 G72 R900 Q3 L600\nN40 G71 E2 R900\nN50 M11\nN60 G28\nM30\n")
    checked = rbcnc("check", program)
    assert "W507" in checked.stdout and "260 mm straight that no block asks for" in checked.stdout
    assert "L860" in checked.stdout and "G72 R0 L260" in checked.stdout  # both fixes, with their numbers
    verified = rbcnc("verify", "--json", program)
    stretches = json.loads(verified.stdout)["stretches"]
    kinds = [(s["kind"], s["asked"]) for s in stretches]
    assert kinds == [("leading end", False), ("G71 E1", True), ("G72", True), ("straight", False),
                     ("G71 E2", True), ("trailing end", False)]
    assert sum(s["length"] for s in stretches) == pytest.approx(1400)  # they add up to the stock
    assert [round(s["length"]) for s in stretches if s["kind"] == "straight"] == [260]
    text = rbcnc("verify", program).stdout
    assert "straight, not asked for (W507)" in text and "= 1 400.0 mm" in text
    fixed = program.read_text().replace("L600", "L860")
    program.write_text(fixed)
    assert "W507" not in rbcnc("check", program).stdout


def test_a_first_run_from_the_prior_says_why_it_is_off_and_what_to_do(tmp_path):
    program = tmp_path / "z.rbp"
    program.write_text((PROGRAMS / "z-frame.rbp").read_text())
    ran = rbcnc("verify", program)
    assert ran.returncode == 1 and "feeds come from the physical prior" in ran.stdout
    assert f"rbcnc record {program} --radius R --line N" in ran.stdout
