"""Force feedback from the drives (drive-link v1.1 torque objects): read with every poll, journalled with each
operation, checked against the machine's limit; against the real drive-sim bending a piece with the plant."""

import json
import subprocess
import sys

import pytest
import yaml

from rbcnc.forming.forces import forces as prior_forces
from rbcnc.forming.prior import Prior
from rbcnc.interp.compile import compile_file
from rbcnc.machine.link.drivesim import Piece

from .linkkit import PROFILE, z_frame

PIECE = ("--material", "6063-T5", "--section", "Z H=40 B=20 T=2")


def run_link(program, url, tmp_path):
    journal = tmp_path / "journal.jsonl"
    proc = subprocess.run([sys.executable, "-m", "rbcnc.cli", "run", str(program), "--link", url, "--journal",
                           str(journal), "--json"], capture_output=True, text=True, timeout=120)
    events = [json.loads(line) for line in journal.read_text().splitlines()] if journal.exists() else []
    return proc, events


def test_the_forces_the_drives_report_are_journalled_with_each_operation(drives, tmp_path):
    sim = drives(*PIECE, "--seed", "3", speedup=200)
    program = z_frame(tmp_path)
    compiled = compile_file(str(program))
    proc, events = run_link(program, sim.url, tmp_path)
    assert proc.returncode == 0, proc.stderr
    done = [e for e in events if e["event"] == "done"]
    prebend = next(e for e in done if e["kind"] == "rapid" and e["axes"].get("X1", 0) > 5)  # X1 up onto the piece
    feed = prebend["axes"]["X1"]
    plant = Piece(PROFILE, "6063-T5", "Z H=40 B=20 T=2").side_roll(feed)
    assert prebend["forces"]["X1"] == pytest.approx(plant, abs=200)  # what the plant needs, read through the noise
    prior = prior_forces(Prior(PROFILE.rolls, compiled.setup.section, compiled.setup.material), feed).side_roll_force
    assert 0.5 * prior < prebend["forces"]["X1"] < 2 * prior  # and of the size the compiler predicted
    assert abs(prebend["forces"]["X2"]) < 200  # the other side roll touches nothing: noise
    assert prebend["peak"]["X1"] >= prebend["forces"]["X1"] - 200
    clamped = next(e for e in done if e["kind"] == "clamp")
    assert clamped["forces"]["P"] == pytest.approx(clamped["axes"]["P"] * 1000, abs=200)


def _weak_profile(tmp_path, limit_kn):
    doc = yaml.safe_load(open(PROFILE.source))
    doc["name"] = "weak-cylinders"
    doc.setdefault("limits", {})["side_roll_force_kN"] = limit_kn
    path = tmp_path / "weak.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def test_a_side_roll_force_past_the_limit_stops_the_run_as_a_fault_does(drives, tmp_path):
    machine = _weak_profile(tmp_path, 2.0)  # the program's predicted forces (1.7-1.8 kN) pass its check ...
    sim = drives(*PIECE, "--yield-factor", "1.5", speedup=100, machine=machine, log=tmp_path / "sim.log")  # ...
    program = tmp_path / "p.rbp"
    percent, name, rest = z_frame(tmp_path).read_text().split("\n", 2)  # after the % and the program's O-number
    program.write_text(f'{percent}\n{name}\nMACHINE "{machine}"\n{rest}')
    assert compile_file(str(program)).errors == 0
    proc, events = run_link(program, sim.url, tmp_path)  # ... but this batch is half as strong again
    assert proc.returncode == 1 and "past the machine's limit 2 kN" in proc.stderr
    stopped = events[-1]
    assert stopped["event"] == "stopped" and set(stopped["quick_stop"]) == {"Z", "X1", "X2", "U", "P"}


@pytest.mark.slow
def test_a_torque_reading_that_stops_changing_while_its_side_roll_moves_stops_the_run(drives, tmp_path):
    sim = drives(*PIECE, "--stuck-torque", "X1", speedup=20)
    proc, events = run_link(z_frame(tmp_path), sim.url, tmp_path)
    assert proc.returncode == 1 and "torque reading of side roll X1 did not change" in proc.stderr
    assert events[-1]["event"] == "stopped" and events[-1]["axis"] == "X1"


def test_a_rack_that_reports_no_torque_runs_as_before_and_says_so(drives, tmp_path):
    doc = yaml.safe_load(open(PROFILE.source))
    del doc["link"]["offsets"]["torque"]  # a rack of v1.0 drives: the register is there, and reads 0
    older = tmp_path / "v10.yaml"
    older.write_text(yaml.safe_dump(doc))
    sim = drives(speedup=200, machine=older)
    proc, events = run_link(z_frame(tmp_path), sim.url, tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "measured no force" in proc.stdout + proc.stderr
    assert events[-1]["event"] == "end"


def test_the_force_loop_watches_every_drive_last_before_it_decides(drives, tmp_path):
    """While the loop samples one side roll's torque register, every 4th poll, counted back from the last, reads and
    watches every drive: each reading ends with a full poll, and no poll more follows it (it was two requests more)."""
    from rbcnc.forming.control import Controller
    from rbcnc.machine.link.client import DriveLink, StartPlan, parse_url

    sim = drives(*PIECE, "--seed", "3", speedup=500)
    compiled = compile_file(str(z_frame(tmp_path)))
    link = DriveLink(compiled.setup.machine, parse_url(sim.url), handle_signals=False,
                     controller=Controller(compiled.curve.model.prior, gain_trials=1))
    requests: list[str] = []
    readings: list[list[str]] = []
    read, poll, sample = link.bus.read, link.check_drives, link._read_force

    def counted_read(first, count, *args, **kwargs):
        requests.append("one" if count == 1 else "span")
        return read(first, count, *args, **kwargs)

    def counted_poll():
        requests.append("poll")
        return poll()

    def counted_sample(axis, samples=DriveLink.SAMPLES):
        requests.clear()
        found = sample(axis, samples)
        readings.append([r for r in requests if r != "span"])  # a poll's own reads are spans
        return found

    link.bus.read, link.check_drives, link._read_force = counted_read, counted_poll, counted_sample
    link.run(compiled.ops, StartPlan(journal_path=str(tmp_path / "j.jsonl"), header={"rbcnc_journal": 1}))
    assert len(readings) >= 2 * sum(op.adjust is not None for op in compiled.ops) - 2  # at rest, and at the feed sent
    for seen in readings:
        assert len(seen) in (DriveLink.SAMPLES, DriveLink.SAMPLES_AFTER), seen
        assert seen[-1] == "poll"  # the last reading before the decision watched every drive ...
        polls = [i for i, r in enumerate(seen) if r == "poll"]
        assert all(b - a == DriveLink.WATCH_EVERY for a, b in zip(polls, polls[1:]))  # ... as every 4th did
        assert polls[0] < DriveLink.WATCH_EVERY  # never more than three single reads in a row
    assert link.applied and all(a.correction.corrected for a in link.applied)
