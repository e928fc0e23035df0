"""Benchmark: start-up of `rbcnc check` on a 3-line program against
`python -c "import click, rich.console, lark"` (the yardstick), wall time,
best of N runs each, alternating.  Target: <= 1.5x the yardstick (issue 27).

Measured twice: as this environment runs Python, and with compiled bytecode.  A
pip install writes .pyc files for every package, and so does a user's Python at
its first run, but where PYTHONDONTWRITEBYTECODE is set (this workplace sets it)
rbcnc's own modules are compiled from source at every start while the
yardstick's come from the .pyc pip wrote: that measures the compiler, not
start-up.  The second run keeps rbcnc's bytecode in a temporary folder
(PYTHONPYCACHEPREFIX), never in the source tree.

Run it where rbcnc is installed as a user installs it (``pip install .``): an editable install
(``pip install -e .``) adds its own import hook, which imports pathlib and more at every start.

Run: python bench/startup.py [--runs N]
"""

from __future__ import annotations

import argparse
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
import time


def wall(cmd: list[str], env: dict | None = None) -> float:
    start = time.perf_counter()
    subprocess.run(cmd, check=False, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    return time.perf_counter() - start


def measure(check: list[str], yardstick: list[str], runs: int, env: dict | None) -> tuple[float, float]:
    wall(check, env)  # the first run builds lark's parser cache (and, with bytecode, the .pyc files)
    ours, theirs = [], []
    for _ in range(runs):
        theirs.append(wall(yardstick, env))
        ours.append(wall(check, env))
    return min(ours), min(theirs)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--runs", type=int, default=15)
    args = parser.parse_args()
    folder = pathlib.Path(tempfile.mkdtemp())
    program = folder / "three.rbp"
    program.write_text("G21 G90\nG0 Z10 X1=2\nM30\n")
    script = shutil.which("rbcnc")
    rbcnc = [script] if script else [sys.executable, "-m", "rbcnc.cli"]
    yardstick = [sys.executable, "-c", "import click, rich.console, lark"]
    check = rbcnc + ["check", str(program)]
    as_is = "PYTHONDONTWRITEBYTECODE set: rbcnc compiled at every start" if os.environ.get(
        "PYTHONDONTWRITEBYTECODE") else "bytecode as Python keeps it"
    compiled = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    compiled["PYTHONPYCACHEPREFIX"] = str(folder / "pycache")
    print(f"start-up, best of {args.runs} (pid {os.getpid()})")
    for what, env in ((as_is, None), ("with compiled bytecode", compiled)):
        best_ours, best_theirs = measure(check, yardstick, args.runs, env)
        print(f"  {what}:")
        print(f"    python -c 'import click, rich.console, lark'  {best_theirs * 1000:7.1f} ms")
        print(f"    rbcnc check three-line.rbp                   {best_ours * 1000:7.1f} ms")
        print(f"    ratio                                        {best_ours / best_theirs:7.2f}x  (target <= 1.5x)")


if __name__ == "__main__":
    main()
