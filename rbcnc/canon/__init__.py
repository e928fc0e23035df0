"""The canon: the one seam between what a program means and what a machine does.

The interpreter writes it; check, dry-run, the simulator and the drive link read it and nothing
else (LinuxCNC's canonical machining functions).  ops.py holds the operations, text.py their
stable text form.  It imports nothing of rbcnc, so both sides of the seam may import it.
"""

from .ops import (
    AXES,
    CLAMP,
    DWELL,
    END,
    FEED,
    HOME,
    KINDS,
    MESSAGE,
    RAPID,
    STOP,
    UNCLAMP,
    VALUE_KINDS,
    Adjust,
    Aim,
    Op,
    ordered,
    printed,
)
from .text import format_op, trace

__all__ = ["AXES", "CLAMP", "DWELL", "END", "FEED", "HOME", "KINDS", "MESSAGE", "RAPID", "STOP", "UNCLAMP", "VALUE_KINDS",
           "Adjust", "Aim", "Op", "format_op", "ordered", "printed", "trace"]
