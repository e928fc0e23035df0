"""Every stopped part can be finished: the controller killed at each journal line of a run with force
corrections and a measured pass, then resumed from its journal, bends the same part.

The drive-sim serves a piece of a batch 8 % weaker (its torque readings from its own plant, no noise)
and a gauge. A reference run gives the journal and the feeds the force loop sent. Each try starts a
fresh rack, freezes the controller (SIGSTOP) as soon as its journal holds a given number of lines,
kills it (the drives' watchdog stops them), and resumes with ``--reset-faults``: the part must be
finished, with the same corrected feeds as the run that was never stopped.
"""

import json
import os
import signal
import subprocess
import sys
import time

import pytest
import yaml

from .linkkit import PROFILE

pytestmark = pytest.mark.slow  # thirty-odd runs on real drives over Modbus TCP

CLI = [sys.executable, "-m", "rbcnc.cli"]
PROGRAM = """MATERIAL "6063-T5"
SECTION Z H=40 B=20 T=2
STOCK LENGTH=2400
G70
G71 E1 R1800
G72 R1800 Q2
G71 E2 R1800
G28
M30
"""
PIECE = ["--material", "6063-T5", "--section", "Z H=40 B=20 T=2", "--yield-factor", "0.92", "--force-noise", "0",
         "--seed", "1"]


def _setup(tmp_path):
    """A folder of its own (a run that ends records its measured pass into the curve store beside it: each try
    must start, as the reference did, from no curve)."""
    tmp_path.mkdir(exist_ok=True)
    doc = yaml.safe_load(open(PROFILE.source))
    doc["gauge"] = {"distance_mm": 450, "chord_mm": 300, "accuracy_mm": 0.5}
    machine = tmp_path / "gauged.yaml"
    machine.write_text(yaml.safe_dump(doc))
    program = tmp_path / "p.rbp"
    program.write_text(f'MACHINE "{machine.name}"\n' + PROGRAM)
    return machine, program


def _events(journal):
    return [json.loads(line) for line in journal.read_text().splitlines() if line.strip().endswith("}")]


def _feeds(events):
    """operation index -> the feed the force loop last sent there."""
    return {e["index"]: e["feed"] for e in events if e["event"] == "adjusted"}


def test_a_run_killed_at_any_journal_line_resumes_to_the_same_part(drives, tmp_path):
    machine, program = _setup(tmp_path / "reference")
    sim = drives(*PIECE, speedup=100, machine=machine)
    reference = tmp_path / "reference.jsonl"
    done = subprocess.run(CLI + ["run", str(program), "--link", sim.url, "--journal", str(reference)],
                          capture_output=True, text=True, timeout=120, cwd=program.parent)
    assert done.returncode == 0, done.stderr
    events = _events(reference)
    want = _feeds(events)
    assert len(want) == 4 and any(e["event"] == "measured" for e in events)  # corrections and a measured pass
    sim.stop()
    # the lines around the force loop (adjust, adjusted, measured, and the sent/done of those operations)
    # and every tenth of the others
    around = {e["index"] for e in events if e["event"] in ("adjust", "adjusted", "measured")}
    kills = [number for number, e in enumerate(events, 1)
             if number > 2 and (e.get("index") in around or number % 10 == 0) and e["event"] != "end"]
    stopped_at = set()
    for target in kills:
        machine, program = _setup(tmp_path / f"try{target}")
        rack = drives(*PIECE, speedup=100, machine=machine)
        journal = tmp_path / f"j{target}.jsonl"
        proc = subprocess.Popen(CLI + ["run", str(program), "--link", rack.url, "--journal", str(journal)],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=program.parent)
        deadline = time.monotonic() + 60
        while proc.poll() is None and time.monotonic() < deadline:
            if journal.exists() and journal.read_bytes().count(b"\n") >= target:
                os.kill(proc.pid, signal.SIGSTOP)  # frozen where it stands, then killed: nothing more is written
                break
            time.sleep(0.0005)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
        written = len(_events(journal))
        if _events(journal)[-1]["event"] == "end":
            continue  # it finished before it could be stopped
        stopped_at.add((written, _events(journal)[-1]["event"]))
        deadline = time.monotonic() + 5  # the drives' watchdog stops them (later on a loaded machine)
        while not all(state["statusword"] & 0x004F == 0x0008 for state in rack.registers().values()):
            assert time.monotonic() < deadline, "the drives' watchdog did not stop them"
            time.sleep(0.02)
        resumed = subprocess.run(CLI + ["run", str(program), "--link", rack.url, "--resume", str(journal),
                                        "--reset-faults"], capture_output=True, text=True, timeout=120,
                                 cwd=program.parent)
        assert resumed.returncode == 0, f"killed after line {written} ({_events(journal)[-1]['event']}): " \
                                        f"{resumed.stderr[-1500:]}"
        after = _events(journal)
        assert after[-1]["event"] == "end"
        got = _feeds(after)
        assert got.keys() == want.keys()
        for index, feed in want.items():
            assert got[index] == pytest.approx(feed, abs=0.005), (written, index)
        rack.stop()
    kinds = {kind for _, kind in stopped_at}
    assert {"adjust", "adjusted", "measured", "sent", "done"} <= kinds, stopped_at


def test_from_block_accepts_a_side_roll_where_a_correction_put_it(drives, tmp_path):
    """Killed right after the force loop moved a side roll off its planned feed: --from-block at the next
    operation starts with it where the correction left it (inside the band the check accepted), not refused."""
    machine, program = _setup(tmp_path / "part")
    for attempt in range(5):  # the kill must land between the correction's line and the next: a loaded machine
        rack = drives(*PIECE, speedup=100, machine=machine)  # may let the run write one more first; then again
        journal = tmp_path / f"j{attempt}.jsonl"
        proc = subprocess.Popen(CLI + ["run", str(program), "--link", rack.url, "--journal", str(journal)],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=program.parent)
        deadline = time.monotonic() + 60
        while proc.poll() is None and time.monotonic() < deadline:  # the third correction: the last pass's, after
            if journal.exists() and journal.read_bytes().count(b'"event": "adjusted"') >= 3:  # the measured one
                os.kill(proc.pid, signal.SIGSTOP)
                break
            time.sleep(0.0005)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
        events = _events(journal)
        moved = [e for e in events if e["event"] == "adjusted"][-1]
        if events[-1] is moved:
            break
        rack.stop()
    planned = next(e["planned"] for e in events if e["event"] == "adjust" and e["index"] == moved["index"])
    assert abs(moved["feed"] - planned) > 0.05 and events[-1] is moved, "no correction moved a side roll last"
    deadline = time.monotonic() + 5
    while not all(state["statusword"] & 0x004F == 0x0008 for state in rack.registers().values()):
        assert time.monotonic() < deadline
        time.sleep(0.02)
    assert abs(rack.registers()[moved["axis"]]["actual"] - moved["feed"]) < 0.01  # it stands at the corrected feed
    started = subprocess.run(CLI + ["run", str(program), "--link", rack.url, "--from-block", str(moved["index"] + 1),
                                    "--reset-faults", "--journal", str(tmp_path / "k.jsonl")],
                             capture_output=True, text=True, timeout=120, cwd=program.parent)
    assert started.returncode == 0, started.stderr[-1500:]
    assert _events(tmp_path / "k.jsonl")[-1]["event"] == "end"
