"""Benchmark: learning from few bends (issue 16) — the adaptive loop on plants whose physics
differ from the prior.

Two independent plant models, each with variants:

- **the project's plant** (rbcnc/forming/plant.py, what ``rbcnc run`` and ``verify`` form parts
  with): Swift hardening, the clamped-cantilever loaded shape κ0 − share·M0/EI = 1/R_geo, the
  frame's compliance, the material's yield scatter; variants: stronger yield, softer machine,
  more pinch fall-off (share 0.5 instead of 1/3), higher hardening;
- **the test plant** (tests/plant.py, no code shared with rbcnc.forming): Swift hardening of its
  own, a moment falling along the span on the loading curve, compliance, a side roll 1 mm off,
  1 % yield scatter, 0.05 % measurement noise; variants as above (pinch fall-off 3 % instead
  of 1.5 %) and two more (no fall-off, weaker yield).

For each curve model, plant and sequence of targets — radii jumping across 900–3000 mm
(900 → 1400 → 2400 → random), rising from 900 to 3000 mm, one radius repeated — over several
seeds: predict the feed from the curve, bend a new piece, measure, record, refit.  Reported as
mean |R − target| / target: the first part, bends 2–10, bends 4–10; then the worst row.
``--random N`` adds N plants drawn at random from both models' parameter ranges (a batch's
yield ±10–15 %, hardening, stiffness 5–1000 kN/mm, loaded shape, side-roll position) and
reports their mean, 90th percentile and worst run.  Goals (issue 16): first part <= 0.5 %,
bends 2–10 <= 0.3 %.  ``--floor`` prints the part-to-part floor beside each row: bends 2–10 of
a model that knew the plant's nominal piece exactly (the yield scatter alone).

``--loop``: the same on a machine that measures (issue 23): each piece is read by the force loop at the
curve's feed and bent at the corrected one, and its trial carries the feed sent and the force read there.

Run: python bench/curve_convergence.py [--seeds N] [--models physics,local,powerlaw] [--floor] [--random N] [--loop]
"""

from __future__ import annotations

import argparse
import math
import pathlib
import random
import sys
import time
from dataclasses import replace

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402
from scipy.optimize import brentq  # noqa: E402

from rbcnc.forming.bends import Trial  # noqa: E402
from rbcnc.forming.curve import Curve, Model
from rbcnc.forming.materials import material  # noqa: E402
from rbcnc.forming.plant import Plant as ProjectPlantModel  # noqa: E402
from rbcnc.forming.prior import Prior  # noqa: E402
from rbcnc.forming.sections import section  # noqa: E402
from rbcnc.machine.profile import load_profile  # noqa: E402
from tests.plant import Plant as TestPlant  # noqa: E402

BENDS = 10
SECTION = {"kind": "Z", "H": 40, "B": 20, "T": 2}
ROLLS = load_profile().rolls
SEC = section("Z", {"H": 40, "B": 20, "T": 2})
MATERIAL = material("6063-T5")
STIFFNESS = load_profile().side_roll_stiffness


class ProjectPlant:
    """rbcnc's own plant with piece-to-piece yield scatter and measurement noise (the finished
    curvature interpolated over nine yield factors, as ``verify --parts`` does)."""

    FACTORS = np.linspace(0.96, 1.04, 9)
    _built: dict = {}

    def __init__(self, seed: int, stiffness: float = STIFFNESS, yield_factor: float = 1.0, swift_n: float | None = None,
                 swift_e0: float | None = None, pinch_share: float = 1 / 3, noise: float = 0.0005) -> None:
        self.rng = np.random.default_rng(seed + 1000)
        self.noise = noise
        self.scatter = MATERIAL.scatter_pct / 100
        key = (stiffness, yield_factor, swift_n, swift_e0, pinch_share)
        if key not in self._built:
            mat = replace(MATERIAL, swift_n=MATERIAL.swift_n if swift_n is None else swift_n,
                          swift_e0=MATERIAL.swift_e0 if swift_e0 is None else swift_e0)
            self._built[key] = [ProjectPlantModel(ROLLS, SEC, mat, stiffness, yield_factor * f, pinch_share)
                                for f in self.FACTORS]
        self.plants = self._built[key]

    def _curvature(self, feed: float, factor: float) -> float:
        found = [p.state(feed).finished_curvature for p in self.plants]
        return float(np.interp(factor, self.FACTORS, found))

    def bend(self, feed: float) -> float:
        kappa = self._curvature(feed, 1 + self.scatter * self.rng.standard_normal())
        return 1 / kappa * (1 + self.noise * self.rng.standard_normal())

    # the force loop (--loop): a piece drawn first, read at one feed, bent at another
    def draw(self) -> float:
        return 1 + self.scatter * self.rng.standard_normal()

    def force(self, feed: float, factor: float) -> float:
        return float(np.interp(factor, self.FACTORS, [p.state(feed).side_roll_force for p in self.plants]))

    def formed(self, feed: float, factor: float) -> float:
        return 1 / self._curvature(feed, factor)

    def measured(self, feed: float, factor: float) -> float:
        return self.formed(feed, factor) * (1 + self.noise * self.rng.standard_normal())

    def true_radius(self, feed: float) -> float:
        return 1 / self._curvature(feed, 1.0)


class _LoopTestPlant(TestPlant):
    """tests/plant.py, for the force loop: a piece drawn first, read at one feed, bent at another."""

    def draw(self) -> float:
        return 1 + self.yield_scatter * self.rng.standard_normal()

    def force(self, feed: float, factor: float) -> float:
        return self.bend_with_force(feed, factor)[1]

    def formed(self, feed: float, factor: float) -> float:
        return self.bend_with_force(feed, factor)[0]

    def measured(self, feed: float, factor: float) -> float:
        return self.formed(feed, factor) * (1 + self.noise * self.rng.standard_normal())


def _test_plant(seed: int, **variant) -> TestPlant:
    plant = _LoopTestPlant(seed)
    for name, value in variant.items():
        setattr(plant, name, value)
    return plant


PLANTS = {
    "project plant": (ProjectPlant, {}),
    "  stronger yield (+15 %)": (ProjectPlant, {"yield_factor": 1.15}),
    "  softer machine (5 kN/mm)": (ProjectPlant, {"stiffness": 5000.0}),
    "  more pinch fall-off (0.5)": (ProjectPlant, {"pinch_share": 0.5}),
    "  higher hardening (n 0.2)": (ProjectPlant, {"swift_n": 0.2}),
    "test plant": (_test_plant, {}),
    "  stronger yield (170 MPa)": (_test_plant, {"yield_nominal": 170.0}),
    "  softer machine (5 kN/mm) ": (_test_plant, {"stiffness": 5000.0}),
    "  more pinch fall-off (3 %)": (_test_plant, {"moment_falloff": 0.03}),
    "  higher hardening (n 0.2) ": (_test_plant, {"swift_n": 0.2}),
    "  no pinch fall-off": (_test_plant, {"moment_falloff": 0.0}),
    "  weaker yield (135 MPa)": (_test_plant, {"yield_nominal": 135.0}),
}


def random_plant(index: int):
    """A plant drawn from either model's plausible parameter range (even: the test plant, odd: the project's)."""
    rng = random.Random(7919 * index + 13)
    if index % 2 == 0:
        return _test_plant(index, yield_nominal=145 * rng.uniform(0.9, 1.15), swift_n=rng.uniform(0.05, 0.2),
                           stiffness=math.exp(rng.uniform(math.log(5000), math.log(50000))),
                           moment_falloff=rng.uniform(0.0, 0.03), x0=190 + rng.uniform(-1, 1),
                           modulus=68900 * rng.uniform(0.97, 1.01))
    return ProjectPlant(index, stiffness=math.exp(rng.uniform(math.log(5000), math.log(1e6))),
                        yield_factor=rng.uniform(0.9, 1.15), swift_n=rng.uniform(0.05, 0.2),
                        swift_e0=rng.uniform(0.003, 0.01), pinch_share=rng.uniform(0.0, 0.4))


def reseeded(plant, seed: int):
    """The plant with its pieces drawn afresh: every model bends the same pieces."""
    plant.rng = np.random.default_rng(seed + 555)
    return plant


def targets(kind: str, seed: int) -> list[float]:
    rng = random.Random(seed)
    if kind == "jumping":
        return [900.0, 1400.0, 2400.0] + [rng.uniform(900.0, 3000.0) for _ in range(BENDS - 3)]
    if kind == "rising":
        return [900.0 + (3000.0 - 900.0) * k / (BENDS - 1) * rng.uniform(0.97, 1.0) for k in range(BENDS)]
    return [rng.choice((1000.0, 1500.0, 2200.0))] * BENDS  # one radius repeated


SEQUENCES = ("jumping", "rising", "repeated")


def run(model: str, plant, kind: str, seed: int, prior: Prior) -> list[float]:
    curve = Curve("jing2023", "6063-T5", dict(SECTION), model=model)
    errors = []
    for target in targets(kind, seed):
        feed = Model(curve, prior).feed_for(target).value
        radius = plant.bend(feed)
        errors.append(abs(radius - target) / target * 100)
        curve.trials.append(Trial(feed, radius))
    return errors


FORCE_NOISE = 40.0 / math.sqrt(24)  # N: the link's mean of 24 readings with 2 ‰ (40 N) of noise each


def run_loop(model: str, plant, kind: str, seed: int, prior: Prior, second: list | None = None) -> list[float]:
    """As ``run``, on a machine that measures: each piece read at the curve's feed, bent at the force loop's
    (forming/control.py), its trial recorded with the feed sent and the force read there.  ``second`` gets, for
    bend 2, (its error, the error of the same piece bent at the prior's feed), both without the measurement's
    noise: did the one trial move bend 2's radius further from the truth than the prior alone would have bent it?"""
    from rbcnc.forming.control import Reading, band, controller_for

    curve = Curve("jing2023", "6063-T5", dict(SECTION), model=model)
    noise = random.Random(seed + 77)
    errors = []
    for target in targets(kind, seed):
        fitted = Model(curve, prior)
        planned = fitted.feed_for(target).value
        loop = controller_for(prior, fitted.params, tuple((t.d, t.F * 1000) for t in fitted.trials if t.F is not None))
        factor = plant.draw()
        reading = Reading(plant.force(planned, factor) + noise.gauss(0, FORCE_NOISE), 24)
        feed = loop.correct(target, planned, *band(planned, 0.10, 60.0), reading).feed
        radius = plant.measured(feed, factor)
        if second is not None and len(errors) == 1:
            alone = Model(Curve("jing2023", "6063-T5", dict(SECTION), model=model), prior).feed_for(target).value
            second.append((abs(plant.formed(feed, factor) - target) / target * 100,
                           abs(plant.formed(alone, factor) - target) / target * 100))
        errors.append(abs(radius - target) / target * 100)
        curve.trials.append(Trial(feed, radius, F=(plant.force(feed, factor) + noise.gauss(0, FORCE_NOISE)) / 1000))
    return errors


def floor(plant, kind: str, seed: int) -> float:
    """Bends 2-10 of a model that knew the plant's nominal piece: the same pieces (the plant's random
    draws in the same order), each bent at the feed that forms a nominal piece to its target."""
    errors = []
    for target in targets(kind, seed):
        feed = brentq(lambda d, target=target: plant.true_radius(d) - target, 5.0, 45.0)
        errors.append(abs(plant.bend(feed) - target) / target * 100)
    return sum(errors[1:]) / (len(errors) - 1)


def summary(errors: list[list[float]]) -> tuple[float, float, float]:
    a = np.array(errors)
    return float(a[:, 0].mean()), float(a[:, 1:].mean()), float(a[:, 3:].mean())


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--seeds", type=int, default=6)
    parser.add_argument("--models", default="physics,local,powerlaw")
    parser.add_argument("--floor", action="store_true",
                        help="also the part-to-part floor (slow: the plant solved for each target)")
    parser.add_argument("--random", type=int, default=0, help="also this many plants drawn at random")
    parser.add_argument("--loop", action="store_true",
                        help="a machine that measures: each piece read by the force loop and its feed corrected, "
                             "its trial recorded with its force (forming/control.py)")
    args = parser.parse_args()
    runner = run_loop if args.loop else run
    models = args.models.split(",")
    prior = Prior(ROLLS, SEC, MATERIAL)
    started = time.perf_counter()
    print(f"learning from few bends: {args.seeds} seeds per row, {BENDS} bends, targets 900-3000 mm; "
          "mean error %: first part | bends 2-10 | bends 4-10 (goals: <= 0.5 | <= 0.3 | —)")
    header = f"{'plant':<28} {'sequence':<9} " + " ".join(f"{m:>21}" for m in models)
    if args.floor:
        header += f" {'floor 2-10':>10}"
    print(header)
    worst = {m: [0.0, 0.0, 0.0] for m in models}
    means = {m: [0.0, 0.0, 0.0] for m in models}
    second = {m: [] for m in models}  # (bend 1, bend 2) of every jumping run: is bend 2 ever worse?
    against_prior = {m: [] for m in models}  # --loop: (bend 2, the prior's at bend 2's radius), same pieces
    rows = 0
    for plant_name, (make, variant) in PLANTS.items():
        for kind in SEQUENCES:
            cells = []
            for model in models:
                if args.loop and kind == "jumping":
                    runs = [run_loop(model, make(seed, **variant), kind, seed, prior, against_prior[model])
                            for seed in range(args.seeds)]
                else:
                    runs = [runner(model, make(seed, **variant), kind, seed, prior) for seed in range(args.seeds)]
                if kind == "jumping":
                    second[model].extend((run[0], run[1]) for run in runs)
                found = summary(runs)
                for slot, value in enumerate(found):
                    worst[model][slot] = max(worst[model][slot], value)
                    means[model][slot] += value
                cells.append(f"{found[0]:6.2f} |{found[1]:6.3f} |{found[2]:6.3f}")
            rows += 1
            row = f"{plant_name:<28} {kind:<9} " + " ".join(f"{c:>21}" for c in cells)
            if args.floor:
                row += f" {sum(floor(make(seed, **variant), kind, seed) for seed in range(args.seeds)) / args.seeds:>10.3f}"
            print(row, flush=True)
    print("over the rows:")
    for model in models:
        first, early, late = worst[model]
        verdict = "meets both goals" if first <= 0.5 and early <= 0.3 else "does NOT meet the goals"
        m = [v / rows for v in means[model]]
        print(f"  {model:>9}: worst row: first part {first:.2f} %, bends 2-10 {early:.3f} %, bends 4-10 {late:.3f} % "
              f"({verdict}); mean row: {m[0]:.2f} %, {m[1]:.3f} %, {m[2]:.3f} %")
        pairs = second[model]
        worse = sum(1 for one, two in pairs if two > one)
        print(f"  {model:>9}: jumping radii (900 -> 1400): bend 2 worse than bend 1 in {worse} of {len(pairs)} runs; "
              f"bend 2 {np.mean([two for _, two in pairs]):.3f} % mean, {max(two for _, two in pairs):.3f} % worst")
        if args.loop:
            pairs = against_prior[model]
            further = sum(1 for two, alone in pairs if two > alone)
            print(f"  {model:>9}: the same pieces at bend 2 (R1400), without the measurement's noise: one trial took "
                  f"bend 2 further from its target than the prior alone would have bent it in {further} of "
                  f"{len(pairs)} runs ({np.mean([two for two, _ in pairs]):.3f} % against the prior's "
                  f"{np.mean([alone for _, alone in pairs]):.3f} % mean, worst {max(two - alone for two, alone in pairs):+.3f} "
                  "points)")
    if args.random:
        print(f"{args.random} random plants, jumping and rising (mean | 90th percentile | worst run of bends 2-10):")
        plants = [random_plant(index) for index in range(args.random)]
        for model in models:
            runs = [runner(model, reseeded(plant, index), kind, index, prior)
                    for index, plant in enumerate(plants) for kind in ("jumping", "rising")]
            per_run = np.array(runs)[:, 1:].mean(axis=1)
            first, early, late = summary(runs)
            b23 = float(np.array(runs)[:, 1:3].mean())
            print(f"  {model:>9}: first part {first:.2f} %, bends 2-10 {early:.3f} % | {np.percentile(per_run, 90):.3f} % | "
                  f"{per_run.max():.3f} %, bends 2-3 {b23:.3f} %, bends 4-10 {late:.3f} %", flush=True)
    print(f"({time.perf_counter() - started:.0f} s)")


if __name__ == "__main__":
    main()
