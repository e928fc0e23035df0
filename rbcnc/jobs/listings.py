"""What rbcnc knows, for people and for scripts: materials, section kinds, machines,
and the help topics built from the code's own tables (one source for the docs,
the listings and did-you-mean)."""

from __future__ import annotations

from typing import Any

SECTION_EXAMPLES = {
    "RECT": "SECTION RECT H=10 B=50",
    "Z": "SECTION Z H=40 B=20 T=2",
    "CHANNEL": "SECTION CHANNEL H=40 B=20 T=3",
    "TEE": "SECTION TEE H=40 B=30 T=4",
    "ANGLE": "SECTION ANGLE H=40 B=40 T=4",
    "BOX": "SECTION BOX H=40 B=30 T=2",
    "TUBE": "SECTION TUBE D=40 T=2",
}
DIMENSIONS = {"H": "depth in the bending plane", "B": "width (flange width)", "T": "wall thickness",
              "D": "outer diameter"}


class UnknownName(ValueError):
    """A name the library does not have (the message names the nearest and the known ones)."""


def _unknown(what: str, name: str, known: list[str]) -> UnknownName:
    from rbcnc.text.suggest import did_you_mean

    guess = did_you_mean(name, known)
    return UnknownName(f"unknown {what} {name!r}; {guess + ' ' if guess else ''}the {what}s are {', '.join(known)}")


def material_names() -> list[str]:
    from rbcnc.forming.materials import library

    return [m.name for m in library().values()]


def materials(name: str | None = None) -> list[dict[str, Any]]:
    from rbcnc.forming.materials import library

    found = []
    for m in library().values():
        if name is not None and m.name.upper() != name.strip().upper():
            continue
        found.append({"name": m.name, "modulus_gpa": m.modulus / 1000, "yield_mpa": m.yield_stress,
                      "hardening_mpa": m.hardening, "poisson": m.poisson, "source": m.source,
                      "plant": {"swift_n": m.swift_n, "swift_e0": m.swift_e0, "scatter_pct": m.scatter_pct}})
    if name is not None and not found:
        raise _unknown("material", name, material_names())
    return found


def sections() -> list[dict[str, Any]]:
    from rbcnc.forming.sections import KINDS

    return [{"kind": kind, "dimensions": {d: DIMENSIONS[d] for d in dims}, "example": SECTION_EXAMPLES[kind]}
            for kind, dims in KINDS.items()]


def section_kinds() -> list[str]:
    from rbcnc.forming.sections import KINDS

    return list(KINDS)


def machine_names() -> list[str]:
    from rbcnc.machine.profile import builtin_names

    return builtin_names()


def machines(name: str | None = None) -> list[dict[str, Any]]:
    from rbcnc.machine.profile import ProfileError, load_profile

    names = machine_names() if name is None else [name]
    found = []
    for each in names:
        try:
            profile = load_profile(each)
        except ProfileError as exc:
            if name is not None and each not in machine_names():
                raise _unknown("machine", name, machine_names()) from None
            raise UnknownName(str(exc)) from None
        rolls = profile.rolls
        found.append({
            "name": profile.name, "description": profile.description, "source": profile.source,
            "rolls": {"upper_diameter": rolls.upper_diameter, "lower_diameter": rolls.lower_diameter,
                      "side_diameter": rolls.side_diameter, "side_inclination_deg": rolls.inclination_deg,
                      "side_x0": rolls.x0, "travel": rolls.travel, "position_accuracy": rolls.accuracy},
            "axes": {axis: {"min": lim.min, "max": lim.max, "rate": lim.rate, "accel": lim.accel}
                     for axis, lim in profile.axes.items()},
            "limits": {"side_roll_force_kN": profile.side_roll_force_kn, "drive_torque_Nm": profile.drive_torque_nm,
                       "max_passes": profile.max_passes, "max_dwell_s": profile.max_dwell,
                       "max_cycle_time_s": profile.max_cycle_time, "min_margin": profile.min_margin},
            "clamp": {"default_force": profile.default_clamp_force, "feeding_minimum": profile.feeding_minimum,
                      "open_position": profile.open_position},
            "link": {"unit": profile.link.unit, "high_word_first": profile.link.high_word_first,
                     "bases": profile.link.bases, "offsets": profile.link.offsets, "scale": profile.link.scale},
        })
    return found


# ---------------------------------------------------------------------- help topics
def topic_codes() -> str:
    from rbcnc.interp.codes import TABLE

    lines = ["The G and M codes of .rbp (the full reference: docs/language.md)", ""]
    lines.append(f"{'code':<6}{'group':<11}{'words':<14}meaning")
    for code in TABLE:
        lines.append(f"{code.name:<6}{code.group:<11}{' '.join(code.words) or '—':<14}{code.meaning}")
    return "\n".join(lines)


def topic_diagnostics() -> str:
    from rbcnc.lang.diagnostics import CODES

    lines = ["Every diagnostic code (how much is reported: docs/diagnostics.md)", ""]
    lines += [f"{code}  {severity:<8} {title}" for code, (severity, title) in CODES.items()]
    return "\n".join(lines)


def topic_profile() -> str:
    from rbcnc.machine.profile import _KEYS

    lines = ["The fields of a machine profile (each explained in docs/machine-profile.md)", ""]
    for where, keys in _KEYS.items():
        lines.append(f"{where or '(top level)'}: {', '.join(keys)}")
    return "\n".join(lines)


def topic_language() -> str:
    from rbcnc.lang.parser import O_KEYWORDS, SETUP_KEYWORDS

    return "\n".join([
        "The .rbp language in one screen (the complete reference: docs/language.md)", "",
        "  a block per line: [/] [N…] words | #param = value | SETUP statement | O-word",
        "  words: G M F P Q R E L A Z U X1= X2=   values: 12.5  #1  #<name>  [expr]  SIN[30]",
        f"  setup statements: {' '.join(SETUP_KEYWORDS)}",
        f"  O-words: {' '.join(O_KEYWORDS)}",
        "  comments: ( … ) and ; …   operator messages: (MSG, text)",
        "  cycles: G70 [P] centring · G71 E1|E2 R [Q] pre-bend an end · G72 R [Q] [L|A] roll bending",
        "", "rbcnc help codes      the code table",
        "rbcnc help diagnostics  every diagnostic code",
        "rbcnc help profile      the machine profile's fields",
    ])


TOPICS = {"language": topic_language, "codes": topic_codes, "diagnostics": topic_diagnostics,
          "profile": topic_profile}
