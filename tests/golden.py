"""The golden corpus, in the manner of LinuxCNC's tests/interp: each
tests/programs/ok/NAME.rbp has NAME.canon, its expected canon trace followed by
its expected diagnostics; each tests/programs/bad/NAME.rbp names on its first
line the first error it must give.  ``python -m tests.golden`` rewrites the
.canon files (read the diff before committing it).
"""

from __future__ import annotations

import pathlib
import re

from rbcnc.canon import trace
from rbcnc.interp.compile import compile_file
from rbcnc.interp.interpreter import Options

HERE = pathlib.Path(__file__).parent / "programs"
OK = sorted((HERE / "ok").glob("*.rbp"))
BAD = sorted((HERE / "bad").glob("*.rbp"))
EXPECT = re.compile(r";\s*expect:\s*(\w+) line (\d+) col (\d+)")


def options_for(path: pathlib.Path) -> Options:
    first = path.read_text(encoding="utf-8").split("\n", 1)[0]
    return Options(block_delete="block-delete" in first if first.startswith("; options:") else False)


def render(path: pathlib.Path) -> str:
    result = compile_file(str(path), options_for(path))
    text = trace(result.ops)
    for diag in result.diagnostics:
        text += f"# {diag.code} {diag.line}:{diag.column} {diag.message}\n"
    return text


def expectation(path: pathlib.Path) -> tuple[str, int, int]:
    match = EXPECT.match(path.read_text(encoding="utf-8").split("\n", 1)[0])
    assert match, f"{path} does not start with '; expect: CODE line N col M'"
    return match.group(1), int(match.group(2)), int(match.group(3))


if __name__ == "__main__":
    for program in OK:
        program.with_suffix(".canon").write_text(render(program), encoding="utf-8")
        print("wrote", program.with_suffix(".canon"))
