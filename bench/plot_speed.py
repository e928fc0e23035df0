"""Benchmark: `rbcnc verify --plot` beside `rbcnc verify` (issue 27), fresh processes, best of 5.

An SVG plot is drawn directly (rbcnc/report/svgchart.py, no matplotlib); a PNG goes through matplotlib.  Goal:
`verify --plot PART.svg` within 1.5x `verify`.

Run: python bench/plot_speed.py [--program programs/z-frame.rbp]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time


def best(args: list[str], runs: int = 5) -> float:
    times = []
    for _ in range(runs):
        started = time.perf_counter()
        subprocess.run([sys.executable, "-m", "rbcnc.cli", *args], capture_output=True)
        times.append(time.perf_counter() - started)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--program", default="programs/z-frame.rbp")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        plain = best(["verify", args.program])
        svg = best(["verify", args.program, "--plot", f"{folder}/part.svg"])
        png = best(["verify", args.program, "--plot", f"{folder}/part.png"])
    print(f"verify {plain:.2f} s; verify --plot part.svg {svg:.2f} s: {svg / plain:.2f}x (goal <= 1.5x); "
          f"--plot part.png (matplotlib) {png:.2f} s: {png / plain:.2f}x")


if __name__ == "__main__":
    main()
