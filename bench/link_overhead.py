"""Benchmark: the drive link's own overhead per move on loopback.

Starts `rbcnc drive-sim --speedup K` (K = 1000 by default) in a subprocess,
runs a 200-move program over the link in this process, and prints
(wall time − motion time) / moves, where the motion time is the planned
duration of every move divided by K.  Target: <= 5 ms per move.  Each move is
set-points, the bit-4 edge, the acknowledge, target reached with every drive's
statusword watched, the window check, and a journal line flushed and fsynced.

Run: python bench/link_overhead.py [--speedup K] [--moves N]
"""

from __future__ import annotations

import argparse
import os
import pathlib
import socket
import subprocess
import sys
import tempfile
import threading
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--speedup", type=float, default=1000.0)
    parser.add_argument("--moves", type=int, default=200)
    args = parser.parse_args()
    from rbcnc.interp.compile import compile_source
    from rbcnc.machine.link.client import DriveLink, Journal, parse_url
    from rbcnc.machine.safety import Monitor
    from rbcnc.machine.sim import op_duration

    lines = ["M10 P5", "F3000"]
    for i in range(args.moves - 1):
        lines.append(f"G1 Z{(i % 2) * 40 - 20} X1={(i % 5) * 0.5:.1f}" if i % 3 else f"G0 Z{(i % 2) * 30} X2={(i % 4) * 0.5:.1f}")
    compiled = compile_source("\n".join(lines) + "\n", "bench.rbp")
    assert compiled.errors == 0, compiled.diagnostics[:3]
    ops = compiled.ops
    monitor = Monitor(compiled.setup.machine)
    planned = 0.0
    for op in ops:
        planned += op_duration(op, monitor.position, compiled.setup.machine)
        monitor.apply(op)
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    sim = subprocess.Popen(
        [sys.executable, "-m", "rbcnc.cli", "drive-sim", "--port", str(port), "--speedup", str(args.speedup)],
        stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
    )
    try:
        assert "listening" in sim.stderr.readline()
        threading.Thread(target=sim.stderr.read, daemon=True).start()
        folder = tempfile.mkdtemp()
        journal = Journal(os.path.join(folder, "bench.journal.jsonl"))
        link = DriveLink(compiled.setup.machine, parse_url(f"modbus://127.0.0.1:{port}"), journal)
        started = time.perf_counter()
        link.run(ops)
        wall = time.perf_counter() - started
        journal.close()
    finally:
        sim.kill()
        sim.wait()
    motion = planned / args.speedup
    overhead = (wall - motion) / len(ops)
    print(f"drive link, {len(ops)} moves on loopback against drive-sim --speedup {args.speedup:g}")
    print(f"  wall {wall:.3f} s, motion (planned / speedup) {motion:.3f} s, set-points {link.set_points_sent}")
    print(f"  overhead per move {overhead * 1000:.2f} ms  (target <= 5 ms; includes enabling the drives)")


if __name__ == "__main__":
    main()
