"""The real drive-sim (a pymodbus server) in a subprocess, for the link tests."""

import json
import os
import pathlib
import signal
import socket
import subprocess
import sys
import threading

from rbcnc.machine.link.registers import RegisterMap
from rbcnc.machine.profile import load_profile

PROGRAMS = pathlib.Path(__file__).parent.parent / "programs"
PROFILE = load_profile()


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


class DriveSim:
    def __init__(self, *args, speedup=200, machine=None, log=None):
        self.port = free_port()
        self.log = log
        command = [sys.executable, "-m", "rbcnc.cli", "drive-sim", "--port", str(self.port), "--speedup", str(speedup), *args]
        if log:
            command += ["--log", str(log)]
        if machine:
            command += ["--machine", str(machine)]
        self.proc = subprocess.Popen(command, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
        line = self.proc.stderr.readline()
        assert "listening" in line, line
        threading.Thread(target=self.proc.stderr.read, daemon=True).start()
        self.url = f"modbus://127.0.0.1:{self.port}"

    def registers(self, profile=PROFILE):
        from pymodbus.client import ModbusTcpClient

        regmap = RegisterMap.of(profile)
        client = ModbusTcpClient("127.0.0.1", port=self.port, timeout=1)
        assert client.connect()
        try:
            found = {}
            for axis in ("Z", "X1", "X2", "U", "P"):
                first, count = regmap.block_span(axis)
                words = client.read_holding_registers(first, count=count, device_id=regmap.unit).registers

                def at(name, words=words, first=first, axis=axis):
                    return words[regmap.address(axis, name) - first :]

                found[axis] = {"statusword": at("statusword")[0], "actual": regmap.units(axis, regmap.from_words(at("actual")[:2])),
                               "error": at("error_code")[0]}
                if regmap.has("watchdog"):
                    address = regmap.address(axis, "watchdog")
                    found[axis]["watchdog"] = client.read_holding_registers(address, count=1, device_id=regmap.unit).registers[0]
            return found
        finally:
            client.close()

    def writes(self):
        """The drive-sim's log of write requests (needs log=PATH)."""
        if not self.log or not pathlib.Path(self.log).exists():
            return []
        return [json.loads(line) for line in pathlib.Path(self.log).read_text().splitlines() if line.strip()]

    def stop(self):
        if self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGCONT)
            self.proc.kill()
        self.proc.wait(10)


def z_frame(tmp_path) -> pathlib.Path:
    program = tmp_path / "z.rbp"
    program.write_text((PROGRAMS / "z-frame.rbp").read_text())
    return program




def final_targets(ops) -> dict:
    """Where every axis stands once all of ``ops`` are done."""
    final = {}
    for op in ops:
        final.update(dict(op.axes))
    return final
