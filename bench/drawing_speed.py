"""Benchmark: importing a 2 000-entity drawing (target <= 1 s) and verifying a 6 m part
against its drawing (target <= 1 s), in process, best of 3.

The drawing: a tangent chain of 1 000 straights and 1 000 arcs (R3 000, 0.1° each),
6.2 m of centre line; the machine: jing2023 with 10 m of Z travel (its own 5 m
would refuse the part, E513).

Run: python bench/drawing_speed.py
"""

from __future__ import annotations

import math
import pathlib
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def drawing(path: pathlib.Path) -> None:
    import ezdxf

    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = 4
    msp = doc.modelspace()
    x = y = h = 0.0
    for _ in range(1000):
        nx, ny = x + 1.0 * math.cos(h), y + 1.0 * math.sin(h)
        msp.add_line((x, y), (nx, ny))
        x, y = nx, ny
        radius, sweep = 3000.0, 0.1
        cx, cy = x - radius * math.sin(h), y + radius * math.cos(h)
        a0 = math.degrees(h) - 90
        msp.add_arc((cx, cy), radius, a0, a0 + sweep)
        h += math.radians(sweep)
        x, y = cx + radius * math.sin(h), cy - radius * math.cos(h)
    doc.saveas(path)


def best(func, runs: int = 3) -> float:
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        func()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    from rbcnc.drawing import compare, part, program, reader
    from rbcnc.interp.compile import compile_source
    from rbcnc.jobs import runs

    folder = pathlib.Path(tempfile.mkdtemp())
    path = folder / "long.dxf"
    drawing(path)
    read_time = best(lambda: part.segments(reader.read(str(path))))
    found = reader.read(str(path))
    segments = part.segments(found)
    machine = folder / "long-machine.yaml"
    builtin = (ROOT / "rbcnc" / "machine" / "profiles" / "jing2023.yaml").read_text()
    machine.write_text(builtin.replace("name: jing2023", "name: long").replace(
        "Z:  {min: -5000.0, max: 5000.0,", "Z:  {min: -10000.0, max: 10000.0,"))
    imported = program.write(found, segments, "6063-T5", "Z H=40 B=20 T=2", str(machine))
    print(f"  import of {len(found.pieces)} entities ({sum(s.length for s in segments) / 1000:.2f} m): "
          f"{read_time:.2f} s (read, chain, segments)")
    source = folder / "long.rbp"
    source.write_text(imported.text)
    from rbcnc.interp.interpreter import Options

    compiled = compile_source(imported.text.encode(), str(source), Options(allow_paths=(str(folder),)))
    assert not compiled.errors, compiled.diagnostics[:3]
    setup = compiled.setup

    def verify() -> None:
        outcome = runs.execute(compiled, physics="prior")
        compare.compare(outcome.sim.part, reader.read(str(path)), setup.stock_length,
                        setup.machine.leading_allowance, setup.machine.trailing_allowance, 1.0)

    print(f"  verify --against of the {imported.stock_length / 1000:.2f} m part: {best(verify):.2f} s "
          "(simulate, read the drawing, fit, compare)")


if __name__ == "__main__":
    main()
