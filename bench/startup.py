"""Benchmark: start-up of `rbcnc check` on a 3-line program against
`python -c "import click, rich.console, lark"` (the yardstick), wall time,
best of N runs each, alternating.  Target: <= 2x the yardstick.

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


def wall(cmd: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run(cmd, check=False, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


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
    wall(check)  # first run builds lark's parser cache
    ours, theirs = [], []
    for _ in range(args.runs):
        theirs.append(wall(yardstick))
        ours.append(wall(check))
    best_ours, best_theirs = min(ours), min(theirs)
    print(f"start-up, best of {args.runs} (pid {os.getpid()})")
    print(f"  python -c 'import click, rich.console, lark'  {best_theirs * 1000:7.1f} ms")
    print(f"  rbcnc check three-line.rbp                   {best_ours * 1000:7.1f} ms")
    print(f"  ratio                                        {best_ours / best_theirs:7.2f}x  (target <= 2x)")


if __name__ == "__main__":
    main()
