"""Benchmark: the adaptive loop (forming.md) on a plant whose physics differ
from the prior (tests/plant.py: Swift hardening, a loaded shape that is not a
circular arc, machine compliance, 1 % yield scatter, 0.05 % measurement noise).

For each model and each of several random sequences of targets between 900
and 3000 mm (one curve): predict the feed, bend a new piece on the plant,
measure, record, refit.  Prints the mean |R − target| / target trial by trial
and the mean from the 4th trial on.  Goal: <= 0.5 % from the 4th trial on.

Run: python bench/curve_convergence.py [--sequences N] [--trials N]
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

VARIANTS = {
    "stronger yield (170 MPa)": {"yield_nominal": 170.0},
    "softer machine (5 kN/mm)": {"stiffness": 5000.0},
    "more pinch concentration": {"moment_falloff": 0.03},
    "harder hardening (n 0.2)": {"swift_n": 0.2},
}


def run(model: str, seed: int, trials: int, prior: Prior, variant: dict | None = None) -> list[float]:
    rng = random.Random(seed)
    plant = Plant(seed)
    for name, value in (variant or {}).items():
        setattr(plant, name, value)
    curve = Curve("jing2023", "6063-T5", {"kind": "Z", "H": 40, "B": 20, "T": 2}, model=model)
    errors = []
    for _ in range(trials):
        target = rng.uniform(900.0, 3000.0)
        feed = Model(curve, prior).feed_for(target).value
        radius = plant.bend(feed)
        errors.append(abs(radius - target) / target * 100)
        curve.trials.append(Trial(feed, radius))
    return errors


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--sequences", type=int, default=8)
    parser.add_argument("--trials", type=int, default=12)
    parser.add_argument("--no-variants", action="store_true", help="skip the plant variants")
    args = parser.parse_args()
    prior = Prior(load_profile().rolls, section("Z", {"H": 40, "B": 20, "T": 2}), material("6063-T5"))
    started = time.perf_counter()
    models = ("powerlaw", "default", "physics")
    table = {}
    for model in models:
        runs = [run(model, seed, args.trials, prior) for seed in range(args.sequences)]
        table[model] = [sum(r[k] for r in runs) / len(runs) for k in range(args.trials)]
        late = [e for r in runs for e in r[3:]]
        table[model + "_late"] = sum(late) / len(late)
        table[model + "_worst"] = max(late)
        early = [e for r in runs for e in r[1:10]]
        table[model + "_early"] = sum(early) / len(early)
    print(f"adaptive loop on the plant: {args.sequences} sequences x {args.trials} trials, targets 900-3000 mm")
    print(f"{'trial':>5} " + " ".join(f"{m + ' %':>11}" for m in models))
    for k in range(args.trials):
        print(f"{k + 1:>5} " + " ".join(f"{table[m][k]:>11.3f}" for m in models))
    for model in models:
        print(f"{model:>9}: mean from trial 4 on {table[model + '_late']:.3f} %, worst {table[model + '_worst']:.3f} %, "
              f"bends 2-10 {table[model + '_early']:.3f} %")
    if not args.no_variants:
        print("robustness: the same loop on plant variants (6 sequences each), mean from trial 4 on")
        print(f"{'variant':<28} " + " ".join(f"{m + ' %':>11}" for m in models))
        for name, variant in VARIANTS.items():
            means = []
            for model in models:
                late = [e for seed in range(6) for e in run(model, seed, args.trials, prior, variant)[3:]]
                means.append(sum(late) / len(late))
            print(f"{name:<28} " + " ".join(f"{m:>11.3f}" for m in means))
    print(f"({time.perf_counter() - started:.1f} s)")


if __name__ == "__main__":
    main()
