"""The one table of the G and M codes of .rbp: checking and execution both read it.

Each :class:`Code` says its modal group, where it runs within a block (the
``order``, LinuxCNC's), the words it owns, the words it needs, the setup
statements it needs and the canon it emits.  docs/language.md prints this table
and a test keeps the two the same.
"""

from __future__ import annotations

from typing import NamedTuple

from rbcnc.lang.parser import SETUP_KEYWORDS  # noqa: F401 (one list, the grammar's)


class Code(NamedTuple):
    letter: str  # "G" or "M"
    number: int
    group: str  # modal group; one code per group in a block
    order: int  # execution order within a block (lower first)
    words: tuple[str, ...]  # the words this code owns (F is everyone's: the modal feed)
    needs: tuple[str, ...]  # words it must have
    setup: tuple[str, ...]  # setup statements it needs before it
    emits: tuple[str, ...]  # canon kinds it emits
    meaning: str

    @property
    def name(self) -> str:
        return f"{self.letter}{self.number}"


_CYCLE_SETUP = ("MATERIAL", "SECTION", "STOCK")

#: execution order within a block: messages first, then these groups in turn
ORDER = ("units", "distance", "feed", "clamp", "non-modal", "motion", "cycle", "stop", "subprogram")

TABLE: tuple[Code, ...] = (
    Code("G", 21, "units", 1, (), (), (), (), "millimetres (the default): every length word after it is in mm"),
    Code("G", 20, "units", 1, (), (), (), (), "inches: every length word after it is in inches (feeds in in/min)"),
    Code("G", 90, "distance", 2, (), (), (), (), "absolute (the default): axis words are positions"),
    Code("G", 91, "distance", 2, (), (), (), (), "incremental: axis words of G0/G1 are distances from where the axis is"),
    Code("M", 10, "clamp", 4, ("P",), (), (), ("clamp",), "close the lower roll and clamp, P kN (default the machine's)"),
    Code("M", 11, "clamp", 4, (), (), (), ("unclamp",), "release the clamp and open the lower roll"),
    Code("G", 4, "non-modal", 5, ("P",), ("P",), (), ("dwell",), "dwell P seconds"),
    Code("G", 28, "non-modal", 5, (), (), (), ("home",),
         "home: side rolls to 0, lower roll open, clamp released, Z unchanged"),
    Code("G", 0, "motion", 6, ("Z", "X1", "X2", "U", "P"), (), (), ("rapid",),
         "positioning move of any of Z X1= X2= U P, each axis at its own maximum rate"),
    Code("G", 1, "motion", 6, ("Z", "X1", "X2"), ("Z",), (), ("feed",),
         "coordinated move at feed F; X1=/X2= change linearly with Z"),
    Code("G", 70, "cycle", 7, ("P",), (), _CYCLE_SETUP, ("rapid", "clamp"),
         "centring: side rolls down, clamp (P kN), the profile's centre to the pinch"),
    Code("G", 71, "cycle", 7, ("E", "R", "Q"), ("E", "R"), _CYCLE_SETUP, ("rapid", "feed"),
         "pre-bend the leading (E1) or trailing (E2) end to radius R, leaving a straight edge Q"),
    Code("G", 72, "cycle", 7, ("R", "Q", "L", "A", "C", "H", "K"), (), _CYCLE_SETUP, ("rapid", "feed"),
         "roll bending to radius R in Q passes over L mm, a sweep of A degrees, or chord C (with R or rise H); "
         "with K, the radius changes evenly in curvature from R to K (a clothoid); default: to the end of the stock"),
    Code("M", 0, "stop", 8, (), (), (), ("stop",), "program stop: wait for the operator"),
    Code("M", 1, "stop", 8, (), (), (), ("stop",), "optional stop: wait for the operator when optional stops are on"),
    Code("M", 2, "stop", 8, (), (), (), ("end",), "program end"),
    Code("M", 30, "stop", 8, (), (), (), ("end",), "program end (rewind)"),
    Code("M", 98, "subprogram", 9, ("P", "L"), ("P",), (), (),
         "call subprogram O<P> (O… to M99, after the main program's end) L times (default 1)"),
    Code("M", 99, "subprogram", 9, (), (), (), (), "end of a subprogram: back to the block after its M98"),
)

CODES: dict[tuple[str, int], Code] = {(code.letter, code.number): code for code in TABLE}
G_CODES: dict[int, Code] = {code.number: code for code in TABLE if code.letter == "G"}
M_CODES: dict[int, Code] = {code.number: code for code in TABLE if code.letter == "M"}
G_GROUPS = {number: code.group for number, code in G_CODES.items()}
M_GROUPS = {number: code.group for number, code in M_CODES.items()}

#: letters that can be words, and the extended addresses of v1
WORD_LETTERS = frozenset("GMFPQRELAZUCHK") | {"X1", "X2"}
LENGTH_AXES = ("Z", "X1", "X2", "U")
AXIS_WORDS = ("Z", "X1", "X2", "U", "P")
CYCLE_WORDS = {code.number: code.words + ("F",) for code in TABLE if code.group == "cycle"}


def owners(letter: str) -> list[Code]:
    """The codes that own a word letter (for hints)."""
    return [code for code in TABLE if letter in code.words]


INCH = 25.4
