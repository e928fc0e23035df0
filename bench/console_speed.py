"""Benchmark: the operator console (`rbcnc serve`, a real uvicorn server on loopback).

1. The program list of a 50-program folder (target <= 200 ms): the first list of a
   folder nobody has checked yet (every program compiled), then the list as the
   operator sees it (checked once, re-checked when a program or the curve store
   changes), then the list after one program changed.
2. Live progress during a run on the simulated machine (target >= 10 updates/s):
   the Server-Sent Events a page receives, counted with the axis positions that
   changed between them.
3. Stop under load (target <= 300 ms): a run on the drives (drive-sim over Modbus
   TCP) in its first long Z feed, thirty `verify.svg` requests in flight, then
   Stop; the time from the press to the last of the five quick stops in the
   drive-sim's log (its own clock), and what the thirty plots were answered.
   Then the same with fifty pages of a program whose journal is 30 MB in flight
   (its journal page and its program page).

Run: python bench/console_speed.py [--programs 50] [--lists 20]
"""

from __future__ import annotations

import argparse
import http.cookiejar
import json
import pathlib
import shutil
import statistics
import sys
import tempfile
import time
import urllib.request

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def folder_of(count: int) -> pathlib.Path:
    """``count`` programs: the examples with their radii varied, so no two compile alike."""
    folder = pathlib.Path(tempfile.mkdtemp()) / "programs"
    folder.mkdir()
    examples = sorted((ROOT / "programs").glob("*.rbp"))
    for number in range(count):
        source = examples[number % len(examples)]
        text = source.read_text().replace("#<r> = 1000", f"#<r> = {900 + 7 * number}")
        (folder / f"{number:02d}-{source.name}").write_text(text)
    return folder


def timed(opener, url: str) -> tuple[float, bytes]:
    started = time.perf_counter()
    with opener.open(url) as response:
        body = response.read()
    return time.perf_counter() - started, body


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--programs", type=int, default=50)
    parser.add_argument("--lists", type=int, default=20)
    parser.add_argument("--stop-only", action="store_true", help="only the Stop under load")
    args = parser.parse_args()
    from tests.consolekit import Served

    if args.stop_only:
        folder = folder_of(len(list((ROOT / "programs").glob("*.rbp"))))
        try:
            stop_under_loads(folder, next(folder.glob("*z-frame.rbp")).name)
        finally:
            shutil.rmtree(folder.parent, ignore_errors=True)
        return

    folder = folder_of(args.programs)
    opener = urllib.request.build_opener(urllib.request.HTTPCookieProcessor(http.cookiejar.CookieJar()))

    # a folder nobody has checked: the console's own check at start-up is not waited for
    served = Served(folder, speedup=20)
    try:
        first, body = timed(opener, served.url + "/")
        assert body.count(b'class="program"') == args.programs, "not every program listed"
        pending = body.count("checking…".encode())
        while b'data-pending="yes"' in body:
            time.sleep(0.02)
            _, body = timed(opener, served.url + "/")
        all_checked = time.perf_counter() - served.ready
        lists = sorted(timed(opener, served.url + "/")[0] for _ in range(args.lists))
        changed_file = next(folder.glob("*.rbp"))
        changed_file.write_text(changed_file.read_text() + "\n")
        one_changed, _ = timed(opener, served.url + "/")
        print(f"program list, {args.programs} programs (target <= 200 ms):")
        print(f"  first list (nothing checked yet)   {first * 1000:7.1f} ms ({pending} still being checked)")
        print(f"  every program checked              {all_checked * 1000:7.1f} ms after the server answered")
        print(f"  the list (checked, unchanged)      {statistics.median(lists) * 1000:7.1f} ms median, "
              f"{lists[int(0.95 * (len(lists) - 1))] * 1000:.1f} ms p95 over {args.lists}")
        print(f"  the list after one program changed {one_changed * 1000:6.1f} ms")

        program = next(folder.glob("*z-frame.rbp")).name
        progress(opener, served, program, "sim", f"on the simulated machine, {program} at 20x")
    finally:
        served.stop()
    from tests.linkkit import DriveSim

    drives = DriveSim(speedup=20)
    served = Served(folder, "--link", drives.url)
    try:
        opener = urllib.request.build_opener(urllib.request.HTTPCookieProcessor(http.cookiejar.CookieJar()))
        progress(opener, served, program, "link", f"on the drives (drive-sim at 20x over Modbus TCP), {program}")
    finally:
        served.stop()
        drives.stop()
    try:
        stop_under_loads(folder, program)
    finally:
        shutil.rmtree(folder.parent, ignore_errors=True)


def stop_under_loads(folder: pathlib.Path, program: str) -> None:
    stop_under_load(folder, program)
    big = big_journal(folder)
    stop_under_load(folder, program, 50, pages=(f"/programs/{big}/journal", f"/programs/{big}"),
                    what=f"pages of a {(folder / big).with_suffix('.journal.jsonl').stat().st_size >> 20} MB "
                         "journal (the journal page and the program page)")


def big_journal(folder: pathlib.Path, megabytes: int = 30) -> str:
    """A program in the folder with a journal of ``megabytes``: a long run's, stopped (its pages read it)."""
    name = "long-run.rbp"
    shutil.copy(next(folder.glob("*z-frame.rbp")), folder / name)
    lines = [json.dumps({"event": "start", "rbcnc_journal": 1, "program": str(folder / name), "sha256": "0" * 64,
                         "moves": 10 ** 6, "t": time.time()})]
    size, index = 0, 0
    while size < megabytes << 20:
        for event in ("sent", "done"):
            line = json.dumps({"event": event, "index": index, "line": 14, "kind": "feed",
                               "axes": {"Z": index / 10, "X2": 18.8}, "t": time.time()})
            lines.append(line)
            size += len(line) + 1
        index += 1
    lines.append(json.dumps({"event": "stopped", "index": index, "line": 14, "reason": "stopped by the operator",
                             "quick_stop": ["Z", "X1", "X2", "U", "P"], "t": time.time()}))
    (folder / name).with_suffix(".journal.jsonl").write_text("\n".join(lines) + "\n")
    return name


def stop_under_load(folder: pathlib.Path, program: str, plots: int = 30, runs: int = 3,
                    pages: tuple[str, ...] | None = None, what: str = "verify.svg requests") -> None:
    import threading
    import urllib.error

    from tests.consolekit import Served
    from tests.linkkit import DriveSim

    latencies, answered, answered_in = [], [], []
    for run in range(runs):
        log = folder.parent / f"sim-{run}.log"
        drives = DriveSim(speedup=2, log=log)
        served = Served(folder, "--link", drives.url)
        try:
            opener = urllib.request.build_opener(urllib.request.HTTPCookieProcessor(http.cookiejar.CookieJar()))
            opener.open(served.url + "/")
            opener.open(urllib.request.Request(f"{served.url}/programs/{program}/run", data=b"on=link", method="POST",
                                               headers={"Origin": served.url})).read()
            deadline = time.monotonic() + 30
            while served.state()["line"] != 14 and time.monotonic() < deadline:
                time.sleep(0.01)
            statuses: list[int] = []

            def plot(number: int, opener=opener, served=served, statuses=statuses) -> None:
                wanted = pages or (f"/programs/{program}/verify.svg",)
                try:
                    with opener.open(served.url + wanted[number % len(wanted)], timeout=120) as answer:
                        answer.read()
                        statuses.append(answer.status)
                except urllib.error.HTTPError as refused:
                    statuses.append(refused.code)

            threads = [threading.Thread(target=plot, args=(number,)) for number in range(plots)]
            for thread in threads:
                thread.start()
            time.sleep(0.2)
            pressed = time.time()
            opener.open(urllib.request.Request(served.url + "/run/stop", data=b"", method="POST",
                                               headers={"Origin": served.url})).read()
            answered_in.append(time.time() - pressed)
            for thread in threads:
                thread.join(120)
            time.sleep(0.5)
        finally:
            served.stop()
            drives.stop()
        stops = [entry["t"] for entry in map(json.loads, log.read_text().splitlines())
                 if entry["t"] >= pressed and entry["set"] and entry["set"][0].get("means") == "quick stop"]
        assert len(stops) == 5, stops
        latencies.append(max(stops) - pressed)
        answered.append(f"{statuses.count(200)} answered, {statuses.count(503)} told 503")
    print(f"Stop on the drives with {plots} {what} in flight, {runs} runs (target <= 300 ms):")
    print(f"  press -> last quick stop: median {statistics.median(latencies) * 1000:.0f} ms, "
          f"worst {max(latencies) * 1000:.0f} ms (Stop answered in {statistics.median(answered_in) * 1000:.0f} ms); "
          f"the pages: {'; '.join(answered)}")


def progress(opener, served, program: str, where: str, what: str) -> None:
    """Run ``program`` and count the Server-Sent Events a page receives while it runs."""
    opener.open(served.url + "/")  # the page hands over the cookie
    request = urllib.request.Request(f"{served.url}/programs/{program}/run", data=f"on={where}".encode(),
                                     method="POST", headers={"Origin": served.url})
    opener.open(request).read()
    events, moved, last = [], 0, None
    with opener.open(served.url + "/run/events") as stream:
        started = time.perf_counter()
        for raw in stream:
            line = raw.decode().strip()
            if line.startswith("event: end"):
                break
            if line.startswith("data: ") and line != "data: {}":
                state = json.loads(line[6:])
                events.append((time.perf_counter(), state))
                if last is not None and state["positions"] != last:
                    moved += 1
                last = state["positions"]
        wall = time.perf_counter() - started
    assert events[-1][1]["state"] == "done", events[-1][1]
    running = [t for t, s in events if s["state"] == "running"]
    span = running[-1] - running[0] if len(running) > 1 else wall
    gaps = sorted(b - a for a, b in zip(running, running[1:]))
    print(f"live progress {what} (target >= 10 updates/s):")
    print(f"  {len(events)} events in {wall:.2f} s; while running {len(running) / span:.1f} updates/s, "
          f"{moved} with the axes moved; longest gap {gaps[-1] * 1000:.0f} ms, median {statistics.median(gaps) * 1000:.0f} ms")


if __name__ == "__main__":
    main()
