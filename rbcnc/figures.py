"""Pictures: matplotlib with the Agg backend, saved atomically as PNG or SVG."""

from __future__ import annotations

import os
import tempfile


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


def save(fig, out: str, dpi: int = 110) -> str:
    """Write ``fig`` to ``out`` whole or not at all (temporary file, then rename)."""
    plt = pyplot()
    ext = image_format(out)
    handle = tempfile.NamedTemporaryFile(dir=os.path.dirname(os.path.abspath(out)), prefix=".~", suffix="." + ext, delete=False)
    handle.close()
    try:
        fig.savefig(handle.name, format=ext, dpi=dpi)
        os.replace(handle.name, out)
    finally:
        plt.close(fig)
        if os.path.exists(handle.name):
            os.unlink(handle.name)
    return out
