"""Benchmark: `rbcnc check` of a program of many radii beside the check of as many straight moves (issue 27).

Drawings give programs of thousands of radii (spirals, clothoids, tapering arches).  Two programs of 2 000
blocks each on the same stock, checked in a fresh process (start-up included), best of 3:

- 2 000 ``G72 R… A0.05`` with the radius creeping from 900 to 3 000 mm (each a feed from the curve's
  model, its forces, its reach and the band the force loop may use);
- 2 000 ``G1 Z…`` moves (the yardstick).

Goal: the radii within 3x the straight moves.

Run: python bench/radii_speed.py [--blocks N]
"""

from __future__ import annotations

import argparse
import pathlib
import subprocess
import sys
import tempfile
import time

HEAD = 'MATERIAL "6063-T5"\nSECTION Z H=40 B=20 T=2\nSTOCK LENGTH=4000\nG70\nG0 Z100\n'


def programs(blocks: int, folder: pathlib.Path) -> tuple[pathlib.Path, pathlib.Path]:
    radii = folder / "radii.rbp"
    radii.write_text(HEAD + "".join(f"G72 R{900 + 2100 * i / blocks:.1f} A0.05\n" for i in range(blocks)) + "M30\n")
    straight = folder / "straight.rbp"
    straight.write_text(HEAD + "".join(f"G1 Z{100 + (i % 2) * 10} F2000\n" for i in range(blocks)) + "M30\n")
    return radii, straight


def best(path: pathlib.Path) -> float:
    times = []
    for _ in range(3):
        started = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "rbcnc.cli", "check", str(path)], capture_output=True, text=True)
        times.append(time.perf_counter() - started)
        assert proc.returncode == 0, proc.stderr[-400:]
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--blocks", type=int, default=2000)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        radii, straight = programs(args.blocks, pathlib.Path(folder))
        r, s = best(radii), best(straight)
    print(f"rbcnc check, {args.blocks} blocks, fresh process, best of 3: radii {r:.2f} s, straight moves {s:.2f} s: "
          f"{r / s:.1f}x (goal <= 3x)")


if __name__ == "__main__":
    main()
