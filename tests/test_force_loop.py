"""The force loop (forming/control.py): the machine reads the piece at the planned feed and corrects the feed
within a band the check checked; the simulator and the drive link call the same controller."""

import json
import math
import subprocess
import sys

import pytest
import yaml

from rbcnc import canon
from rbcnc.forming.bends import Trial
from rbcnc.forming.control import LEAST_FORCE, Controller, Reading, band, controller_for, model_force
from rbcnc.forming.curve import Curve, Model
from rbcnc.forming.materials import material
from rbcnc.forming.plant import Plant
from rbcnc.forming.prior import Prior
from rbcnc.forming.sections import parse_section
from rbcnc.interp.compile import compile_source
from rbcnc.jobs.linked import _state_before
from rbcnc.machine.safety import check_ops
from rbcnc.store.curves import create_curve as write_curve
from rbcnc.store.document import parse_curve

from .linkkit import PROFILE

SECTION = parse_section("Z H=40 B=20 T=2")
MATERIAL = material("6063-T5")
PRIOR = Prior(PROFILE.rolls, SECTION, MATERIAL)
PROGRAM = """MATERIAL "6063-T5"
SECTION Z H=40 B=20 T=2
STOCK LENGTH=2400
G70
G71 E1 R{r}
G72 R{r} Q{q}
G71 E2 R{r}
G28
M30
"""


def plant(factor):
    return Plant(PROFILE.rolls, SECTION, MATERIAL, PROFILE.side_roll_stiffness, factor)


def learnt(radii=(1000, 1500, 2200, 3000, 1200, 2600), with_force=True):
    """A curve learnt on the plant's nominal batch, as six measured runs would leave it."""
    old = plant(1.0)
    trials = []
    for radius in radii:
        model = Model(Curve("jing2023", "6063-T5", SECTION.to_json(), trials=list(trials)), PRIOR)
        feed = model.feed_for(radius).value
        state = old.state(feed)
        trials.append(Trial(feed, 1 / state.finished_curvature, F=state.side_roll_force / 1000 if with_force else None))
    return Model(Curve("jing2023", "6063-T5", SECTION.to_json(), trials=trials), PRIOR)


def controller(model):
    measured = tuple((t.d, t.F * 1000) for t in model.trials if t.F is not None)
    return controller_for(PRIOR, model.physics.params, measured)


@pytest.mark.parametrize("factor", [0.92, 1.05])
def test_a_new_batch_is_bent_right_from_the_force_its_side_roll_reads(factor):
    model = learnt()
    loop = controller(model)
    assert loop.gain_trials == 6
    piece = plant(factor)
    for radius in (900, 1800, 3000):
        planned = model.feed_for(radius).value
        low, high = band(planned, 0.10, 60)
        correction = loop.correct(radius, planned, low, high, Reading(piece.state(planned).side_roll_force, 24))
        assert correction.corrected
        assert correction.yield_factor == pytest.approx(factor, rel=0.01)
        before = 1 / piece.state(planned).finished_curvature
        after = 1 / piece.state(correction.feed).finished_curvature
        assert abs(after - radius) / radius < 0.002, (radius, before, after)
        assert abs(after - radius) < abs(before - radius) / 3  # far better than the planned feed


def test_one_trial_with_its_force_takes_a_stronger_batch_out_of_the_error():
    """One trial places the machine only near its radius; what the loop can take out is the batch: a stronger
    piece, corrected, bends as the curve's own batch does at the planned feed."""
    model = learnt(radii=(1400,))
    loop = controller(model)
    piece, own = plant(1.05), plant(1.0)
    for radius in (900, 1400, 3000):
        planned = model.feed_for(radius).value
        correction = loop.correct(radius, planned, *band(planned, 0.1, 60), Reading(piece.state(planned).side_roll_force, 24))
        after = 1 / piece.state(correction.feed).finished_curvature
        batch = 1 / own.state(planned).finished_curvature
        uncorrected = 1 / piece.state(planned).finished_curvature
        # one trial gives the machine's force gain at its own feed only: 0.1 % near it, 0.5 % two radii away
        assert abs(after - batch) / batch < 0.006
        assert abs(after - batch) < abs(uncorrected - batch) / 2


def test_without_a_trial_that_carries_a_force_the_loop_keeps_the_plan_and_says_why():
    model = learnt(with_force=False)
    loop = controller(model)
    assert loop.gain_trials == 0
    planned = model.feed_for(1000).value
    correction = loop.correct(1000, planned, *band(planned, 0.1, 60), Reading(1800.0, 24))
    assert not correction.corrected and correction.feed == planned
    assert "no trial with a force" in correction.reason


@pytest.mark.parametrize("reading, why", [
    (Reading(None), "no force was read"),
    (Reading(LEAST_FORCE / 2, 24), "too little to be bending"),
    (Reading(1800.0, 24, spread=0.2), "scatter"),
    (Reading(1e6, 24), "doubtful"),
    (Reading(math.nan, 24), "no force was read"),
])
def test_a_doubtful_reading_falls_back_to_the_planned_feed(reading, why):
    loop = controller(learnt())
    correction = loop.correct(1000, 18.0, 16.2, 19.8, reading)
    assert not correction.corrected and correction.feed == 18.0
    assert why in correction.reason


def test_the_band_stops_a_correction_and_says_so():
    model = learnt()
    loop = controller(model)
    planned = model.feed_for(3000).value
    weak = plant(0.8).state(planned).side_roll_force  # springs back less: it wants much less feed
    correction = loop.correct(3000, planned, planned * 0.99, planned * 1.01, Reading(weak, 24))
    assert correction.clamped and correction.feed == pytest.approx(planned * 0.99)
    assert "the band" in correction.reason


def test_the_force_gain_is_what_the_machine_reads_against_the_model():
    model = learnt()
    loop = controller(model)
    old = plant(1.0)
    for radius in (1000, 2500):
        feed = model.feed_for(radius).value
        assert loop.expected_force(feed) == pytest.approx(old.state(feed).side_roll_force, rel=0.01)
    assert Controller(PRIOR).expected_force(15.0) == pytest.approx(model_force(PRIOR, 15.0, (0.0,) * 5))


# ---------------------------------------------------------------------- the canon and the check
def _profile(tmp_path, **changes):
    doc = yaml.safe_load(open(PROFILE.source))
    doc["name"] = "changed"
    for path, value in changes.items():
        table, key = path.split(".")
        if value is None:
            doc[table].pop(key, None) if key != "torque" else doc[table]["offsets"].pop("torque")
        else:
            doc[table][key] = value
    out = tmp_path / "m.yaml"
    out.write_text(yaml.safe_dump(doc))
    return out


def _compiled(tmp_path, machine=None, r=1000, q=2):
    text = (f'MACHINE "{machine}"\n' if machine else "") + PROGRAM.format(r=r, q=q)
    path = tmp_path / "p.rbp"
    path.write_text(text)
    return compile_source(text, str(path))


def test_every_feed_onto_the_piece_carries_a_band_that_holds_the_planned_feed(tmp_path):
    compiled = _compiled(tmp_path)
    bands = [op for op in compiled.ops if op.adjust is not None]
    assert len(bands) == 4  # G71 E1, two passes, G71 E2
    for op in bands:
        feed = op.target(op.adjust.axis)
        assert op.adjust.low == pytest.approx(feed * 0.9, abs=1e-6)
        assert op.adjust.high == pytest.approx(feed * 1.1, abs=1e-6)
        assert op.kind == canon.RAPID
    assert [round(op.adjust.radius) for op in bands][::2] == [1000, 1000]
    assert [op.adjust.measure for op in bands] == [False, True, False, False]  # the pass before the last
    measured, last = bands[1], bands[2]
    # a brand-new curve (the prior): the measured pass rolls 10 % below the last pass's feed, on the open side
    assert measured.target("X2") == pytest.approx(0.9 * last.target("X1"), rel=1e-6)
    assert measured.adjust.radius > 1100
    assert "adjust X2=" in canon.trace(compiled.ops)
    assert json.loads(json.dumps(bands[0].to_json()))["adjust"]["axis"] == "X2"


def test_no_band_where_the_machine_measures_nothing_or_allows_no_correction(tmp_path):
    for change in ({"bending.correction_band": 0}, {"link.torque": None}):
        machine = _profile(tmp_path, **change)
        compiled = _compiled(tmp_path, machine)
        assert not compiled.errors, compiled.diagnostics
        assert all(op.adjust is None for op in compiled.ops)


def test_the_top_of_a_band_never_pushes_past_the_cylinders(tmp_path):
    from rbcnc.forming.geometry import contact_distance, loaded_radius
    from rbcnc.forming.springback import bend

    def force(d):
        return bend(SECTION, MATERIAL, 1 / loaded_radius(d, SECTION.depth, PROFILE.rolls)).moment \
            / contact_distance(d, PROFILE.rolls)

    planned = next(op for op in _compiled(tmp_path).ops if op.adjust is not None).target("X2")
    limit = (force(planned) + force(planned * 1.1)) / 2  # the plan passes; the band's top would not
    machine = _profile(tmp_path, **{"limits.side_roll_force_kN": limit / 1000})
    compiled = _compiled(tmp_path, machine)
    assert not compiled.errors, compiled.diagnostics
    op = next(op for op in compiled.ops if op.adjust is not None)
    high = op.adjust.high
    assert planned <= high < planned * 1.1
    assert force(high) <= limit + 1e-6
    assert force(high + 0.01) > limit


def test_the_check_refuses_a_band_past_the_travel(tmp_path):
    compiled = _compiled(tmp_path)
    ops = list(compiled.ops)
    at = next(i for i, op in enumerate(ops) if op.adjust is not None)
    ops[at] = ops[at]._replace(adjust=ops[at].adjust._replace(high=75.0))
    found = check_ops(ops, PROFILE, 2400)
    assert [(p.code, p.axis) for _, p in found] == [("E513", "X2")]
    assert "band" in found[0][1].message


def test_a_resume_starts_from_the_corrections_the_journal_holds(tmp_path):
    compiled = _compiled(tmp_path)
    at = next(i for i, op in enumerate(compiled.ops) if op.adjust is not None)
    planned = compiled.ops[at].target("X2")
    assert _state_before(compiled, at + 1)["X2"] == planned
    assert _state_before(compiled, at + 1, {at: ("X2", planned * 0.97)})["X2"] == pytest.approx(planned * 0.97)
    assert _state_before(compiled, at + 1, {at: ("X2", 99.0)})["X2"] == compiled.ops[at].adjust.high  # never past


# ---------------------------------------------------------------------- the curve file
def test_a_trial_keeps_its_force_and_a_bad_one_is_refused(tmp_path):
    path = tmp_path / "c.yaml"
    write_curve(str(path), Curve("jing2023", "6063-T5", SECTION.to_json(), trials=[Trial(18.0, 1000.0, F=1.9)]))
    again = parse_curve(path.read_bytes(), str(path))
    assert again.trials[0].F == pytest.approx(1.9)
    text = path.read_text()
    for bad in ("-1.9", "'strong'", "20000"):
        broken = text.replace("F: 1.9", f"F: {bad}")
        with pytest.raises(ValueError, match="F"):
            parse_curve(broken, str(path))


# ---------------------------------------------------------------------- the simulator, through the CLI
def rbcnc(*args, cwd):
    return subprocess.run([sys.executable, "-m", "rbcnc.cli", *args], capture_output=True, text=True, timeout=300,
                          cwd=cwd)


@pytest.mark.slow
def test_the_simulator_corrects_a_weaker_batch_once_the_curve_holds_forces(tmp_path):
    for radius in (1000, 1500, 2200, 3000):
        (tmp_path / f"p{radius}.rbp").write_text(PROGRAM.format(r=radius, q=1))
        proc = rbcnc("run", f"p{radius}.rbp", "--learn", cwd=tmp_path)
        assert proc.returncode in (0, 1), proc.stderr
    curve = next((tmp_path / "curves").glob("*.yaml"))
    assert all(t.F and 1.0 < t.F < 3.0 for t in parse_curve(curve.read_bytes()).trials)
    (tmp_path / "q.rbp").write_text(PROGRAM.format(r=1800, q=1))
    opened = json.loads(rbcnc("run", "q.rbp", "--batch", "0.92", "--no-feedback", "--json", cwd=tmp_path).stdout)
    closed = json.loads(rbcnc("run", "q.rbp", "--batch", "0.92", "--json", cwd=tmp_path).stdout)  # the last record
    g72 = [s for s in closed["segments"] if s["kind"] == "G72"][0]
    plain = [s for s in opened["segments"] if s["kind"] == "G72"][0]
    assert abs(g72["error_pct"]) < 0.3 < abs(plain["error_pct"])
    assert opened["loop"] == []
    loop = [a for a in closed["loop"] if a["line"] == 6]
    assert loop and loop[0]["corrected"] and loop[0]["yield_factor"] == pytest.approx(0.92, rel=0.01)
    assert g72["feed_mm"] == pytest.approx(loop[-1]["feed"], abs=1e-4)
    record = json.loads((tmp_path / "q.runs.jsonl").read_text().splitlines()[-1])
    segment = next(s for s in record["segments"] if s["kind"] == "G72")
    assert segment["feed"] == pytest.approx(loop[-1]["feed"], abs=1e-4)
    assert segment["planned_feed"] == pytest.approx(loop[-1]["planned"], abs=1e-4)
    assert segment["force_N"] > 1000


# ---------------------------------------------------------------------- the drives (a real Modbus server)
def test_the_link_closes_the_loop_on_the_drives_and_a_recorded_radius_carries_the_force(drives, tmp_path):
    model = learnt()
    curves = tmp_path / "curves"
    curves.mkdir()
    from rbcnc.store.curves import store_curve

    write_curve(store_curve(str(curves), "jing2023", "6063-T5", SECTION.to_json()), model.curve)
    program = tmp_path / "p.rbp"
    program.write_text(PROGRAM.format(r=900, q=1))
    sim = drives("--material", "6063-T5", "--section", "Z H=40 B=20 T=2", "--yield-factor", "0.92", "--seed", "5",
                 speedup=200)
    journal = tmp_path / "j.jsonl"
    proc = rbcnc("run", "p.rbp", "--link", sim.url, "--journal", str(journal), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "force loop (line 6, X2): reads" in proc.stderr
    events = [json.loads(line) for line in journal.read_text().splitlines()]
    adjusted = [e for e in events if e["event"] == "adjusted"]
    asked = [e for e in events if e["event"] == "adjust"]
    assert len(adjusted) == len(asked) == 3
    assert all(e["corrected"] and e["yield_factor"] == pytest.approx(0.92, abs=0.02) for e in asked)  # 4 sigma of 24 readings
    # the journal says the correction before its set-point, and the done line after it
    kinds = [(e["event"], e.get("index")) for e in events]
    first = asked[0]["index"]
    assert kinds.index(("adjust", first)) < kinds.index(("adjusted", first)) < kinds.index(("done", first))
    shown = rbcnc("journal", "show", str(journal), cwd=tmp_path).stdout
    assert "yield ×0.9" in shown and " sent, reads " in shown  # journal show says what the loop did
    piece = plant(0.92)
    g72 = next(e for e in adjusted if e["line"] == 6)
    assert f"X2={g72['feed']:.3f} (planned " in shown  # the done row: what was sent, beside what was planned
    formed = 1 / piece.state(g72["feed"]).finished_curvature
    assert abs(formed - 900) / 900 < 0.003
    proc = rbcnc("record", "p.rbp", "--radius", f"{formed:.2f}", "--line", "6", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    trial = parse_curve(next(curves.glob("*.yaml")).read_bytes()).trials[-1]
    assert trial.d == pytest.approx(g72["feed"], abs=1e-5)  # the feed sent, not the planned one
    assert trial.F == pytest.approx(g72["force_after_N"] / 1000, abs=1e-3)


# ---------------------------------------------------------------------- measured passes
def _gauged(tmp_path):
    doc = yaml.safe_load(open(PROFILE.source))
    doc["gauge"] = {"distance_mm": 450, "chord_mm": 300, "accuracy_mm": 0.5}
    out = tmp_path / "gauged.yaml"
    out.write_text(yaml.safe_dump(doc))
    return out


@pytest.mark.parametrize("radius, q", [(900, 2), (3000, 2), (1800, 3)])
@pytest.mark.parametrize("batch", [0.92, 1.08])
def test_a_brand_new_machine_and_curve_bend_right_from_a_measured_pass(tmp_path, radius, q, batch):
    from rbcnc.jobs.runs import execute

    compiled = _compiled(tmp_path, _gauged(tmp_path), r=radius, q=q)
    assert compiled.curve.path is None  # no curve at all: the prior
    closed = execute(compiled, batch=batch)
    opened = execute(compiled, batch=batch, feedback=False)
    g72 = next(s for s in closed.segments if s.kind == "G72")
    plain = next(s for s in opened.segments if s.kind == "G72")
    assert abs(g72.error_pct) < 0.5 < abs(plain.error_pct)
    assert len(closed.sim.measured) == q - 1 and all(m.source == "gauge" for m in closed.sim.measured)
    # every measured pass stayed on the open side: a bend is never opened again
    assert all(m.radius > radius for m in closed.sim.measured)


def test_the_operator_measures_a_pass_and_a_doubtful_entry_falls_back(tmp_path):
    from rbcnc.jobs.runs import _workpiece
    from rbcnc.machine.sim import SimulatedMachine

    compiled = _compiled(tmp_path, r=1800, q=2)  # the built-in machine: no gauge
    piece, _ = _workpiece(compiled, None, None)
    asked = []

    def operator(line, aim, value=None):
        asked.append((line, aim))
        return value

    def run(entry):
        machine = SimulatedMachine(compiled.setup.machine, piece, compiled.curve.controller(), "ask",
                                   lambda line, aim: operator(line, aim, entry(machine, aim)))
        return machine.run(compiled.ops)

    true = run(lambda machine, aim: machine.finished_radius(machine.loop.rolling.sent))
    assert asked and asked[0][0] == 6 and true.measured[0].source == "operator"
    last = [a for a in true.applied if a.line == 6][-1].correction
    assert last.corrected and "operator measured" in last.reason
    wild = run(lambda machine, aim: aim * 3)  # a misread: three times the aim
    last = [a for a in wild.applied if a.line == 6][-1].correction
    assert not last.corrected and "doubtful" in last.reason
    nothing = run(lambda machine, aim: None)  # the operator skipped it
    last = [a for a in nothing.applied if a.line == 6][-1].correction
    assert "no radius was measured" in last.reason


def test_the_link_reads_the_gauge_after_a_measured_pass_and_sets_the_last_from_it(drives, tmp_path):
    """A brand-new machine and curve (no trial at all): the drive-sim's gauge reads its own plant's piece."""
    machine = _gauged(tmp_path)
    program = tmp_path / "p.rbp"
    program.write_text(f'MACHINE "{machine.name}"\n' + PROGRAM.format(r=1800, q=2))
    sim = drives("--material", "6063-T5", "--section", "Z H=40 B=20 T=2", "--yield-factor", "0.92", speedup=200,
                 machine=machine)
    journal = tmp_path / "j.jsonl"
    proc = rbcnc("run", "p.rbp", "--link", sim.url, "--journal", str(journal), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    events = [json.loads(line) for line in journal.read_text().splitlines()]
    measured = [e for e in events if e["event"] == "measured"]
    assert len(measured) == 1 and measured[0]["source"] == "gauge"
    piece = plant(0.92)
    # the gauge read what the piece springs back to at the feed the pass was rolled at
    assert measured[0]["radius"] == pytest.approx(1 / piece.state(measured[0]["sent"]).finished_curvature, rel=2e-3)
    assert measured[0]["radius"] > 1800  # the open side
    last = [e for e in events if e["event"] == "adjusted" and e["line"] == 7][-1]
    formed = 1 / piece.state(last["feed"]).finished_curvature
    assert abs(formed - 1800) / 1800 < 0.005
    assert "the gauge measured" in proc.stderr
    # an in-process measurement goes into the curve with no `rbcnc record`: the pass's feed, radius and force
    trials = parse_curve(next((tmp_path / "curves").glob("*.yaml")).read_bytes()).trials
    assert len(trials) == 1 and "pass 1: measured by the gauge" in trials[0].note
    assert trials[0].d == pytest.approx(measured[0]["sent"], abs=1e-4)
    assert trials[0].R == pytest.approx(measured[0]["radius"], abs=1e-3) and trials[0].F > 1.0
    record = json.loads((tmp_path / "p.runs.jsonl").read_text().splitlines()[-1])
    assert record["measured"][0]["radius"] == pytest.approx(measured[0]["radius"], abs=1e-3)


@pytest.mark.slow
def test_a_rack_without_the_gauge_runs_the_passes_from_the_force_and_says_so(drives, tmp_path):
    machine = _gauged(tmp_path)
    program = tmp_path / "p.rbp"
    program.write_text(f'MACHINE "{machine.name}"\n' + PROGRAM.format(r=1800, q=2))
    sim = drives("--material", "6063-T5", "--section", "Z H=40 B=20 T=2", "--strict-reads", speedup=200)  # no gauge
    proc = rbcnc("run", "p.rbp", "--link", sim.url, "--journal", str(tmp_path / "j.jsonl"), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.count("refuses reads of the gauge") == 1


def test_compile_explain_says_what_the_loop_will_measure(tmp_path):
    (tmp_path / "p.rbp").write_text(PROGRAM.format(r=1800, q=2))
    proc = rbcnc("compile", "--explain", "p.rbp", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    said = [line for line in proc.stdout.splitlines() if "the loop reads" in line]
    assert len(said) == 4  # G71 E1, two passes, G71 E2
    assert "no trial of the curve carries a force yet" in said[0]
    assert "measured when the operator gives its radius" in said[1] and "measured" not in said[2]


def test_a_skipped_measurement_leaves_the_earlier_one_and_the_last_pass_ends_the_block():
    from rbcnc.forming.control import PassLoop

    model = learnt()
    loop = PassLoop(controller(model))
    reading = Reading(None)
    d1, d2, d3 = (model.feed_for(r).value for r in (1300.0, 1030.0, 1000.0))
    loop.decide(7, 1300.0, d1, d1 * 0.9, d1 * 1.1, True, reading)
    loop.rolled(7, 1300.0, d1, d1, True)
    loop.took(1290.0, "operator")
    second = loop.decide(7, 1030.0, d2, d2 * 0.9, d2 * 1.1, True, reading)
    assert second.corrected and "R1290.0" in second.reason
    loop.rolled(7, 1030.0, d2, second.feed, True)
    loop.took(None, "operator")  # skipped: the first measurement still stands for the last pass
    last = loop.decide(7, 1000.0, d3, d3 * 0.9, d3 * 1.1, False, reading)
    assert last.corrected and "R1290.0" in last.reason
    again = loop.decide(7, 1300.0, d1, d1 * 0.9, d1 * 1.1, True, reading)  # the block again (a loop): afresh
    assert not again.corrected and "measured" not in again.reason
    assert [m.radius for m in loop.measured] == [1290.0, None]


def test_run_measure_ask_takes_the_operators_radius_at_a_terminal_and_asks_again_when_far_off(tmp_path):
    """`rbcnc run --measure ask` on a real terminal (a pty): a wrong entry is asked again, a radius far off the
    pass's aim must be entered twice, Enter skips."""
    import os
    import pty
    import select
    import time

    (tmp_path / "p.rbp").write_text(PROGRAM.format(r=1800, q=3))
    master, slave = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "rbcnc.cli", "run", "p.rbp", "--measure", "ask"], cwd=tmp_path,
                            stdin=slave, stdout=slave, stderr=slave, close_fds=True)
    os.close(slave)
    answers = [b"about a metre\n", b"2500\n", b"2500\n", b"\n"]
    sent = 0
    output = b""
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        ready, _, _ = select.select([master], [], [], 0.2)
        if ready:
            try:
                chunk = os.read(master, 4096)
            except OSError:
                break
            if not chunk:
                break
            output += chunk
            while sent < len(answers) and output.count(b"(Enter: none)") > sent:  # a question waits
                os.write(master, answers[sent])
                sent += 1
        elif proc.poll() is not None:
            break
    if proc.poll() is None:
        proc.kill()
    proc.wait(30)
    os.close(master)
    text = output.decode(errors="replace")
    assert "a radius in mm, e.g. 1031.5" in text
    assert "off the pass's aim" in text and "enter it again to take it" in text
    assert "the operator measured R2500.0" in text
