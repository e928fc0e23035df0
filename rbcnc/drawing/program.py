"""A part program from a drawing's segments: what a CAM programmer would type.

MATERIAL, SECTION, STOCK (the developed length plus the machine's handling
allowance at each end), G70, a G71 pre-bend of each curved end, one G72 per
arc (R with A, or L where a pre-bend has taken the start or the end of it), R0
for the straights, M11, G28, M30 — each block with a comment that names the
drawing's entities it came from.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from .part import Segment, on_neutral_axis
from .reader import Drawing, DrawingError


@dataclass(frozen=True, slots=True)
class Imported:
    text: str
    developed_length: float
    stock_length: float
    leading_allowance: float
    segments: list[Segment]


def _num(value: float) -> str:
    text = f"{value:.3f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


HEADER = "; rbcnc import:"  # the line verify --against reads what the import read the drawing with from


def header(drawing: Drawing, contour: str, layer: str | None, tolerance_mm: float) -> str:
    """What the import read the drawing with, in the program, so that verify --against reads it the same."""
    units = {1.0: "mm", 10.0: "cm", 1000.0: "m", 25.4: "in", 304.8: "ft"}.get(drawing.scale)
    words = [f"contour={contour}", f"units={units}" if units else None, f"layer={layer}" if layer and
             layer.isprintable() and " " not in layer and "=" not in layer else None,
             f"tolerance_mm={tolerance_mm:g}", f"join_mm={drawing.join:g}"]
    return f"{HEADER} " + " ".join(word for word in words if word)


def read_header(lines: list[str]) -> dict[str, str]:
    """The import's header of a program (its first lines), as words; {} without one."""
    for line in lines[:12]:
        if line.startswith(HEADER):
            found = {}
            for word in line[len(HEADER):].split()[:8]:
                key, sep, value = word.partition("=")
                if sep and key in ("contour", "units", "layer", "tolerance_mm", "join_mm") and len(value) <= 64:
                    found[key] = value
            return found
    return {}


def write(drawing: Drawing, segments: list[Segment], material: str, section_text: str, machine: str = "jing2023",
          contour: str = "centre", layer: str | None = None, tolerance_mm: float = 0.2) -> Imported:
    """The program's text for ``segments`` (raises DrawingError when the parts do not fit the machine)."""
    from rbcnc.forming.materials import FormingError
    from rbcnc.forming.materials import material as library_material
    from rbcnc.forming.sections import parse_section
    from rbcnc.machine.profile import ProfileError, load_profile

    try:
        library_material(material)
        section = parse_section(section_text)
        profile = load_profile(machine)
    except (FormingError, ProfileError) as exc:
        raise DrawingError(str(exc)) from None
    drawn = segments  # as drawn: on the face the drawing shows (RADIUS names it, so the program reads as drawn)
    segments = on_neutral_axis(segments, section, contour, drawing.path)
    developed = sum(s.length for s in segments)
    lead, trail = profile.leading_allowance, profile.trailing_allowance
    stock = developed + lead + trail
    span = profile.rolls.x0 + profile.prebend_overlap
    name = os.path.basename(drawing.path)
    lines = [
        f"; imported by rbcnc from {name}" + (f", layer {layer}" if layer else "")
        + f": {len(segments)} segment(s), developed length {_num(developed)} mm",
        f"; drawing units: {drawing.units}" + ("" if drawing.scale == 1.0 else f", converted to mm (x{drawing.scale:g})"),
        header(drawing, contour, layer, tolerance_mm),
        "; the drawing shows " + {"centre": "the centre line (the neutral axis)",
                                  "inner": f"the inner face: its radii as drawn, the neutral axis {_num(section.centroid)} "
                                           "mm outside them",
                                  "outer": f"the outer face: its radii as drawn, the neutral axis "
                                           f"{_num(section.depth - section.centroid)} mm inside them"}[contour],
        f'MATERIAL "{material}"',
        f"SECTION {section_text.strip()}",
        f"STOCK LENGTH={_num(stock)}    (the part, plus {_num(lead)} mm at the leading end and {_num(trail)} mm "
        "at the trailing end to hold it by)",
    ]
    for gap in drawing.joined[:20]:
        lines.insert(3, f"; joined (--join {drawing.join:g}): {gap}")
    if drawing.closed:  # a ring: rolled whole, end to end; the ends held to bend it are its flats
        lines.insert(3, f"; a closed ring: the whole of it is rolled; the flats, {_num(lead)} mm at the leading "
                        f"end and {_num(trail)} mm at the trailing end, stay straight: cut them off to close it")
    if machine != "jing2023":
        lines.insert(3, f'MACHINE "{machine}"')
    if contour != "centre":
        lines.append(f"RADIUS {contour.upper()}         (the radii below are the {contour} face's, as drawn)")
    lines.append("G70                  (centre and clamp)")
    remaining = [s.length for s in segments]
    first, last = segments[0], segments[-1]
    lead_bend = first.kind == "arc" and first.length >= span
    trail_bend = last.kind == "arc" and last.length >= span and (len(segments) > 1 or first.length >= 2 * span)
    if lead_bend:
        lines.append(f"G71 E1 R{_num(drawn[0].radius)} Q{_num(lead)}   (pre-bend the leading end: "
                     f"{_where(first)})")
        remaining[0] -= span
    else:
        lines.append(f"G0 Z{_num(lead)}            (the part's start at the pinch)")
    if trail_bend:
        remaining[-1] -= span
    for index, (segment, length, as_drawn) in enumerate(zip(segments, remaining, drawn), 1):
        if length <= 0.01:
            continue
        whole = abs(length - segment.length) < 1e-9
        if segment.kind == "straight":
            lines.append(f"G72 R0 L{_num(length)}          (segment {index}: straight, {_where(segment)})")
        elif segment.kind == "clothoid":
            lines.append(f"G72 R{_num(as_drawn.radius)} K{_num(as_drawn.end_radius)} L{_num(length)}   (segment "
                         f"{index}: a changing radius, {_where(segment)})")
        elif whole:
            lines.append(f"G72 R{_num(as_drawn.radius)} A{_num(segment.sweep_deg)}   (segment {index}: arc, "
                         f"{_where(segment)})")
        else:
            lines.append(f"G72 R{_num(as_drawn.radius)} L{_num(length)}   (segment {index}: arc, the rest after the "
                         f"pre-bend, {_where(segment)})")
    if trail_bend:
        lines.append(f"G71 E2 R{_num(drawn[-1].radius)} Q{_num(trail)}   (pre-bend the trailing end: "
                     f"{_where(last)})")
    lines += ["M11", "G28", "M30"]
    return Imported("\n".join(lines) + "\n", developed, stock, lead, segments)


def _where(segment: Segment) -> str:
    handles = ", ".join(segment.handles[:3]) + (" …" if len(segment.handles) > 3 else "")
    return f"{segment.source} {handles}"
