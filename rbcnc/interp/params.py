"""Parameters: numbered #1…#5000, named locals per call frame, named globals."""

from __future__ import annotations

from .errors import BlockError

MAX_NUMBERED = 5000

CALL_LOCALS = 30  # #1…#30 are saved across a call and hold its arguments (LinuxCNC)


class Parameters:
    def __init__(self) -> None:
        self.numbered = [0.0] * (MAX_NUMBERED + 1)
        self.globals: dict[str, float] = {"_value": 0.0, "_value_returned": 0.0}  # 0 before any return (LinuxCNC)
        self.frames: list[dict[str, float]] = [{}]  # named locals, innermost last
        self._saved: list[list[float]] = []
        self.line = 0  # the line of the block running: #<_line> (LinuxCNC's), read only

    def read_named(self, name: str, col: int) -> float:
        if name == "_line":
            return float(self.line)
        table = self.globals if name.startswith("_") else self.frames[-1]
        try:
            return table[name]
        except KeyError:
            if not name:
                raise BlockError("E304", col, "#<> has no name") from None
            from rbcnc.text.suggest import close

            scope = "global" if name.startswith("_") else "local"
            near = close(name, [n for n in table if n.startswith("_") == name.startswith("_")], count=1)
            hint = f"did you mean #<{near[0]}>? Or set it first" if near else "set it first"
            raise BlockError(
                "E304",
                col,
                f"#<{name}> is read before it is set",
                f"{hint} (#<{name}> = …); a {scope} parameter has no default",
                causes=(f"#<{name}>",),
            ) from None

    def is_set(self, name: str) -> bool:
        return name == "_line" or name in (self.globals if name.startswith("_") else self.frames[-1])

    def write_named(self, name: str, value: float, col: int) -> None:
        if not name:
            raise BlockError("E304", col, "#<> has no name")
        if name == "_line":
            raise BlockError("E304", col, "#<_line> is the line of the block running: it is read, never set",
                             "use a name of your own")
        (self.globals if name.startswith("_") else self.frames[-1])[name] = value

    def enter(self, args: list[float]) -> None:
        numbered = self.numbered
        self._saved.append(numbered[1 : CALL_LOCALS + 1])
        values = args[:CALL_LOCALS] + [0.0] * (CALL_LOCALS - min(len(args), CALL_LOCALS))
        numbered[1 : CALL_LOCALS + 1] = values
        self.frames.append({})

    def leave(self) -> None:
        self.numbered[1 : CALL_LOCALS + 1] = self._saved.pop()
        self.frames.pop()

    def enter_subprogram(self) -> None:
        """An M98 call: #1 … #30 stay the caller's (Fanuc's subprograms share them); named locals are its own."""
        self.frames.append({})

    def leave_subprogram(self) -> None:
        self.frames.pop()
