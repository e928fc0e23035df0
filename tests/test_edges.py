"""Edges where a run, a page or a reading could get stuck or mislead: each as the user meets it.

A short register read from a rack; a stop's advice where a drive's watchdog was left armed; the
console framed by another site; a program saved with CR line ends.
"""

import socket
import struct
import subprocess
import sys
import threading

import pytest

from .consolekit import client, shop_folder


def _short_rack():
    """A Modbus TCP server that answers every read with one register, whatever was asked."""
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen()

    def serve():
        conn, _ = listener.accept()
        with conn:
            while True:
                header = conn.recv(7)
                if len(header) < 7:
                    return
                tid, _, length, unit = struct.unpack(">HHHB", header)
                pdu = conn.recv(length - 1)
                answer = struct.pack(">BBH", pdu[0], 2, 0x1234)
                conn.sendall(struct.pack(">HHHB", tid, 0, len(answer) + 1, unit) + answer)

    threading.Thread(target=serve, daemon=True).start()
    return listener


def test_a_short_register_read_is_a_link_error_not_an_internal_one():
    from rbcnc.machine.link.bus import Bus, Endpoint, LinkError
    from rbcnc.machine.link.registers import RegisterMap
    from rbcnc.machine.profile import load_profile

    listener = _short_rack()
    try:
        bus = Bus(Endpoint("127.0.0.1", listener.getsockname()[1], None), RegisterMap.of(load_profile("jing2023")))
        bus.connect()
        with pytest.raises(LinkError, match="answered a read of 5 registers with 1"):
            bus.read(0, 5, "Z")
        bus.close()
    finally:
        listener.close()


def test_a_stop_that_left_a_watchdog_armed_advises_a_fault_reset():
    from rbcnc.jobs.linked import stop_advice
    from rbcnc.machine.link.bus import LinkError

    error = LinkError("interrupted (Ctrl-C, SIGINT)")
    error.sent, error.index = True, 4
    error.quick_stopped = ["Z", "X1", "X2", "U", "P"]
    assert "--reset-faults" not in stop_advice(error, "p.rbp", "modbus://h:1", "j.jsonl")
    error.quick_stopped = ["Z", "X1", "U", "P"]  # X2 did not confirm: its watchdog fires once the link is gone
    assert stop_advice(error, "p.rbp", "modbus://h:1", "j.jsonl").endswith("--reset-faults")


def test_no_other_site_may_frame_the_console(tmp_path):
    http, _ = client(shop_folder(tmp_path))
    with http:
        for path in ("/", "/programs/z-frame.rbp", "/static/console.css", "/nowhere"):
            answer = http.get(path)
            assert answer.headers["x-frame-options"] == "DENY", path
            assert "frame-ancestors 'none'" in answer.headers["content-security-policy"], path
            assert answer.headers["x-content-type-options"] == "nosniff", path


@pytest.mark.parametrize("ending", ["\r", "\r\n", "\n"])
def test_every_line_end_reads_as_one(tmp_path, ending):
    program = tmp_path / "p.rbp"
    program.write_bytes(ending.join(["%", "M10", "G0 Z10", "G0 Z20 Q1", "M30", "%", ""]).encode())
    done = subprocess.run([sys.executable, "-m", "rbcnc.cli", "check", str(program), "--format", "json"],
                          capture_output=True, text=True, timeout=60)
    import json

    (found,) = json.loads(done.stdout)["files"][0]["diagnostics"]
    assert (found["line"], found["column"]) == (4, 8), found  # the Q on the fourth line, whatever ends the lines


def test_fmt_refuses_a_line_past_the_checkers_limit_and_keeps_the_file(tmp_path):
    program = tmp_path / "long.rbp"
    text = "M10\nG1 Z1 " + " ".join(f"X1={i}" for i in range(1, 150_000)) + "\nM30\n"
    program.write_text(text)
    for args in (["--check"], []):
        done = subprocess.run([sys.executable, "-m", "rbcnc.cli", "fmt", *args, str(program)], capture_output=True,
                              text=True, timeout=60)
        assert done.returncode == 1 and "Traceback" not in done.stderr
        assert f"{program}:2: line is {len(text.splitlines()[1])} characters long; the limit is 4096" in done.stderr
    assert program.read_text() == text  # left alone
    from rbcnc.editor.fmt import format_text

    assert format_text(text).splitlines()[1] == text.splitlines()[1]  # the language server's formatting keeps it too


def test_journal_show_lists_every_event_of_a_large_journal(tmp_path):
    import json

    events = [{"event": "start", "rbcnc_journal": 1, "program": "p.rbp", "sha256": "0" * 64, "moves": 20000,
               "t": 1.0}]
    for index in range(20000):
        events.append({"event": "sent", "index": index, "line": 5, "kind": "feed", "axes": {"Z": index / 10}, "t": 2.0})
        events.append({"event": "done", "index": index, "line": 5, "kind": "feed", "axes": {"Z": index / 10}, "t": 3.0})
    path = tmp_path / "big.journal.jsonl"
    path.write_text("".join(json.dumps(e) + "\n" for e in events))
    done = subprocess.run([sys.executable, "-m", "rbcnc.cli", "journal", "show", str(path)], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    rows = [line for line in done.stdout.splitlines() if " │ " in line]
    assert len(rows) == 1 + len(events)  # the heading and every event
    assert rows[-1].split("│")[1].strip() == "done" and rows[-1].split("│")[2].strip() == "19999"


def test_a_journal_at_a_glance_says_what_reading_it_whole_says(tmp_path):
    """The console's pages glance at a journal (its first and last lines); what they say of it is what the full
    read that a resume trusts says: operations done, the next one, ended, the last stop."""
    from rbcnc.machine.link import journal as journals

    path = str(tmp_path / "p.journal.jsonl")
    journal = journals.Journal.create(path)
    journal.write(event="start", rbcnc_journal=journals.FORMAT, program="p.rbp", sha256="0" * 64, moves=900)
    for index in range(500):
        journal.write(event="sent", index=index, line=7, kind="feed", axes={"Z": index / 2})
        journal.write(event="done", index=index, line=7, kind="feed", axes={"Z": index / 2})
    journal.write(event="stopped", index=500, line=7, reason="interrupted (Ctrl-C, SIGINT)", quick_stop=["Z"])
    journal.write(event="resume", first=500, moves=900)
    for index in range(500, 650):
        journal.write(event="done", index=index, line=7, kind="feed", axes={"Z": index / 2})
    journal.close()
    with open(path, "ab") as handle:
        handle.write(b'{"event": "sent", "ind')  # a run that died mid-write
    whole, seen = journals.read(path), journals.glance(path, 200)
    assert seen.next_index == whole.next_index() == 650 == len(whole.done_indices())
    assert seen.ended == whole.ended() is False and seen.finished() == whole.finished() is False
    assert seen.stopped == [e for e in whole.events if e["event"] == "stopped"][-1]
    assert seen.cut_line and whole.cut_line and seen.tail == whole.events[-200:] and seen.more
    with open(path, "ab") as handle:  # the same run, finished: every line whole, and its end
        handle.write(b'ex": 650}\n')
    journal = journals.Journal.append_to(path)
    journal.write(event="end", moves=900)
    journal.close()
    whole, seen = journals.read(path), journals.glance(path, 2000)
    assert seen.ended and whole.ended() and seen.finished() and not seen.cut_line
    assert seen.tail == whole.events and not seen.more


def test_the_journal_page_shows_the_last_events_and_says_so(tmp_path):
    import json

    folder = shop_folder(tmp_path)
    events = [{"event": "start", "rbcnc_journal": 1, "program": "z-frame.rbp", "sha256": "0" * 64, "moves": 20}]
    for index in range(19):
        for repeat in range(30):
            events.append({"event": "sent", "index": index, "line": 13, "kind": "feed", "axes": {"Z": repeat}})
        events.append({"event": "done", "index": index, "line": 13, "kind": "feed", "axes": {"Z": 1.0}})
    (folder / "z-frame.journal.jsonl").write_text("".join(json.dumps(e) + "\n" for e in events))
    http, _ = client(folder)
    with http:
        page = http.get("/programs/z-frame.rbp/journal")
    assert page.status_code == 200
    assert "Its last 200 events" in page.text
    assert "Stopped after 19 of 20 operations; it resumes at operation 19" in page.text


def test_the_consoles_front_times_out_a_head_that_never_ends_and_joins_the_rest(tmp_path, monkeypatch):
    """A connection that never finishes its request head is answered 408 and closed (uvicorn alone would hold
    it open for ever); one too large, 431; a whole one reaches the console, one request a connection."""
    import asyncio

    from rbcnc.console import front

    monkeypatch.setattr(front, "HEAD_TIMEOUT", 0.3)
    heads = []

    async def console(reader, writer):  # stands in for uvicorn on its private socket
        heads.append(await reader.readuntil(b"\r\n\r\n"))
        writer.write(b"HTTP/1.1 200 OK\r\nContent-Length: 2\r\n\r\nok")
        await writer.drain()
        writer.close()

    async def scenario():
        inner = str(tmp_path / "c.sock")
        upstream = await asyncio.start_unix_server(console, inner)
        listening = socket.socket()
        listening.bind(("127.0.0.1", 0))
        listening.listen()
        gate = await front.start(listening, inner)
        port = listening.getsockname()[1]

        async def ask(data: bytes) -> bytes:
            reader, writer = await asyncio.open_connection("127.0.0.1", port)
            writer.write(data)
            await writer.drain()
            answer = await asyncio.wait_for(reader.read(), 5)
            writer.close()
            return answer

        slow = await ask(b"GET / HTTP/1.1\r\nHost: localhost\r\nX-Slow: ")  # and nothing more
        large = await ask(b"GET / HTTP/1.1\r\n" + b"X-Big: " + b"a" * (front.MAX_HEAD + 10) + b"\r\n\r\n")
        whole = await ask(b"GET / HTTP/1.1\r\nHost: localhost\r\nConnection: keep-alive\r\n\r\n")
        gate.close()
        upstream.close()
        return slow, large, whole

    slow, large, whole = asyncio.run(scenario())
    assert slow.startswith(b"HTTP/1.1 408")
    assert large.startswith(b"HTTP/1.1 431")
    assert whole.endswith(b"ok") and len(heads) == 1
    assert b"Connection: close" in heads[0] and b"keep-alive" not in heads[0]
