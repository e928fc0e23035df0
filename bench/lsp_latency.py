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
    report(f"a 2 000-line program, {len(times)} one-line changes (a real client over stdio)", first, times,
           "p95 <= 50 ms")
    radii(args.changes)
    burst()


def radii(changes: int) -> None:
    """One-line changes in a program of 2 000 radii (bench/radii_speed.py's): a radius moved by a tenth of a mm
    (issue 27: median <= 150 ms)."""
    from radii_speed import HEAD

    from tests.lspkit import Client

    lines = (HEAD + "".join(f"G72 R{900 + 2100 * i / 2000:.1f} A0.05\n" for i in range(2000)) + "M30\n").split("\n")
    folder = pathlib.Path(tempfile.mkdtemp())
    uri = f"file://{folder}/radii.rbp"
    client = Client().start(folder)
    client.open(uri, "\n".join(lines))
    started = time.perf_counter()
    client.diagnostics(uri, 1, timeout=120)
    first = time.perf_counter() - started
    rng = random.Random(11)
    times = []
    for version in range(2, changes + 2):
        row = rng.randrange(6, 2000)
        radius = float(lines[row].split()[1][1:]) + 0.1
        lines[row] = f"G72 R{radius:.1f} A0.05"
        started = time.perf_counter()
        client.change(uri, "\n".join(lines), version)
        client.diagnostics(uri, version, timeout=120)
        times.append(time.perf_counter() - started)
    client.stop()
    report(f"a program of 2 000 radii, {len(times)} one-line changes", first, times, "median <= 150 ms")
    from rbcnc.interp.compile import compile_source

    text = "\n".join(lines)  # the peer in the same run: the last text compiled from the start, in process
    compile_source(text, str(folder / "radii.rbp"))
    whole = []
    for _ in range(5):
        started = time.perf_counter()
        compile_source(text, str(folder / "radii.rbp"))
        whole.append(time.perf_counter() - started)
    print(f"  the same program compiled from the start, in process: median {statistics.median(whole) * 1000:.1f} ms "
          "(the server resumes from the last checkpoint before the change: interp/resume.py)")


def report(what: str, first: float, times: list[float], target: str) -> None:
    times = sorted(times)
    p95 = times[int(0.95 * (len(times) - 1))]
    print(f"rbcnc lsp, {what}")
    print(f"  first diagnostics on open   {first * 1000:7.1f} ms")
    print(f"  after a change: median      {statistics.median(times) * 1000:7.1f} ms, p95 {p95 * 1000:.1f} ms "
          f"(target: {target})")


def burst(changes: int = 100, rows: int = 20_000) -> None:
    """A hundred full changes of a 20 000-line document as fast as the pipe takes them: the time from the
    last change to the diagnostics of its version (target <= 2 s), and how many checks were published."""
    from tests.lspkit import Client

    folder = pathlib.Path(tempfile.mkdtemp())
    uri = f"file://{folder}/burst.rbp"
    body = "".join(f"G1 Z{i % 50} X1={i % 7 * 0.1:.1f} F1000\n" for i in range(rows))
    client = Client().start(folder)
    client.open(uri, "M10\n" + body)
    client.diagnostics(uri, 1, timeout=300)
    for version in range(2, changes + 2):
        client.change(uri, f"M10\n(edit {version})\n" + body, version)
    sent = time.perf_counter()
    published = 0
    while True:
        message = client._read()
        if message.get("method") == "textDocument/publishDiagnostics":
            published += 1
            if message["params"]["version"] == changes + 1:
                break
    answered = time.perf_counter() - sent
    client.stop()
    print(f"rbcnc lsp, {changes} full changes of a {rows // 1000} 000-line document in a burst")
    print(f"  the last change to its diagnostics {answered * 1000:7.1f} ms, {published} checks published "
          "(target <= 2 s)")


if __name__ == "__main__":
    main()
