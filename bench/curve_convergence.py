"""Benchmark: learning from few bends (issue 16) — the adaptive loop on a plant whose physics
differ from the prior (tests/plant.py: Swift hardening, a loaded shape that is not a circular
arc, machine compliance, 1 % yield scatter, 0.05 % measurement noise).

For each curve model, each plant (the test plant and four variants: stronger yield, softer
machine, more pinch fall-off, higher hardening) and each of three sequences of targets —
radii jumping across 900–3000 mm (900 → 1400 → 2400 → random), rising from 900 to 3000 mm,
one radius repeated — over several seeds: predict the feed from the curve, bend a new piece
on the plant, measure, record, refit.  Reported separately, as mean |R − target| / target:
the first part, bends 2–10 and bends 4–10; then the worst row.  Goals (issue 16): first part
<= 0.5 %, bends 2–10 <= 0.3 %, on every variant.  The part-to-part floor (1 % yield scatter)
is printed beside them: no model can do better than the pieces allow.

Run: python bench/curve_convergence.py [--seeds N] [--models default,powerlaw,physics] [--floor]
"""

from __future__ import annotations

import argparse
import pathlib
import random
import sys
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent))

from rbcnc.forming.curve import Curve, Model, Trial  # noqa: E402
from rbcnc.forming.materials import material  # noqa: E402
from rbcnc.forming.prior import Prior  # noqa: E402
from rbcnc.forming.sections import section  # noqa: E402
from rbcnc.machine.profile import load_profile  # noqa: E402
from tests.plant import Plant  # noqa: E402

BENDS = 10
PLANTS = {
    "test plant": {},
    "stronger yield (170 MPa)": {"yield_nominal": 170.0},
    "softer machine (5 kN/mm)": {"stiffness": 5000.0},
    "more pinch fall-off": {"moment_falloff": 0.03},
    "higher hardening (n 0.2)": {"swift_n": 0.2},
}


def targets(kind: str, seed: int) -> list[float]:
    rng = random.Random(seed)
    if kind == "jumping":
        return [900.0, 1400.0, 2400.0] + [rng.uniform(900.0, 3000.0) for _ in range(BENDS - 3)]
    if kind == "rising":
        return [900.0 + (3000.0 - 900.0) * k / (BENDS - 1) * rng.uniform(0.97, 1.0) for k in range(BENDS)]
    return [rng.choice((1000.0, 1500.0, 2200.0))] * BENDS  # one radius repeated


SEQUENCES = ("jumping", "rising", "repeated")


def plant_for(seed: int, variant: dict) -> Plant:
    plant = Plant(seed)
    for name, value in variant.items():
        setattr(plant, name, value)
    return plant


def run(model: str, seed: int, kind: str, prior: Prior, variant: dict) -> list[float]:
    plant = plant_for(seed, variant)
    curve = Curve("jing2023", "6063-T5", {"kind": "Z", "H": 40, "B": 20, "T": 2}, model=model)
    errors = []
    for target in targets(kind, seed):
        feed = Model(curve, prior).feed_for(target).value
        radius = plant.bend(feed)
        errors.append(abs(radius - target) / target * 100)
        curve.trials.append(Trial(feed, radius))
    return errors


def floor(seed: int, kind: str, variant: dict) -> float:
    """Bends 2-10 of a model that knew the plant's nominal piece exactly: the same pieces (the plant's
    random draws in the same order), each bent at the feed that forms a nominal piece to its target."""
    from scipy.optimize import brentq

    plant = plant_for(seed, variant)
    errors = []
    for target in targets(kind, seed):
        feed = brentq(lambda d, target=target: plant.true_radius(d) - target, 3.0, 45.0)
        errors.append(abs(plant.bend(feed) - target) / target * 100)
    return sum(errors[1:]) / (len(errors) - 1)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--seeds", type=int, default=6)
    parser.add_argument("--models", default="default,powerlaw,physics")
    parser.add_argument("--floor", action="store_true",
                        help="also the part-to-part floor (slow: the plant solved for each target)")
    args = parser.parse_args()
    models = args.models.split(",")
    prior = Prior(load_profile().rolls, section("Z", {"H": 40, "B": 20, "T": 2}), material("6063-T5"))
    started = time.perf_counter()
    print(f"learning from few bends: {args.seeds} seeds per row, {BENDS} bends, targets 900-3000 mm; "
          "mean error: first part | bends 2-10 | bends 4-10 (goals: <= 0.5 | <= 0.3 | —)")
    header = f"{'plant':<26} {'sequence':<9} " + " ".join(f"{m:>21}" for m in models)
    if args.floor:
        header += f" {'floor 2-10':>10}"
    print(header)
    worst = {m: [0.0, 0.0, 0.0] for m in models}
    for plant_name, variant in PLANTS.items():
        for kind in SEQUENCES:
            cells = []
            for model in models:
                runs = [run(model, seed, kind, prior, variant) for seed in range(args.seeds)]
                first = sum(r[0] for r in runs) / len(runs)
                early = sum(sum(r[1:10]) for r in runs) / (9 * len(runs))
                late = sum(sum(r[3:10]) for r in runs) / (7 * len(runs))
                for slot, value in enumerate((first, early, late)):
                    worst[model][slot] = max(worst[model][slot], value)
                cells.append(f"{first:6.2f} |{early:6.3f} |{late:6.3f}")
            row = f"{plant_name:<26} {kind:<9} " + " ".join(f"{c:>21}" for c in cells)
            if args.floor:
                row += f" {sum(floor(seed, kind, variant) for seed in range(args.seeds)) / args.seeds:>10.3f}"
            print(row, flush=True)
    print("worst row:")
    for model in models:
        first, early, late = worst[model]
        verdict = "meets both goals" if first <= 0.5 and early <= 0.3 else "does NOT meet the goals"
        print(f"  {model:>9}: first part {first:.2f} %, bends 2-10 {early:.3f} %, bends 4-10 {late:.3f} %: {verdict}")
    print(f"({time.perf_counter() - started:.0f} s)")


if __name__ == "__main__":
    main()
