"""The drive link against a real Modbus TCP server on loopback: `rbcnc drive-sim`
in a subprocess (pymodbus server, CiA 402 drives), never a mocked client."""

import json
import os
import signal
import socket
import subprocess
import sys
import time

import pytest

from rbcnc.interp.compile import compile_file
from rbcnc.machine.profile import load_profile

from .linkkit import PROFILE, PROGRAMS, final_targets, free_port, z_frame


def run_link(program, url, tmp_path, *extra, timeout=60):
    journal = tmp_path / "journal.jsonl"
    proc = subprocess.run(
        [sys.executable, "-m", "rbcnc.cli", "run", str(program), "--link", url, "--journal", str(journal), "--json", *extra],
        capture_output=True, text=True, timeout=timeout,
    )
    events = [json.loads(line) for line in journal.read_text().splitlines()] if journal.exists() else []
    return proc, events


def test_clean_run_reaches_every_target_in_order(drives, tmp_path):
    sim = drives()
    program = z_frame(tmp_path)
    ops = compile_file(str(program)).ops
    proc, events = run_link(program, sim.url, tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["ok"] is True
    assert "W502" in proc.stderr  # the check's warnings are shown before the drives move: feeds from the prior
    done = [e for e in events if e["event"] == "done"]
    assert [e["index"] for e in done] == list(range(len(ops)))
    assert [e["axes"] for e in done] == [dict(op.axes) for op in ops]
    assert events[0]["event"] == "start" and events[-1]["event"] == "end"
    state = sim.registers()
    for axis, target in final_targets(ops).items():
        assert state[axis]["actual"] == pytest.approx(target, abs=0.0011)
        assert state[axis]["statusword"] & 0x006F == 0x0021  # at rest at the end: shut down (ready to switch on)
        assert state[axis]["watchdog"] == 0  # disarmed only then
    (armed,) = [e for e in events if e["event"] == "watchdog"]
    assert armed["ms"] == 200 and armed["armed"] == ["Z", "X1", "X2", "U", "P"]
    assert events[-1]["drives"] == "disabled"
    # what was bent, for `rbcnc record`: the run record beside the program names the link and the feeds
    (record,) = [json.loads(line) for line in program.with_suffix(".runs.jsonl").read_text().splitlines()]
    assert record["where"] == sim.url and record["journal"] == str(tmp_path / "journal.jsonl")
    assert json.loads(proc.stdout)["run_record"] == str(program.with_suffix(".runs.jsonl"))
    assert [s["feed"] for s in record["segments"]] == [s.feed for s in compile_file(str(program)).segments]


def test_fault_mid_move_stops_everything(drives, tmp_path):
    sim = drives("--fault", "X2:2:0x7500", speedup=100)
    proc, events = run_link(z_frame(tmp_path), sim.url, tmp_path)
    assert proc.returncode == 1
    assert "X2" in proc.stderr and "0x7500" in proc.stderr and "line 13" in proc.stderr  # its 2nd set-point: X2 down after the G71 E1
    stopped = events[-1]
    assert stopped["event"] == "stopped" and stopped["axis"] == "X2"
    assert set(stopped["quick_stop"]) == {"Z", "X1", "X2", "U", "P"}
    # nothing after the fault: no completed move from the failed one on
    assert all(e["index"] < stopped["index"] for e in events if e["event"] == "done")
    state = sim.registers()
    assert state["X2"]["statusword"] & 0x004F == 0x0008 and state["X2"]["error"] == 0x7500
    for axis in ("Z", "X1", "U", "P"):
        assert state[axis]["statusword"] & 0x006F == 0x0007  # quick stop active


def test_fault_at_enable_sends_no_set_point(drives, tmp_path):
    sim = drives("--fault", "X1:0")
    proc, events = run_link(z_frame(tmp_path), sim.url, tmp_path)
    assert proc.returncode == 1
    assert "X1: in fault: following error (0x8611)" in proc.stderr and "--reset-faults" in proc.stderr
    assert not [e for e in events if e["event"] == "done"]
    state = sim.registers()
    assert state["Z"]["actual"] == 0 and state["Z"]["statusword"] & 0x006F == 0x0040  # never enabled


def test_position_outside_the_window_stops(drives, tmp_path):
    sim = drives("--position-error", "X2:1:0.5")
    proc, events = run_link(z_frame(tmp_path), sim.url, tmp_path)
    assert proc.returncode == 1
    assert "X2 stopped at" in proc.stderr and "window" in proc.stderr
    assert events[-1]["event"] == "stopped" and events[-1]["axis"] == "X2"


def _kill_during_run(drives, tmp_path, sig):
    sim = drives(speedup=5)  # slow: the run is still going when the signal comes
    program = z_frame(tmp_path)
    journal = tmp_path / "journal.jsonl"
    proc = subprocess.Popen(
        [sys.executable, "-m", "rbcnc.cli", "run", str(program), "--link", sim.url, "--journal", str(journal), "--json"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:  # wait for the first moves to complete
        if journal.exists() and journal.read_text().count('"done"') >= 3:
            break
        time.sleep(0.05)
    os.kill(sim.proc.pid, sig)
    out, err = proc.communicate(timeout=60)  # a link that never notices fails here
    events = [json.loads(line) for line in journal.read_text().splitlines()]
    return proc.returncode, err, events


@pytest.mark.slow
def test_connection_dropping_stops_the_run(drives, tmp_path):
    code, err, events = _kill_during_run(drives, tmp_path, signal.SIGKILL)
    assert code == 1 and "no answer" in err
    assert events[-1]["event"] == "stopped"
    done = [e["index"] for e in events if e["event"] == "done"]
    assert done == list(range(len(done))) and len(done) >= 3  # says exactly which moves completed


@pytest.mark.slow
def test_drive_that_stops_answering_stops_the_run(drives, tmp_path):
    code, err, events = _kill_during_run(drives, tmp_path, signal.SIGSTOP)
    assert code == 1 and "no answer" in err
    assert "sent, not confirmed" in err and "NOT reached" not in err.split("sent, not confirmed")[0]  # it may land
    assert events[-1]["event"] == "stopped"


def test_a_program_that_fails_its_check_opens_no_connection(tmp_path):
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen(5)
    listener.settimeout(0.2)
    port = listener.getsockname()[1]
    program = tmp_path / "bad.rbp"
    program.write_text("M10\nG0 X1=75\n")
    proc, events = run_link(program, f"modbus://127.0.0.1:{port}", tmp_path)
    assert proc.returncode == 1 and "E513" in proc.stderr and "nothing was sent" in proc.stderr
    with pytest.raises(socket.timeout):
        listener.accept()
    listener.close()
    assert events == []


def test_the_link_refuses_a_set_point_outside_travel(drives, tmp_path):
    from rbcnc import canon
    from rbcnc.canon import Op
    from rbcnc.machine.link.client import DriveLink, LinkError, parse_url

    sim = drives()
    link = DriveLink(PROFILE, parse_url(sim.url))
    ops = [Op(canon.CLAMP, 1, axes=(("U", 0.0), ("P", 5.0))), Op(canon.RAPID, 2, axes=(("X1", 75.0),))]
    with pytest.raises(LinkError, match="nothing was sent: .*X1=75 is past its travel") as caught:
        link.run(ops)  # the rest of the program is checked again from the positions read, before any write
    assert caught.value.axis == "X1" and not caught.value.sent
    assert sim.registers()["X1"]["actual"] == 0  # never sent
    link2 = DriveLink(PROFILE, parse_url(sim.url))
    link2.bus.connect()
    with pytest.raises(LinkError, match="refused: X2=-3"):  # and the set-point writer checks travel on its own
        link2._move(Op(canon.RAPID, 3), (("X2", -3.0),), {"Z": 0, "X1": 0, "X2": 0, "U": 0, "P": 5}, 0)


def test_another_register_map_from_the_profile(drives, tmp_path):
    import yaml

    doc = yaml.safe_load(open(PROFILE.source))
    doc["name"] = "remapped"
    doc["link"]["bases"] = {"Z": 1000, "X1": 1100, "X2": 1200, "U": 1300, "P": 1400}
    doc["link"]["word_order"] = "low_first"
    doc["link"]["unit"] = 7
    machine = tmp_path / "remapped.yaml"
    machine.write_text(yaml.safe_dump(doc))
    sim = drives(machine=machine)
    program = tmp_path / "p.rbp"
    program.write_text(f'MACHINE "{machine}"\nM10 P4\nG0 X1=12.5\nG1 Z-30 X1=10 F1200\nG0 X1=0\nM11\n')
    proc, events = run_link(program, sim.url + "/7", tmp_path)
    assert proc.returncode == 0, proc.stderr
    state = sim.registers(load_profile(str(machine)))
    assert state["Z"]["actual"] == pytest.approx(-30) and state["P"]["actual"] == 0
    assert [e["axes"] for e in events if e["event"] == "done"][2] == {"Z": -30.0, "X1": 10.0}


def test_bad_link_url_is_a_usage_error(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "rbcnc.cli", "run", str(PROGRAMS / "z-frame.rbp"), "--link", "http://x"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "modbus://HOST:PORT" in proc.stderr


def test_a_server_that_refuses_wide_reads_gets_finer_ones(drives, tmp_path):
    sim = drives("--strict-reads")
    proc, events = run_link(z_frame(tmp_path), sim.url, tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert [e for e in events if e["event"] == "done"][-1]["kind"] == "end"


def test_no_traceback_for_link_and_server_trouble(drives, tmp_path):
    program = z_frame(tmp_path)
    cli = [sys.executable, "-m", "rbcnc.cli"]
    journal = subprocess.run(cli + ["run", str(program), "--link", "modbus://127.0.0.1:1", "--journal", str(tmp_path / "no" / "j")],
                             capture_output=True, text=True, timeout=60)
    assert journal.returncode == 1 and "cannot write the journal" in journal.stderr
    refused = subprocess.run(cli + ["run", str(program), "--link", f"modbus://127.0.0.1:{free_port()}"],
                             capture_output=True, text=True, timeout=60)
    assert refused.returncode == 1 and "cannot connect" in refused.stderr and "nothing was sent" in refused.stderr
    sim = drives()
    taken = subprocess.run(cli + ["drive-sim", "--port", str(sim.port)], capture_output=True, text=True, timeout=60)
    assert taken.returncode == 1 and "cannot listen" in taken.stderr and "listening" not in taken.stderr
    for proc in (journal, refused, taken):
        assert "Traceback" not in proc.stderr and "internal error" not in proc.stderr


def test_a_move_at_the_triangle_limit_gets_its_velocity_not_a_math_domain_error():
    """A resumed move (shortened) can land exactly where a trapezoid becomes a triangle: a·T² = 4·d, where
    rounding makes a²T² − 4ad a hair below zero (the console's resume hit it as 'internal error')."""
    from rbcnc import canon
    from rbcnc.canon import Op
    from rbcnc.machine.link.client import DriveLink, parse_url

    link = DriveLink(PROFILE, parse_url("modbus://127.0.0.1:9"), handle_signals=False)
    accel = PROFILE.axes["Z"].accel
    distance, seconds = 16.71014206371086, 0.5781027947296373  # found by search for accel 200 mm/s²
    assert accel == 200.0 and not accel * seconds * seconds < 4 * distance  # the triangle branch is taken ...
    assert accel * accel * seconds * seconds - 4 * accel * distance < 0  # ... and the root's argument rounds below 0
    moves = link._velocities(Op(canon.RAPID, 1, axes=(("Z", distance),)), {"Z": 0.0}, seconds)
    rate = PROFILE.axes["Z"].rate
    assert moves["Z"][0] == pytest.approx(min(accel * seconds / 2, rate), rel=1e-6)
