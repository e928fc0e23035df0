"""Benchmark: the adaptive loop end to end on the simulator's plant.

For the Z-frame and the three-radius frame, starting with no curve (the
physical prior alone): bend a part (`run --learn`, a piece with the
material's yield scatter, a new seed each part), record its radii into the
curve, and verify the next part (a nominal piece).  Prints, part by part, the
largest radius error of the verify on every segment.  Target: within ±0.5 %
after 4–6 parts.

Run: python bench/learning_loop.py [--parts N] [--model physics|local|powerlaw]
"""

from __future__ import annotations

import argparse
import pathlib
import shutil
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--parts", type=int, default=8)
    parser.add_argument("--model", default="physics", help="the curve model to learn with (physics, local, powerlaw)")
    args = parser.parse_args()
    from rbcnc.interp.interpreter import Options
    from rbcnc.jobs import runs

    print("adaptive loop on the plant (--physics plant): largest |radius error| of a verify after each learnt part")
    for name in ("z-frame.rbp", "three-radius-frame.rbp"):
        folder = pathlib.Path(tempfile.mkdtemp())
        program = folder / name
        shutil.copy(ROOT / "programs" / name, program)
        options = Options(curves_dir=str(folder / "curves"))
        row = []
        for part in range(args.parts + 1):
            check = runs.simulate(str(program), options)
            row.append(max(abs(s.error_pct) for s in check.segments if s.error_pct is not None))
            if part == args.parts:
                break
            scatter = check.compiled.setup.material.scatter_pct
            bent = runs.simulate(str(program), options, scatter_pct=scatter, seed=1000 + part)
            runs.keep_record(bent, options, learn_radii=True)
            for made in (folder / "curves").glob("*.yaml"):  # the curve the run made, with the model asked for
                made.write_text(made.read_text().replace("model: physics", f"model: {args.model}"))
        shown = "  ".join(f"{e:5.2f}" for e in row)
        within = next((i for i, e in enumerate(row) if e <= 0.5 and all(x <= 0.5 for x in row[i:])), None)
        print(f"  {name:<24} parts learnt 0…{args.parts}: {shown} %   within ±0.5 % from part {within}")
        shutil.rmtree(folder)


if __name__ == "__main__":
    main()
