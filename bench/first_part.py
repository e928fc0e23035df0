"""Benchmark: the first part right (issue 23) — a machine that measures the piece while it bends.

Two plants of different form, neither of them the compiler's prior:

- **the project's plant** (rbcnc/forming/plant.py, what ``rbcnc run`` and drive-sim bend with): Swift
  hardening, the clamped-cantilever loaded shape, the frame's compliance;
- **the test plant** (tests/plant.py, no code shared with rbcnc.forming): its own Swift law, a moment
  falling along the span, compliance, a side roll 1 mm from where the profile says.

Four first parts, each at R900, R1800 and R3000:

- **a new batch**: the curve was learnt on this machine from six parts of the old batch (each with the
  force its side roll read, as a linked run records it); the new batch is 8 % weaker;
- **one trial**: the curve holds one part of the old batch (R1400, with its force); the new batch is 5 %
  stronger;
- **a new material on a calibrated machine**: the machine bent 6063-T5 (six parts, with forces); now
  6061-T6 on the same section, with no curve of its own;
- **a brand-new machine and curve**: nothing but the prior.

Each with neither loop, the force loop alone (one pass), measured passes alone (G72 Q2: the pass before
the last measured by the gauge), both, and both with three passes (two measured).  The executor is the one the simulator and the drive link
use (``forming.control.PassLoop``): the same code decides.  Every reading is noisy as the machine's:
the trial pieces scatter 1 % in yield and are measured to 0.05 %, the force is the mean of 24 readings
with 40 N noise, the gauge reads to its stated accuracy (0.5 mm).  Reported: mean and worst
|R − target| / target over the radii and ``--seeds`` seeds.

Goals (issue 23): a new batch with force feedback ≤ 0.3 % at each radius; one trial, then a batch 5 %
stronger, ≤ 0.5 % at R900 and R3000; a brand-new machine with measured passes ≤ 0.5 %.

Run: python bench/first_part.py [--seeds N] [--shares]
"""

from __future__ import annotations

import argparse
import math
import pathlib
import random
import sys
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent))

from rbcnc.forming.bends import Trial  # noqa: E402
from rbcnc.forming.control import LEAST_FORCE, PassLoop, Reading, band, controller_for  # noqa: E402
from rbcnc.forming.curve import Curve, Model
from rbcnc.forming.materials import material  # noqa: E402
from rbcnc.forming.plant import Plant as ProjectPlantModel  # noqa: E402
from rbcnc.forming.prior import Prior  # noqa: E402
from rbcnc.forming.sections import parse_section  # noqa: E402
from rbcnc.interp.cycles import measured_margin, pass_feeds  # noqa: E402
from rbcnc.machine.profile import load_profile  # noqa: E402
from tests.plant import Plant as TestPlantModel  # noqa: E402

PROFILE = load_profile()
SECTION = parse_section("Z H=40 B=20 T=2")
RADII = (900, 1800, 3000)
CALIBRATION = (1000, 1500, 2200, 3000, 1200, 2600)  # the six parts the curve was learnt from
BAND = PROFILE.correction_band
FORCE_NOISE = 40.0 / math.sqrt(24)  # N: 2 ‰ of 20 N a reading, the mean of 24 (the link's SAMPLES)
GAUGE_ACCURACY = 0.5  # mm
MEASUREMENT = 0.0005  # a trial's measured radius, relative


class ProjectPlant:
    """rbcnc's plant for one material; a piece is (radius, force) at a feed for its yield factor."""

    name = "project plant"

    def __init__(self, material_name: str) -> None:
        self.material = material(material_name)
        self.plants: dict[float, ProjectPlantModel] = {}

    def piece(self, factor: float, feed: float) -> tuple[float, float]:
        key = round(factor, 6)
        if key not in self.plants:
            self.plants[key] = ProjectPlantModel(PROFILE.rolls, SECTION, self.material, PROFILE.side_roll_stiffness,
                                                 factor)
        state = self.plants[key].state(feed)
        radius = 1 / state.finished_curvature if state.finished_curvature > 0 else math.inf
        return radius, state.side_roll_force


class TestPlant:
    """tests/plant.py: another model of the same machine; 6061-T6 as its own yield and modulus."""

    name = "test plant"

    def __init__(self, material_name: str) -> None:
        self.model = TestPlantModel(seed=0, yield_scatter=0.0, noise=0.0)
        if material_name != "6063-T5":
            other, base = material(material_name), material("6063-T5")
            self.model.yield_nominal *= other.yield_stress / base.yield_stress
            self.model.modulus *= other.modulus / base.modulus
        self.cache: dict[tuple[float, float], tuple[float, float]] = {}

    def piece(self, factor: float, feed: float) -> tuple[float, float]:
        key = (round(factor, 6), round(feed, 6))
        if key not in self.cache:
            radius, force = self.model.bend_with_force(feed, factor)
            self.cache[key] = (float(radius), float(force))
        return self.cache[key]


def prior(material_name: str) -> Prior:
    return Prior(PROFILE.rolls, SECTION, material(material_name))


def calibrate(plant, rng: random.Random, material_name: str, radii: tuple[float, ...] = CALIBRATION) -> Model:
    """Six parts of the old batch through the curve (or the parts at ``radii``), each measured and recorded
    with its force."""
    trials: list[Trial] = []
    nominal = prior(material_name)
    for radius in radii:
        model = Model(Curve("jing2023", material_name, SECTION.to_json(), trials=list(trials)), nominal)
        feed = model.feed_for(radius).value
        formed, force = plant.piece(1 + 0.01 * rng.gauss(0, 1), feed)
        trials.append(Trial(feed, formed * (1 + MEASUREMENT * rng.gauss(0, 1)), F=force / 1000))
    return Model(Curve("jing2023", material_name, SECTION.to_json(), trials=trials), nominal)


def controller(model: Model):
    return controller_for(model.prior, model.params, tuple((t.d, t.F * 1000) for t in model.trials if t.F is not None))


def bend(plant, model: Model, factor: float, radius: float, mode: str, rng: random.Random) -> float:
    """One first part's segment at ``radius``: what it forms to with ``mode`` (neither, force, passes, both)."""
    force_on = mode in ("force", "both", "both, Q3")
    passes = {"passes": 2, "both": 2, "both, Q3": 3}.get(mode, 1)
    loop = PassLoop(controller(model))
    planned = model.feed_for(radius).value
    most = min(model.prior.max_feed(), PROFILE.axes["X2"].max)

    def read(feed: float) -> Reading:
        if not force_on:
            return Reading(None)
        return Reading(plant.piece(factor, feed)[1] + rng.gauss(0, FORCE_NOISE), 24)

    sent = []
    margin = measured_margin(model, radius) if passes > 1 else None
    for share, feed_share in pass_feeds(passes, margin):
        if feed_share is None:
            aim = radius / share
            feed = planned if share == 1.0 else model.feed_for(aim).value
            measure = False
        else:
            feed = planned * feed_share
            aim = model.radius_for(feed).value
            measure = True
        low, high = band(feed, BAND, most)
        correction = loop.decide(1, aim, feed, low, high, measure, read(feed))
        sent.append(correction.feed)
        loop.rolled(1, aim, feed, correction.feed, measure)
        if measure:
            formed = plant.piece(factor, correction.feed)[0]
            loop.took(formed + rng.gauss(0, GAUGE_ACCURACY), "gauge")
    return plant.piece(factor, max(sent))[0]  # a point keeps the tightest bend it was given


MODES = ("neither", "force", "passes", "both", "both, Q3")


def scenario(plant_class, name: str, seeds: int) -> list[tuple[str, dict[str, tuple[float, float]]]]:
    rows = []
    for what in ("a new batch (yield -8 %)", "one trial (R1400), a batch +5 %", "a new material, calibrated machine",
                 "a brand-new machine"):
        errors: dict[str, list[float]] = {mode: [] for mode in MODES}
        for seed in range(seeds):
            rng = random.Random(seed)
            if what.startswith("a new batch"):
                plant = plant_class("6063-T5")
                model, factor = calibrate(plant, rng, "6063-T5"), 0.92
            elif what.startswith("one trial"):  # the curve holds one part of the old batch, with its force
                plant = plant_class("6063-T5")
                model, factor = calibrate(plant, rng, "6063-T5", (1400,)), 1.05
            elif what.startswith("a new material"):
                # the machine's 6063-T5 curve says nothing rbcnc carries to another material: its fitted loaded
                # shape and feed scale absorb the material model's errors too (carried over, they took the
                # project plant from 15 % to 2.7 % and the test plant from 4.4 % to 8.1 %): a new curve starts
                # from the prior, and the measured passes bring its first part in
                plant = plant_class("6061-T6")
                model = Model(Curve("jing2023", "6061-T6", SECTION.to_json()), prior("6061-T6"))
                factor = 1.0 + 0.01 * rng.gauss(0, 1)
            else:
                plant = plant_class("6063-T5")
                model = Model(Curve("jing2023", "6063-T5", SECTION.to_json()), prior("6063-T5"))
                factor = 1.0 + 0.01 * rng.gauss(0, 1)
            for radius in RADII:
                for mode in MODES:
                    formed = bend(plant, model, factor, radius, mode,
                                  random.Random(seed * 1_000_003 + radius * 7 + MODES.index(mode)))
                    errors[mode].append(100 * abs(formed - radius) / radius)
        rows.append((what, {mode: (sum(v) / len(v), max(v)) for mode, v in errors.items()}))
    return rows


def shares(plant_class, seeds: int) -> None:
    """Where the force loop's error on a new batch (yield -8 %) comes from, read without noise at the planned
    feed: the yield the reading gives, and the feed change sent as a share of the one the piece needs (the
    feed at which the plant bends the target, found by a root on the plant itself).  Beside it the share of
    an elastic-only prediction (Hardt's: the moment read, M = F·L, unloads elastically, 1/R = 1/R_target +
    ΔM/EI, and the curve's slope turns that into a feed), which uses no loaded-shape model at all."""
    from scipy.optimize import brentq

    from rbcnc.forming.geometry import contact_distance

    factor = 0.92
    for seed in range(seeds):
        plant = plant_class("6063-T5")
        model = calibrate(plant, random.Random(seed), "6063-T5")
        control = controller(model)
        nominal = model.prior
        stiffness = nominal.material.modulus * nominal.section.inertia
        cells = []
        for radius in RADII:
            planned = model.feed_for(radius).value
            needed = brentq(lambda d, p=plant, r=radius: p.piece(factor, d)[0] - r, planned * 0.7, planned * 1.3)
            force = plant.piece(factor, planned)[1]
            u = control.piece_yield(planned, force)
            low, high = band(planned, BAND, min(nominal.max_feed(), PROFILE.axes["X2"].max))  # as bend() has it
            sent = control.correct(radius, planned, low, high, Reading(force, 24)).feed
            moment = (control.expected_force(planned) - force) * contact_distance(planned, nominal.rolls)
            predicted = 1 / (1 / radius + moment / stiffness)
            elastic = planned * planned / model.feed_for(predicted).value
            cells.append(f"R{radius}: yield ×{math.exp(u) if u is not None else math.nan:.3f}, "
                         f"{(sent - planned) / (needed - planned):.2f} (elastic {(elastic - planned) / (needed - planned):.2f})")
        print(f"{plant_class.name:<14} seed {seed}  " + "   ".join(cells))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--shares", action="store_true",
                        help="where a new batch's error comes from: the yield read and the share of the feed change "
                             "the piece needs that the loop sends")
    args = parser.parse_args()
    started = time.perf_counter()
    if args.shares:
        print("a new batch (yield x0.920), read at the planned feed without noise: the yield the force gives, and the "
              "feed change sent / the change the piece needs (1.00: right; elastic: Hardt's elastic-only prediction)")
        for plant_class in (ProjectPlant, TestPlant):
            shares(plant_class, args.seeds)
        print(f"({time.perf_counter() - started:.1f} s)")
        return
    print(f"first part |R - target| / target over R{', R'.join(map(str, RADII))} and {args.seeds} seeds: "
          "mean / worst, %")
    print(f"{'plant':<14} {'first part of':<36} " + " ".join(f"{mode:>14}" for mode in MODES))
    for plant_class in (ProjectPlant, TestPlant):
        for what, figures in scenario(plant_class, plant_class.name, args.seeds):
            cells = " ".join(f"{figures[m][0]:6.2f} / {figures[m][1]:5.2f}" for m in MODES)
            print(f"{plant_class.name:<14} {what:<36} {cells}")
    print(f"({time.perf_counter() - started:.1f} s; least force a correction rests on {LEAST_FORCE:g} N, band "
          f"±{100 * BAND:g} %)")


if __name__ == "__main__":
    main()
