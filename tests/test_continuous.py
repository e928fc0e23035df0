"""Consecutive G72s of one pass roll as one continuous pass: the side roll never goes down between them, and
where the radius changes it ramps while the profile runs; and the passes of a G72 rise pass by pass."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from rbcnc import canon
from rbcnc.interp.compile import compile_source
from rbcnc.interp.cycles import FEED_MARGIN, pass_feeds
from rbcnc.machine.motion import cycle_time
from rbcnc.machine.profile import load_profile

HEAD = 'MATERIAL "6063-T5"\nSECTION Z H=40 B=20 T=2\nSTOCK LENGTH=2000\nG70\nG0 Z300\n'
MACHINE = load_profile("jing2023")


def compiled(text: str):
    result = compile_source(text, "<test>")
    assert not result.errors, result.diagnostics
    return result


def test_consecutive_g72s_roll_as_one_pass_with_the_side_roll_up_throughout():
    result = compiled(HEAD + "G72 R1200 L300\nG72 R1000 L300\nG72 R0 L200\nG72 R900 L300\nM11\nG28\nM30\n")
    ops = result.ops
    rise = next(i for i, op in enumerate(ops) if op.kind == canon.RAPID and (op.target("X2") or 0) > 0)
    down = next(i for i, op in enumerate(ops) if i > rise and op.kind == canon.RAPID and op.target("X2") == 0)
    inside = ops[rise + 1:down]
    assert inside and all(op.kind == canon.FEED for op in inside)  # no rapid, no stop of the roll between segments
    assert all(op.blend for op in inside[:-1]) and not inside[-1].blend  # one chain, ending at rest
    zs = [op.target("Z") for op in inside]
    assert zs == sorted(zs) and zs[-1] == pytest.approx(300 + 1100)  # Z only forward, to the end of the last segment
    # the side roll changes only while Z moves, across each boundary, within the transition length
    half = MACHINE.transition_length / 2
    for boundary in (600.0, 900.0, 1100.0):
        ramp = [op for op in inside if op.target("X2") is not None]
        near = [op.target("Z") for op in ramp if abs(op.target("Z") - boundary) <= half + 1e-6]
        assert near, boundary
    assert all(op.target("Z") is not None for op in inside)
    # the segments are the program's, each with its own feed
    assert [round(s.target_radius) for s in result.segments] == [1200, 1000, 0, 900]


def test_the_ramp_from_a_straight_bends_as_much_as_a_step_would():
    """The pieces of a ramp follow the finished curvature, not the feed: a part whose straight runs into an arc
    turns as far as the drawing's step would (within a hundredth of its sweep) on the simulator's plant."""
    from rbcnc.jobs import runs

    text = HEAD + "G72 R0 L250\nG72 R1000 A40\nG72 R0 L250\nM11\nG28\nM30\n"
    outcome = runs.execute(compiled(text), physics="prior")
    assert outcome.sim.problem is None
    assert outcome.sim.part.measures()["sweep_deg"] == pytest.approx(40.0, abs=0.05)


def test_the_spiral_of_many_arcs_takes_about_the_time_of_one_pass():
    arcs = 200
    lines = []
    for k in range(arcs):
        radius = 3000 - 2400 * (k + 0.5) / arcs
        lines.append(f"G72 R{radius:.3f} L5")
    many = compiled(HEAD + "\n".join(lines) + "\nM11\nG28\nM30\n")
    one = compiled(HEAD + f"G72 R1000 L{5 * arcs}\nM11\nG28\nM30\n")
    ratio = cycle_time(many.ops, MACHINE) / cycle_time(one.ops, MACHINE)
    assert ratio < 1.2
    assert not any(op.kind == canon.RAPID and op.target("X2") == 0 for op in many.ops[6:-4])


def test_a_pass_of_several_or_a_move_between_ends_the_continuous_pass():
    result = compiled(HEAD + "G72 R1200 L300\nG72 R1000 Q2 L300\nG72 R900 L300\nG0 Z1500\nG72 R800 L200\nM30\n")
    downs = [i for i, op in enumerate(result.ops) if op.kind == canon.RAPID and op.target("X2") == 0
             and op.target("X1") is None]
    assert len(downs) >= 3  # after the single pass before the Q2, after the Q2's passes, and before the G0


def test_a_rejected_g72_closes_the_pass_without_a_false_interlock():
    result = compile_source(HEAD + "G72 R1200 L300\nG72 R5 L300\nM11\nG28\nM30\n", "<test>")
    codes = [d.code for d in result.diagnostics if d.is_error]
    assert codes == ["E510"]  # the unreachable radius, and nothing after it (the roll went down before M11)
    ends = [op for op in result.ops if op.origin and op.origin.startswith("G72 (line 6)")]
    assert [op.kind for op in ends] == [canon.FEED, canon.RAPID]
    assert ends[0].target("Z") == pytest.approx(600)


def test_the_roll_rises_at_rest_where_the_leading_end_has_not_reached_it():
    result = compiled('MATERIAL "6063-T5"\nSECTION Z H=40 B=20 T=2\nSTOCK LENGTH=2000\nG70\nG0 Z60\n'
                      "G72 R0 L100\nG72 R1000 L400\nM30\n")
    rise = [op for op in result.ops if op.kind == canon.RAPID and (op.target("X2") or 0) > 0]
    assert len(rise) == 1 and result.ops[result.ops.index(rise[0]) - 1].target("Z") == pytest.approx(160)


@pytest.mark.parametrize("passes", range(2, 9))
@pytest.mark.parametrize("margin", [None, FEED_MARGIN["fit"], FEED_MARGIN["one-trial"], FEED_MARGIN["prior"], 0.3])
def test_the_passes_of_a_g72_rise_pass_by_pass(passes, margin):
    plan = pass_feeds(passes, margin)
    assert len(plan) == passes and plan[-1] == (1.0, None)
    feed_shares = [feed for _, feed in plan if feed is not None]
    assert feed_shares == sorted(feed_shares) and len(set(feed_shares)) == len(feed_shares)  # no pass repeats one
    curvature_shares = [share for share, feed in plan if feed is None]
    assert curvature_shares == sorted(curvature_shares) and len(set(curvature_shares)) == len(curvature_shares)
    if margin is not None:
        assert min(feed_shares) == pytest.approx(1 - margin)  # the measured pass keeps its margin


def test_a_q3_on_a_machine_that_measures_never_rolls_one_feed_twice():
    result = compiled(HEAD + "G72 R1200 Q3 L400\nM30\n")
    feeds = [op.target("X1") or op.target("X2") for op in result.ops if op.adjust is not None]
    assert len(feeds) == 3 and len(set(round(f, 6) for f in feeds)) == 3


def test_dry_run_json_says_which_moves_run_on(tmp_path):
    program = tmp_path / "c.rbp"
    program.write_text(HEAD + "G72 R1200 L300\nG72 R1000 L300\nM30\n", encoding="utf-8")
    found = subprocess.run([sys.executable, "-m", "rbcnc", "dry-run", "--json", str(program)], capture_output=True,
                           text=True)
    assert found.returncode == 0, found.stderr
    moves = json.loads(found.stdout)["moves"]
    chain = [m for m in moves if m["blend"]]
    assert chain and all(m["kind"] == "feed" for m in chain)
    total = sum(m["duration_s"] for m in moves)
    assert math.isclose(total, json.loads(found.stdout)["cycle_time_s"], rel_tol=1e-9)


@pytest.mark.slow
def test_a_continuous_pass_on_the_drives_and_resumed_from_the_middle_of_it(drives, tmp_path):
    """On drive-sim: the pass runs piece by piece with the side roll never down between the segments; killed in
    the middle of a ramp, it is resumed from its journal and finishes the part with the same moves."""
    import os
    import signal
    import time

    program = tmp_path / "c.rbp"
    program.write_text(HEAD + "G72 R1200 L300\nG72 R1000 L300\nG72 R0 L200\nG72 R900 L300\nM11\nG28\nM30\n",
                       encoding="utf-8")
    cli = [sys.executable, "-m", "rbcnc.cli"]
    piece = ["--material", "6063-T5", "--section", "Z H=40 B=20 T=2"]
    rack = drives(*piece, speedup=100)
    journal = tmp_path / "whole.jsonl"
    done = subprocess.run(cli + ["run", str(program), "--link", rack.url, "--journal", str(journal)],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert f"next: measure the radius of each rolled segment and record it: rbcnc record {program} --line 6 " \
           "--radius R" in done.stdout.replace("\n", " ")
    events = [json.loads(line) for line in journal.read_text().splitlines() if line.strip()]
    assert events[-1]["event"] == "end"
    rack.stop()
    ops = compiled(program.read_text()).ops
    ramp = next(i for i, op in enumerate(ops) if op.blend and op.target("X2") is not None and i > 8)
    rack = drives(*piece, speedup=100)
    cut = tmp_path / "cut.jsonl"
    proc = subprocess.Popen(cli + ["run", str(program), "--link", rack.url, "--journal", str(cut)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    deadline = time.monotonic() + 60
    while proc.poll() is None and time.monotonic() < deadline:
        if cut.exists() and f'"index": {ramp}'.encode() in cut.read_bytes():
            os.kill(proc.pid, signal.SIGSTOP)
            break
        time.sleep(0.0005)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(10)
    deadline = time.monotonic() + 5
    while not all(state["statusword"] & 0x004F == 0x0008 for state in rack.registers().values()):
        assert time.monotonic() < deadline, "the drives' watchdog did not stop them"
        time.sleep(0.02)
    resumed = subprocess.run(cli + ["run", str(program), "--link", rack.url, "--resume", str(cut), "--reset-faults"],
                             capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert resumed.returncode == 0, resumed.stderr[-1500:]
    after = [json.loads(line) for line in cut.read_text().splitlines() if line.strip()]
    assert after[-1]["event"] == "end"
    assert {e["index"] for e in after if e["event"] == "done"} >= set(range(ramp, len(ops) - 1))


def test_a_changing_radius_turns_as_its_curvature_says_and_its_feed_follows_it():
    from rbcnc.jobs import runs

    result = compiled(HEAD + "G72 R0 L200\nG72 R0 K1000 L300\nG72 R1000 A30\nG72 R1000 K600 L300\nM11\nG28\nM30\n")
    clothoid = [op for op in result.ops if op.line == 7 and op.kind == canon.FEED and op.target("X2") is not None]
    feeds = [op.target("X2") for op in clothoid]
    assert len(feeds) > 5 and feeds == sorted(feeds)  # the feed rises along the transition curve
    segments = {s.line: s for s in result.segments}
    assert segments[7].end - segments[7].start == pytest.approx(300)
    assert segments[7].target_radius == pytest.approx(2000)  # the radius of the same sweep over the same length
    assert segments[9].target_radius == pytest.approx(750)
    outcome = runs.execute(result, physics="prior")
    judged = {s.line: s for s in outcome.segments}
    for line, sweep in ((7, math.degrees(300 / 2000)), (8, 30.0), (9, math.degrees(300 / 750))):
        assert judged[line].sweep_deg == pytest.approx(sweep, rel=0.01), line
        assert judged[line].ok


@pytest.mark.parametrize("words, code", [("G72 R1000 K600 Q2 L300", "E412"), ("G72 R1000 K600 C300 H20", "E415"),
                                         ("G72 R0 K0 L300", "E412"), ("G72 K600 L300", "E411"),
                                         ("G72 R1000 K600", "E411"), ("G72 R1000 K20 L300", "E510"),
                                         ("G72 R1000 K600 L300 A20", "E415")])
def test_changing_radius_slips(words, code):
    found = compile_source(HEAD + words + "\nM30\n", "<test>")
    assert [d.code for d in found.diagnostics if d.is_error][:1] == [code]


def test_a_changing_radius_given_by_its_sweep():
    result = compiled(HEAD + "G72 R1000 K500 A30\nM30\n")
    (segment,) = result.segments
    assert segment.end - segment.start == pytest.approx(math.radians(30) * 2 / (1 / 1000 + 1 / 500))


def test_a_spiral_drawn_as_many_arcs_imports_as_a_few_changing_radii(tmp_path):
    pytest.importorskip("ezdxf")
    from .drawkit import spiral

    drawing = tmp_path / "spiral.dxf"
    spiral(drawing, arcs=400, length=1200.0, tightest=700.0)  # a polyline of bulges, the curvature rising evenly
    program = tmp_path / "spiral.rbp"
    made = subprocess.run([sys.executable, "-m", "rbcnc", "import", str(drawing), "--material", "6063-T5",
                           "--section", "Z H=40 B=20 T=2", "-o", str(program)], capture_output=True, text=True)
    assert made.returncode == 0, made.stderr
    blocks = [line for line in program.read_text().splitlines() if line.startswith("G72")]
    assert 1 <= len(blocks) <= 5 and all(" K" in line for line in blocks), blocks
    found = subprocess.run([sys.executable, "-m", "rbcnc", "verify", str(program), "--physics", "prior", "--against",
                            str(drawing), "--json"], capture_output=True, text=True)
    assert json.loads(found.stdout)["max_deviation_mm"] < 0.2


def test_on_the_drives_z_rests_only_where_the_plan_slows_it_by_more_than_a_fifth():
    """The link's runs of a continuous pass (Z's one set-point each, the side roll's streamed): they cover the
    pass, each ends at the pass's end or where Z must slow by more than a fifth, and Z rests far fewer times
    than there are pieces."""
    from rbcnc.machine.link import stream

    result = compiled(HEAD + "G72 R1200 L300\nG72 R1000 L300\nG72 R0 L200\nG72 R900 L300\nM11\nG28\nM30\n")
    ops, rate = list(result.ops), MACHINE.axes["Z"].rate
    z, index, runs = 0.0, 0, []
    while index < len(ops):
        end = stream.streamed_run(ops, index, z, rate, set())
        if end > index:
            runs.append((index, end))
        for op in ops[index:max(end, index + 1)]:
            z = op.target("Z") if op.target("Z") is not None else z
        index = max(end, index + 1)
    pieces = [i for i, op in enumerate(ops) if op.blend or (i and ops[i - 1].blend)]
    covered = {i for start, end in runs for i in range(start, end)}
    assert len(covered) >= 0.8 * len(pieces) and covered <= set(pieces)
    for start, end in runs:
        speeds = [stream.z_velocity(op, rate) for op in ops[start:end]]
        assert min(speeds) >= stream.RATIO * max(speeds)
        assert all(op.blend for op in ops[start:end - 1])
        after = ops[end] if end < len(ops) else None
        if ops[end - 1].blend and after is not None:  # a run that ends inside the pass ends where Z must slow
            assert stream.z_velocity(after, rate) < stream.RATIO * max(speeds) or \
                stream.z_velocity(after, rate) * stream.RATIO > min(speeds)
    assert stream.rests(ops, rate)[1] <= len(pieces) / 4


@pytest.mark.slow
def test_on_drive_sim_the_pass_streams_the_side_roll_ahead_of_one_z_set_point(drives, tmp_path):
    program = tmp_path / "c.rbp"
    program.write_text(HEAD + "G72 R1200 L300\nG72 R1000 L300\nG72 R0 L200\nG72 R900 L300\nM11\nG28\nM30\n",
                       encoding="utf-8")
    log, journal = tmp_path / "drives.log", tmp_path / "c.jsonl"
    rack = drives("--material", "6063-T5", "--section", "Z H=40 B=20 T=2", speedup=50, log=log)
    done = subprocess.run([sys.executable, "-m", "rbcnc.cli", "run", str(program), "--link", rack.url, "--journal",
                           str(journal)], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    events = [json.loads(line) for line in journal.read_text().splitlines() if line.strip()]
    ops = compiled(program.read_text()).ops
    assert {e["index"] for e in events if e["event"] == "done"} >= set(range(len(ops) - 1))  # every piece, journalled
    streamed = [(e["index"], e["streamed"]) for e in events if e["event"] == "sent" and "streamed" in e]
    inside = {i for start, count in streamed for i in range(start, start + count)}
    assert len(inside) >= 30, streamed  # most of the pass's 40 pieces
    z_writes = [w for line in log.read_text().splitlines() for w in json.loads(line).get("set", [])
                if w["axis"] == "Z" and w["object"] == "target"]
    z_moves = sum(1 for i, op in enumerate(ops) if op.target("Z") is not None and i not in inside)
    assert len(z_writes) == z_moves + len(streamed)  # one Z set-point a streamed run: Z does not rest inside it
    x2_writes = [w for line in log.read_text().splitlines() for w in json.loads(line).get("set", [])
                 if w["axis"] == "X2" and w["object"] == "target"]
    assert len(x2_writes) >= sum(1 for i in inside if ops[i].target("X2") is not None)  # each piece's side roll
