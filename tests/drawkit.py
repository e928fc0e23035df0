"""Drawings for the tests and benches, as CAD programs write them."""

import math


def spiral(path, arcs: int, length: float, tightest: float, widest: float = 3000.0) -> None:
    """A spiral as CAD writes it: a polyline of ``arcs`` bulges over ``length`` mm, its curvature rising evenly
    from 1/``widest`` to 1/``tightest`` mm⁻¹ (mm, $INSUNITS 4)."""
    import ezdxf

    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = 4
    x = y = heading = 0.0
    points = []
    for index in range(arcs):
        curvature = 1 / widest + (1 / tightest - 1 / widest) * (index + 0.5) / arcs
        sweep = length / arcs * curvature
        chord = 2 / curvature * math.sin(sweep / 2)
        points.append((x, y, math.tan(sweep / 4)))
        x += chord * math.cos(heading + sweep / 2)
        y += chord * math.sin(heading + sweep / 2)
        heading += sweep
    points.append((x, y, 0.0))
    doc.modelspace().add_lwpolyline(points, format="xyb")
    doc.saveas(path)
