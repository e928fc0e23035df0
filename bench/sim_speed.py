"""Benchmark: the simulated machine on the paper's Z-frame.

Prints (1) the simulation speed — simulated cycle time over the wall time of
executing the canon and forming the part (start-up and compile excluded),
target >= 1000x real time; and (2) the wall time of `rbcnc verify
programs/z-frame.rbp` as a fresh process, start-up included, target <= 1.5 s.

Run: python bench/sim_speed.py [--runs N]
"""

from __future__ import annotations

import argparse
import pathlib
import shutil
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--runs", type=int, default=5)
    args = parser.parse_args()
    import numpy  # noqa: F401  (start-up, which the figure excludes: the simulator imports it lazily)

    from rbcnc.interp.compile import compile_file
    from rbcnc.machine.sim import SimulatedMachine, Workpiece

    program = ROOT / "programs" / "z-frame.rbp"
    compiled = compile_file(str(program))
    setup = compiled.setup
    speeds = []
    for _ in range(args.runs):
        start = time.perf_counter()
        machine = SimulatedMachine(setup.machine, Workpiece(setup.stock_length, setup.section, setup.material))
        result = machine.run(compiled.ops)
        wall = time.perf_counter() - start
        speeds.append(result.cycle_time / wall)
    script = shutil.which("rbcnc")
    command = [script] if script else [sys.executable, "-m", "rbcnc.cli"]
    walls = []
    for _ in range(args.runs):
        start = time.perf_counter()
        subprocess.run(command + ["verify", str(program)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
        walls.append(time.perf_counter() - start)
    print(f"z-frame: simulated cycle time {result.cycle_time:.1f} s, {len(compiled.ops)} operations")
    print(f"  simulation speed   first run {speeds[0]:,.0f}x real time, best {max(speeds):,.0f}x  (target >= 1000x)")
    print(f"  rbcnc verify wall  best {min(walls):.3f} s, worst {max(walls):.3f} s of {args.runs}  (target <= 1.5 s)")


if __name__ == "__main__":
    main()
