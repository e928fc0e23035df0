"""Benchmark: `rbcnc lsp` diagnostics after a one-line change in a 2 000-line program
(target p95 <= 50 ms), measured by a real client over stdio (tests/lspkit.py): the
time from sending didChange to receiving its publishDiagnostics.

Run: python bench/lsp_latency.py [--changes N]
"""

from __future__ import annotations

import argparse
import pathlib
import random
import statistics
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--changes", type=int, default=40)
    args = parser.parse_args()
    from check_speed import program

    from tests.lspkit import Client

    lines = program(2000).split("\n")
    folder = pathlib.Path(tempfile.mkdtemp())
    uri = f"file://{folder}/big.rbp"
    client = Client().start(folder)
    client.open(uri, "\n".join(lines))
    started = time.perf_counter()
    client.diagnostics(uri, 1)
    first = time.perf_counter() - started
    rng = random.Random(7)
    times = []
    for version in range(2, args.changes + 2):
        row = rng.randrange(10, len(lines) - 10)
        if lines[row].startswith("G1 Z"):
            lines[row] = f"G1 Z{rng.randrange(0, 1000)}"
        else:
            lines[row] = lines[row] + " "
        started = time.perf_counter()
        client.change(uri, "\n".join(lines), version)
        client.diagnostics(uri, version)
        times.append(time.perf_counter() - started)
    client.stop()
    times.sort()
    p95 = times[int(0.95 * (len(times) - 1))]
    print(f"rbcnc lsp, a 2 000-line program, {len(times)} one-line changes (a real client over stdio)")
    print(f"  first diagnostics on open   {first * 1000:7.1f} ms")
    print(f"  after a change: median      {statistics.median(times) * 1000:7.1f} ms, p95 {p95 * 1000:.1f} ms "
          "(target <= 50 ms)")


if __name__ == "__main__":
    main()
