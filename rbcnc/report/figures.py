"""Pictures: matplotlib with the Agg backend, saved atomically as PNG or SVG."""

from __future__ import annotations

import os


class PlotError(ValueError):
    """A picture that cannot be written (the message says why)."""


def image_format(out: str) -> str:
    ext = os.path.splitext(out)[1].lower().lstrip(".")
    if ext not in ("png", "svg"):
        raise PlotError(f"a plot file ends in .png or .svg, not {out!r}")
    return ext


def pyplot():
    """matplotlib.pyplot on the Agg backend (imported only by the commands that draw)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def render(fig, ext: str = "svg", dpi: int = 110) -> bytes:
    """``fig`` as PNG or SVG bytes (the figure is closed)."""
    import io

    plt = pyplot()
    buffer = io.BytesIO()
    try:
        fig.savefig(buffer, format=ext, dpi=dpi)
    finally:
        plt.close(fig)
    return buffer.getvalue()


def save(fig, out: str, dpi: int = 110) -> str:
    """Write ``fig`` to ``out`` whole or not at all (temporary file, then rename)."""
    from rbcnc.files.atomic import write_atomic

    write_atomic(out, render(fig, image_format(out), dpi))
    return out
