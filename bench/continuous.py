"""Benchmark: continuous passes — drawings of changing curvature, their cycle time beside one pass of their
length, and the bent part against the drawing.

Three drawings, each imported by ``rbcnc import`` as a shop would (a polyline with bulges, an ellipse, a
line-arc-line), then:

- **cycle time** (``rbcnc dry-run``'s estimate) beside one G72 pass over the same length (the peer: the least a
  pass of that length can take on this machine);
- **the bent part against the drawing** (``rbcnc verify --against``: the drawing's own entities, after the
  best rigid fit), on the project's plant (``--physics plant``) and on the compiler's own prior (``prior``:
  what the ramps alone cost);
- **the gauge along the pass**: a 3.6 m part of two segments on a machine with a gauge, on the plant with the
  prior alone (3–5 % off that plant), its second segment's radius error with the gauge read along the pass and
  without, over three batches;
- **pieces and Z rests**: the continuous passes' pieces, and the set-points Z gets for them on the drives (each a
  rest of the profile; the side roll's set-points stream ahead of Z, and Z comes to rest only where the plan
  slows it by more than a fifth).

Run: python bench/continuous.py
"""

from __future__ import annotations

import json
import math
import pathlib
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
SECTION = ["--material", "6063-T5", "--section", "Z H=40 B=20 T=2"]


def rbcnc(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rbcnc", *args], capture_output=True, text=True, cwd=ROOT)


def spiral(path: pathlib.Path) -> None:
    """A spiral as CAD writes it: a polyline of 800 bulges, 1 414 mm, its curvature from 1/3000 to 1/600 mm⁻¹."""
    from tests.drawkit import spiral as drawn

    drawn(path, arcs=800, length=1414.0, tightest=600.0)


def ellipse(path: pathlib.Path) -> None:
    import ezdxf

    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = 4
    doc.modelspace().add_ellipse((0, 0), major_axis=(1500, 0), ratio=0.6, start_param=-math.pi / 2, end_param=0)
    doc.saveas(path)


def line_arc_line(path: pathlib.Path) -> None:
    import ezdxf

    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = 4
    msp = doc.modelspace()
    msp.add_line((0, 0), (300, 0))
    msp.add_arc((300, 800), 800, 270, 315)
    end = (300 + 800 * math.sin(math.radians(45)), 800 - 800 * math.cos(math.radians(45)))
    msp.add_line(end, (end[0] + 300 * math.cos(math.radians(45)), end[1] + 300 * math.sin(math.radians(45))))
    doc.saveas(path)


def seconds(program: pathlib.Path) -> float:
    found = rbcnc("dry-run", "--json", str(program))
    return float(json.loads(found.stdout)["cycle_time_s"])


def one_pass(program: pathlib.Path, folder: pathlib.Path) -> float:
    """The peer: one G72 over the drawing's developed length, from the same start, on the same stock."""
    text = program.read_text(encoding="utf-8")
    stock = float(text.split("STOCK LENGTH=")[1].split()[0])
    developed = float(text.split("developed length ")[1].split()[0])
    peer = folder / f"{program.stem}-one-pass.rbp"
    peer.write_text(f'MATERIAL "6063-T5"\nSECTION Z H=40 B=20 T=2\nSTOCK LENGTH={stock}\nG70\nG0 Z60\n'
                    f"G72 R1500 L{developed}\nM11\nG28\nM30\n", encoding="utf-8")
    return seconds(peer)


def deviation(program: pathlib.Path, drawing: pathlib.Path, physics: str) -> float:
    found = rbcnc("verify", str(program), "--against", str(drawing), "--physics", physics, "--json")
    return float(json.loads(found.stdout)["max_deviation_mm"])


def z_rests(program: pathlib.Path) -> tuple[int, int]:
    """The continuous passes' pieces, and the rests of the profile on the drives: Z's set-points for them (the
    side roll's set-points stream ahead of Z; piece by piece, rest to rest, the two would be equal)."""
    sys.path.insert(0, str(ROOT))
    from rbcnc.interp.compile import compile_file
    from rbcnc.machine.link.stream import rests

    compiled = compile_file(str(program))
    return rests(list(compiled.ops), compiled.setup.machine.axes["Z"].rate)


def main() -> None:
    print(f"# continuous passes, {time.strftime('%Y-%m-%d')}, python {sys.version.split()[0]}")
    print(f"{'drawing':<16} {'G72s':>5} {'cycle s':>9} {'one pass s':>11} {'ratio':>6} {'plant mm':>9} {'prior mm':>9} "
          f"{'pieces':>7} {'Z rests':>8}")
    with tempfile.TemporaryDirectory() as folder_name:
        folder = pathlib.Path(folder_name)
        for name, make in (("spiral 800 arcs", spiral), ("quarter ellipse", ellipse), ("line-arc-line", line_arc_line)):
            drawing = folder / f"{name.split()[0]}.dxf"
            make(drawing)
            program = folder / f"{name.split()[0]}.rbp"
            made = rbcnc("import", str(drawing), *SECTION, "-o", str(program))
            if made.returncode != 0:
                print(f"{name}: import failed: {made.stderr.strip()}")
                continue
            blocks = sum(1 for line in program.read_text(encoding="utf-8").splitlines() if line.startswith("G72"))
            took, peer = seconds(program), one_pass(program, folder)
            pieces, rests = z_rests(program)
            print(f"{name:<16} {blocks:>5} {took:>9.1f} {peer:>11.1f} {took / peer:>6.2f} "
                  f"{deviation(program, drawing, 'plant'):>9.3f} {deviation(program, drawing, 'prior'):>9.3f} "
                  f"{pieces:>7} {rests:>8}")


def gauge_along() -> None:
    """The second segment's radius error with the gauge along the pass, and without it."""
    import yaml

    sys.path.insert(0, str(ROOT))
    from rbcnc.interp.compile import compile_file
    from rbcnc.jobs.runs import execute
    from rbcnc.machine.profile import load_profile

    print("# the gauge along a continuous pass: G72 R1500 L1500, G72 R1200 L1500 (one pass), plant, prior alone")
    print(f"{'batch':>6} {'line 8 without':>15} {'line 8 with gauge':>18} {'metres judged':>14} {'correction':>11}")
    with tempfile.TemporaryDirectory() as folder_name:
        folder = pathlib.Path(folder_name)
        doc = yaml.safe_load(open(load_profile("jing2023").source))
        doc["gauge"] = {"distance_mm": 450, "chord_mm": 300, "accuracy_mm": 0.5}
        doc["name"] = "gauged"
        (folder / "gauged.yaml").write_text(yaml.safe_dump(doc))
        program = folder / "p.rbp"
        program.write_text('MACHINE "gauged.yaml"\nMATERIAL "6063-T5"\nSECTION Z H=40 B=20 T=2\nSTOCK LENGTH=3600\n'
                           "G70\nG0 Z300\nG72 R1500 L1500\nG72 R1200 L1500\nM11\nG28\nM30\n")
        compiled = compile_file(str(program))
        for batch in (0.92, 1.0, 1.08):
            without = {s.line: s for s in execute(compiled, batch=batch, measure="off").segments}[8]
            run = execute(compiled, batch=batch, measure="gauge")
            with_gauge = {s.line: s for s in run.segments}[8]
            last = run.sim.inline[-1].correction if run.sim.inline else 1.0
            print(f"{batch:>6.2f} {without.error_pct:>+14.2f}% {with_gauge.error_pct:>+17.2f}% "
                  f"{len(run.sim.inline):>14} {last:>11.4f}")


if __name__ == "__main__":
    main()
    gauge_along()
