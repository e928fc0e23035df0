"""Diagnostics: errors are data.

Every problem with a program is a :class:`Diagnostic` with a stable code (the
table is ``CODES`` below and docs/diagnostics.md), a 1-based line and column and
a one-line message.  Functions return them; exceptions are for bugs.
"""

from __future__ import annotations

from typing import Any, NamedTuple

ERROR = "error"
WARNING = "warning"

#: code -> (severity, short title).  Codes are stable: never renumber one.
CODES: dict[str, tuple[str, str]] = {
    # E1xx: reading the file and the syntax of one line
    "E100": (ERROR, "file cannot be read"),
    "E101": (ERROR, "file is not UTF-8 text"),
    "E102": (ERROR, "file holds NUL bytes (binary)"),
    "E103": (ERROR, "program is empty"),
    "E104": (ERROR, "line too long"),
    "E105": (ERROR, "expression nested too deeply"),
    "E110": (ERROR, "syntax error"),
    "E111": (ERROR, "unclosed comment"),
    "E112": (ERROR, "malformed number"),
    "E113": (ERROR, "unclosed string"),
    "E114": (ERROR, "a unit or a percent sign after a number"),
    "E115": (ERROR, "a name without its quotes"),
    "E120": (ERROR, "too many diagnostics"),
    # E2xx: O-word structure
    "E201": (ERROR, "construct not closed"),
    "E202": (ERROR, "closing word without its opening"),
    "E203": (ERROR, "mislabelled construct"),
    "E204": (ERROR, "subroutine not at top level"),
    "E205": (ERROR, "subroutine defined twice"),
    "E206": (ERROR, "call of an undefined subroutine"),
    "E207": (ERROR, "break or continue outside its loop"),
    "E208": (ERROR, "return outside a subroutine"),
    "E209": (ERROR, "O-word without a keyword"),
    "E210": (ERROR, "bad O-word label"),
    "E211": (ERROR, "wrong number of O-word values"),
    "E212": (ERROR, "M99 outside a subprogram"),
    "E213": (ERROR, "a subroutine called the other style's way"),
    # E3xx: evaluation
    "E301": (ERROR, "division by zero"),
    "E302": (ERROR, "domain error"),
    "E303": (ERROR, "unknown function"),
    "E304": (ERROR, "named parameter read before it is set"),
    "E305": (ERROR, "parameter number out of range"),
    "E306": (ERROR, "number out of range"),
    "E307": (ERROR, "recursion too deep"),
    "E308": (ERROR, "loop ran past the iteration limit"),
    "E309": (ERROR, "bad repeat count"),
    "E310": (ERROR, "execution budget exceeded"),
    # E4xx: words and modal codes
    "E401": (ERROR, "unknown word"),
    "E402": (ERROR, "word repeated in a block"),
    "E403": (ERROR, "unknown G or M code"),
    "E404": (ERROR, "two codes of one modal group"),
    "E405": (ERROR, "word not used by any code in the block"),
    "E406": (ERROR, "word claimed by two codes"),
    "E407": (ERROR, "axis words with no motion mode"),
    "E408": (ERROR, "G1 without Z"),
    "E409": (ERROR, "G1 with no feed rate in force"),
    "E410": (ERROR, "bad feed rate"),
    "E411": (ERROR, "missing word"),
    "E412": (ERROR, "value out of range"),
    "E413": (ERROR, "unknown extended address"),
    "E414": (ERROR, "code needs a whole number"),
    "E415": (ERROR, "words that exclude each other"),
    # E5xx: setup statements and cycles
    "E501": (ERROR, "setup statement given twice"),
    "E502": (ERROR, "setup statement after motion"),
    "E503": (ERROR, "malformed setup statement"),
    "E504": (ERROR, "cycle needs a setup statement"),
    "E505": (ERROR, "unknown machine"),
    "E506": (ERROR, "unknown material"),
    "E507": (ERROR, "bad section"),
    "E508": (ERROR, "curve file cannot be used"),
    "E510": (ERROR, "radius out of reach"),
    "E511": (ERROR, "margin below the machine's minimum"),
    "E512": (ERROR, "rolling past the end of the stock"),
    "E513": (ERROR, "travel or rate limit"),
    "E514": (ERROR, "interlock"),
    "E516": (ERROR, "force or torque beyond the machine's"),
    # E9xx: the tool itself
    "E900": (ERROR, "internal error"),
    # Wxxx: warnings
    "W101": (WARNING, "duplicate sequence number"),
    "W502": (WARNING, "no curve: compiled with the physical prior"),
    "W503": (WARNING, "segments overlap"),
    "W504": (WARNING, "a G72's default span does not meet the G71 E2"),
    "W505": (WARNING, "cycle time past the machine's limit"),
    "W506": (WARNING, "curve trials left out of the fit"),
    "W507": (WARNING, "a straight no block asks for between two bent zones"),
}


class CallSite(NamedTuple):
    """One step of a call chain: subroutine ``sub`` was called at ``line``."""

    sub: str
    line: int
    column: int

    def to_json(self) -> dict[str, Any]:
        return {"sub": self.sub, "line": self.line, "column": self.column}

    def __str__(self) -> str:
        return f"O<{self.sub}> called at line {self.line}"


class _Said(NamedTuple):
    code: str
    line: int
    column: int
    message: str
    hint: str | None = None
    call_chain: tuple[CallSite, ...] = ()
    severity: str = ""


class Diagnostic(_Said):
    """What a check says of one place of a program; its severity is its code's unless given."""

    __slots__ = ()

    def __new__(cls, code: str, line: int, column: int, message: str, hint: str | None = None,
                call_chain: tuple[CallSite, ...] = (), severity: str = "") -> Diagnostic:
        return super().__new__(cls, code, line, column, message, hint, call_chain, severity or CODES[code][0])

    @property
    def is_error(self) -> bool:
        return self.severity == ERROR

    def key(self) -> tuple[str, int, int, str]:
        return (self.code, self.line, self.column, self.message)

    def to_json(self) -> dict[str, Any]:
        return {
            "severity": self.severity,
            "code": self.code,
            "line": self.line,
            "column": self.column,
            "message": self.message,
            "hint": self.hint,
            "call_chain": [site.to_json() for site in self.call_chain],
        }
