"""The G and M codes of .rbp v1 (spec §7, §8) and their modal groups."""

from __future__ import annotations

G_GROUPS = {
    0: "motion",
    1: "motion",
    4: "non-modal",
    28: "non-modal",
    20: "units",
    21: "units",
    90: "distance",
    91: "distance",
    70: "cycle",
    71: "cycle",
    72: "cycle",
}
M_GROUPS = {0: "stop", 1: "stop", 2: "stop", 30: "stop", 10: "clamp", 11: "clamp"}

#: letters that can be words, and the extended addresses of v1
WORD_LETTERS = frozenset("GMFPQRELZU") | {"X1", "X2"}
LENGTH_AXES = ("Z", "X1", "X2", "U")
AXIS_WORDS = ("Z", "X1", "X2", "U", "P")
CYCLE_WORDS = {70: ("P", "F"), 71: ("E", "R", "Q", "F"), 72: ("R", "Q", "L", "F")}

INCH = 25.4
