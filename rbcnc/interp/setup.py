"""Setup statements (docs/language.md): what is bent, on what.

Each statement is read into :class:`SetupState` once; the machine, material and
section are resolved through the machine profile and forming libraries so that
an unknown name is reported at its own word.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from rbcnc.lang.ast import Field, Name, Setup, Str

if TYPE_CHECKING:  # imported where used: a program without setup statements never needs them
    from rbcnc.forming.curve import Curve
    from rbcnc.forming.materials import Material
    from rbcnc.forming.sections import Section
    from rbcnc.machine.profile import MachineProfile

from rbcnc.machine import DEFAULT_MACHINE

from .errors import BlockError

Evaluate = Callable[[Any], float]  # evaluates an expression node of the statement

DEFAULT_TOLERANCE = 1.0  # percent


@dataclass(slots=True)
class SetupState:
    base_dir: str
    lines: dict[str, int] = field(default_factory=dict)  # keyword -> line it was given at
    machine_name: str = DEFAULT_MACHINE
    _machine: MachineProfile | None = None
    material: Material | None = None
    section: Section | None = None
    stock_length: float | None = None
    curve_path: str | None = None
    tolerance: float = DEFAULT_TOLERANCE
    inch: bool = False  # the program's unit: G20 in force when STOCK was given
    allow: tuple[str, ...] = ()  # more folders a program may name files in (--allow-path, RBCNC_PATH)
    confine: str | None = None  # the only folder it may name files in (the console's programs folder)
    face: str = "CENTRE"  # RADIUS: the face the cycles' radius words measure (INNER, CENTRE, OUTER)

    @property
    def machine(self) -> MachineProfile:
        """The machine profile, loaded on first use (plain programs never need it)."""
        if self._machine is None:
            from rbcnc.machine.profile import load_profile

            self._machine = load_profile(self.machine_name, self.base_dir)
        return self._machine

    def piece(self) -> tuple[Material, Section, float]:
        """What is bent: the material, the section and the stock length (the cycles
        check that all three were given before they ask)."""
        if self.material is None or self.section is None or self.stock_length is None:
            raise AssertionError("a cycle ran without MATERIAL, SECTION and STOCK")
        return self.material, self.section, self.stock_length

    def missing_for_cycles(self) -> list[str]:
        return [k for k in ("MATERIAL", "SECTION", "STOCK") if k not in self.lines]


def is_path(name: str) -> bool:
    """A MACHINE value that names a file rather than a built-in profile."""
    return name.endswith((".yaml", ".yml")) or os.sep in name or "/" in name


def _fields(statement: Setup, value: Evaluate, allowed: tuple[str, ...]) -> tuple[dict[str, float], list[Any]]:
    fields: dict[str, float] = {}
    positional = []
    for item in statement.items:
        if isinstance(item, Field):
            if item.name in fields:
                raise BlockError("E503", item.col, f"{item.name}= is given twice")
            if item.name not in allowed:
                from rbcnc.text.suggest import did_you_mean

                what = " ".join(a + "=" for a in allowed) or "no fields"
                guess = did_you_mean(item.name + "=", [a + "=" for a in allowed], cutoff=0.5)
                raise BlockError(
                    "E503", item.col, f"{statement.keyword} does not take {item.name}=",
                    f"{guess} It takes {what}" if guess else f"it takes {what}",
                )
            fields[item.name] = value(item.value)
        else:
            positional.append(item)
    return fields, positional


def apply(state: SetupState, statement: Setup, value: Evaluate, line: int, scale: float = 1.0) -> None:
    """Read one setup statement into ``state``; ``value`` evaluates an expression.

    ``scale`` is the unit in force (25.4 under G20): section dimensions and the
    stock length are length words like any other.
    """
    from rbcnc.forming.materials import FormingError, material
    from rbcnc.forming.sections import section
    from rbcnc.machine.profile import ProfileError, load_profile

    keyword = statement.keyword
    head = statement.head
    head_col = head.col if head is not None else statement.col

    def need_string(example: str) -> str:
        if isinstance(head, Str):
            return head.text
        col = head.col if head is not None else statement.col
        raise BlockError("E503", col, f"{keyword} needs a quoted name", f"write {keyword} {example}")

    def no_positional(positional: list[Any]) -> None:
        if positional:
            raise BlockError("E503", positional[0].col, f"{keyword} takes no value here")

    if keyword == "MACHINE":
        name = need_string(f'"{DEFAULT_MACHINE}"')
        _, positional = _fields(statement, value, ())
        no_positional(positional)
        from .paths import PathRefused, resolve

        try:
            if is_path(name):
                name = resolve(name, state.base_dir, state.allow, state.confine)
            profile = load_profile(name, state.base_dir)
        except PathRefused as exc:
            raise BlockError("E505", head_col, str(exc), "move the profile into the project, or allow its folder") from None
        except ProfileError as exc:
            raise BlockError(
                "E505", head_col, str(exc), "give a built-in profile name or the path of a profile YAML file"
            ) from None
        state.machine_name, state._machine = name, profile
    elif keyword == "MATERIAL":
        name = need_string('"6063-T5"')
        fields, positional = _fields(statement, value, ("YIELD", "MODULUS", "HARDENING"))
        no_positional(positional)
        try:
            state.material = material(name, fields.get("YIELD"), fields.get("MODULUS"), fields.get("HARDENING"))
        except FormingError as exc:
            code = "E506" if "unknown material" in str(exc) else "E503"
            raise BlockError(code, head_col, str(exc)) from None
    elif keyword == "SECTION":
        if not isinstance(head, Name):
            col = head.col if head is not None else statement.col
            raise BlockError("E507", col, "SECTION needs a kind", "for example SECTION Z H=40 B=20 T=2")
        fields, positional = _fields(statement, value, ("H", "B", "T", "D"))
        no_positional(positional)
        try:
            state.section = section(head.text, {k: v * scale for k, v in fields.items()})
        except FormingError as exc:
            raise BlockError("E507", head_col, str(exc)) from None
    elif keyword == "STOCK":
        fields, positional = _fields(statement, value, ("LENGTH",))
        no_positional(positional)
        if "LENGTH" not in fields:
            raise BlockError("E503", statement.col, "STOCK needs LENGTH=", "for example STOCK LENGTH=1300")
        if not fields["LENGTH"] > 0:
            raise BlockError("E412", statement.items[0].col, f"LENGTH= must be positive, not {fields['LENGTH']:g}")
        state.stock_length = fields["LENGTH"] * scale
        state.inch = scale != 1.0
    elif keyword == "CURVE":
        path = need_string('"curves/z40.yaml"')
        _, positional = _fields(statement, value, ())
        no_positional(positional)
        from .paths import PathRefused, resolve

        shown_full = path if os.path.isabs(path) else os.path.join(state.base_dir, path)
        try:
            full = resolve(path, state.base_dir, state.allow, state.confine)
        except PathRefused as exc:
            raise BlockError("E508", head_col, str(exc), "move the curve into the project, or allow its folder") from None
        if not os.path.isfile(full):
            raise BlockError("E508", head_col, f"curve file {path!r} does not exist", f"looked for {shown_full}")
        _check_curve(state, full, path, head_col)
        state.curve_path = full
    elif keyword == "RADIUS":
        _, positional = _fields(statement, value, ())
        no_positional(positional)
        state.face = face_named(head, statement.col)
        return  # not a once-only statement: it holds until the next RADIUS
    elif keyword == "TOLERANCE":
        _, positional = _fields(statement, value, ())
        if len(positional) != 1 or head is not None:
            raise BlockError("E503", statement.col, "TOLERANCE takes one value (percent)", "for example TOLERANCE 0.5")
        tolerance = value(positional[0])
        if not tolerance > 0:
            raise BlockError("E412", positional[0].col, f"TOLERANCE must be positive, not {tolerance:g}")
        state.tolerance = tolerance
    state.lines[keyword] = line


FACES = ("INNER", "CENTRE", "OUTER")
_FACE_WORDS = {"INNER": "INNER", "INSIDE": "INNER", "IN": "INNER", "INTRADOS": "INNER",
               "CENTRE": "CENTRE", "CENTER": "CENTRE", "NEUTRAL": "CENTRE", "MIDDLE": "CENTRE", "MID": "CENTRE",
               "OUTER": "OUTER", "OUTSIDE": "OUTER", "OUT": "OUTER", "EXTRADOS": "OUTER"}


def face_named(head: Any, col: int) -> str:
    """The face of ``RADIUS INNER|CENTRE|OUTER``; CENTER is CENTRE, and a shop's other words for a face are
    said with the word to write."""
    if not isinstance(head, Name):
        raise BlockError("E503", head.col if head is not None else col, "RADIUS names a face: INNER, CENTRE or OUTER",
                         "for example RADIUS INNER (the drawing's radii are on the inside of the bend)")
    word = head.text.upper()
    face = _FACE_WORDS.get(word)
    if face is None:
        from rbcnc.text.suggest import did_you_mean

        guess = did_you_mean(word, list(FACES) + ["CENTER"], cutoff=0.5)
        raise BlockError("E503", head.col, f"RADIUS {head.text}: the faces are INNER, CENTRE and OUTER",
                         guess or "INNER: the face toward the centre of the bend; OUTER: the face away from it")
    if face != word and word != "CENTER":
        raise BlockError("E503", head.col, f"RADIUS {head.text} is not one of its faces; write: RADIUS {face}",
                         f"RADIUS {face} measures the radii on the {face_words(face)}")
    return face


def face_words(face: str) -> str:
    """A face as a shop says it."""
    return {"INNER": "inner face", "CENTRE": "centre line", "OUTER": "outer face"}[face]


def check_identity(curve: Curve, shown: str, machine: str, material: Material, section: Section, col: int) -> None:
    """E508 unless ``curve`` was learnt on this machine, material and section."""
    from rbcnc.forming.curve import identity
    from rbcnc.store.document import describe

    if curve.key() != identity(machine, material.name, section.to_json()):
        raise BlockError(
            "E508",
            col,
            f"curve {shown} belongs to {describe(curve)}",
            f"this program bends {material.name} {section.describe()} on {machine}",
        )


def _check_curve(state: SetupState, full: str, shown: str, col: int) -> None:
    """A CURVE file must read, and belong to this machine, material and section when they are known."""
    from rbcnc.forming.materials import FormingError
    from rbcnc.machine.profile import ProfileError
    from rbcnc.store.curves import read_curve

    try:
        try:
            travel = state.machine.rolls.travel
        except ProfileError:
            travel = None
        curve = read_curve(full, travel)
    except FormingError as exc:
        raise BlockError("E508", col, str(exc).replace(full, shown)) from None
    if state.material is None or state.section is None:
        return  # checked again at the first cycle, when all three are known
    try:
        machine = state.machine.name
    except ProfileError:
        return
    check_identity(curve, shown, machine, state.material, state.section, col)
