"""Benchmark: the batch's certificate as the first part's lever (issue 16, part 4).

A batch of 6063-T5 whose yield is not the library's 145 MPa (its mill
certificate says so). The Z-frame, compiled with no curve, is bent on the
simulator's plant from a piece of that batch: once with the program saying
only MATERIAL "6063-T5", once with MATERIAL "6063-T5" YIELD=<certificate>.
Prints the first part's radius error both ways. What the certificate cannot
remove is the plant's own difference from the prior (its loaded shape and
compliance): that the curve learns.

Run: python bench/certificate.py
"""

from __future__ import annotations

import pathlib
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main() -> None:
    from rbcnc.interp.compile import compile_file
    from rbcnc.interp.interpreter import Options
    from rbcnc.jobs import runs

    folder = pathlib.Path(tempfile.mkdtemp())
    source = (ROOT / "programs" / "z-frame.rbp").read_text()
    options = Options(curves_dir=str(folder / "no-curves"))
    print("first part of the Z-frame on the plant, no curve: radius error of the G72 (R1000)")
    print(f"  {'batch yield':>12}  {'program: library 145 MPa':>26}  {'program: YIELD= certificate':>28}")
    for batch in (130.0, 145.0, 160.0, 175.0):
        nominal = folder / "nominal.rbp"
        nominal.write_text(source)
        certified = folder / "certified.rbp"
        certified.write_text(source.replace('MATERIAL "6063-T5"', f'MATERIAL "6063-T5" YIELD={batch:g}'))
        errors = []
        for path in (nominal, certified):
            outcome = runs.execute(compile_file(str(path), options), piece_yield=batch)
            errors.append(next(s.error_pct for s in outcome.segments if s.kind == "G72"))
        print(f"  {batch:>9.0f} MPa  {errors[0]:>+25.2f} %  {errors[1]:>+27.2f} %")


if __name__ == "__main__":
    main()
