"""Numbers as a shop writes them: no e-notation, thousands apart, never ``-0``; lengths in the program's unit."""

from __future__ import annotations

INCH = 25.4


def shop(value: float, digits: int = 0) -> str:
    """A number as a shop writes it: no e-notation, thousands apart (``8 400``), never ``-0``."""
    text = f"{value:,.{digits}f}".replace(",", " ")
    if text.lstrip("-").strip("0. ") == "":
        text = text.lstrip("-")
    return text


def length(mm: float, inch: bool = False) -> str:
    """A length in the program's unit: ``1 012.4 mm`` or ``39.86 in``."""
    if inch:
        return f"{shop(mm / INCH, 2)} in"
    return f"{shop(mm, 1 if abs(mm) < 1000 else 0)} mm"


def radius_range(low: float, high: float, inch: bool = False) -> str:
    """``R211 … R8 400`` (mm) or ``R8.31 … R330.7 in``."""
    if inch:
        return f"R{shop(low / INCH, 2)} … R{shop(high / INCH, 2 if high / INCH < 100 else 1)} in"
    return f"R{shop(low)} … R{shop(high)}"


def signed_pct(value: float, digits: int = 3) -> str:
    """``+0.125 %``; a value that rounds to zero is ``0.000 %``, never ``-0.000 %``."""
    text = f"{value:+.{digits}f}"
    if float(text) == 0.0:
        text = f"{0.0:.{digits}f}"
    return f"{text} %"
