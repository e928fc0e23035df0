"""Line charts written as SVG text directly: the part over its target without importing matplotlib.

`verify --plot PART.svg` and the console's verify page draw two panels of a few polylines, a grid, ticks
and a legend.  matplotlib takes most of a second to import and lay that out; this writes the same picture
in milliseconds (PNG still goes through matplotlib, figures.py).  Lines are thinned to at most
``MAX_POINTS`` points each by a stride (a part is simulated every 0.25 mm: thousands of points a line); on
a 900-pixel panel the stride stays under a pixel for parts up to 13 m, so the thinning cannot be seen.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from xml.sax.saxutils import escape

MAX_POINTS = 1500
COLOURS = {"C0": "#1f77b4", "C1": "#ff7f0e", "grey": "#808080"}
DASHES = {"-": None, "--": "6,4", ":": "1.5,3"}


@dataclass
class Line:
    xs: list[float]
    ys: list[float]
    style: str = "-"
    colour: str = "C0"
    label: str | None = None


@dataclass
class Panel:
    title: str = ""
    xlabel: str = ""
    ylabel: str = ""
    equal: bool = False  # one mm is one mm on both axes
    lines: list[Line] = field(default_factory=list)
    notes: list[tuple[float, float, str]] = field(default_factory=list)  # (x, y, text) above the point

    def line(self, xs, ys, style: str = "-", colour: str = "C0", label: str | None = None) -> None:
        self.lines.append(Line([float(v) for v in xs], [float(v) for v in ys], style, colour, label))


def nice_ticks(low: float, high: float, count: int = 6) -> list[float]:
    """Round tick values covering low … high (1, 2, 5 × 10^k steps)."""
    if not high > low:
        high = low + 1.0
    raw = (high - low) / count
    power = 10 ** math.floor(math.log10(raw))
    step = next(m * power for m in (1, 2, 5, 10) if m * power >= raw)
    first = math.ceil(low / step - 1e-9) * step
    ticks, value = [], first
    while value <= high + 1e-9 * step:
        ticks.append(0.0 if abs(value) < 1e-12 * step else value)
        value += step
    return ticks


def _label(value: float) -> str:
    text = f"{value:.6g}"
    return text.replace("-", "−")


def thinned(xs: list[float], ys: list[float]) -> tuple[list[float], list[float]]:
    """At most MAX_POINTS points, every stride-th and the last."""
    n = len(xs)
    if n <= MAX_POINTS:
        return xs, ys
    stride = max(1, n // MAX_POINTS)
    keep_x, keep_y = [xs[0]], [ys[0]]
    last = 0
    for i in range(stride, n - 1, stride):
        keep_x.append(xs[i])
        keep_y.append(ys[i])
        last = i
    if last != n - 1:
        keep_x.append(xs[-1])
        keep_y.append(ys[-1])
    return keep_x, keep_y


class Chart:
    """Panels stacked one above the other, as one SVG document."""

    def __init__(self, width: int = 1000, panel_height: int = 380) -> None:
        self.width = width
        self.panel_height = panel_height
        self.panels: list[Panel] = []

    def panel(self, **kwargs) -> Panel:
        made = Panel(**kwargs)
        self.panels.append(made)
        return made

    def svg(self) -> str:
        height = self.panel_height * len(self.panels)
        out = ['<?xml version="1.0" encoding="UTF-8"?>', f'<svg xmlns="http://www.w3.org/2000/svg" width="{self.width}" height="{height}" '
               f'viewBox="0 0 {self.width} {height}" font-family="DejaVu Sans, Arial, sans-serif" font-size="12">',
               f'<rect width="{self.width}" height="{height}" fill="white"/>']
        for index, panel in enumerate(self.panels):
            out.append(self._panel(panel, index * self.panel_height))
        out.append("</svg>")
        return "\n".join(out) + "\n"

    def _panel(self, panel: Panel, top: float) -> str:
        left, right, upper, lower = 80.0, 20.0, 34.0, 52.0
        w, h = self.width - left - right, self.panel_height - upper - lower
        xs = [v for line in panel.lines for v in line.xs if math.isfinite(v)] or [0.0, 1.0]
        ys = [v for line in panel.lines for v in line.ys if math.isfinite(v)] or [0.0, 1.0]
        x0, x1, y0, y1 = min(xs), max(xs), min(ys), max(ys)
        if x1 == x0:
            x1 = x0 + 1.0
        if y1 == y0:
            y0, y1 = y0 - 0.5, y1 + 0.5
        pad_y = (y1 - y0) * 0.08
        y0, y1 = y0 - pad_y, y1 + pad_y
        if panel.equal:  # widen the narrower span so that both axes have one scale
            scale = min(w / (x1 - x0), h / (y1 - y0))
            cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
            x0, x1 = cx - w / scale / 2, cx + w / scale / 2
            y0, y1 = cy - h / scale / 2, cy + h / scale / 2

        def px(x: float) -> float:
            return left + (x - x0) / (x1 - x0) * w

        def py(y: float) -> float:
            return top + upper + h - (y - y0) / (y1 - y0) * h

        parts = [f'<g><rect x="{left}" y="{top + upper}" width="{w}" height="{h}" fill="none" stroke="#333"/>']
        for tick in nice_ticks(x0, x1):
            x = px(tick)
            parts.append(f'<line x1="{x:.1f}" y1="{top + upper}" x2="{x:.1f}" y2="{top + upper + h}" '
                         'stroke="#000" stroke-opacity="0.12"/>')
            parts.append(f'<text x="{x:.1f}" y="{top + upper + h + 16}" text-anchor="middle">{_label(tick)}</text>')
        for tick in nice_ticks(y0, y1):
            y = py(tick)
            parts.append(f'<line x1="{left}" y1="{y:.1f}" x2="{left + w}" y2="{y:.1f}" '
                         'stroke="#000" stroke-opacity="0.12"/>')
            parts.append(f'<text x="{left - 6}" y="{y + 4:.1f}" text-anchor="end">{_label(tick)}</text>')
        parts.append(f'<clipPath id="clip{int(top)}"><rect x="{left}" y="{top + upper}" width="{w}" '
                     f'height="{h}"/></clipPath><g clip-path="url(#clip{int(top)})">')
        for line in panel.lines:
            lx, ly = thinned(line.xs, line.ys)
            points = " ".join(f"{px(a):.1f},{py(b):.1f}" for a, b in zip(lx, ly) if math.isfinite(a) and math.isfinite(b))
            dash = DASHES.get(line.style)
            parts.append(f'<polyline fill="none" stroke="{COLOURS.get(line.colour, line.colour)}" stroke-width="1.6"'
                         + (f' stroke-dasharray="{dash}"' if dash else "") + f' points="{points}"/>')
        parts.append("</g>")
        for x, y, text in panel.notes:
            parts.append(f'<text x="{px(x):.1f}" y="{py(y) - 8:.1f}" text-anchor="middle" font-size="10">'
                         f"{escape(text)}</text>")
        labelled = [line for line in panel.lines if line.label]
        for i, line in enumerate(labelled):  # the legend, top right
            y = top + upper + 16 + 16 * i
            xl = left + w - 250
            dash = DASHES.get(line.style)
            parts.append(f'<line x1="{xl}" y1="{y - 4}" x2="{xl + 28}" y2="{y - 4}" stroke-width="1.6" '
                         f'stroke="{COLOURS.get(line.colour, line.colour)}"' + (f' stroke-dasharray="{dash}"' if dash else "")
                         + "/>")
            parts.append(f'<text x="{xl + 34}" y="{y}">{escape(line.label or "")}</text>')
        parts.append(f'<text x="{left + w / 2}" y="{top + 22}" text-anchor="middle" font-size="14">'
                     f"{escape(panel.title)}</text>")
        parts.append(f'<text x="{left + w / 2}" y="{top + upper + h + 38}" text-anchor="middle">'
                     f"{escape(panel.xlabel)}</text>")
        parts.append(f'<text transform="translate({left - 52},{top + upper + h / 2}) rotate(-90)" '
                     f'text-anchor="middle">{escape(panel.ylabel)}</text></g>')
        return "\n".join(parts)
