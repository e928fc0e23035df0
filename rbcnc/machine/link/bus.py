"""Modbus TCP register reads and writes (pymodbus), every failure a LinkError.

The bus knows whether a request is under way: a request cut short (a signal,
a time-out) leaves the connection in an unknown state, so the stop path opens
a fresh one rather than trust it.
"""

from __future__ import annotations

import re
import threading
import time
from dataclasses import dataclass
from typing import Any

from .registers import RegisterMap


class LinkError(Exception):
    """The link stopped (or never started); ``str`` is the operator's message.

    ``detail`` holds the driver's own text (shown with ``--verbose``);
    ``index``/``op`` the operation it stopped at (None: before the first);
    ``quick_stopped`` the axes whose quick stop the drives confirmed (``unconfirmed``: written and
    not confirmed, ``not_taken`` the part of them the drive answered but did not take); ``sent`` whether anything
    was written to the drives at all; ``signal`` the signal that ended the run."""

    def __init__(self, message: str, axis: str | None = None, detail: str | None = None) -> None:
        super().__init__(message)
        self.axis = axis
        self.detail = detail
        self.op: Any = None  # the canon Op
        self.index: int | None = None
        self.quick_stopped: list[str] = []
        self.unconfirmed: list[str] = []  # quick stops written that no drive confirmed
        self.not_taken: list[str] = []  # quick stops answered, but the drive still reports operation enabled
        self.stop_states: dict[str, str] = {}  # axis -> what it reported at the stop (quick stop active, fault, …)
        self.sent = False
        self.signal: int | None = None
        self.bug = False
        self.next_step: str | None = None


class RefusedRequest(LinkError):
    """The server answered with a Modbus exception (it is there, but said no)."""


class StartRefused(LinkError):
    """The start was refused after reading the drives; nothing was written."""


@dataclass(frozen=True, slots=True)
class Endpoint:
    host: str
    port: int
    unit: int | None

    def __str__(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{host}:{self.port}"


def parse_url(url: str) -> Endpoint:
    match = re.fullmatch(r"modbus://(\[[^\]]+\]|[^:/\[\]]+)(?::(\d+))?(?:/(\d+))?/?", url.strip())
    if not match:
        raise ValueError(f"{url!r} is not modbus://HOST:PORT[/UNIT]")
    host = match.group(1).strip("[]")
    port = int(match.group(2) or 502)
    unit = int(match.group(3)) if match.group(3) else None
    if not 0 < port < 65536 or (unit is not None and not 0 <= unit <= 255):
        raise ValueError(f"{url!r}: port 1 … 65535, unit 0 … 255")
    return Endpoint(host, port, unit)


class Bus:
    """One Modbus TCP connection to the drive rack."""

    def __init__(self, endpoint: Endpoint, regmap: RegisterMap, timeout: float = 0.5) -> None:
        import logging

        from pymodbus.client import ModbusTcpClient

        logging.getLogger("pymodbus").setLevel(logging.CRITICAL)  # the link reports failures itself

        self.map = regmap
        self.endpoint = endpoint
        self.client = ModbusTcpClient(endpoint.host, port=endpoint.port, timeout=timeout, retries=0, reconnect_delay=0)
        self.alive = False
        self.busy = False  # a request is under way (cut short: the connection is not to be trusted)
        self.lock = threading.RLock()  # one request at a time: the link's thread and its watchdog keeper
        self.last = time.monotonic()  # the last request, anyone's
        self.last_own = self.last  # the last request of the link itself (not the keeper's)

    def connect(self) -> None:
        if not self.client.connect():
            self.alive = False
            raise LinkError(f"cannot connect to {self.endpoint}: is the drive rack on and the address right?")
        self.alive = True

    def set_timeout(self, seconds: float) -> None:
        self.client.comm_params.timeout_connect = seconds

    def reconnect(self, timeout: float) -> bool:
        """A fresh connection (the old one is dropped); False when there is none to be had."""
        with self.lock:
            try:
                self.client.close()
            except Exception:  # noqa: BLE001 - a broken socket may fail to close; it is dropped all the same
                pass
            self.busy = False
            self.set_timeout(timeout)
            try:
                self.alive = bool(self.client.connect())
            except Exception:  # noqa: BLE001
                self.alive = False
            return self.alive

    def close(self) -> None:
        with self.lock:
            try:
                self.client.close()
            except Exception:  # noqa: BLE001
                pass
            self.alive = False

    def _call(self, what: str, axis: str | None, func, *args, keeper: bool = False, **kwargs):
        with self.lock:
            self.busy = True
            try:
                response = func(*args, device_id=self.map.unit, **kwargs)
            except Exception as exc:  # pymodbus raises ConnectionException, ModbusIOException, …
                self.alive = False
                raise LinkError("no answer from the drives (the connection was lost or a request timed out)",
                                axis, f"{what}: {type(exc).__name__}: {exc}") from None
            self.last = time.monotonic()
            if not keeper:
                self.last_own = self.last
            if response is None or response.isError():
                self.busy = False
                raise RefusedRequest(f"the drive rack refused a request ({what})", axis, str(response))
            self.busy = False
            return response

    def read(self, first: int, count: int, axis: str | None = None, keeper: bool = False) -> list[int]:
        what = f"reading registers {first}…{first + count - 1}"
        registers = list(self._call(what, axis, self.client.read_holding_registers, first, count=count,
                                    keeper=keeper).registers)
        if len(registers) != count:  # a short (or long) answer: nothing in it can be placed
            self.alive = False
            raise LinkError(f"the drive rack answered a read of {count} registers with {len(registers)}", axis,
                            what)
        return registers

    def write(self, address: int, values: list[int], axis: str | None = None) -> None:
        self._call(f"writing register {address}", axis, self.client.write_registers, address, [v & 0xFFFF for v in values])
