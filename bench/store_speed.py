"""Benchmark: `rbcnc check` of the three-radius frame against the database curve store vs the
file store (target: within 2x the file store's wall time on loopback, start-up included), and
how long an unreachable server takes to be named (target: within 5 s).

A real PostgreSQL server is started for the run (tests/pgkit.py: the OS package's initdb and
pg_ctl in a temporary folder). The same curve — three trials — is in both stores.

Run: python bench/store_speed.py [--runs 15]
"""

from __future__ import annotations

import argparse
import os
import pathlib
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
CLI = [sys.executable, "-m", "rbcnc.cli"]


def wall(args: list[str], env: dict, runs: int) -> list[float]:
    times = []
    for _ in range(runs):
        started = time.perf_counter()
        done = subprocess.run([*CLI, *args], capture_output=True, text=True, env=env)
        times.append(time.perf_counter() - started)
        assert done.returncode == 0, done.stdout + done.stderr
    return sorted(times)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--runs", type=int, default=15)
    args = parser.parse_args()
    from tests.linkkit import free_port
    from tests.pgkit import ROLE_PASSWORD, Server

    folder = pathlib.Path(tempfile.mkdtemp())
    program = folder / "three.rbp"
    program.write_text((ROOT / "programs" / "three-radius-frame.rbp").read_text())
    curves = folder / "curves"
    env = dict(os.environ, PGPASSWORD=ROLE_PASSWORD)
    server = Server()
    try:
        url = server.database()
        subprocess.run([*CLI, "db", "upgrade", url], check=True, env=env, capture_output=True)
        for _ in range(3):  # three parts: the curve is fitted in both stores
            subprocess.run([*CLI, "run", "--learn", str(program), "--curves", str(curves)], check=True, env=env,
                           capture_output=True)
        curve = next(curves.glob("*.yaml"))
        subprocess.run([*CLI, "curve", "push", str(curve), f"{url}#three"], check=True, env=env, capture_output=True)
        with_file = wall(["check", str(program), "--curves", str(curves)], env, args.runs)
        with_db = wall(["check", str(program), "--curves", url], env, args.runs)
        file_median, db_median = statistics.median(with_file), statistics.median(with_db)
        print(f"rbcnc check three-radius-frame.rbp, {args.runs} runs each, start-up included (target <= 2x):")
        print(f"  file store      {file_median * 1000:6.0f} ms median ({with_file[0] * 1000:.0f} best)")
        print(f"  database store  {db_median * 1000:6.0f} ms median ({with_db[0] * 1000:.0f} best), "
              f"{db_median / file_median:.2f}x the file store")
        dead = f"postgresql://rbcnc@127.0.0.1:{free_port()}/shop"
        started = time.perf_counter()
        refused = subprocess.run([*CLI, "check", str(program), "--curves", dead], capture_output=True, text=True, env=env)
        print(f"  unreachable server (nothing on the port): exit {refused.returncode} in "
              f"{(time.perf_counter() - started) * 1000:.0f} ms (target <= 5 s)")
    finally:
        server.stop()
        shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
