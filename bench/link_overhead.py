"""Benchmark: the drive link's own overhead per move on loopback.

Starts `rbcnc drive-sim --speedup K` (K = 1000 by default) in a subprocess,
runs a 200-move program over the link in this process, and prints
(wall time − motion time) / moves, where the motion time is the planned
duration of every move divided by K.  Target: <= 5 ms per move.  Each move is
set-points, the bit-4 edge, the acknowledge, target reached with every drive's
statusword (and the controlword and target read back) watched, the window
check, and two journal lines (sent, done) flushed and fsynced.

Then the force loop's cost on a real part (the Z-frame, every adjustable feed read at rest and corrected)
against the same run without it.

Then the stop latency: `rbcnc run --link` of the Z-frame in a subprocess
against a drive-sim at speedup 5 with `--log`; a signal in the middle of a Z
feed, and the time from the signal to the last quick stop the drive-sim logged
(its own clock), over several runs: SIGINT (Ctrl-C) and SIGQUIT (Ctrl-\\)
through the link's stop path (targets <= 100 ms and <= 300 ms), and SIGKILL,
which nothing of rbcnc outlives: there the drives' own communication watchdog
(200 ms by default) stops them (target <= 500 ms).

Run: python bench/link_overhead.py [--speedup K] [--moves N] [--stops N]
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
    parser.add_argument("--stops", type=int, default=5)
    args = parser.parse_args()
    from rbcnc.interp.compile import compile_source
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
    machine = compiled.setup.machine
    without = machine._replace(link=machine.link._replace(
        offsets={k: v for k, v in machine.link.offsets.items() if k != "torque"}))
    print(f"drive link, {len(ops)} moves on loopback against drive-sim --speedup {args.speedup:g}")
    figures = {}
    for name, profile, piece in (("with force feedback (torque read every poll, a piece in the rolls)", machine,
                                  ["--material", "6063-T5", "--section", "Z H=40 B=20 T=2"]),
                                 ("without (a v1.0 map: no torque)", without, [])):
        wall, sent = run_moves(profile, ops, args.speedup, piece)
        motion = planned / args.speedup
        figures[name] = (wall - motion) / len(ops)
        print(f"  {name}: wall {wall:.3f} s, motion (planned / speedup) {motion:.3f} s, set-points {sent}, "
              f"overhead per move {figures[name] * 1000:.2f} ms")
    first, second = figures.values()
    print(f"  force feedback costs {(first - second) * 1000:+.2f} ms a move (target <= 5 ms more; the overhead "
          "target <= 5 ms; includes the start checks and enabling)")
    loop_cost(args.speedup)
    import signal

    for sig, target in ((signal.SIGINT, 100), (signal.SIGQUIT, 300), (signal.SIGKILL, 500)) if args.stops > 0 else ():
        latencies = [stop_latency(sig) for _ in range(args.stops)]
        what = "watchdog quick stop" if sig == signal.SIGKILL else "quick stop"
        print(f"stop latency, {sig.name} mid-feed -> the last {what} in the drive-sim's log, {len(latencies)} runs")
        print(f"  median {sorted(latencies)[len(latencies) // 2] * 1000:.1f} ms, worst {max(latencies) * 1000:.1f} ms  "
              f"(target <= {target} ms)")


def loop_cost(speedup: float) -> None:
    """The force loop's cost on a real part: the Z-frame (7 adjustable feeds in 29 operations) with a controller
    that corrects every feed (the model's own gain, as if one trial carried its force) against none."""
    from rbcnc.forming.control import Controller
    from rbcnc.interp.compile import compile_file

    compiled = compile_file(str(ROOT / "programs" / "z-frame.rbp"))
    ops = compiled.ops
    adjustable = sum(op.adjust is not None for op in ops)
    piece = ["--material", "6063-T5", "--section", "Z H=40 B=20 T=2"]
    controller = Controller(compiled.curve.model.prior, gain_trials=1)
    runs = {}
    for name, loop in (("with the loop", controller), ("without", None)):
        walls = [run_moves(compiled.setup.machine, ops, speedup, piece, loop)[0] for _ in range(3)]
        runs[name] = sorted(walls)[1]
    extra = runs["with the loop"] - runs["without"]
    print(f"the force loop on the Z-frame ({len(ops)} operations, {adjustable} adjustable feeds), median of 3: "
          f"{runs['with the loop']:.3f} s against {runs['without']:.3f} s wall: {extra * 1000 / len(ops):+.2f} ms an "
          f"operation, {extra * 1000 / adjustable:+.1f} ms an adjustable feed (its force read at rest, 24 polls, one "
          "more set-point, 6 polls there)")


def run_moves(profile, ops, speedup: float, piece: list[str], controller=None) -> tuple[float, int]:
    from rbcnc.machine.link.client import DriveLink, StartPlan, parse_url

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    sim = subprocess.Popen(
        [sys.executable, "-m", "rbcnc.cli", "drive-sim", "--port", str(port), "--speedup", str(speedup), *piece],
        stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
    )
    try:
        assert "listening" in sim.stderr.readline()
        threading.Thread(target=sim.stderr.read, daemon=True).start()
        folder = tempfile.mkdtemp()
        link = DriveLink(profile, parse_url(f"modbus://127.0.0.1:{port}"), controller=controller)
        started = time.perf_counter()
        link.run(ops, StartPlan(journal_path=os.path.join(folder, "bench.journal.jsonl"), header={"rbcnc_journal": 1}))
        return time.perf_counter() - started, link.set_points_sent
    finally:
        sim.kill()
        sim.wait()


def stop_latency(sig) -> float:
    import json
    import signal

    folder = pathlib.Path(tempfile.mkdtemp())
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    log = folder / "sim.log"
    sim = subprocess.Popen([sys.executable, "-m", "rbcnc.cli", "drive-sim", "--port", str(port), "--speedup", "5",
                            "--log", str(log)], stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    try:
        assert "listening" in sim.stderr.readline()
        journal = folder / "j.jsonl"
        run = subprocess.Popen([sys.executable, "-m", "rbcnc.cli", "run", str(ROOT / "programs" / "z-frame.rbp"), "--link",
                                f"modbus://127.0.0.1:{port}", "--journal", str(journal), "--json"],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            lines = journal.read_text().splitlines() if journal.exists() else []
            if lines and '"sent"' in lines[-1] and '"feed"' in lines[-1]:
                break
            time.sleep(0.005)
        time.sleep(0.05)
        signalled = time.time()
        run.send_signal(sig)
        run.wait(30)
        if sig == signal.SIGKILL:
            time.sleep(1.0)  # the drives' watchdog, on its own
        mark = '"watchdog expired' if sig == signal.SIGKILL else '"quick stop"'
        stops = [json.loads(line)["t"] for line in log.read_text().splitlines()
                 if mark in line and json.loads(line)["t"] >= signalled]
        assert len(stops) == 5, stops
        return max(stops) - signalled
    finally:
        sim.kill()
        sim.wait()


if __name__ == "__main__":
    main()
