"""The simulated part for the CAD user: its centre line and its two faces, as DXF or SVG.

The inner face lies the neutral axis' distance from the inner face (the
section's centroid) toward the centre of curvature, the outer face the rest of
the depth away from it.  DXF: one LWPOLYLINE per line, on layers CENTRE, INNER
and OUTER (mm, $INSUNITS 4).  SVG: three polylines, 1 user unit = 1 mm.
"""

from __future__ import annotations

from typing import Any


def faces(part: Any, section: Any) -> dict[str, Any]:
    """(n, 2) points of the centre line and the two faces."""
    import numpy as np

    dx, dy = np.gradient(part.x, part.s), np.gradient(part.y, part.s)
    norm = np.hypot(dx, dy)
    nx, ny = -dy / norm, dx / norm  # to the left: toward the centre of a left-turning bend
    centre = np.column_stack([part.x, part.y])
    inner = centre + np.column_stack([nx, ny]) * section.centroid
    outer = centre - np.column_stack([nx, ny]) * (section.depth - section.centroid)
    return {"CENTRE": centre, "INNER": inner, "OUTER": outer}


def write(part: Any, section: Any, out: str, held: tuple[float, float] | None = None) -> str:
    """``held``: the ends (leading, trailing mm) the machine held the part by; a DXF says so in its header
    (reader.HELD_VARIABLE), so that rbcnc import reads the part without them and adds them again as stock,
    never twice."""
    lines = faces(part, section)
    lower = out.lower()
    if lower.endswith(".dxf"):
        import io

        import ezdxf

        from rbcnc.files.atomic import write_atomic

        from .reader import HELD_VARIABLE

        doc = ezdxf.new("R2010")
        doc.header["$INSUNITS"] = 4
        if held is not None:
            leading_end = lines["CENTRE"][0]
            doc.header.custom_vars.append(HELD_VARIABLE, f"{held[0]:g},{held[1]:g},{float(leading_end[0]):.6f},"
                                                         f"{float(leading_end[1]):.6f}")
        colours = {"CENTRE": 1, "INNER": 3, "OUTER": 5}
        for name, colour in colours.items():
            doc.layers.add(name, color=colour)
        msp = doc.modelspace()
        for name, points in lines.items():
            msp.add_lwpolyline([(float(x), float(y)) for x, y in points], dxfattribs={"layer": name})
        buffer = io.StringIO()
        doc.write(buffer)
        write_atomic(out, buffer.getvalue())
        return out
    if lower.endswith(".svg"):
        import numpy as np

        from rbcnc.files.atomic import write_atomic

        every = np.vstack(list(lines.values()))
        x0, y0 = every.min(axis=0) - 10
        x1, y1 = every.max(axis=0) + 10
        width, height = x1 - x0, y1 - y0
        styles = {"CENTRE": "stroke:#c00;stroke-dasharray:8 4", "INNER": "stroke:#060", "OUTER": "stroke:#006"}
        body = []
        for name, points in lines.items():
            text = " ".join(f"{x - x0:.3f},{y1 - y:.3f}" for x, y in points)  # y up, as in the drawing
            body.append(f'  <polyline id="{name.lower()}" fill="none" style="{styles[name]};stroke-width:1" points="{text}"/>')
        svg = (f'<?xml version="1.0" encoding="UTF-8"?>\n<svg xmlns="http://www.w3.org/2000/svg" '
               f'width="{width:.1f}mm" height="{height:.1f}mm" viewBox="0 0 {width:.3f} {height:.3f}">\n'
               + "\n".join(body) + "\n</svg>\n")
        write_atomic(out, svg)
        return out
    raise ValueError(f"{out}: write a .dxf or an .svg file")
