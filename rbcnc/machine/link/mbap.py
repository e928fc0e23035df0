"""Modbus TCP, the server's side: MBAP frames and the register function codes a drive rack answers.

The drive-sim serves its registers with this rather than with pymodbus' server, because a drive's
communication watchdog belongs to the connection that armed it: every request must be known by the
connection it came on. pymodbus publishes no way to learn that (only its internal request handler
knows, and that handler changed its signature in a patch release). The protocol itself is small and
fixed: the MBAP header of *Modbus Messaging on TCP/IP* and the holding-register function codes of the
*Modbus Application Protocol* (v1.1b3 §6.3, 6.4, 6.6, 6.12, 6.17). The link's client stays pymodbus',
so every link test has an independent implementation on the other end of the socket.

A request the server cannot frame (a protocol id other than 0, a length outside 2 … 254) closes
that connection, as a real device does; one it can frame but not serve gets a Modbus exception.
An error in the served device itself is no client's fault: it stops the server, and ``serve``
raises it, so that a drive-sim never goes on listening while answering nothing.
"""

from __future__ import annotations

import asyncio
import struct
from collections.abc import Awaitable, Callable
from typing import Protocol

ILLEGAL_FUNCTION = 0x01
ILLEGAL_ADDRESS = 0x02
ILLEGAL_VALUE = 0x03
GATEWAY_NO_RESPONSE = 0x0B  # the unit addressed is not this one (what a gateway answers)

READ_HOLDING, READ_INPUT, WRITE_SINGLE, WRITE_MULTIPLE, READ_WRITE = 3, 4, 6, 16, 23
MAX_READ = 125  # registers one read may ask for (the standard's limits)
MAX_WRITE = 123
MAX_READ_WRITE = 121  # the write half of function 23


class ModbusException(Exception):
    """A request the device refuses: ``code`` is the Modbus exception code it answers."""

    def __init__(self, code: int) -> None:
        super().__init__(f"Modbus exception {code}")
        self.code = code


class DeviceFailed(Exception):
    """Serving a request failed in the device itself (not the client's doing): the server has stopped."""


class Device(Protocol):
    """What the server serves: registers read and written by connection (``peer`` is "host:port")."""

    unit: int

    def read(self, peer: str, address: int, count: int) -> list[int]: ...

    def write(self, peer: str, address: int, values: list[int]) -> None: ...


def _pdu(device: Device, peer: str, pdu: bytes) -> bytes:
    """The response PDU to one request PDU (an exception response where the device says no)."""
    function = pdu[0]
    try:
        if function in (READ_HOLDING, READ_INPUT):
            if len(pdu) != 5:
                raise ModbusException(ILLEGAL_VALUE)
            address, count = struct.unpack(">HH", pdu[1:5])
            if not 1 <= count <= MAX_READ:
                raise ModbusException(ILLEGAL_VALUE)
            values = device.read(peer, address, count)
            return struct.pack(f">BB{count}H", function, 2 * count, *values)
        if function == WRITE_SINGLE:
            if len(pdu) != 5:
                raise ModbusException(ILLEGAL_VALUE)
            address, value = struct.unpack(">HH", pdu[1:5])
            device.write(peer, address, [value])
            return pdu
        if function == WRITE_MULTIPLE:
            if len(pdu) < 6:
                raise ModbusException(ILLEGAL_VALUE)
            address, count, size = struct.unpack(">HHB", pdu[1:6])
            if not 1 <= count <= MAX_WRITE or size != 2 * count or len(pdu) != 6 + size:
                raise ModbusException(ILLEGAL_VALUE)
            device.write(peer, address, list(struct.unpack(f">{count}H", pdu[6:])))
            return struct.pack(">BHH", function, address, count)
        if function == READ_WRITE:  # the write happens before the read (§6.17)
            if len(pdu) < 10:
                raise ModbusException(ILLEGAL_VALUE)
            read_at, read_count, write_at, write_count, size = struct.unpack(">HHHHB", pdu[1:10])
            if (not 1 <= read_count <= MAX_READ or not 1 <= write_count <= MAX_READ_WRITE
                    or size != 2 * write_count or len(pdu) != 10 + size):
                raise ModbusException(ILLEGAL_VALUE)
            device.write(peer, write_at, list(struct.unpack(f">{write_count}H", pdu[10:])))
            values = device.read(peer, read_at, read_count)
            return struct.pack(f">BB{read_count}H", function, 2 * read_count, *values)
        raise ModbusException(ILLEGAL_FUNCTION)
    except ModbusException as refused:
        return bytes((function | 0x80, refused.code))


async def _connection(device: Device, reader: asyncio.StreamReader, writer: asyncio.StreamWriter,
                      failed: Callable[[BaseException], None]) -> None:
    name = writer.get_extra_info("peername")
    peer = f"{name[0]}:{name[1]}" if isinstance(name, tuple) else "?"
    try:
        while True:
            header = await reader.readexactly(7)
            transaction, protocol, length, unit = struct.unpack(">HHHB", header)
            if protocol != 0 or not 2 <= length <= 254:
                return  # not Modbus TCP: nothing after it can be framed
            pdu = await reader.readexactly(length - 1)
            if unit != device.unit:
                answer = bytes((pdu[0] | 0x80, GATEWAY_NO_RESPONSE))
            else:
                try:
                    answer = _pdu(device, peer, pdu)
                except Exception as exc:  # noqa: BLE001 - the device's own fault: the server stops (see the module)
                    failed(exc)
                    return
            writer.write(struct.pack(">HHHB", transaction, 0, len(answer) + 1, unit) + answer)
            await writer.drain()
    except (asyncio.IncompleteReadError, ConnectionError):
        return  # the client went away, mid-frame or between frames
    finally:
        writer.close()


async def serve(device: Device, host: str, port: int, bound: Callable[[], Awaitable[None] | None] | None = None) -> None:
    """Serve ``device`` on ``host:port`` until cancelled; raises OSError when the port cannot be had, and
    DeviceFailed when serving a request failed in the device."""
    failure: asyncio.Future[BaseException] = asyncio.get_running_loop().create_future()

    def failed(exc: BaseException) -> None:
        if not failure.done():
            failure.set_result(exc)

    server = await asyncio.start_server(lambda r, w: _connection(device, r, w, failed), host, port)
    try:
        if bound is not None:
            started = bound()
            if started is not None:
                await started
        exc = await failure
        raise DeviceFailed(f"{type(exc).__name__}: {exc}") from exc
    finally:
        server.close()  # not wait_closed(): it would wait for every client to hang up
