"""Cross-sections as stacks of rectangles across the depth H of the bending plane.

y runs from 0 (the inner face of the bend: the side toward the centre of
curvature) to H.  A section is the list of (y0, y1, width) bands; a tube is
sliced into thin bands of the exact area.  Stresses over a band are integrated
exactly (rbcnc.forming.springback), which is why rectangles reproduce Gardiner's
closed form to rounding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .materials import FormingError

KINDS = {
    "RECT": ("H", "B"),
    "Z": ("H", "B", "T"),
    "CHANNEL": ("H", "B", "T"),
    "TEE": ("H", "B", "T"),
    "ANGLE": ("H", "B", "T"),
    "BOX": ("H", "B", "T"),
    "TUBE": ("D", "T"),
}
TUBE_BANDS = 400


@dataclass(frozen=True, slots=True)
class Section:
    kind: str
    dims: tuple[tuple[str, float], ...]  # in KINDS order
    bands: tuple[tuple[float, float, float], ...]  # (y0, y1, width)
    # depth, area, centroid, inertia: summed over the bands once (the springback integration asks for them
    # tens of thousands of times in a program of many radii)
    _props: tuple[float, float, float, float] = field(init=False, repr=False, compare=False, hash=False)
    _hash: int = field(init=False, repr=False, compare=False, hash=False)

    def __hash__(self) -> int:  # once: a tube's 400 bands are a key of every table and cache
        return self._hash

    def __post_init__(self) -> None:
        bands = self.bands
        area = sum((y1 - y0) * w for y0, y1, w in bands)
        centroid = sum((y1 * y1 - y0 * y0) / 2 * w for y0, y1, w in bands) / area if area > 0 else 0.0
        inertia = sum(w * ((y1 - centroid) ** 3 - (y0 - centroid) ** 3) / 3 for y0, y1, w in bands)
        depth = max((b[1] for b in bands), default=0.0)
        object.__setattr__(self, "_props", (depth, area, centroid, inertia))
        object.__setattr__(self, "_hash", hash((self.kind, self.dims, bands)))

    @property
    def depth(self) -> float:
        return self._props[0]

    def dim(self, name: str) -> float:
        return dict(self.dims)[name]

    @property
    def area(self) -> float:
        return self._props[1]

    @property
    def centroid(self) -> float:
        """Elastic neutral axis, from the inner face."""
        return self._props[2]

    @property
    def inertia(self) -> float:
        """Second moment of area about the elastic neutral axis, mm⁴."""
        return self._props[3]

    @property
    def plastic_axis(self) -> float:
        """The fully plastic neutral axis (halves the area), from the inner face."""
        half = self.area / 2
        below = 0.0
        for y0, y1, w in self.bands:
            band = (y1 - y0) * w
            if below + band >= half:
                return y0 + (half - below) / w
            below += band
        return self.depth

    def to_neutral(self, face: str, radius: float) -> float:
        """The neutral-axis radius of a bend whose ``face`` ("INNER", "CENTRE", "OUTER") has ``radius``:
        the inner face lies ``centroid`` inside the neutral axis, the outer face ``depth - centroid`` outside."""
        if face == "INNER":
            return radius + self.centroid
        if face == "OUTER":
            return radius - (self.depth - self.centroid)
        return radius

    def from_neutral(self, face: str, radius: float) -> float:
        """The radius of ``face`` of a bend whose neutral axis has ``radius``."""
        return radius - (self.to_neutral(face, radius) - radius)

    def describe(self) -> str:
        return " ".join([self.kind] + [f"{k}={v:g}" for k, v in self.dims])

    def to_json(self) -> dict:
        return {"kind": self.kind, **{k: v for k, v in self.dims}}


def section(kind: str, dims: dict[str, float]) -> Section:
    """Build a section from its kind and dimension words (mm)."""
    kind = kind.strip().upper()
    if kind not in KINDS:
        from rbcnc.text.suggest import did_you_mean

        guess = did_you_mean(kind, KINDS)
        raise FormingError(f"unknown section kind {kind!r}; {guess + ' The' if guess else 'the'} kinds are {', '.join(KINDS)}")
    wanted = KINDS[kind]
    dims = {k.upper(): float(v) for k, v in dims.items()}
    missing = [w for w in wanted if w not in dims]
    if missing and kind == "TUBE" and "H" in dims:
        raise FormingError(f"SECTION TUBE is a round tube (D= T=); a rectangular tube is SECTION BOX "
                           f"H={dims['H']:g} B={dims.get('B', dims['H']):g} T={dims.get('T', 2):g}")
    if missing:
        raise FormingError(f"SECTION {kind} needs {' '.join(w + '=' for w in missing)} (it takes {' '.join(wanted)})")
    extra = [k for k in dims if k not in wanted]
    if extra:
        box = (f"; a rectangular tube is SECTION BOX H={dims.get('H', 40):g} B={dims.get('B', 20):g} "
               f"T={dims.get('T', 2):g}" if kind == "TUBE" and {"H", "B"} & set(extra) else "")
        raise FormingError(f"SECTION {kind} takes {' '.join(wanted)}, not {' '.join(extra)}{box}")
    for name in wanted:
        if not dims[name] > 0 or not math.isfinite(dims[name]):
            raise FormingError(f"SECTION {kind} {name}= must be a positive length, not {dims[name]:g}")
    return Section(kind, tuple((w, dims[w]) for w in wanted), _bands(kind, dims))


def _bands(kind: str, d: dict[str, float]) -> tuple[tuple[float, float, float], ...]:
    if kind == "RECT":
        return ((0.0, d["H"], d["B"]),)
    if kind == "TUBE":
        return _tube(d["D"], d["T"])
    h, b, t = d["H"], d["B"], d["T"]
    if kind in ("Z", "CHANNEL", "BOX"):
        if not 2 * t < h:
            raise FormingError(f"SECTION {kind}: T= ({t:g}) must be less than half of H= ({h:g})")
        if not t < b or (kind == "BOX" and not 2 * t < b):
            raise FormingError(f"SECTION {kind}: T= ({t:g}) is too thick for B= ({b:g})")
        web = 2 * t if kind == "BOX" else t
        return ((0.0, t, b), (t, h - t, web), (h - t, h, b))
    if not t < h or not t < b:
        raise FormingError(f"SECTION {kind}: T= ({t:g}) must be less than H= ({h:g}) and B= ({b:g})")
    if kind == "TEE":  # flange on the outer face, web toward the centre of curvature
        return ((0.0, h - t, t), (h - t, h, b))
    # ANGLE: the B leg on the inner face
    return ((0.0, t, b), (t, h, t))


def _tube(diameter: float, wall: float) -> tuple[tuple[float, float, float], ...]:
    if not 2 * wall < diameter:
        raise FormingError(f"SECTION TUBE: T= ({wall:g}) must be less than half of D= ({diameter:g})")
    outer, inner = diameter / 2, diameter / 2 - wall

    def under(radius: float, y: float) -> float:  # area of the disc below height y (from centre)
        y = max(-radius, min(radius, y))
        return radius * radius * math.asin(y / radius) + y * math.sqrt(radius * radius - y * y)

    bands = []
    # cosine spacing: thin bands where the width changes fastest
    edges = [outer * -math.cos(math.pi * i / TUBE_BANDS) for i in range(TUBE_BANDS + 1)]
    for y0, y1 in zip(edges, edges[1:]):
        area = (under(outer, y1) - under(outer, y0)) - (under(inner, y1) - under(inner, y0))
        bands.append((y0 + outer, y1 + outer, area / (y1 - y0)))
    return tuple(bands)


def parse_section(text: str) -> Section:
    """``"Z H=40 B=20 T=2"`` -> Section (the SECTION statement's words)."""
    parts = text.replace(",", " ").split()
    if not parts:
        raise FormingError("a section is a kind and its dimensions, e.g. \"Z H=40 B=20 T=2\"")
    dims = {}
    for part in parts[1:]:
        name, sep, value = part.partition("=")
        if not sep:
            raise FormingError(f"section dimension {part!r} is not NAME=value")
        try:
            dims[name.upper()] = float(value)
        except ValueError:
            raise FormingError(f"section dimension {part!r}: {value!r} is not a number") from None
    return section(parts[0], dims)
