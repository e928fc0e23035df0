"""Benchmark: `verify --parts 1000` of the Z-frame (target <= 10 s on 2 cores).

Prints the in-process time of simulating N parts (best of 3; the plant's tables
built fresh each time) and the wall time of the CLI command, start-up included.

Run: python bench/capability_speed.py [--parts N]
"""

from __future__ import annotations

import argparse
import pathlib
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--parts", type=int, default=1000)
    args = parser.parse_args()
    from rbcnc.forming.plant import plant_for
    from rbcnc.interp.compile import compile_file
    from rbcnc.jobs import capability

    program = ROOT / "programs" / "z-frame.rbp"
    compiled = compile_file(str(program))
    best = {}
    for physics in ("plant", "prior"):
        times = []
        for _ in range(3):
            plant_for.cache_clear()
            start = time.perf_counter()
            found = capability.simulate_parts(compiled, args.parts, seed=1, physics=physics)
            times.append(time.perf_counter() - start)
        best[physics] = min(times)
        print(f"  {args.parts} parts, {physics:<5} physics, in process   {best[physics]:6.2f} s  "
              f"(part yield {found.part_yield_pct:.1f} %)")
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "rbcnc.cli", "verify", "--parts", str(args.parts), str(program)],
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
    print(f"  rbcnc verify --parts {args.parts} (plant), wall    {time.perf_counter() - start:6.2f} s")


if __name__ == "__main__":
    main()
