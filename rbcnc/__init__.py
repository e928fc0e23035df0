"""rbcnc: the part-program toolchain for four-roll CNC profile bending machines."""

__version__ = "0.1.0"
