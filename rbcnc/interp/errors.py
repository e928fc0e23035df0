"""The interpreter's internal signal for a bad block (it becomes a Diagnostic)."""

from __future__ import annotations

from typing import Any


class BlockError(Exception):
    """Raised while a block is evaluated; the block is thrown away whole.

    ``col`` is a template (shape) column; the interpreter maps it to the source.
    ``fatal`` errors stop the run (control flow can no longer be followed).
    ``causes`` name what the block needed that an earlier block would have
    given ("SECTION", "motion", "feed"): when each was rejected, this error is
    a follow-on of that rejection, reported once.
    """

    def __init__(
        self, code: str, col: int, message: str, hint: str | None = None, fatal: bool = False, block: Any = None,
        causes: tuple[str, ...] = (),
    ) -> None:
        super().__init__(message)
        self.block = block  # report at this block instead of the one running (a loop's opening word)
        self.code = code
        self.col = col
        self.message = message
        self.hint = hint
        self.fatal = fatal
        self.causes = causes
