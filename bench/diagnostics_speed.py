"""Benchmark: rendering diagnostics as text (target >= 20 000 diagnostics/s).

A program of 90 000 blocks with a repeated N number gives 89 999 W101 warnings.
Prints the rate of the text renderer alone (every diagnostic printed:
--max-diagnostics 0), and the wall time of the whole `rbcnc check` in text
(default limit and all) and in JSON, through a real subprocess.

Run: python bench/diagnostics_speed.py [--blocks N]
"""

from __future__ import annotations

import argparse
import io
import pathlib
import subprocess
import sys
import tempfile
import time


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--blocks", type=int, default=90_000)
    args = parser.parse_args()
    from rich.console import Console

    from rbcnc.interp.compile import compile_source
    from rbcnc.report import checks as report

    source = "N10 G4 P0\n" * args.blocks
    result = compile_source(source, "many.rbp")
    count = len(result.diagnostics)
    best = min(_render(report, result, Console(file=io.StringIO())) for _ in range(3))
    print(f"text rendering, {count:,} diagnostics (best of 3), python {sys.version.split()[0]}")
    print(f"  render_text, all printed          {count / best:>12,.0f} diagnostics/s  ({best:.2f} s)")
    folder = pathlib.Path(tempfile.mkdtemp())
    path = folder / "many.rbp"
    path.write_text(source)
    for label, extra in (("check (text, first 200)", []), ("check (text, all)", ["--max-diagnostics", "0"]),
                         ("check --format json", ["--format", "json"])):
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "rbcnc.cli", "check", *extra, str(path)], stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL, check=False)
        print(f"  {label:<33}{time.perf_counter() - start:>12.2f} s wall")


def _render(report, result, console) -> float:
    start = time.perf_counter()
    report.render_text([result], console, limit=0)
    return time.perf_counter() - start


if __name__ == "__main__":
    main()
