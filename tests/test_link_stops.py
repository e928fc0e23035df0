"""Every way a linked run ends leaves the drives stopped, and a stopped part can be
finished: against the real drive-sim (rbcnc's own Modbus TCP server, pymodbus' client) in a subprocess, never a
mocked client.  What reached each drive, and in which order, is read from the drive-sim's own log
of writes; how fast is bench/link_overhead.py's to measure, not a test's."""

import gc
import json
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from rbcnc.interp.compile import compile_file
from rbcnc.machine.link import journal as journals

from .linkkit import PROFILE, final_targets, free_port, z_frame

pytestmark = pytest.mark.slow  # real drives stopped, killed and frozen: left out of the fast subset (-m 'not slow')

CLI = [sys.executable, "-m", "rbcnc.cli"]


def events_of(path) -> list[dict]:
    return journals.read(str(path)).events


def start_run(program, url, journal, *extra):
    return subprocess.Popen(CLI + ["run", str(program), "--link", url, "--journal", str(journal), "--json", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for_done(journal, count, timeout=30):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if journal.exists() and journal.read_text().count('"event": "done"') >= count:
            return
        time.sleep(0.01)
    raise AssertionError(f"fewer than {count} operations done in {timeout} s")


def wait_for_sent_feed(journal, timeout=30, sim=None):
    """Until a Z feed has been sent and not yet reached (``sim`` with a log: and its target is at the drive —
    the journal line is written ahead of the set-point, and a loaded machine may take a while between them)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if journal.exists():
            lines = [json.loads(x) for x in journal.read_text().splitlines() if x.strip()]
            if lines and lines[-1]["event"] == "sent" and lines[-1]["kind"] == "feed":
                sent = lines[-1]
                if sim is None or not sim.log:
                    return sent
                while time.monotonic() < deadline:
                    written = [w for e in sim.writes() for w in e.get("set", []) if w["axis"] == "Z"
                               and w["object"] == "target"]
                    if written and written[-1]["units"] == sent["axes"]["Z"]:
                        return sent
                    time.sleep(0.002)
        time.sleep(0.005)
    raise AssertionError("no feed was sent")


def first_writes(sim, after):
    """What each axis was first written after a moment: the stop path writes nothing before its quick stop."""
    first: dict[str, str] = {}
    for entry in sim.writes():
        if entry["t"] >= after:
            for wrote in entry["set"]:
                first.setdefault(wrote["axis"], wrote.get("means", wrote["object"]))
    return first


def quick_stops(sim, after=0.0):
    return {entry["set"][0]["axis"]: entry["t"] for entry in sim.writes()
            if entry["t"] >= after and entry["set"] and entry["set"][0].get("means") == "quick stop"}


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGQUIT, signal.SIGPIPE, signal.SIGRTMIN + 3])
def test_a_signal_mid_move_quick_stops_every_drive_at_once(drives, tmp_path, sig):
    code = 128 + sig  # the shell's way: 130 for Ctrl-C, 131 for Ctrl-\\, 143 for SIGTERM
    sim = drives(speedup=5, log=tmp_path / "sim.log")
    journal = tmp_path / "j.jsonl"
    proc = start_run(z_frame(tmp_path), sim.url, journal)
    wait_for_sent_feed(journal, sim=sim)
    time.sleep(0.05)  # well into the move
    signalled = time.time()
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == code, err
    stops = quick_stops(sim, signalled)
    assert set(stops) == {"Z", "X1", "X2", "U", "P"}
    assert set(first_writes(sim, signalled).values()) == {"quick stop"}  # no set-point went out before the stop
    stopped = events_of(journal)[-1]
    assert stopped["event"] == "stopped" and stopped["signal"] == sig and set(stopped["quick_stop"]) == set(stops)
    assert json.loads(out)["ok"] is False and "--resume" in json.loads(out)["next"]
    z1 = sim.registers()["Z"]["actual"]
    time.sleep(0.3)
    state = sim.registers()
    assert state["Z"]["actual"] == z1  # Z stands: the drive did not go on to its target
    assert all(state[a]["statusword"] & 0x006F == 0x0007 for a in ("Z", "X1", "X2", "U", "P"))  # quick stop active


def test_a_quick_stop_that_does_not_take_is_not_reported_as_done_and_the_watchdog_stops_the_drive(drives, tmp_path):
    """Z answers the quick stop and goes on (a write rewritten on its way): the link reads every drive for its
    confirmation, says plainly that Z did not confirm, disarms only the others' watchdogs, and falls silent, so
    that Z's own watchdog stops it."""
    sim = drives("--ignore-quick-stop", "Z", speedup=5, log=tmp_path / "sim.log")
    journal = tmp_path / "j.jsonl"
    proc = start_run(z_frame(tmp_path), sim.url, journal)
    wait_for_sent_feed(journal, sim=sim)
    time.sleep(0.05)
    signalled = time.time()
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    report = json.loads(out)
    stopped = events_of(journal)[-1]
    assert {"X1", "X2", "U", "P"} <= set(report["quick_stopped"]) and report["states"].get("Z") != "quick stop active"
    if "Z" in report["not_taken"]:  # it still reported operation enabled: the link fell silent, its watchdog fires
        assert stopped["not_taken"] == ["Z"] and "Z" not in stopped["quick_stop"]
    else:  # the stop came mid-request, on a fresh connection: the old one's watchdogs fired during the confirmation
        assert report["states"]["Z"] == "fault" and stopped["states"]["Z"] == "fault"
    deadline = time.monotonic() + 2
    while not (watchdog := [e for e in sim.writes() if e.get("event") == "watchdog" and e["axis"] == "Z"]):
        assert time.monotonic() < deadline, "Z's watchdog never stopped it"
        time.sleep(0.02)
    assert watchdog[0]["t"] - signalled < 1.0  # Z stopped by itself within a second of the signal
    z1 = sim.registers()["Z"]["actual"]
    time.sleep(0.3)
    state = sim.registers()
    assert state["Z"]["actual"] == z1 and state["Z"]["error"] == 0x8130  # Z stands, faulted by its watchdog
    done = subprocess.run(CLI + ["run", str(tmp_path / "z.rbp"), "--link", sim.url, "--journal",
                                 str(tmp_path / "k.jsonl")], capture_output=True, text=True, timeout=60)
    assert "Traceback" not in done.stderr


def test_a_quick_stop_that_does_not_take_is_said_in_words(drives, tmp_path):
    sim = drives("--ignore-quick-stop", "X2", speedup=5)
    journal = tmp_path / "j.jsonl"
    proc = subprocess.Popen(CLI + ["run", str(z_frame(tmp_path)), "--link", sim.url, "--journal", str(journal)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wait_for_sent_feed(journal)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130
    said = [line for line in err.splitlines() if "confirmed by" in line][0]
    assert "X2" not in said.split(";")[0] and ("NOT confirmed: X2" in said or "stopped, in fault: X2" in said)
    assert "quick stop sent to" not in err


@pytest.mark.parametrize("how", [signal.SIGKILL, signal.SIGSTOP])
def test_a_controller_killed_or_frozen_mid_move_is_stopped_by_the_drives_watchdog(drives, tmp_path, how):
    sim = drives(speedup=5, log=tmp_path / "sim.log")
    journal = tmp_path / "j.jsonl"
    proc = start_run(z_frame(tmp_path), sim.url, journal)
    sent = wait_for_sent_feed(journal, sim=sim)  # its target at the drive: then the move is under way
    try:
        proc.send_signal(how)  # nothing of rbcnc runs after this: no stop path, no journal line
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and not all(
                s["statusword"] & 0x004F == 0x0008 for s in sim.registers().values()):
            time.sleep(0.02)
        state = sim.registers()
        for axis in ("Z", "X1", "X2", "U", "P"):  # every drive stopped itself: quick stop, then fault 0x8130
            assert state[axis]["statusword"] & 0x004F == 0x0008 and state[axis]["error"] == 0x8130, (axis, state[axis])
        fired = [e for e in sim.writes() if e.get("event") == "watchdog"]
        assert sorted(e["axis"] for e in fired) == sorted(("Z", "X1", "X2", "U", "P"))
        assert all(e["silent_s"] >= 0.2 for e in fired)  # the master's silence (logged to 0.1 ms), not anything it said
        time.sleep(0.3)
        assert sim.registers()["Z"]["actual"] == state["Z"]["actual"] != sent["axes"]["Z"]  # Z stands short of its target
        assert events_of(journal)[-1]["event"] == "sent"  # the controller never got to say a thing
        z_targets = [w for e in sim.writes() for w in e["set"] if w["axis"] == "Z" and w["object"] == "target"]
        assert z_targets[-1]["units"] == sent["axes"]["Z"]  # the log has the whole 32-bit value, not its high word
    finally:
        if how == signal.SIGSTOP:
            proc.send_signal(signal.SIGCONT)
        proc.kill()
        proc.communicate(timeout=30)


def _link_run_with_a_stall(sim, tmp_path, stall, patience=None):
    """The Z-frame over the link in this process, its thread held up ``stall`` s after operation 3
    (as a journal's fsync on a busy disk would hold it)."""
    from rbcnc.machine.link.client import DriveLink, LinkError, StartPlan, parse_url

    tmp_path.mkdir()
    compiled = compile_file(str(z_frame(tmp_path)))
    link = DriveLink(compiled.setup.machine, parse_url(sim.url), handle_signals=False)
    if patience is not None:
        link.PATIENCE = patience

    def progress(index, op):
        if index == 3:
            time.sleep(stall)

    try:
        link.run(compiled.ops, StartPlan(journal_path=str(tmp_path / "j.jsonl"), header={"rbcnc_journal": 1}), progress)
    except LinkError as exc:
        return exc
    return None


def test_the_watchdog_is_fed_while_the_link_is_held_up_and_not_when_it_hangs(drives, tmp_path):
    sim = drives(speedup=200)
    assert _link_run_with_a_stall(sim, tmp_path / "a", 0.8) is None  # four times the watchdog's time: fed, done
    assert all(s["statusword"] & 0x006F == 0x0021 for s in sim.registers().values())
    hung = drives(speedup=200)
    stopped = _link_run_with_a_stall(hung, tmp_path / "b", 1.5, patience=0.4)  # past its patience: not fed
    assert stopped is not None and "0x8130" in str(stopped)
    assert all(s["error"] == 0x8130 for s in hung.registers().values())


def test_no_collection_pauses_the_link_while_the_drives_watch(drives, tmp_path):
    """A full collection holds every thread, the watchdog keeper too: over the few hundred thousand objects
    of a long-lived process it took 240-355 ms here, past the drives' 0.2 s.  During a run no
    collection runs by itself, an explicit one walks only what the run made, and a compile that ends in
    another thread meanwhile does not turn the collector back on."""
    from rbcnc.interp.compile import compile_source
    from rbcnc.machine.link.client import DriveLink, StartPlan, parse_url

    sim = drives(speedup=200)
    compiled = compile_file(str(z_frame(tmp_path)))
    heap = [[index] for index in range(100_000)]  # what a console gathers over a day
    seen = {}

    def progress(index, op):
        if index == 2:
            page = threading.Thread(target=compile_source, args=("G21 G90\nM10\nG1 Z10 F600\nM30\n",))
            page.start()  # the console's page thread checks a program meanwhile
            page.join()
            gc.collect()
            seen.update(enabled=gc.isenabled(), frozen=gc.get_freeze_count(), walked=len(gc.get_objects(2)))

    was = gc.isenabled()
    link = DriveLink(compiled.setup.machine, parse_url(sim.url), handle_signals=False)
    link.run(compiled.ops, StartPlan(), progress)
    assert seen["enabled"] is False and seen["frozen"] > len(heap) and seen["walked"] < len(heap) / 10
    assert gc.isenabled() is was and gc.get_freeze_count() == 0  # given back after the run
    gc.collect()
    assert len(gc.get_objects(generation=2)) > len(heap)


def test_holds_on_the_collector_nest_across_threads_and_the_last_gives_it_back():
    """A compile begun in the console's page thread before a run, and ended during it, once turned the
    collector back on under the run (each saved and restored ``gc.isenabled()`` itself)."""
    from rbcnc.runtime.collector import held_off

    began, end = threading.Event(), threading.Event()

    def a_compile_in_another_thread():
        with held_off():
            began.set()
            end.wait(10)

    assert gc.isenabled()
    other = threading.Thread(target=a_compile_in_another_thread)
    other.start()
    began.wait(10)
    with held_off(freeze=True):  # the run
        assert not gc.isenabled() and gc.get_freeze_count() > 0
        end.set()
        other.join()
        assert not gc.isenabled() and gc.get_freeze_count() > 0  # the compile's end gives nothing back
    assert gc.isenabled() and gc.get_freeze_count() == 0


def test_the_drive_sims_own_stall_is_not_counted_as_the_masters_silence():
    """A drive's firmware is never held up; the simulator is (a loaded machine): requests sent while it stood
    still wait unread in its socket, so that time is not the master's.  Silence while it runs still trips."""
    from rbcnc.machine.link.drivesim import LIFE_GUARD, DriveRack

    rack = DriveRack(PROFILE)
    rack.heard_from("master")
    for drive in rack.drives.values():
        rack._arm(drive, 200)
    stood = time.monotonic() - 0.5  # the simulator's process stood still for half a second
    rack.looked, rack.heard["master"] = stood, stood
    rack.watch()
    assert all(drive.error_code == 0 for drive in rack.drives.values())
    rack.heard_from("master")  # the request that waited in the socket
    rack.watch()
    assert all(drive.watchdog == 0.2 for drive in rack.drives.values())
    deadline = time.monotonic() + 5
    while any(drive.error_code != LIFE_GUARD for drive in rack.drives.values()) and time.monotonic() < deadline:
        rack.watch()  # looking every few ms, as serve() does, with nothing heard from the master
        time.sleep(0.004)
    assert all(drive.error_code == LIFE_GUARD for drive in rack.drives.values())


def test_a_second_ctrl_c_does_not_skip_the_stop(drives, tmp_path):
    sim = drives(speedup=5, log=tmp_path / "sim.log")
    journal = tmp_path / "j.jsonl"
    proc = start_run(z_frame(tmp_path), sim.url, journal)
    wait_for_sent_feed(journal)
    signalled = time.time()
    proc.send_signal(signal.SIGINT)
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=30)
    assert proc.returncode == 130
    assert set(quick_stops(sim, signalled)) == {"Z", "X1", "X2", "U", "P"}
    assert events_of(journal)[-1]["event"] == "stopped"


def _small_tmpfs(path):
    if os.geteuid() != 0:
        pytest.skip("a full filesystem needs a small tmpfs, which needs root")
    path.mkdir()
    made = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=8k", "tmpfs", str(path)], capture_output=True)
    if made.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {made.stderr.decode().strip()}")


def test_a_full_disk_under_the_journal_stops_the_machine_first(drives, tmp_path):
    full = tmp_path / "full"
    _small_tmpfs(full)
    try:
        with open(full / "filler", "wb") as handle:  # leave room for a few lines only
            handle.write(b"x" * 4096)  # one of the two pages
        sim = drives(speedup=20, log=tmp_path / "sim.log")
        journal = full / "j.jsonl"
        proc = start_run(z_frame(tmp_path), sim.url, journal)
        out, err = proc.communicate(timeout=60)
        assert proc.returncode == 1, err
        assert "disk is full" in err and "machine was stopped first" in err
        assert "Traceback" not in err and "internal error" not in err
        assert set(quick_stops(sim)) == {"Z", "X1", "X2", "U", "P"}
        record = journals.read(str(journal))  # whatever was written reads back; a cut last line is noted
        assert record.start and not record.ended()
        state = sim.registers()
        assert all(state[a]["statusword"] & 0x006F == 0x0007 for a in ("Z", "X1", "X2", "U", "P"))
    finally:
        subprocess.run(["umount", str(full)], check=False)


def test_a_journal_naming_the_program_is_refused_and_the_program_kept(tmp_path):
    program = z_frame(tmp_path)
    before = program.read_bytes()
    proc = subprocess.run(CLI + ["run", str(program), "--link", f"modbus://127.0.0.1:{free_port()}", "--journal", str(program)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1 and "not an rbcnc journal" in proc.stderr
    assert program.read_bytes() == before


def test_a_failed_connect_keeps_the_previous_journal(drives, tmp_path):
    sim = drives()
    program = z_frame(tmp_path)
    journal = tmp_path / "j.jsonl"
    first = start_run(program, sim.url, journal)
    first.communicate(timeout=60)
    assert first.returncode == 0
    before = journal.read_bytes()
    proc = subprocess.run(CLI + ["run", str(program), "--link", f"modbus://127.0.0.1:{free_port()}", "--journal", str(journal)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1 and "cannot connect" in proc.stderr
    assert journal.read_bytes() == before and not (tmp_path / "j.jsonl.1").exists()


def test_an_earlier_journal_is_rotated_never_overwritten(drives, tmp_path):
    sim = drives()
    program = z_frame(tmp_path)
    journal = tmp_path / "j.jsonl"
    for _ in range(2):
        proc = start_run(program, sim.url, journal)
        proc.communicate(timeout=60)
        assert proc.returncode == 0
    assert events_of(journal)[-1]["event"] == "end"
    assert events_of(tmp_path / "j.jsonl.1")[-1]["event"] == "end"
    assert events_of(journal)[0]["sha256"] == journals.sha256_file(str(program))


def test_a_second_master_is_refused_and_the_first_run_goes_on(drives, tmp_path):
    sim = drives(speedup=10, log=tmp_path / "sim.log")  # the Z-frame in 9 s: the second master tries 2-3 s in
    program = z_frame(tmp_path)
    first = start_run(program, sim.url, tmp_path / "first.jsonl")
    wait_for_done(tmp_path / "first.jsonl", 4)
    second = subprocess.run(CLI + ["run", str(program), "--link", sim.url, "--journal", str(tmp_path / "second.jsonl")],
                            capture_output=True, text=True, timeout=60)
    assert second.returncode == 1
    assert "another master" in second.stderr or "moving" in second.stderr
    assert "nothing was sent" in second.stderr
    out, err = first.communicate(timeout=120)
    assert first.returncode == 0, err  # the first master never saw a foreign write
    peers = {entry["peer"] for entry in sim.writes()}
    assert len(peers) == 1  # the second master wrote nothing at all
    assert not (tmp_path / "second.jsonl").exists()


def test_a_foreign_write_to_an_idle_axis_stops_the_run_within_a_second(drives, tmp_path):
    from pymodbus.client import ModbusTcpClient

    sim = drives(speedup=5, log=tmp_path / "sim.log")
    journal = tmp_path / "j.jsonl"
    proc = start_run(z_frame(tmp_path), sim.url, journal)
    wait_for_sent_feed(journal)  # Z is feeding; X2 is idle
    intruder = ModbusTcpClient("127.0.0.1", port=sim.port, timeout=1)
    assert intruder.connect()
    x2_target = PROFILE.link.bases["X2"] + PROFILE.link.offsets["target"]
    written = time.time()
    intruder.write_registers(x2_target, [0, 30000], device_id=1)  # 30 mm, no set-point edge
    intruder.close()
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 1
    result = json.loads(out)
    assert result["axis"] == "X2" and "another master" in result["error"]
    stops = quick_stops(sim, written)
    assert set(stops) == {"Z", "X1", "X2", "U", "P"}
    # taken at once: the run finished no operation after the foreign write but the one under way (the link
    # may have been writing the next set-point as it landed; its next poll sees it)
    assert len([e for e in events_of(journal) if e["event"] == "done" and e["t"] >= written]) <= 1


def test_a_start_state_away_from_the_programs_is_refused_then_home_fixes_it(drives, tmp_path):
    sim = drives("--position", "X1=10", "--position", "X2=50", "--position", "Z=123", log=tmp_path / "sim.log")
    program = z_frame(tmp_path)
    journal = tmp_path / "j.jsonl"
    proc = subprocess.run(CLI + ["run", str(program), "--link", sim.url, "--journal", str(journal)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1
    assert "X1: stands at 10.000 mm; the program starts from 0.000" in proc.stderr
    assert "X2: stands at 50.000 mm" in proc.stderr and "rbcnc home --link" in proc.stderr
    assert sim.writes() == [] and not journal.exists()  # nothing written, no journal
    homed = subprocess.run(CLI + ["home", "--link", sim.url], capture_output=True, text=True, timeout=60)
    assert homed.returncode == 0, homed.stderr
    state = sim.registers()
    assert state["X1"]["actual"] == 0 and state["X2"]["actual"] == 0 and state["U"]["actual"] == PROFILE.open_position
    assert state["Z"]["actual"] == 123  # Z is left where it stands
    rerun = start_run(program, sim.url, journal)
    out, err = rerun.communicate(timeout=60)
    assert rerun.returncode == 0, err


def test_resume_after_a_fault_needs_reset_faults_and_finishes_the_part(drives, tmp_path):
    sim = drives("--fault", "X2:2", speedup=50, log=tmp_path / "sim.log")
    program = z_frame(tmp_path)
    ops = compile_file(str(program)).ops
    journal = tmp_path / "j.jsonl"
    proc = start_run(program, sim.url, journal)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 1 and "following error (0x8611)" in err
    stopped = events_of(journal)[-1]
    assert stopped["event"] == "stopped" and stopped["axis"] == "X2"
    assert "--resume" in err and "--reset-faults" in err
    resume = CLI + ["run", str(program), "--link", sim.url, "--resume", str(journal)]
    refused = subprocess.run(resume, capture_output=True, text=True, timeout=60)
    assert refused.returncode == 1 and "X2: in fault: following error (0x8611)" in refused.stderr
    assert "--reset-faults" in refused.stderr
    done = subprocess.run(resume + ["--reset-faults", "--json"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    events = events_of(journal)
    kinds = [e["event"] for e in events]
    assert kinds.count("start") == 1 and "resume" in kinds and "fault_reset" in kinds and kinds[-1] == "end"
    resumed_at = next(e for e in events if e["event"] == "resume")["first"]
    assert resumed_at == stopped["index"]  # the interrupted operation is sent again
    assert sorted({e["index"] for e in events if e["event"] == "done"}) == list(range(len(ops)))
    state = sim.registers()
    for axis, target in final_targets(ops).items():
        assert state[axis]["actual"] == pytest.approx(target, abs=0.0011)


def test_resume_with_another_programs_journal_is_refused(drives, tmp_path):
    sim = drives("--fault", "X2:2", speedup=50)
    program = z_frame(tmp_path)
    journal = tmp_path / "j.jsonl"
    start_run(program, sim.url, journal).communicate(timeout=60)
    other = tmp_path / "other.rbp"
    other.write_text(program.read_text().replace("R1000", "R1100", 1))
    proc = subprocess.run(CLI + ["run", str(other), "--link", sim.url, "--resume", str(journal), "--reset-faults"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1 and "journal of another program" in proc.stderr


def test_from_block_checks_the_state_at_that_block(drives, tmp_path):
    sim = drives()
    program = z_frame(tmp_path)
    proc = subprocess.run(CLI + ["run", str(program), "--link", sim.url, "--from-block", "7"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1 and "operation 7" in proc.stderr and "nothing was sent" in proc.stderr


def test_journal_show_tolerates_a_cut_last_line(tmp_path):
    journal = tmp_path / "j.jsonl"
    start = {"event": "start", "rbcnc_journal": 1, "program": "p.rbp", "sha256": "ab", "moves": 3}
    done = {"event": "done", "index": 0, "line": 2, "kind": "clamp", "axes": {"U": 0.0, "P": 8.0}}
    journal.write_text(json.dumps(start) + "\n" + json.dumps(done) + "\n" + '{"event": "sent", "ind')
    shown = subprocess.run(CLI + ["journal", "show", str(journal)], capture_output=True, text=True, timeout=60)
    assert shown.returncode == 0 and "line 3 is cut short" in shown.stdout and "starts at operation 1" in shown.stdout
    as_json = json.loads(subprocess.run(CLI + ["journal", "show", str(journal), "--json"], capture_output=True,
                                        text=True, timeout=60).stdout)
    assert as_json["cut_line"] == 3 and as_json["next_index"] == 1 and len(as_json["events"]) == 2
    not_journal = tmp_path / "x.txt"
    not_journal.write_text("hello\n")
    refused = subprocess.run(CLI + ["journal", "show", str(not_journal)], capture_output=True, text=True, timeout=60)
    assert refused.returncode == 1 and "not an rbcnc journal" in refused.stderr and "hello" not in refused.stderr


def test_a_journal_of_the_wrong_structure_is_a_clear_error_never_a_traceback(tmp_path):
    start = {"event": "start", "rbcnc_journal": 1, "program": "p.rbp", "sha256": "ab", "moves": 3}
    nested = "[" * 100_000 + "]" * 100_000
    for name, line in (("negative", json.dumps({"event": "done", "index": -19, "axes": {}})),
                       ("text index", json.dumps({"event": "sent", "index": "3", "axes": {}})),
                       ("no event", json.dumps({"index": 2}))):
        journal = tmp_path / f"{name}.jsonl"
        journal.write_text(json.dumps(start) + "\n" + line + "\n")
        for command in (["journal", "show", str(journal)],
                        ["run", str(z_frame(tmp_path)), "--link", "modbus://127.0.0.1:9", "--resume", str(journal)]):
            shown = subprocess.run(CLI + command, capture_output=True, text=True, timeout=60)
            assert shown.returncode == 1 and "line 2 is not a journal line rbcnc wrote" in shown.stderr, (name, shown)
            said = (shown.stdout + shown.stderr).replace(str(tmp_path), "")  # (its path may hold "pytest-19…")
            assert "Traceback" not in shown.stderr and "-19" not in said
    deep = tmp_path / "deep.jsonl"
    deep.write_text(json.dumps(start) + "\n" + nested + "\n" + json.dumps({"event": "end"}) + "\n")
    shown = subprocess.run(CLI + ["journal", "show", str(deep), "--json"], capture_output=True, text=True, timeout=60)
    assert shown.returncode == 0 and "Traceback" not in shown.stderr  # a line nested past any depth is not an event
    assert json.loads(shown.stdout)["bad_lines"] == [2]


def test_journal_show_and_resume_agree_on_a_journal_whose_end_line_was_cut(drives, tmp_path):
    sim = drives(speedup=200)
    program = z_frame(tmp_path)
    journal = tmp_path / "j.jsonl"
    done = subprocess.run(CLI + ["run", str(program), "--link", sim.url, "--journal", str(journal)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    lines = journal.read_bytes().splitlines(keepends=True)
    assert b'"end"' in lines[-1]
    journal.write_bytes(b"".join(lines[:-1]) + lines[-1][:20])  # the run died writing its end line
    shown = subprocess.run(CLI + ["journal", "show", str(journal)], capture_output=True, text=True, timeout=60)
    resumed = subprocess.run(CLI + ["run", str(program), "--link", sim.url, "--resume", str(journal)],
                             capture_output=True, text=True, timeout=60)
    assert shown.returncode == 0 and "finished: every operation is done" in shown.stdout
    assert resumed.returncode == 1 and "finished: nothing to resume" in resumed.stderr


def test_error_codes_are_translated():
    from rbcnc.machine.link.cia402 import describe_error

    assert describe_error(0x8611) == "following error (0x8611)"
    assert describe_error(0x2310) == "over-current (0x2310)"
    assert describe_error(0x4321) == "error 0x4321 (temperature class)"


def test_ctrl_c_at_an_m0_on_a_terminal_exits_130_cleanly(drives, tmp_path):
    """The operator's question waits on the terminal in a thread of its own; Ctrl-C there stops the drives and
    ends the process with 130, never Python's own abort at shutdown ("Fatal Python error", 134)."""
    import pty

    sim = drives(speedup=5)
    program = tmp_path / "m0.rbp"
    program.write_text(z_frame(tmp_path).read_text().replace("N30 ", "N25 M0 (check the clamp)\nN30 ", 1))
    journal = tmp_path / "j.jsonl"
    leader, follower = pty.openpty()
    proc = subprocess.Popen(CLI + ["run", str(program), "--link", sim.url, "--journal", str(journal)],
                            stdin=follower, stdout=follower, stderr=follower, start_new_session=True)
    os.close(follower)
    seen = b""
    deadline = time.monotonic() + 60
    try:
        while b"continue?" not in seen and time.monotonic() < deadline:
            import select

            if select.select([leader], [], [], 0.2)[0]:
                try:
                    seen += os.read(leader, 4096)
                except OSError:
                    break
        assert b"continue?" in seen, seen[-2000:]
        time.sleep(0.3)  # the drives held, the question open
        proc.send_signal(signal.SIGINT)
        assert proc.wait(30) == 130
        while True:
            try:
                chunk = os.read(leader, 4096)
            except OSError:
                break
            if not chunk:
                break
            seen += chunk
    finally:
        if proc.poll() is None:
            proc.kill()
        os.close(leader)
    assert b"Fatal Python error" not in seen and b"Traceback" not in seen
    assert events_of(journal)[-1]["event"] == "stopped"
    state = sim.registers()
    assert all(state[a]["statusword"] & 0x006F == 0x0007 for a in ("Z", "X1", "X2", "U", "P"))  # quick stop active


def test_a_slow_disk_does_not_starve_the_watchdogs_just_armed(drives, tmp_path, monkeypatch):
    """Every fsync takes 0.3 s from the start (longer than the drives' 0.2 s watchdog): the keeper feeds the
    watchdogs from the moment they are armed, so the run does not fault before its first operation."""
    from rbcnc.machine.link import journal as journal_module
    from rbcnc.machine.link.client import DriveLink, StartPlan, parse_url

    real_fsync = os.fsync

    def slow_fsync(fd):
        time.sleep(0.3)
        real_fsync(fd)

    monkeypatch.setattr(journal_module.os, "fsync", slow_fsync)
    sim = drives(speedup=50, log=tmp_path / "sim.log")
    compiled = compile_file(str(z_frame(tmp_path)))
    link = DriveLink(compiled.setup.machine, parse_url(sim.url), handle_signals=False)
    link.run(compiled.ops, StartPlan(journal_path=str(tmp_path / "j.jsonl")))
    assert not [e for e in sim.writes() if e.get("event") == "watchdog"]  # no drive faulted 0x8130
    lines = [json.loads(line) for line in (tmp_path / "j.jsonl").read_text().splitlines()]
    assert lines[-1]["event"] == "end" and not [e for e in lines if e["event"] == "stopped"]


def test_a_second_run_of_a_running_program_file_is_refused_and_leaves_its_journal_alone(drives, tmp_path):
    first_rack, second_rack = drives(speedup=5), drives(speedup=5)
    program = z_frame(tmp_path)
    journal = tmp_path / "z.journal.jsonl"  # the default journal of the program, for both runs
    first = subprocess.Popen(CLI + ["run", str(program), "--link", first_rack.url], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    wait_for_done(journal, 2)
    second = subprocess.run(CLI + ["run", str(program), "--link", second_rack.url], capture_output=True, text=True,
                            timeout=60)
    assert second.returncode == 1 and "Traceback" not in second.stderr
    assert "is being written by another run" in second.stderr and f"process {first.pid}" in second.stderr
    assert "nothing was sent" in second.stderr
    assert not list(tmp_path.glob("z.journal.jsonl.*[0-9]"))  # the live journal was not rotated away
    first.send_signal(signal.SIGINT)
    _, err = first.communicate(timeout=30)
    assert first.returncode == 130 and f"journal: {journal}" in err  # the first run names its own journal
    assert events_of(journal)[-1]["event"] == "stopped"
    assert second_rack.registers()["Z"]["statusword"] & 0x006F == 0x0040  # the second rack was never enabled
    again = subprocess.run(CLI + ["run", str(program), "--link", second_rack.url, "--json"], capture_output=True,
                           text=True, timeout=120)  # the first run is over: its lock went with it
    assert "being written by another run" not in again.stderr
