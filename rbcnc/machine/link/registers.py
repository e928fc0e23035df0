"""The register map of one machine (from its profile, never from constants here)."""

from __future__ import annotations

from dataclasses import dataclass

from rbcnc.canon import AXES

from ..profile import MachineProfile

MAX_READ = 125  # Modbus: registers per read request


@dataclass(frozen=True, slots=True)
class RegisterMap:
    unit: int
    high_word_first: bool
    bases: dict
    offsets: dict
    scale: dict  # counts per axis unit

    @classmethod
    def of(cls, profile: MachineProfile, unit: int | None = None) -> RegisterMap:
        link = profile.link
        return cls(link.unit if unit is None else unit, link.high_word_first, dict(link.bases), dict(link.offsets), dict(link.scale))

    def address(self, axis: str, name: str) -> int:
        return self.bases[axis] + self.offsets[name]

    def has(self, name: str) -> bool:
        """The drives have this object (the optional ones of drive-link v1.1: ``watchdog``)."""
        return name in self.offsets

    # What the link reads of every axis in every poll: the status (with the torque where the drives
    # report it), and what was last written to the controlword and target (so another master shows).
    STATUS = (("statusword", 1), ("mode_display", 1), ("actual", 2), ("error_code", 1))
    WRITTEN = (("controlword", 1), ("target", 2))

    @property
    def status_objects(self) -> tuple[tuple[str, int], ...]:
        return self.STATUS + ((("torque", 1),) if self.has("torque") else ())

    def without(self, name: str) -> RegisterMap:
        """The same map without one optional object (a rack that refuses to serve it)."""
        return RegisterMap(self.unit, self.high_word_first, self.bases,
                           {k: v for k, v in self.offsets.items() if k != name}, self.scale)

    def block_span(self, axis: str, written: bool = True) -> tuple[int, int]:
        """(first, count) of the registers the link reads for ``axis``."""
        objects = self.status_objects + (self.WRITTEN if written else ())
        lows = [self.address(axis, n) for n, _ in objects]
        highs = [self.address(axis, n) + count for n, count in objects]
        return min(lows), max(highs) - min(lows)

    def read_plans(self) -> list[tuple[list[tuple[int, int, str | None]], bool]]:
        """Ways to read every axis' status, most economical first, each with
        whether it reads back the written objects: spans over several axes; one
        span per axis; one read per CiA 402 object (for a server that refuses
        registers it does not define as readable); last, the status objects
        alone (a server that refuses reads of written objects: then another
        master cannot be seen)."""
        plans: list[tuple[list[tuple[int, int, str | None]], bool]] = []
        for written in (True, False):
            objects = self.status_objects + (self.WRITTEN if written else ())
            per_axis: list[tuple[int, int, str | None]] = [(*self.block_span(a, written), a) for a in AXES]
            per_object: list[tuple[int, int, str | None]] = [(self.address(a, name), count, a) for a in AXES
                                                             for name, count in objects]
            if written:
                plans.append(([(first, count, None) for first, count in self.read_plan()], True))
                plans.append((per_axis, True))
            plans.append((per_object, written))
        return plans

    def read_plan(self) -> list[tuple[int, int]]:
        """Contiguous reads (each <= 125 registers) that cover every axis' status and written objects."""
        spans = sorted(self.block_span(a) for a in AXES)
        plan: list[list[int]] = []
        for first, count in spans:
            end = first + count
            if plan and end - plan[-1][0] <= MAX_READ and first >= plan[-1][0]:
                plan[-1][1] = max(plan[-1][1], end)
            else:
                plan.append([first, end])
        return [(first, end - first) for first, end in plan]

    def to_words(self, value: int, signed: bool = True) -> list[int]:
        value &= 0xFFFFFFFF
        high, low = value >> 16, value & 0xFFFF
        return [high, low] if self.high_word_first else [low, high]

    def from_words(self, words, signed: bool = True) -> int:
        high, low = (words[0], words[1]) if self.high_word_first else (words[1], words[0])
        value = (high << 16) | low
        if signed and value & 0x80000000:
            value -= 1 << 32
        return value

    @staticmethod
    def signed16(word: int) -> int:
        return word - 0x10000 if word & 0x8000 else word

    def counts(self, axis: str, units: float) -> int:
        return int(round(units * self.scale[axis]))

    def units(self, axis: str, counts: int) -> float:
        return counts / self.scale[axis]
