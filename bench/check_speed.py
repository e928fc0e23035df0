"""Benchmark: `rbcnc check` throughput on a 100 000-line program, beside yardsticks.

The program is 70 % plain motion words, 20 % words with expressions and 10 %
parameter assignments, and it passes every check (limits and interlocks too).  Printed, in one process and on the same text:

- rbcnc: the full check (parse by shape + interpret into the canon), lines/s,
  also with a comment of its own on every motion line (comments are not part
  of a line's shape, so they do not defeat the shape cache);
- lark: the plain LALR parse of every line with the same grammar (no shape
  cache, no semantics), lines/s;
- gcodeparser (regex only, no semantics; `pip install gcodeparser`), lines/s;
- both on a program of plain moves only (``G1 Z… X1=…``, what an imported drawing gives).

Each rbcnc run is timed in turn with a gcodeparser run on the same text, and each pair's ratio is printed
with their median: this machine's speed drifts within a minute, and a ratio of two moments says little.

Run: python bench/check_speed.py [--lines N] [--runs N]
"""

from __future__ import annotations

import argparse
import random
import statistics
import sys
import time


def program(lines: int, seed: int = 2023) -> str:
    """A valid program: Z walks to and fro over 0 … 1000 mm and the side rolls
    taper slowly, so that it passes the machine's limits and interlocks too."""
    rng = random.Random(seed)
    out = ["G21 G90", "M10", "#1 = 10", "#2 = 2.5", "F2400"]
    z, x1, x2 = 500.0, 10.0, 10.0
    for _ in range(lines - len(out)):
        roll = rng.random()
        if roll >= 0.9:
            out.append(f"#{rng.choice((3, 4))} = [#{rng.choice((1, 2))} + {rng.uniform(-1, 1):.4f}]")
            continue
        step = rng.uniform(5, 15) * rng.choice((-1, 1))
        z = z + step if 0 <= z + step <= 1000 else z - step
        x1 = min(30.0, max(0.0, x1 + rng.uniform(-0.3, 0.3)))
        x2 = min(30.0, max(0.0, x2 + rng.uniform(-0.3, 0.3)))
        if roll < 0.7:
            out.append(f"G1 Z{z:.3f} X1={x1:.3f} X2={x2:.2f}")
        else:
            a = rng.randint(0, 9)
            out.append(f"G1 Z[#1 * {a} + {z - 10 * a:.3f}] X1=[#2 + {x1 - 2.5:.3f}]")
    return "\n".join(out) + "\n"


def plain_moves(lines: int) -> str:
    """A valid program of plain moves only, as an imported drawing gives: Z walks to and fro, a side roll
    steps now and then."""
    out = ["M10 P5", "F6000"] + [f"G1 Z{100 + (i % 20) * 37}.5 X1={(i // 300) % 2}.25" for i in range(lines - 2)]
    return "\n".join(out) + "\n"


def best_of(runs: int, func) -> tuple[float, float]:
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        func()
        times.append(time.perf_counter() - start)
    return min(times), statistics.median(times)


def side_by_side(runs: int, ours, theirs) -> tuple[tuple[float, float], tuple[float, float], list[float]]:
    """Both timed in turn, ``runs`` times (this machine's speed drifts by up to 2× within a minute, so runs
    of one after runs of the other compare two moments, not two programs): each one's (best, median), and
    each pair's ratio of their time to ours."""
    mine, yours = [], []
    for _ in range(runs):
        for func, into in ((ours, mine), (theirs, yours)):
            start = time.perf_counter()
            func()
            into.append(time.perf_counter() - start)
    ratios = [y / m for m, y in zip(mine, yours)]
    return (min(mine), statistics.median(mine)), (min(yours), statistics.median(yours)), ratios


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--lines", type=int, default=100_000)
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args()
    text = program(args.lines)
    lines = text.splitlines()

    from rbcnc.interp.compile import compile_source
    from rbcnc.lang.parser import Parser

    def checker(source: str):
        def check() -> None:
            import rbcnc.lang.parser as parsing

            parsing._default_parser = Parser()  # a cold shape cache, as a fresh `rbcnc check`
            result = compile_source(source, "bench.rbp")
            assert result.errors == 0, result.diagnostics[:3]

        return check

    try:
        from gcodeparser import parse_gcode_lines
    except ImportError:
        parse_gcode_lines = None
    results: dict[str, tuple[float, float]] = {}
    paired: dict[str, list[float]] = {}

    def beside_gcodeparser(source: str, ours: str, theirs: str, pair: str) -> None:
        """rbcnc's check of ``source``, and gcodeparser's parse of it timed in turn where it is installed."""
        if parse_gcode_lines is None:
            results[ours] = best_of(args.runs, checker(source))
            return
        results[ours], results[theirs], paired[pair] = side_by_side(
            args.runs, checker(source), lambda: list(parse_gcode_lines(source)))

    checker(text)()  # warm the lark parser tables
    beside_gcodeparser(text, "rbcnc check (full semantics)", "gcodeparser (regex, no semantics)", "the mixed program")
    commented = "\n".join(f"{line} (step {i})" if line.startswith("G1") else line for i, line in enumerate(lines)) + "\n"
    results["… the same, a distinct comment on every G1"] = best_of(args.runs, checker(commented))

    from lark import Lark

    from rbcnc.lang.tables import grammar_text

    lark_parser = Lark(grammar_text(shaped=False), parser="lalr")
    sample = lines[: max(1, len(lines) // 10)]  # lark is slow: time a tenth, scale up

    def lark_plain():
        for line in sample:
            lark_parser.parse(line)

    best, median = best_of(1, lark_plain)
    scale = len(lines) / len(sample)
    results["lark LALR parse alone (same grammar)"] = (best * scale, median * scale)
    beside_gcodeparser(plain_moves(len(lines)), "plain moves only: rbcnc check", "plain moves only: gcodeparser",
                       "plain moves only")

    print(f"check throughput, {len(lines)} lines (best of {args.runs}; median in brackets), python {sys.version.split()[0]}")
    for name, (best, median) in results.items():
        print(f"  {name:<40} {len(lines) / best:>10,.0f} lines/s  ({len(lines) / median:,.0f})")
    for name, ratios in paired.items():
        shown = " ".join(f"{ratio:.2f}" for ratio in ratios)
        print(f"  rbcnc beside gcodeparser, {name}, each pair timed in turn: median {statistics.median(ratios):.2f}x "
              f"({shown})")
    if parse_gcode_lines is None:
        print("  gcodeparser not installed: pip install gcodeparser")


if __name__ == "__main__":
    main()
