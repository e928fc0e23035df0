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
