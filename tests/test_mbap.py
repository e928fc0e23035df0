"""drive-sim's Modbus TCP server (rbcnc/machine/link/mbap.py) against pymodbus' client and raw frames.

pymodbus' public client is the independent peer: what it reads and writes must land as the standard
says. Raw frames check what a client library would never send. A device that fails stops the server
with its error: it never goes on listening while answering nothing.
"""

import asyncio
import socket
import struct
import threading
from importlib.metadata import version

import pytest

from rbcnc.machine.link import mbap


class Registers:
    """A device of 64 holding registers that records which connection each request came on."""

    unit = 1

    def __init__(self, broken: bool = False) -> None:
        self.values = [0] * 64
        self.peers: list[str] = []
        self.broken = broken

    def read(self, peer, address, count):
        if self.broken:
            raise KeyError("a bug in the device")
        if address + count > len(self.values):
            raise mbap.ModbusException(mbap.ILLEGAL_ADDRESS)
        self.peers.append(peer)
        return self.values[address:address + count]

    def write(self, peer, address, values):
        if address + len(values) > len(self.values):
            raise mbap.ModbusException(mbap.ILLEGAL_ADDRESS)
        self.peers.append(peer)
        self.values[address:address + len(values)] = values


class Running:
    """The server on a free loopback port, in a thread of its own; ``outcome`` is how serve() ended."""

    def __init__(self, device):
        self.device = device
        self.loop = asyncio.new_event_loop()
        self.bound = threading.Event()
        self.outcome: BaseException | None = None
        with socket.socket() as probe:
            probe.bind(("127.0.0.1", 0))
            self.port = probe.getsockname()[1]
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()
        assert self.bound.wait(10)

    def _run(self):
        async def main():
            self.task = asyncio.current_task()
            await mbap.serve(self.device, "127.0.0.1", self.port, self.bound.set)

        try:
            self.loop.run_until_complete(main())
        except BaseException as exc:  # noqa: BLE001 - kept for the test to look at
            self.outcome = exc

    def stop(self):
        if self.thread.is_alive():
            self.loop.call_soon_threadsafe(self.task.cancel)
        self.thread.join(10)


def frame(pdu: bytes, unit=1, transaction=7, protocol=0, length=None) -> bytes:
    return struct.pack(">HHHB", transaction, protocol, len(pdu) + 1 if length is None else length, unit) + pdu


def ask(port, data: bytes) -> bytes:
    with socket.create_connection(("127.0.0.1", port), timeout=5) as conn:
        conn.sendall(data)
        header = conn.recv(7)
        if not header:
            return b""
        _, _, length, _ = struct.unpack(">HHHB", header)
        return header + conn.recv(length - 1)


def test_pymodbus_client_reads_and_writes_as_the_standard_says():
    from pymodbus.client import ModbusTcpClient

    device = Registers()
    server = Running(device)
    try:
        client = ModbusTcpClient("127.0.0.1", port=server.port, timeout=2, retries=0)
        assert client.connect()
        named = f"pymodbus {version('pymodbus')}"
        assert not client.write_registers(10, [1, 2, 0xFFFF], device_id=1).isError(), named
        assert not client.write_register(20, 0x1234, device_id=1).isError(), named
        assert device.values[10:13] == [1, 2, 0xFFFF] and device.values[20] == 0x1234, named
        assert client.read_holding_registers(9, count=5, device_id=1).registers == [0, 1, 2, 0xFFFF, 0], named
        assert client.read_input_registers(20, count=1, device_id=1).registers == [0x1234], named
        refused = client.read_holding_registers(60, count=10, device_id=1)  # past the device's end
        assert refused.isError() and refused.exception_code == mbap.ILLEGAL_ADDRESS, named
        other = client.read_holding_registers(0, count=1, device_id=9)  # another unit
        assert other.isError() and other.exception_code == mbap.GATEWAY_NO_RESPONSE, named
        local = client.comm_params.host
        client.close()
        assert len(set(device.peers)) == 1 and device.peers[0].startswith(local + ":")  # one connection, known
    finally:
        server.stop()


def test_frames_no_client_library_would_send():
    device = Registers()
    server = Running(device)
    try:
        # an unknown function code: exception 1, the connection stays usable
        assert ask(server.port, frame(b"\x2b\x0e\x01\x00"))[7:] == bytes((0x2B | 0x80, mbap.ILLEGAL_FUNCTION))
        # a read of 126 registers (the standard's limit is 125): exception 3
        assert ask(server.port, frame(struct.pack(">BHH", 3, 0, 126)))[7:] == bytes((0x83, mbap.ILLEGAL_VALUE))
        # a write whose byte count disagrees with its register count: exception 3, nothing written
        assert ask(server.port, frame(struct.pack(">BHHB", 16, 0, 2, 2) + b"\x00\x05"))[7:] == bytes((0x90, 3))
        assert device.values[0] == 0
        # function 23: the write first, then the read
        answer = ask(server.port, frame(struct.pack(">BHHHHBH", 23, 5, 1, 5, 1, 2, 99)))
        assert answer[7:] == struct.pack(">BBH", 23, 2, 99)
        # the transaction id comes back as sent
        assert struct.unpack(">H", ask(server.port, frame(struct.pack(">BHH", 3, 0, 1), transaction=0xBEEF))[:2]) \
            == (0xBEEF,)
        # not Modbus TCP (protocol id 1, a length of 0): the connection is closed, nothing is answered
        assert ask(server.port, frame(struct.pack(">BHH", 3, 0, 1), protocol=1)) == b""
        assert ask(server.port, frame(b"", length=0)) == b""
        assert server.thread.is_alive()  # a client's mistakes do not stop the server
    finally:
        server.stop()


def test_a_device_that_fails_stops_the_server_with_its_error():
    server = Running(Registers(broken=True))
    try:
        assert ask(server.port, frame(struct.pack(">BHH", 3, 0, 1))) == b""  # no answer: it has stopped
        server.thread.join(10)
        assert isinstance(server.outcome, mbap.DeviceFailed) and "KeyError" in str(server.outcome)
        with pytest.raises(OSError):
            socket.create_connection(("127.0.0.1", server.port), timeout=2)  # nothing listens any more
    finally:
        server.stop()
