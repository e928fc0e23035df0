"""The gauge along a continuous pass: the bias it reads on a metre is taken off the next, every reading checked
for range, change and age; the simulator and the drive link run the same loop (forming/inline.py)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest
import yaml

from rbcnc.forming.inline import METRE, MIN_READINGS, InlineLoop
from rbcnc.machine.profile import load_profile

PROGRAM = ('MACHINE "gauged.yaml"\nMATERIAL "6063-T5"\nSECTION Z H=40 B=20 T=2\nSTOCK LENGTH=3600\nG70\nG0 Z300\n'
           "G72 R1500 L1500\nG72 R1200 L1500\nM11\nG28\nM30\n")


def gauged(folder):
    doc = yaml.safe_load(open(load_profile("jing2023").source))
    doc["gauge"] = {"distance_mm": 450, "chord_mm": 300, "accuracy_mm": 0.5}
    doc["name"] = "gauged"
    (folder / "gauged.yaml").write_text(yaml.safe_dump(doc))
    program = folder / "p.rbp"
    program.write_text(PROGRAM)
    return program


def walk(loop, gain, until, aim=1 / 1000, reading=None, step=10.0, distance=450.0):
    """The pinch from where the loop stands to ``until`` mm: the material bent at ``aim`` × the correction then,
    times the machine's ``gain``; the gauge ``distance`` back reads it (``reading(at, radius)`` may replace it)."""
    z = loop.start + getattr(loop, "_walked", 0.0)
    updates = []
    while z < loop.start + until:
        z += step
        loop.bending(z, aim)
        loop.now_bending(z)
        at = z - distance
        corrected = loop._correction_at(at - loop.start) if at >= loop.start else 1.0
        radius = 1 / (aim * corrected * gain) if at - 150 >= loop.start else None
        if reading is not None and radius is not None:
            radius = reading(at, radius)
        loop.read(at, radius, 0.0)
        update = loop.metre_passed(at, 0.0)
        if update is not None:
            updates.append(update)
    loop._walked = z - loop.start
    return updates


def test_the_bias_of_the_first_metre_is_taken_off_the_second_and_it_converges():
    loop = InlineLoop(0.0, True, accuracy=0.5, band=0.05, chord=300.0)
    updates = walk(loop, 1.04, 3 * METRE + 500)
    assert [round(u.at) for u in updates] == [1000, 2000, 3000]
    assert updates[0].bias == pytest.approx(1.04, rel=1e-3) and updates[0].correction == pytest.approx(1 / 1.04, rel=1e-3)
    assert updates[-1].correction == pytest.approx(1 / 1.04, rel=2e-3)  # what the corrected metres ask: the same
    # the feed moves by what the correction asks of its curvature, within the band around the plan
    assert loop.feed(20.0, 1 / 1000, 15_000.0, 0.0, 60.0) == pytest.approx(20.0 + 15.0 * (1 / 1.04 - 1), rel=1e-3)
    assert loop.feed(20.0, 1 / 1000, 1e9, 0.0, 60.0) == pytest.approx(20.0 * 0.95)
    assert loop.feed(20.0, 0.0, 15_000.0, 0.0, 60.0) == 20.0  # a straight is never corrected


def test_a_misread_a_jump_and_a_stale_metre_are_not_taken():
    loop = InlineLoop(0.0, True, accuracy=0.5, band=0.05, chord=300.0)
    assert loop.read(100.0, 1000.0, 0.0) == "no bend aimed at there"  # the pinch has not bent it yet
    walk(loop, 1.03, 700)
    assert "more than 30 % off" in loop.read(200.0, 1000 / 1.5, 0.0)
    assert "jumps" in loop.read(210.0, 1000 / 1.12, 0.0)
    assert loop.read(220.0, None, 0.0) == "no reading"
    stale = InlineLoop(0.0, True, accuracy=0.5, band=0.05, chord=300.0)
    for z in range(10, 1500, 10):
        stale.bending(float(z), 1 / 1000)
    for at in range(200, 1000, 20):
        stale.read(float(at), 1000 / 1.03, 0.0)
    assert stale.metre_passed(1000.0, 3600.0) is None  # every reading an hour old when its metre is judged
    assert stale.correction == 1.0 and "good readings on metre 1" in stale.said[0]


def test_too_few_readings_change_nothing_and_say_so():
    loop = InlineLoop(0.0, True, accuracy=0.5, band=0.05, chord=300.0)
    for z in range(10, 1500, 10):
        loop.bending(float(z), 1 / 1000)
    for at in (500.0, 600.0):
        assert loop.read(at, 1000 / 1.03, 0.0) is None
    assert MIN_READINGS > 2 and loop.metre_passed(1000.0, 0.0) is None and loop.correction == 1.0
    assert "2 good readings" in loop.said[0]


def test_on_the_simulator_the_gauge_along_the_pass_brings_the_second_segment_in(tmp_path):
    from rbcnc.interp.compile import compile_file
    from rbcnc.jobs.runs import execute

    compiled = compile_file(str(gauged(tmp_path)))
    assert compiled.errors == 0
    for batch in (0.92, 1.08):
        with_gauge = execute(compiled, batch=batch, measure="gauge")
        without = execute(compiled, batch=batch, measure="off")
        second = {s.line: s for s in with_gauge.segments}[8]
        plain = {s.line: s for s in without.segments}[8]
        assert abs(second.error_pct) < 1.0 < 2.0 < abs(plain.error_pct), (batch, second.error_pct, plain.error_pct)
        assert with_gauge.sim.inline and without.sim.inline == []
        first = with_gauge.sim.inline[0]
        assert first.at == pytest.approx(300 + METRE) and first.readings >= MIN_READINGS
        assert math.log(first.bias) * math.log(first.correction) < 0  # the correction goes against the bias


@pytest.mark.slow
def test_on_drive_sim_the_link_reads_the_gauge_along_the_pass_corrects_and_resumes(drives, tmp_path):
    import os
    import signal
    import time

    program = gauged(tmp_path)
    cli = [sys.executable, "-m", "rbcnc.cli"]
    piece = ["--material", "6063-T5", "--section", "Z H=40 B=20 T=2"]
    rack = drives(*piece, speedup=50, machine=tmp_path / "gauged.yaml")
    journal = tmp_path / "whole.jsonl"
    done = subprocess.run(cli + ["run", str(program), "--link", rack.url, "--journal", str(journal)],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    events = [json.loads(line) for line in journal.read_text().splitlines() if line.strip()]
    inline = [e for e in events if e["event"] == "inline"]
    assert inline and inline[0]["at_mm"] == pytest.approx(1300.0) and inline[0]["correction"] < 1 < inline[0]["bias"]
    assert "the gauge along the pass (line 7)" in done.stdout + done.stderr
    feeds = [e for e in events if e["event"] == "inline_feed"]
    assert feeds and all(e["axis"] == "X2" for e in feeds)
    rack.stop()
    rack = drives(*piece, speedup=20, machine=tmp_path / "gauged.yaml")
    cut = tmp_path / "cut.jsonl"
    proc = subprocess.Popen(cli + ["run", str(program), "--link", rack.url, "--journal", str(cut)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tmp_path)
    deadline = time.monotonic() + 60
    while proc.poll() is None and time.monotonic() < deadline:
        if cut.exists() and cut.read_text().count('"inline_feed"') >= 2:
            os.kill(proc.pid, signal.SIGINT)
            break
        time.sleep(0.005)
    assert proc.wait(20) == 130
    resumed = subprocess.run(cli + ["run", str(program), "--link", rack.url, "--resume", str(cut)],
                             capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert resumed.returncode == 0, resumed.stderr[-1500:]
    after = [json.loads(line) for line in cut.read_text().splitlines() if line.strip()]
    assert after[-1]["event"] == "end"
