"""A part's centre line from a DXF drawing (ezdxf), chained end to end.

LINE, ARC, CIRCLE, LWPOLYLINE and POLYLINE (with bulges) become exact lines
and arcs; SPLINE and ELLIPSE become fine polylines whose curvature varies (the
program fits them with constant-radius stretches).  Pieces are chained end to
end within ``SNAP`` (0.01 mm); a gap, a branch, an overlap, a corner, a 3D
entity or a zero-length one is a :class:`DrawingError` naming the entity's
handle and where, in drawing units converted to mm.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any

SNAP = 0.01  # mm: ends closer than this are one point
CORNER_DEG = 0.5  # a joint turning more than this is a corner, not a tangent
MAX_BYTES = 64 * 1024 * 1024
MAX_ENTITIES = 25_000  # DXF objects (group code 0) a drawing of one part may hold; counted before ezdxf reads it
MAX_COORDINATE = 1e7  # mm (10 km): past this a coordinate is not a part's
NAMED_UNITS = {"mm": (1.0, "mm"), "cm": (10.0, "cm"), "m": (1000.0, "m"), "in": (25.4, "inches"),
               "ft": (304.8, "feet")}  # --units: what the user says the drawing is drawn in
PLAUSIBLE_MM = (10.0, 50_000.0)  # a bent part's developed length: a part outside this is read in the wrong units
UNITS = {0: (1.0, "unitless (taken as mm)"), 1: (25.4, "inches"), 2: (304.8, "feet"), 4: (1.0, "mm"),
         5: (10.0, "cm"), 6: (1000.0, "m"), 8: (0.0000254, "microinches"), 9: (0.0254, "mils")}


class DrawingError(ValueError):
    """A drawing rbcnc cannot take a centre line from (the message says where and why)."""


@dataclass(frozen=True, slots=True)
class Piece:
    """A line (``center`` None) or an arc from ``start`` to ``end``, in mm, along the chain."""

    start: tuple[float, float]
    end: tuple[float, float]
    handle: str
    kind: str  # the DXF entity type it came from
    center: tuple[float, float] | None = None
    radius: float = 0.0
    ccw: bool = True  # an arc's direction from start to end
    free: bool = False  # part of a spline/ellipse: variable curvature

    @property
    def length(self) -> float:
        if self.center is None:
            return math.dist(self.start, self.end)
        return self.radius * abs(self.sweep)

    @property
    def sweep(self) -> float:
        """Signed turning angle, radians (+: to the left)."""
        if self.center is None:
            return 0.0
        a0 = math.atan2(self.start[1] - self.center[1], self.start[0] - self.center[0])
        a1 = math.atan2(self.end[1] - self.center[1], self.end[0] - self.center[0])
        turn = (a1 - a0) % (2 * math.pi) if self.ccw else -((a0 - a1) % (2 * math.pi))
        if abs(turn) < 1e-12 and math.dist(self.start, self.end) < SNAP:
            turn = 2 * math.pi if self.ccw else -2 * math.pi  # a full circle
        return turn

    def reversed(self) -> Piece:
        return Piece(self.end, self.start, self.handle, self.kind, self.center, self.radius, not self.ccw, self.free)

    def heading_at_start(self) -> float:
        return self._heading(self.start, True)

    def heading_at_end(self) -> float:
        return self._heading(self.end, False)

    def _heading(self, point: tuple[float, float], start: bool) -> float:
        if self.center is None:
            return math.atan2(self.end[1] - self.start[1], self.end[0] - self.start[0])
        radial = math.atan2(point[1] - self.center[1], point[0] - self.center[0])
        return radial + (math.pi / 2 if self.ccw else -math.pi / 2)

    def points(self, step: float) -> list[tuple[float, float]]:
        """Points along the piece at about ``step`` mm (both ends included)."""
        count = max(1, int(math.ceil(self.length / step)))
        if self.center is None:
            return [(self.start[0] + (self.end[0] - self.start[0]) * i / count,
                     self.start[1] + (self.end[1] - self.start[1]) * i / count) for i in range(count + 1)]
        a0 = math.atan2(self.start[1] - self.center[1], self.start[0] - self.center[0])
        sweep = self.sweep
        return [(self.center[0] + self.radius * math.cos(a0 + sweep * i / count),
                 self.center[1] + self.radius * math.sin(a0 + sweep * i / count)) for i in range(count + 1)]


@dataclass(slots=True)
class Drawing:
    path: str
    pieces: list[Piece]  # chained, in order, oriented along the chain
    closed: bool
    units: str
    scale: float  # mm per drawing unit
    layers: list[str] = field(default_factory=list)
    ignored: list[str] = field(default_factory=list)  # what was not read, and why
    joined: list[str] = field(default_factory=list)  # each gap --join closed: how wide, between what, where
    join: float = 0.01  # mm: ends closer than this were joined
    held: tuple[float, float, tuple[float, float]] | None = None  # rbcnc's export: (leading, trailing mm held, where
    #   the leading end lies, mm): the line holds the ends the machine held the part by


def _where(point: tuple[float, float]) -> str:
    return f"({point[0]:.3f}, {point[1]:.3f})"


def read(path: str, layer: str | None = None, units: str | None = None, blocks: bool = True,
         join: float | None = None) -> Drawing:
    """Read ``path`` and chain its centre line (all layers, or only ``layer``); ``units`` (mm, cm, m, in,
    ft) overrides what the drawing's header says; ``blocks``: a part inside a block (INSERT) is read
    exploded, with the INSERT's position, rotation, scale and mirror (ezdxf's virtual entities)."""
    import ezdxf
    from ezdxf import recover

    try:
        size = os.path.getsize(path)
    except OSError as exc:
        raise DrawingError(f"{path}: cannot be read: {exc.strerror or exc}") from None
    if size > MAX_BYTES:
        raise DrawingError(f"{path}: {size} bytes is more than a drawing of one part needs ({MAX_BYTES})")
    try:
        with open(path, "rb") as handle:  # read once: counted here, searched for $INSUNITS below
            data = handle.read(MAX_BYTES + 1)
    except OSError as exc:
        raise DrawingError(f"{path}: cannot be read: {exc.strerror or exc}") from None
    _count_objects(data, path)
    try:
        try:  # the strict reader is fast; recover mode reads what it refuses, and audits it
            doc, auditor = ezdxf.readfile(path), None
        except Exception:
            doc, auditor = recover.readfile(path)
    except ezdxf.DXFStructureError as exc:
        raise DrawingError(f"{path}: is not a readable DXF drawing: its structure is broken{_near(exc)}") from None
    except Exception as exc:  # ezdxf's readers raise many kinds on junk; none may reach the user as a traceback
        raise DrawingError(f"{path}: is not a readable DXF drawing ({type(exc).__name__}{_near(exc)})") from None
    if auditor is not None and auditor.has_errors:
        raise DrawingError(f"{path}: the drawing has {len(auditor.errors)} error(s) ezdxf cannot repair "
                           f"(the first: code {auditor.errors[0].code})")
    stated = b"$INSUNITS" in data  # ezdxf fills a missing header with its own defaults (metres): only the file's counts
    code = int(doc.header.get("$INSUNITS", 0) or 0) if stated else 0
    if units is not None:
        scale, unit_name = NAMED_UNITS[units]
        unit_name += " (--units)"
    elif code in UNITS:
        scale, unit_name = UNITS[code]
    else:
        raise DrawingError(f"{path}: its units ($INSUNITS {code}) are not ones rbcnc reads as lengths: say what it "
                           "is drawn in with --units mm|cm|m|in|ft")
    pieces: list[Piece] = []
    ignored: list[str] = []
    layers = sorted({e.dxf.layer for e in doc.modelspace()})
    if layer is not None:  # DXF layer names are case-insensitive: "part" is layer PART
        layer = next((name for name in layers if name.casefold() == layer.casefold()), layer)
    if layer is not None and layer not in layers:
        from rbcnc.text.suggest import did_you_mean

        guess = did_you_mean(layer, layers)
        raise DrawingError(f"{path}: no entity on layer {layer!r}; {guess + ' ' if guess else ''}"
                           f"the layers are {', '.join(layers) or 'none'}")
    inserts: list[str] = []
    plane = _Plane()  # this drawing's elevation, from its first point
    for entity in _exploded(doc.modelspace(), blocks, inserts, path):
        kind = entity.dxftype()
        if layer is not None and entity.dxf.layer.casefold() != layer.casefold():
            ignored.append(f"{kind} {entity.dxf.handle} on layer {entity.dxf.layer}")
            continue
        if kind not in LINE_KINDS or (kind == "POLYLINE" and not (entity.is_2d_polyline or entity.is_3d_polyline)):
            ignored.append(f"{'POLYLINE (a mesh)' if kind == 'POLYLINE' else kind} {entity.dxf.handle}")
            continue  # text, dimensions, hatches, points, faces, solids, infinite lines, …: not the part's line
        pieces.extend(_pieces(entity, scale, path, plane))
    if not pieces:
        blocked = f"; the part may be inside a block: INSERT {', '.join(inserts[:3])} (read without --no-blocks)" \
            if inserts and not blocks else ""
        held = left_out(ignored)
        raise DrawingError(f"{path}: no LINE, ARC, CIRCLE, LWPOLYLINE, POLYLINE, SPLINE or ELLIPSE to take a centre line from"
                           + (f" on layer {layer}" if layer else "")
                           + (f" (it holds only {held}, which are not lines of a part)" if held else "") + blocked)
    join = SNAP if join is None else max(join, SNAP)
    joined: list[str] = []
    chained, closed = chain(pieces, path, join, joined)
    length = sum(piece.length for piece in chained)
    if not PLAUSIBLE_MM[0] <= length <= PLAUSIBLE_MM[1]:
        said = "by --units" if units is not None else f"by its header ($INSUNITS {code})" if stated else "by default"
        def mm(value: float) -> str:
            return f"{value:,.0f}".replace(",", " ")

        other = ", ".join(f"--units {name}: {mm(length / scale * factor)} mm" for name, (factor, _) in NAMED_UNITS.items()
                          if factor != scale and PLAUSIBLE_MM[0] <= length / scale * factor <= PLAUSIBLE_MM[1])
        raise DrawingError(f"{path}: read in {unit_name.split(' (')[0]} ({said}), the part is {mm(length)} mm long, "
                           "which no bent part is; if it is drawn in other units, say so"
                           + (f" ({other})" if other else " with --units mm|cm|m|in|ft"))
    return Drawing(path, chained, closed, unit_name, scale, layers, ignored, joined, join, _held(doc, scale))


HELD_VARIABLE = "RBCNC_HELD_ENDS"  # a custom header property rbcnc's export writes: "leading,trailing,x,y" (mm)


def _held(doc: Any, scale: float) -> tuple[float, float, tuple[float, float]] | None:
    """The held ends rbcnc's own export says its lines include (its custom header property), else None."""
    try:
        if not doc.header.custom_vars.has_tag(HELD_VARIABLE):
            return None
        values = [float(v) for v in str(doc.header.custom_vars.get(HELD_VARIABLE)).split(",")[:4]]
    except (ValueError, TypeError, AttributeError):
        return None
    if len(values) != 4 or not all(math.isfinite(v) for v in values) or not 0 <= values[0] <= 1e4 \
            or not 0 <= values[1] <= 1e4:
        return None
    return values[0], values[1], (values[2] * scale, values[3] * scale)


def without_held_ends(drawing: Drawing) -> Drawing:
    """The drawing's line less the ends rbcnc's export says were held (an import adds them again as STOCK)."""
    if drawing.held is None or drawing.closed:
        return drawing
    leading, trailing, at = drawing.held
    pieces = list(drawing.pieces)
    if math.dist(pieces[-1].end, at) < math.dist(pieces[0].start, at):  # chained from the trailing end
        leading, trailing = trailing, leading
    total = sum(piece.length for piece in pieces)
    if leading + trailing >= total - 1.0:
        return drawing
    pieces = _cut_start(pieces, leading)
    pieces = [piece.reversed() for piece in reversed(_cut_start([p.reversed() for p in reversed(pieces)], trailing))]
    return Drawing(drawing.path, pieces, False, drawing.units, drawing.scale, drawing.layers, drawing.ignored,
                   drawing.joined, drawing.join, None)


def _cut_start(pieces: list[Piece], amount: float) -> list[Piece]:
    left = amount
    while pieces and left > 0:
        piece = pieces[0]
        if piece.length <= left + 1e-9:
            left -= piece.length
            pieces = pieces[1:]
            continue
        share = left / piece.length
        if piece.center is None:
            start = (piece.start[0] + (piece.end[0] - piece.start[0]) * share,
                     piece.start[1] + (piece.end[1] - piece.start[1]) * share)
        else:
            a0 = math.atan2(piece.start[1] - piece.center[1], piece.start[0] - piece.center[0]) + piece.sweep * share
            start = (piece.center[0] + piece.radius * math.cos(a0), piece.center[1] + piece.radius * math.sin(a0))
        pieces = [Piece(start, piece.end, piece.handle, piece.kind, piece.center, piece.radius, piece.ccw,
                        piece.free)] + pieces[1:]
        left = 0.0
    return pieces


LINE_KINDS = frozenset(("LINE", "ARC", "CIRCLE", "LWPOLYLINE", "POLYLINE", "SPLINE", "ELLIPSE"))  # (and INSERTs of them)


def left_out(ignored: list[str]) -> str:
    """What was left out, counted by kind: "2 TEXT, 1 DIMENSION" (entities on other layers count as such)."""
    counts: dict[str, int] = {}
    for item in ignored:
        kind = "entities on other layers" if " on layer " in item else item.rsplit(" ", 1)[0]
        counts[kind] = counts.get(kind, 0) + 1
    return ", ".join(f"{count} {kind}" for kind, count in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))


def _count_objects(data: bytes, path: str) -> None:
    """Refuse a drawing of more than ``MAX_ENTITIES`` objects before ezdxf spends seconds reading it: every
    DXF object (entity, vertex, table record) starts with a group code 0 line, counted in the raw bytes."""
    import re

    # a group code 0 line is followed by its object's type name; a value "0" (layer 0) by the next group code
    count = len(re.findall(rb"(?m)^[ \t]*0[ \t]*\r?\n[ \t]*[A-Za-z_$]", data))
    if count > MAX_ENTITIES:
        raise DrawingError(f"{path}: the drawing holds {count} objects, more than a drawing of one part needs "
                           f"({MAX_ENTITIES}): export only the part (or put it on a layer of its own and save that)")


MAX_BLOCK_DEPTH = 8  # blocks inside blocks


def _exploded(entities: Any, blocks: bool, inserts: list[str], path: str = "", depth: int = 0,
              prefix: str = "") -> Any:
    """The entities, each INSERT replaced by its block's entities placed as it places them (handles
    INSERT:n, so messages still point at the drawing); with ``blocks`` False the INSERTs stay (ignored)."""
    count = 0
    for entity in entities:
        if entity.dxftype() != "INSERT" or not blocks:
            if entity.dxftype() == "INSERT":
                inserts.append(str(entity.dxf.handle))
            yield entity
            continue
        handle = entity.dxf.handle or prefix
        if depth >= MAX_BLOCK_DEPTH:
            raise DrawingError(f"{path}: INSERT {handle}: blocks nest more than {MAX_BLOCK_DEPTH} deep")
        virtual = []
        for number, part in enumerate(entity.virtual_entities()):
            part.dxf.handle = f"{handle}:{number}"
            virtual.append(part)
            count += 1
            if count > MAX_ENTITIES:
                raise DrawingError(f"{path}: INSERT {handle}: its blocks hold more than {MAX_ENTITIES} entities")
        yield from _exploded(virtual, blocks, inserts, path, depth + 1, str(handle))


def _near(exc: Any) -> str:
    """Where ezdxf stopped reading — never what it read (a file's content stays out of messages)."""
    import re

    found = re.search(r"line (\d+)", str(exc))
    return f" near line {found.group(1)}" if found else ""


def _mirrored(entity: Any) -> bool:
    """The entity's OCS is the XY plane seen from below (extrusion (0, 0, -1)), as mirror operations and many
    exporters write it: its x runs the other way, and its arcs turn the other way."""
    extrusion = getattr(entity.dxf, "extrusion", None)
    return extrusion is not None and abs(extrusion[0]) <= 1e-9 and abs(extrusion[1]) <= 1e-9 and extrusion[2] < 0


def _flat(entity: Any, path: str) -> None:
    """A part's centre line lies in the drawing's XY plane (seen from above or, mirrored, from below)."""
    extrusion = getattr(entity.dxf, "extrusion", None)
    if entity.dxftype() in ("LINE", "SPLINE", "ELLIPSE"):  # world coordinates: the extrusion is no plane of theirs
        return
    if extrusion is not None and (abs(extrusion[0]) > 1e-9 or abs(extrusion[1]) > 1e-9):
        raise DrawingError(f"{path}: {entity.dxftype()} {entity.dxf.handle} is not in the XY plane (extrusion "
                           f"{tuple(round(v, 3) for v in extrusion)}): flatten the drawing to 2D first")


def _sane(values: tuple[float, ...], entity: Any, path: str) -> None:
    """A coordinate or radius a part can have: finite, and within ``MAX_COORDINATE`` of the origin."""
    for value in values:
        if not math.isfinite(value) or abs(value) > MAX_COORDINATE:
            shown = "not a number" if math.isnan(value) else "infinite" if math.isinf(value) else f"{value:.3g} mm"
            raise DrawingError(f"{path}: {entity.dxftype()} {entity.dxf.handle} has a coordinate or radius that is "
                               f"{shown} (a part lies within {MAX_COORDINATE:.0e} mm of the origin): the drawing is "
                               "damaged, or its units are not what it says")


class _Plane:
    """One drawing's elevation: a part drawn in a plane parallel to XY at a constant z is planar; a z that
    differs from the first one seen is a 3D drawing."""

    def __init__(self) -> None:
        self.z: float | None = None

    def check(self, z: float, entity: Any, path: str, where: str) -> None:
        if self.z is None:
            self.z = z
        elif abs(z - self.z) > 1e-6:
            raise DrawingError(f"{path}: {entity.dxftype()} {entity.dxf.handle} is 3D (z = {z:g}{where}, where the "
                               f"rest lies at z = {self.z:g}): flatten the drawing to 2D first")


def _point(vec: Any, scale: float, entity: Any, path: str, plane: _Plane) -> tuple[float, float]:
    _sane(tuple(float(v) for v in vec), entity, path)
    if len(vec) > 2:
        plane.check(float(vec[2]), entity, path, f" at ({vec[0]:.3f}, {vec[1]:.3f})")
    point = (float(vec[0]) * scale, float(vec[1]) * scale)
    _sane(point, entity, path)
    return point


def _pieces(entity: Any, scale: float, path: str, plane: _Plane) -> list[Piece]:
    from ezdxf.math import bulge_to_arc

    kind = entity.dxftype()
    handle = entity.dxf.handle
    _flat(entity, path)
    out: list[Piece] = []
    if kind == "LINE":
        out.append(Piece(_point(entity.dxf.start, scale, entity, path, plane), _point(entity.dxf.end, scale, entity, path, plane),
                         handle, kind))
    elif kind in ("ARC", "CIRCLE"):
        center = _point(entity.dxf.center, scale, entity, path, plane)
        radius = float(entity.dxf.radius) * scale
        start_deg = float(entity.dxf.start_angle) if kind == "ARC" else 0.0  # a CIRCLE has no angles: all of it
        end_deg = float(entity.dxf.end_angle) if kind == "ARC" else 360.0
        _sane((radius, start_deg, end_deg), entity, path)
        a0, a1 = math.radians(start_deg), math.radians(end_deg)
        mirror = _mirrored(entity)
        if mirror:  # seen from below: x = -x_ocs, an angle a is pi - a, counterclockwise is clockwise
            center, a0, a1 = (-center[0], center[1]), math.pi - a0, math.pi - a1
        start = (center[0] + radius * math.cos(a0), center[1] + radius * math.sin(a0))
        end = (center[0] + radius * math.cos(a1), center[1] + radius * math.sin(a1))
        out.append(Piece(start, end, handle, kind, center, radius, not mirror))
    elif kind in ("LWPOLYLINE", "POLYLINE"):
        if kind == "POLYLINE" and not (entity.is_2d_polyline or entity.is_3d_polyline):
            raise DrawingError(f"{path}: POLYLINE {handle} is a mesh or a polyface, not a line")
        if kind == "LWPOLYLINE":
            vertices = [(x, y, b) for x, y, _, _, b in entity.get_points("xyseb")]
            closed = entity.closed
            plane.check(float(entity.dxf.get("elevation", 0.0)), entity, path, "")
        else:
            vertices = []
            for vertex in entity.vertices:
                location = vertex.dxf.location
                plane.check(float(location[2]), entity, path, "")
                vertices.append((location[0], location[1], vertex.dxf.get("bulge", 0.0)))
            closed = entity.is_closed
        if _mirrored(entity):  # seen from below: x runs the other way, and so do the bulges' arcs
            vertices = [(-x, y, -b) for x, y, b in vertices]
        if closed and vertices:
            vertices.append((vertices[0][0], vertices[0][1], 0.0))
        for x, y, bulge in vertices:
            _sane((float(x), float(y), float(bulge), float(x) * scale, float(y) * scale), entity, path)
        kept = vertices[:1]  # a repeated vertex (and a closed polyline's last one repeating the first) draws nothing
        for vertex in vertices[1:]:
            if math.dist((vertex[0] * scale, vertex[1] * scale), (kept[-1][0] * scale, kept[-1][1] * scale)) < SNAP:
                # the segment from here on is the later vertex's: its bulge draws; the zero-length one's draws nothing
                kept[-1] = (kept[-1][0], kept[-1][1], vertex[2])
                continue
            kept.append(vertex)
        vertices = kept
        for (x0, y0, bulge), (x1, y1, _) in zip(vertices, vertices[1:]):
            p0, p1 = (x0 * scale, y0 * scale), (x1 * scale, y1 * scale)
            if abs(bulge) < 1e-12:
                out.append(Piece(p0, p1, handle, kind))
            else:
                center, _, _, radius = bulge_to_arc(p0, p1, bulge)
                out.append(Piece(p0, p1, handle, kind, (float(center[0]), float(center[1])), float(radius), bulge > 0))
    elif kind in ("SPLINE", "ELLIPSE"):
        points = [_point(v, scale, entity, path, plane) for v in _flattened(entity, 0.002 / max(scale, 1e-9), path)]
        for p0, p1 in zip(points, points[1:]):
            if math.dist(p0, p1) > 1e-9:
                out.append(Piece(p0, p1, handle, kind, free=True))
    else:
        return []
    for piece in out:
        if piece.length < SNAP and not (piece.center is not None and abs(piece.sweep) > 1.0):
            raise DrawingError(f"{path}: {kind} {handle} at {_where(piece.start)} has zero length: delete it")
    return out


def _flattened(entity: Any, distance: float, path: str) -> list[Any]:
    """A spline's or an ellipse's points within ``distance`` of the curve (drawing units).  A spline drawn
    through fit points that repeat (CAD programs write a closing or a double-clicked point twice) is fitted
    through the distinct ones: the curve the user drew, which ezdxf's own fit cannot make of a repeated point."""
    handle = entity.dxf.handle
    try:
        if entity.dxftype() == "SPLINE" and entity.fit_point_count() >= 2:
            fit = [tuple(float(v) for v in point) for point in entity.fit_points]
            distinct = fit[:1]
            for point in fit[1:]:
                if math.dist(point, distinct[-1]) > 1e-9 * max(1.0, abs(point[0]), abs(point[1])):
                    distinct.append(point)
            if len(distinct) < 2:
                raise DrawingError(f"{path}: SPLINE {handle} has all its fit points in one place: delete it")
            if len(distinct) != len(fit):
                entity = entity.copy()  # the drawing's own spline, through its distinct fit points
                entity.fit_points = distinct
        return list(entity.flattening(distance))
    except DrawingError:
        raise
    except (ArithmeticError, ValueError, IndexError) as exc:  # ezdxf's math on a degenerate curve
        raise DrawingError(f"{path}: {entity.dxftype()} {handle} cannot be followed ({type(exc).__name__}: its "
                           "points or knots are degenerate): redraw it, or save it as a polyline") from None


def _not_one_chain(pieces: list[Piece], ends: dict[int, list[tuple[int, bool]]], loose: list[int], path: str,
                   join: float = SNAP) -> str:
    """Why the pieces are not one chain: the separate parts they make (each with its entities and length), and
    the gaps between *different* parts, smallest first (the two ends of one part are no gap)."""
    parent = list(range(len(pieces)))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for users in ends.values():  # pieces that share a joint are one line
        for (a, _), (b, _) in zip(users, users[1:]):
            parent[root(a)] = root(b)
    lines: dict[int, list[int]] = {}
    for index in range(len(pieces)):
        lines.setdefault(root(index), []).append(index)
    ends_of = []  # (point, its line, the piece's name)
    for joint in loose:
        index, at_start = ends[joint][0]
        piece = pieces[index]
        ends_of.append((piece.start if at_start else piece.end, root(index), f"{piece.kind} {piece.handle}"))
    gaps: dict[frozenset, tuple[float, str]] = {}
    import numpy as np  # (ezdxf has imported it already)

    xy = np.array([point for point, _, _ in ends_of], dtype=float)
    line_of = np.array([line for _, line, _ in ends_of])
    for pa, la, na in ends_of[:64]:  # bounded: the nearest end of another line, for the first ends
        # numpy finds the nearest few among tens of thousands of ends; math.dist then picks among them exactly
        # as over all of them (ties by point, then name)
        near = np.hypot(xy[:, 0] - pa[0], xy[:, 1] - pa[1])
        near[line_of == la] = np.inf
        nearest = float(near.min())
        if nearest == math.inf:  # every loose end is this line's own
            continue
        distance, pb, nb = min((math.dist(pa, ends_of[i][0]), ends_of[i][0], ends_of[i][2])
                               for i in np.flatnonzero(near <= nearest * (1 + 1e-9) + 1e-12))
        gaps[frozenset((pa, pb))] = (distance, f"{distance:.3f} mm between {na} at {_where(pa)} and {nb} at "
                                               f"{_where(pb)}")
    shown = [text for _, text in sorted(gaps.values())[:3]]
    count = len(lines)
    parts = []
    for members in sorted(lines.values(), key=lambda found: -sum(pieces[i].length for i in found))[:5]:
        names = []
        for i in members:
            name = f"{pieces[i].kind} {pieces[i].handle}"
            if name not in names:
                names.append(name)
        length = sum(pieces[i].length for i in members)
        parts.append(f"{', '.join(names[:4])}{' …' if len(names) > 4 else ''} ({length:.1f} mm)")
    listed = "; ".join(f"{number}: {text}" for number, text in enumerate(parts, 1)) + (" …" if count > 5 else "")
    smallest = min((distance for distance, _ in gaps.values()), default=math.inf)
    suggest = f"; --join {math.ceil(smallest * 1000 * 1.2) / 1000:g} joins the nearest" if smallest <= 5.0 else ""
    return (f"{path}: the drawing holds {count} separate parts, not one chain — {listed}. The nearest ends of "
            f"different parts: " + "; ".join(shown) + f" (ends closer than {join:g} mm join; --join MM joins "
            f"ends closer than MM{suggest}). Choose the part's layer with --layer, or draw it as one line")


def chain(pieces: list[Piece], path: str, join: float = SNAP, joined: list[str] | None = None
          ) -> tuple[list[Piece], bool]:
    """Order and orient the pieces into one chain; (pieces, closed).  Ends closer than ``join`` mm are one
    point; each gap wider than SNAP that this closes is said in ``joined``."""
    def cell(point: tuple[float, float]) -> tuple[int, int]:
        return (round(point[0] / join), round(point[1] / join))

    ends: dict[int, list[tuple[int, bool]]] = {}  # a joint (its first point's number) -> the pieces ending there
    joints: list[tuple[float, float]] = []
    cells: dict[tuple[int, int], list[int]] = {}

    closed_gaps: list[tuple[float, tuple[float, float], int, int]] = []  # (width, where, joint, piece)
    naming: list[int] = [-1]  # the piece whose ends are being placed

    def near(point: tuple[float, float]) -> int:
        """The joint within ``join`` of ``point`` (as measured: not a grid's cell), or a new one."""
        k = cell(point)
        for dx in (-1, 0, 1):  # a point on a cell's edge may round either way
            for dy in (-1, 0, 1):
                for joint in cells.get((k[0] + dx, k[1] + dy), ()):
                    distance = math.dist(point, joints[joint])
                    if distance <= join:
                        if distance > SNAP and naming[0] >= 0:
                            closed_gaps.append((distance, point, joint, naming[0]))
                        return joint
        joints.append(point)
        cells.setdefault(k, []).append(len(joints) - 1)
        return len(joints) - 1

    seen_pairs: dict[tuple[int, int, int, tuple[int, int]], str] = {}
    for index, piece in enumerate(pieces):
        naming[0] = index
        a, b = near(piece.start), near(piece.end)
        ends.setdefault(a, []).append((index, True))
        ends.setdefault(b, []).append((index, False))
        middle = piece.points(max(piece.length / 2, SNAP))[1] if piece.length > 0 else piece.start
        pair = (min(a, b), max(a, b), round(piece.length / SNAP), cell(middle))  # two semicircles: not one twice
        if pair in seen_pairs and not piece.free:
            raise DrawingError(f"{path}: {piece.kind} {piece.handle} and {seen_pairs[pair]} overlap from "
                               f"{_where(piece.start)} to {_where(piece.end)}: keep one")
        seen_pairs[pair] = f"{piece.kind} {piece.handle}"
    for users in ends.values():
        if len(users) > 2:
            names = ", ".join(f"{pieces[i].kind} {pieces[i].handle}" for i, _ in users)
            where = pieces[users[0][0]].start if users[0][1] else pieces[users[0][0]].end
            raise DrawingError(f"{path}: the line branches at {_where(where)} ({names}): a part is one chain")
    naming[0] = -1
    if joined is not None:
        for width, where, joint, index in sorted(closed_gaps, key=lambda gap: -gap[0])[:50]:
            other = next((pieces[i] for i, _ in ends.get(joint, ()) if i != index), None)
            between = f"{pieces[index].kind} {pieces[index].handle}" + (
                f" and {other.kind} {other.handle}" if other is not None else "")
            joined.append(f"{width:.3f} mm between {between} at {_where(where)}")
    loose = [p for p, users in ends.items() if len(users) == 1]
    closed = not loose
    if len(loose) > 2:
        raise DrawingError(_not_one_chain(pieces, ends, loose, path, join))
    start_key = loose[0] if loose else near(pieces[0].start)
    # start an open chain at its leftmost end (a stable, readable choice)
    if len(loose) == 2:
        def coordinate(k: int) -> tuple[float, float]:
            index, at_start = ends[k][0]
            point = pieces[index].start if at_start else pieces[index].end
            return (point[0], point[1])
        start_key = min(loose, key=coordinate)
    ordered: list[Piece] = []
    used = [False] * len(pieces)
    current = start_key
    for _ in range(len(pieces)):
        nxt = next(((i, s) for i, s in ends[current] if not used[i]), None)
        if nxt is None:
            break
        index, at_start = nxt
        used[index] = True
        piece = pieces[index] if at_start else pieces[index].reversed()
        ordered.append(piece)
        current = near(piece.end)
    if not all(used):
        missing = next(pieces[i] for i, u in enumerate(used) if not u)
        raise DrawingError(f"{path}: the line is not one chain: {missing.kind} {missing.handle} at "
                           f"{_where(missing.start)} is not connected to the rest")
    for before, after in zip(ordered, ordered[1:] + ([ordered[0]] if closed else [])):
        if before.free and after.free and before.handle == after.handle:
            continue  # within one spline or ellipse: its flattening's own joints; where it meets another, a corner counts
        turn = (after.heading_at_start() - before.heading_at_end() + math.pi) % (2 * math.pi) - math.pi
        if abs(math.degrees(turn)) > CORNER_DEG:
            raise DrawingError(f"{path}: a corner of {abs(math.degrees(turn)):.1f}° at {_where(before.end)} between "
                               f"{before.kind} {before.handle} and {after.kind} {after.handle}: a bent profile has no "
                               "corners (its arcs and straights meet tangentially)")
    return ordered, closed
