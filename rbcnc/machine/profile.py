"""Machine profiles: YAML files, by name from the built-in library or by path.

A profile is validated when it is loaded; a problem raises :class:`ProfileError`
whose message names the file and the field.  The records it builds for forming
(:class:`~rbcnc.forming.geometry.RollGeometry`) are defined there.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from functools import lru_cache
from types import MappingProxyType
from typing import Any, NamedTuple

from rbcnc.canon import AXES
from rbcnc.files import packaged
from rbcnc.forming.geometry import RollGeometry

from . import DEFAULT_MACHINE


class ProfileError(ValueError):
    """A machine profile that cannot be used; the message says where and why."""


class AxisLimits(NamedTuple):
    min: float
    max: float
    rate: float  # unit/s
    accel: float  # unit/s²


class LinkTiming(NamedTuple):
    """The link's timings (profile ``link.timing``, seconds)."""

    poll: float = 0.0005  # between status reads while waiting
    step_timeout: float = 2.0  # for each state change and each set-point acknowledge
    deadline_factor: float = 2.0  # a move must reach its target within this × its planned duration …
    deadline_slack: float = 1.0  # … plus this
    master_gap: float = 0.05  # between the two start reads that look for another master
    stop_timeout: float = 0.1  # per request on the stop path
    watchdog: float = 0.2  # the drives' communication watchdog: silence longer than this quick-stops them


FORCE_PER_PERMILLE = {"Z": 1.0, "X1": 20.0, "X2": 20.0, "U": 20.0, "P": 20.0}  # N·m for Z, N for the others


class LinkMap(NamedTuple):
    """Where each axis' CiA 402 objects sit in the Modbus holding registers."""

    unit: int
    high_word_first: bool
    bases: dict
    offsets: dict
    scale: dict
    windows: dict  # axis -> accepted position error, axis units
    block_size: int = 32  # holding registers per axis block
    timing: LinkTiming = LinkTiming()  # the profile's link.timing (a tuple: one default serves every map)
    end_state: str = "disabled"  # what the drives are left in once a program has ended at rest
    force_per_permille: Mapping[str, float] = MappingProxyType(FORCE_PER_PERMILLE)  # N (N·m for Z) per ‰


class Gauge(NamedTuple):
    """A radius meter downstream of the exit side roll (drive-link v1.1): it reads the finished profile;
    its registers are at GAUGE_STATUS and GAUGE_RADIUS of its block."""

    distance: float  # mm along the profile from the pinch to the gauge's centre
    chord: float  # mm the gauge measures over
    accuracy: float  # mm on the radius, as its maker states it
    base: int = 160  # link.bases.gauge: the gauge's register block


GAUGE_STATUS = 1  # offset of the gauge's status word (bit 10: the reading is valid)
GAUGE_RADIUS = 10  # offset of its radius, i32 in 0.001 mm (0: straight or no reading)
GAUGE_VALID = 1 << 10


class MachineProfile(NamedTuple):
    name: str
    source: str  # file it was loaded from
    description: str
    rolls: RollGeometry
    axes: dict  # axis -> AxisLimits
    default_clamp_force: float
    feeding_minimum: float
    open_position: float
    default_bending_feed: float
    min_margin: float
    link: LinkMap
    max_dwell: float = 600.0  # s: the longest G4 a program may ask for
    max_passes: int = 20  # bending.max_passes: the most passes a G72 may ask for
    prebend_overlap: float = 20.0  # bending.prebend_overlap, mm a pre-bend drives past the side roll's reach
    max_cycle_time: float = 3600.0  # s: a program estimated to run longer gets W505
    straight_sagitta: float = 1.0  # verify.straight_sagitta, mm: an R0 segment is straight when it bows less
    side_roll_stiffness: float = 20_000.0  # simulation.side_roll_stiffness, N/mm: the plant's frame compliance
    side_roll_force_kn: float = 10.0  # limits.side_roll_force_kN: what a side roll's cylinder can push
    drive_torque_nm: float = 500.0  # limits.drive_torque_Nm: what the upper roll's drive can give
    leading_allowance: float = 60.0  # handling.leading_allowance, mm of stock before a drawn part (import)
    trailing_allowance: float = 60.0  # handling.trailing_allowance, mm after it

    @property
    def transition_length(self) -> float:
        """mm of profile over which a continuous pass ramps the side roll from one radius's feed to the next:
        the side roll's radius, the length of its contact arc's reach along the profile (the roll geometry)."""
        return self.rolls.side_diameter / 2
    correction_band: float = 0.0  # bending.correction_band: ± share of a planned feed the force loop may move it
    gauge: Gauge | None = None  # gauge: a radius meter downstream of the rolls (measured passes)
    identification: dict[str, str] | None = None  # identification: manufacturer, model, serial_number (OPC UA)

    @property
    def measures_force(self) -> bool:
        """The drives report their torque (drive-link v1.1): the loop at the machine can correct feeds."""
        return "torque" in self.link.offsets

    @property
    def adjusts_feeds(self) -> bool:
        """Feeds get a band: the machine measures and its profile allows a correction."""
        return self.measures_force and self.correction_band > 0

    def limits(self, axis: str) -> AxisLimits:
        return self.axes[axis]

    def position_window(self, axis: str) -> float:
        """How far from its target the link accepts an axis' actual position."""
        return self.link.windows.get(axis, self.rolls.accuracy)


_LINK_OFFSETS = (
    "controlword",
    "statusword",
    "mode",
    "mode_display",
    "target",
    "velocity",
    "acceleration",
    "actual",
    "error_code",
)
WIDE_OBJECTS = ("target", "velocity", "acceleration", "actual")  # 32-bit: two registers
OPTIONAL_OFFSETS = {"watchdog": 14}  # drive-link v1.1: left out -> the default; null -> the drives have none
MEASURING_OFFSETS = ("torque",)  # drive-link v1.1: left out (or null) -> the drives report none
CORRECTION_BAND = 0.10  # ±10 % of a planned feed: a batch ±25 % in yield, at the largest radii (docs/forming.md)
END_STATES = ("disabled", "enabled")  # shutdown (no torque, the default) or left in operation enabled


def builtin_names() -> list[str]:
    return sorted(name[:-5] for name in os.listdir(packaged.folder("rbcnc.machine", "profiles"))
                  if name.endswith(".yaml"))


def resolve(name: str, base_dir: str | None = None) -> str:
    """The file of a profile given by built-in name or by path."""
    if name.endswith((".yaml", ".yml")) or os.sep in name or "/" in name:  # interp.setup.is_path
        path = name if os.path.isabs(name) or base_dir is None else os.path.join(base_dir, name)
        if not os.path.isfile(path):
            raise ProfileError(f"machine profile file {path!r} does not exist")
        return path
    builtin = packaged.folder("rbcnc.machine", "profiles", f"{name.lower()}.yaml")
    if not os.path.isfile(builtin):
        known = ", ".join(builtin_names())
        raise ProfileError(f"unknown machine {name!r}; the built-in profiles are: {known}")
    return builtin


def load_profile(name: str = DEFAULT_MACHINE, base_dir: str | None = None) -> MachineProfile:
    return _load(resolve(name, base_dir))


MAX_PROFILE_BYTES = 1024 * 1024


@lru_cache(maxsize=16)
def _load(path: str) -> MachineProfile:
    """Read, bound and validate a profile.  Start-up: importing yaml costs more
    than the rest of a small check, so the validated document is kept as JSON
    in the user's private cache (rbcnc/files/cache.py), keyed by the SHA-256 of
    the file's bytes; it is validated again when read back."""
    import hashlib
    import json

    from rbcnc.files import cache as usercache

    data = _read_bytes(path)
    key = f"profile-{hashlib.sha256(data).hexdigest()}.json"
    cached = usercache.read(key)
    if cached is not None:
        try:
            return build_profile(json.loads(cached), path)
        except (ValueError, ProfileError):
            pass  # not what was written: read the YAML
    doc = _parse_yaml(data, path)
    profile = build_profile(doc, path)
    try:
        usercache.write(key, json.dumps(doc).encode())
    except (TypeError, ValueError):
        pass  # not JSON-able (a date, say): no cache
    return profile


def _read_bytes(path: str) -> bytes:
    try:
        with open(path, "rb") as handle:
            data = handle.read(MAX_PROFILE_BYTES + 1)
    except OSError as exc:
        raise ProfileError(f"{path}: cannot be read: {exc.strerror or exc}") from None
    if len(data) > MAX_PROFILE_BYTES:
        raise ProfileError(f"{path}: larger than {MAX_PROFILE_BYTES} bytes: not a machine profile")
    return data


def _parse_yaml(data: bytes, path: str):
    from rbcnc.files.safeyaml import YamlError, load

    try:
        return load(data, path, MAX_PROFILE_BYTES)
    except YamlError as exc:
        raise ProfileError(str(exc)) from None


def _kind(value) -> str:
    """A value's type, never its content (a file that fails validation may hold secrets)."""
    return {str: "text", bool: "true/false", type(None): "empty", list: "a list", dict: "a mapping"}.get(
        type(value), type(value).__name__)


_KEYS = {
    "": ("rbcnc-machine", "name", "description", "rolls", "position_accuracy", "axes", "clamp", "bending", "link",
         "max_dwell", "max_cycle_time", "verify", "simulation", "limits", "handling", "gauge", "identification"),
    "gauge": ("distance_mm", "chord_mm", "accuracy_mm"),
    "identification": ("manufacturer", "model", "serial_number"),
    "limits": ("side_roll_force_kN", "drive_torque_Nm"),
    "handling": ("leading_allowance", "trailing_allowance"),
    "verify": ("straight_sagitta",),
    "simulation": ("side_roll_stiffness",),
    "rolls": ("upper_diameter", "lower_diameter", "side_diameter", "side_inclination_deg", "side_x0"),
    "axes": AXES,
    "clamp": ("default_force", "feeding_minimum", "open_position"),
    "bending": ("default_feed", "min_margin", "max_passes", "prebend_overlap", "correction_band"),
    "link": ("unit", "word_order", "block_size", "bases", "offsets", "window", "scale", "timing", "end_state",
             "force_per_permille"),
    "link.timing": ("poll", "step_timeout", "deadline_factor", "deadline_slack", "master_gap", "stop_timeout",
                    "watchdog"),
    "link.bases": (*AXES, "gauge"),
    "link.offsets": _LINK_OFFSETS + tuple(OPTIONAL_OFFSETS) + MEASURING_OFFSETS,
    "link.force_per_permille": AXES,
    "link.window": AXES,
    "link.scale": AXES,
}
_AXIS_KEYS = ("min", "max", "rate", "accel")


def _check_keys(read, doc: dict) -> None:
    from rbcnc.files.safeyaml import unknown_keys

    for where, known in _KEYS.items():
        table: Any = doc
        for part in where.split(".") if where else ():
            table = table.get(part) if isinstance(table, dict) else None
        if isinstance(table, dict):
            problem = unknown_keys(table, known, where)
            if problem:
                raise ProfileError(f"{read.path}: {problem}")
    axes = doc.get("axes")
    for axis in AXES:
        axis_table = axes.get(axis) if isinstance(axes, dict) else None
        if isinstance(axis_table, dict):
            problem = unknown_keys(axis_table, _AXIS_KEYS, f"axes.{axis}")
            if problem:
                raise ProfileError(f"{read.path}: {problem}")


class _Reader:
    def __init__(self, path: str) -> None:
        self.path = path

    def fail(self, where: str, what: str):
        raise ProfileError(f"{self.path}: field '{where}': {what}")

    def table(self, doc, where: str) -> dict:
        node = doc
        for part in where.split("."):
            if not isinstance(node, dict) or part not in node:
                self.fail(where, "is missing")
            node = node[part]
        if not isinstance(node, dict):
            self.fail(where, "must be a mapping")
        return node

    def optional(self, table: dict, key: str, where: str, default: float, whole=False, **limits) -> float:
        """A field that may be left out (``default`` then)."""
        if key not in table:
            return float(default)
        value = self.number(table, key, where, **limits)
        if whole and value != int(value):
            self.fail(f"{where}.{key}" if where else key, f"must be a whole number, not {value:g}")
        return value

    def number(self, table: dict, key: str, where: str, low=None, high=None, positive=False) -> float:
        field_name = f"{where}.{key}" if where else key
        if key not in table:
            self.fail(field_name, "is missing")
        value = table[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(field_name, f"must be a number, not {_kind(value)}")
        value = float(value)
        if value != value or value in (float("inf"), float("-inf")):
            self.fail(field_name, "must be finite")
        if positive and value <= 0:
            self.fail(field_name, f"must be > 0, not {value:g}")
        if low is not None and value < low:
            self.fail(field_name, f"must be >= {low:g}, not {value:g}")
        if high is not None and value > high:
            self.fail(field_name, f"must be <= {high:g}, not {value:g}")
        return value


def build_profile(doc, path: str) -> MachineProfile:
    """Validate a parsed profile document and build the records."""
    read = _Reader(path)
    if not isinstance(doc, dict):
        raise ProfileError(f"{path}: a machine profile must be a YAML mapping")
    if doc.get("rbcnc-machine") != 1:
        read.fail("rbcnc-machine", "must be 1 (the profile format version)")
    _check_keys(read, doc)
    name = doc.get("name")
    if not isinstance(name, str) or not name or len(name) > 64 or not name.replace("-", "").replace("_", "").replace(".", "").isalnum():
        read.fail("name", "must be a short name (letters, digits, - _ .)")
    rolls = read.table(doc, "rolls")
    axes_doc = read.table(doc, "axes")
    axes = {}
    for axis in AXES:
        table = read.table(axes_doc, axis)
        where = f"axes.{axis}"
        low = read.number(table, "min", where)
        high = read.number(table, "max", where)
        if high <= low:
            read.fail(f"{where}.max", f"must be above min ({low:g})")
        axes[axis] = AxisLimits(
            low,
            high,
            read.number(table, "rate", where, positive=True),
            read.number(table, "accel", where, positive=True),
        )
    for side in ("X1", "X2"):
        if axes[side].min > 0:
            read.fail(f"axes.{side}.min", "must be <= 0 (0 is first contact with the straight profile)")
    accuracy = read.number(doc, "position_accuracy", "", positive=True)
    geometry = RollGeometry(
        upper_diameter=read.number(rolls, "upper_diameter", "rolls", positive=True),
        lower_diameter=read.number(rolls, "lower_diameter", "rolls", positive=True),
        side_diameter=read.number(rolls, "side_diameter", "rolls", positive=True),
        inclination_deg=read.number(rolls, "side_inclination_deg", "rolls", low=0, high=80),
        x0=read.number(rolls, "side_x0", "rolls", positive=True),
        travel=min(axes["X1"].max, axes["X2"].max),
        accuracy=accuracy,
    )
    clamp = read.table(doc, "clamp")
    bending = read.table(doc, "bending")
    p_max = axes["P"].max
    link_doc = read.table(doc, "link")
    link = _link(read, link_doc)
    return MachineProfile(
        name=str(name),
        source=path,
        description=str(doc.get("description", "")),
        rolls=geometry,
        axes=axes,
        default_clamp_force=read.number(clamp, "default_force", "clamp", positive=True, high=p_max),
        feeding_minimum=read.number(clamp, "feeding_minimum", "clamp", low=0, high=p_max),
        open_position=read.number(clamp, "open_position", "clamp", low=axes["U"].min, high=axes["U"].max),
        default_bending_feed=read.number(bending, "default_feed", "bending", positive=True),
        min_margin=read.number(bending, "min_margin", "bending", low=0),
        link=link,
        max_dwell=read.optional(doc, "max_dwell", "", 600.0, positive=True),
        max_passes=int(read.optional(bending, "max_passes", "bending", 20, low=1, high=1000, whole=True)),
        prebend_overlap=read.optional(bending, "prebend_overlap", "bending", 20.0, low=0, high=1000),
        max_cycle_time=read.optional(doc, "max_cycle_time", "", 3600.0, positive=True),
        straight_sagitta=read.optional(_optional_table(read, doc, "verify"), "straight_sagitta", "verify", 1.0,
                                       positive=True),
        side_roll_stiffness=read.optional(_optional_table(read, doc, "simulation"), "side_roll_stiffness",
                                          "simulation", 20_000.0, positive=True),
        side_roll_force_kn=read.optional(_optional_table(read, doc, "limits"), "side_roll_force_kN", "limits", 10.0,
                                         positive=True),
        drive_torque_nm=read.optional(_optional_table(read, doc, "limits"), "drive_torque_Nm", "limits", 500.0,
                                      positive=True),
        leading_allowance=_allowance(read, doc, "leading_allowance", bending),
        trailing_allowance=_allowance(read, doc, "trailing_allowance", bending),
        correction_band=read.optional(bending, "correction_band", "bending", CORRECTION_BAND, low=0, high=0.5),
        gauge=_gauge(read, doc, read.table(link_doc, "bases"), link),
        identification=_identification(read, doc),
    )


def _identification(read: _Reader, doc: dict) -> dict[str, str] | None:
    """The optional ``identification:`` section: what the machine's plate says (the OPC UA server shows it)."""
    if doc.get("identification") is None:
        return None
    table = _optional_table(read, doc, "identification")
    found = {}
    for key in ("manufacturer", "model", "serial_number"):
        value = table.get(key)
        if value is None:
            continue
        if not isinstance(value, str | int) or isinstance(value, bool) or len(str(value)) > 200:
            read.fail(f"identification.{key}", "must be text of at most 200 characters")
        found[key] = str(value)
    return found


def _gauge(read: _Reader, doc: dict, bases_doc: dict, link: LinkMap) -> Gauge | None:
    """The optional ``gauge:`` section, and its register block (``link.bases.gauge``, default 160),
    which may not overlap an axis' block of the link map read already."""
    if doc.get("gauge") is None:
        return None
    table = _optional_table(read, doc, "gauge")
    size = GAUGE_RADIUS + 2  # the registers the gauge's block holds
    base = int(read.optional(bases_doc, "gauge", "link.bases", 160, low=0, high=65535 - size, whole=True))
    for axis, start in link.bases.items():
        if start < base + size and base < start + link.block_size:
            read.fail("link.bases.gauge", f"the gauge's registers {base} … {base + size - 1} overlap {axis}'s block")
    return Gauge(read.number(table, "distance_mm", "gauge", positive=True, high=10_000),
                 read.number(table, "chord_mm", "gauge", positive=True, high=10_000),
                 read.number(table, "accuracy_mm", "gauge", positive=True, high=1_000), base)


def _allowance(read: _Reader, doc: dict, key: str, bending: dict) -> float:
    """A handling allowance: at least the shortest straight edge a pre-bend leaves (its default)."""
    minimum = read.number(bending, "min_margin", "bending", low=0)
    return read.optional(_optional_table(read, doc, "handling"), key, "handling", minimum, low=minimum)


def _optional_table(read: _Reader, doc: dict, where: str) -> dict:
    table = doc.get(where, {})
    if not isinstance(table, dict):
        read.fail(where, "must be a mapping")
    return table


def _link(read: _Reader, doc: dict) -> LinkMap:
    unit = read.number(doc, "unit", "link", low=0, high=255)
    order = doc.get("word_order", "high_first")
    if order not in ("high_first", "low_first"):
        read.fail("link.word_order", "must be high_first or low_first")
    bases_doc = read.table(doc, "bases")
    offsets_doc = read.table(doc, "offsets")
    scale_doc = read.table(doc, "scale")
    bases = {a: int(read.number(bases_doc, a, "link.bases", low=0, high=65535)) for a in AXES}
    offsets = {k: int(read.number(offsets_doc, k, "link.offsets", low=0, high=65535)) for k in _LINK_OFFSETS}
    for name, default in OPTIONAL_OFFSETS.items():
        if offsets_doc.get(name, default) is not None:
            offsets[name] = int(read.optional(offsets_doc, name, "link.offsets", default, low=0, high=65535, whole=True))
    for name in MEASURING_OFFSETS:
        if offsets_doc.get(name) is not None:
            offsets[name] = int(read.number(offsets_doc, name, "link.offsets", low=0, high=65535))
    taken: dict[int, str] = {}
    for name, offset in offsets.items():  # a register holds one object: never write one object into another
        for register in range(offset, offset + (2 if name in WIDE_OBJECTS else 1)):
            if register in taken:
                given = "" if name not in OPTIONAL_OFFSETS or name in offsets_doc else \
                    f" (its default; name its offset, or write {name}: null if the drives have none)"
                read.fail(f"link.offsets.{name}", f"register {register} is {taken[register]}'s already{given}")
            taken[register] = name
    scale = {a: read.number(scale_doc, a, "link.scale", positive=True) for a in AXES}
    windows_doc = doc.get("window", {})
    if not isinstance(windows_doc, dict):  # noqa: SIM102
        read.fail("link.window", "must be a mapping of axis to window")
    windows = {a: read.number(windows_doc, a, "link.window", positive=True) for a in AXES if a in windows_doc}
    block_size = int(read.number(doc, "block_size", "link", low=1, high=65535)) if "block_size" in doc else 32
    timing_doc = doc.get("timing", {})
    if not isinstance(timing_doc, dict):
        read.fail("link.timing", "must be a mapping of name to seconds")
    defaults = LinkTiming()
    timing = LinkTiming(**{name: read.optional(timing_doc, name, "link.timing", getattr(defaults, name), positive=True,
                                               high=60.0) for name in LinkTiming._fields})
    if not 0.01 <= timing.watchdog <= 65.535:  # the register holds whole ms, u16
        read.fail("link.timing.watchdog", "must be 0.01 … 65.535 s (the drives take whole milliseconds)")
    if timing.watchdog < 4 * timing.poll:
        read.fail("link.timing.watchdog", f"must be at least 4 × link.timing.poll ({4 * timing.poll:g} s): the link "
                                          "feeds it with its polls")
    end_state = doc.get("end_state", "disabled")
    if end_state not in END_STATES:
        read.fail("link.end_state", "must be disabled or enabled")
    per_doc = doc.get("force_per_permille", {})
    if not isinstance(per_doc, dict):
        read.fail("link.force_per_permille", "must be a mapping of axis to newtons (N·m for Z) per ‰")
    per = {a: read.optional(per_doc, a, "link.force_per_permille", FORCE_PER_PERMILLE[a], positive=True, high=1e6)
           for a in AXES}
    return LinkMap(int(unit), order == "high_first", bases, offsets, scale, windows, block_size, timing, end_state,
                   per)
