"""What the `rbcnc curve` and `rbcnc forming` commands do, as plain functions.

The glue between a curve file (forming), the machine profile it names
(machine) and the physical prior; the CLI only parses options and renders.
"""

from __future__ import annotations

import math
from dataclasses import replace

from rbcnc.forming.bends import Trial
from rbcnc.forming.curve import (
    DEFAULT_MODEL,
    Curve,
    Model,
    feed_within_reach,
    fit_powerlaw,
    material_data,
    prior_material,
)
from rbcnc.forming.geometry import check_feed
from rbcnc.forming.materials import FormingError, Material, material
from rbcnc.forming.prior import Prior
from rbcnc.forming.reach import reachable
from rbcnc.forming.sections import Section, parse_section, section
from rbcnc.forming.spread import radius_spread
from rbcnc.machine.profile import ProfileError, load_profile
from rbcnc.store.curves import create_curve, read_curve, record_trial
from rbcnc.store.document import now_iso


def section_of(curve: Curve) -> Section:
    dims = {k: v for k, v in curve.section.items() if k != "kind"}
    return section(curve.section["kind"], dims)


def material_of(curve: Curve) -> Material:
    return prior_material(curve, material(curve.material))


def prior_for(machine: str, mat: Material, sec: Section, base_dir: str | None = None) -> Prior:
    try:
        profile = load_profile(machine, base_dir)
    except ProfileError as exc:
        raise FormingError(str(exc)) from None
    return Prior(profile.rolls, sec, mat)


def model_for(curve: Curve, base_dir: str | None = None) -> Model:
    return Model(curve, prior_for(curve.machine, material_of(curve), section_of(curve), base_dir))


def new_curve(out: str, machine: str, material_name: str, section_text: str, model: str = DEFAULT_MODEL) -> Curve:
    sec = parse_section(section_text)
    mat = material(material_name)
    profile_name = load_profile(machine).name  # validates the machine before anything is written
    curve = Curve(
        profile_name,
        mat.name,
        sec.to_json(),
        model,
        [],
        material_data(mat),
    )
    create_curve(out, curve)
    return curve


def record(path: str, feed: float, radius: float, program: str | None = None, note: str | None = None,
           force: bool = False) -> Model:
    curve = read_curve(path)
    model = model_for(curve)
    check_feed(feed, model.prior.rolls)
    updated = record_trial(path, Trial(feed, radius, now_iso(), program, note, force), curve.key())
    return model_for(updated)


def fit_summary(model: Model) -> dict:
    fit = fit_powerlaw(model.trials)
    summary = {"model": model.curve.model, "regime": model.regime, "n": len(model.trials)}
    if fit is not None:
        summary.update({"a": fit.a, "b": fit.b, "r2": fit.r2})
    if model.physics is not None:
        summary["physics"] = model.physics.parameters()
        summary["physics_text"] = model.physics.text()
    return summary


def predict(path: str, radius: float | None = None, feed: float | None = None) -> dict:
    model = model_for(read_curve(path))
    if radius is not None:
        found = feed_within_reach(model, radius)
        low, high = reachable(model.prior)
        spread = radius_spread(model, radius, found)
        return {"d": found.value, "radius": radius, "regime": found.regime, "model": found.model, "trials": found.trials,
                "explanation": found.describe(), "reachable": [low, high], **spread}
    if feed is None:
        raise FormingError("give a radius or a feed")
    found = model.radius_for(feed)
    return {"radius": found.value, "d": feed, "regime": found.regime, "model": found.model, "trials": found.trials,
            "explanation": found.describe()}


def show(path: str) -> dict:
    curve = read_curve(path)
    model = model_for(curve)
    residuals = model.residuals()
    return {
        "path": path,
        "machine": curve.machine,
        "material": curve.material,
        "section": curve.section,
        "fit": fit_summary(model),
        "trials": [
            {**t.to_yaml(), "residual_pct": None if math.isnan(r) else r, "left_out": model.outliers.get(i)}
            for i, (t, r) in enumerate(zip(curve.trials, residuals))
        ],
    }


def physical(machine: str, material_name: str, section_text: str, feed: float | None = None, radius: float | None = None) -> dict:
    mat = material(material_name)
    prior = prior_for(machine, mat, parse_section(section_text))
    if radius is not None:
        feed = feed_within_reach(Model(Curve(machine, mat.name, {}), prior), radius).value
    if feed is None:
        raise FormingError("give a radius or a feed")
    result = prior.result(feed)
    return {
        "feed": result.feed,
        "loaded_radius": result.loaded_radius,
        "finished_radius": result.finished_radius,
        "springs_back_straight": result.finished_radius is None,
        "neutral_axis_mm": result.neutral_axis,
        "modulus_mpa": mat.modulus,
        "yield_mpa": mat.yield_stress,
        "hardening_mpa": mat.hardening,
        "section": prior.section.to_json(),
        "machine": machine,
    }


def plot(path: str, out: str) -> str:
    """The R–d curve with its trials and fit, and the residuals (the paper's Figs. 17, 18), as ``out``."""
    from rbcnc.report import figures

    figures.image_format(out)  # before any work
    return figures.save(curve_figure(path), out, dpi=120)


def curve_figure(path: str):
    """The picture of :func:`plot` (a matplotlib figure)."""
    import numpy as np

    from rbcnc.report import figures

    plt = figures.pyplot()
    curve = read_curve(path)
    model = model_for(curve)
    low, high = reachable(model.prior)
    radii = [t.R for t in curve.trials]
    lo = max(low, min(radii) * 0.7) if radii else max(low, 300.0)
    hi = max(radii) * 1.3 if radii else min(high, 5000.0)
    grid = np.geomspace(lo, min(hi, high), 200)
    fig, (ax_curve, ax_res) = plt.subplots(1, 2, figsize=(11, 4.5))
    ax_curve.plot(grid, [model.prior.feed_for(r) for r in grid], ":", color="grey", label="physical prior")
    ax_curve.plot(grid, [model.feed_for(r).value for r in grid], "-", color="C0", label=f"{curve.model} model ({model.regime})")
    fit = fit_powerlaw(curve.trials)
    if fit is not None:
        ax_curve.plot(grid, [fit.feed(r) for r in grid], "--", color="C1", label=f"d = {fit.a:.4g}·R^{fit.b:.4f} (R² {fit.r2:.4f})")
    if curve.trials:
        ax_curve.plot(radii, [t.d for t in curve.trials], "o", color="C3", label="trials")
    ax_curve.set_xlabel("finished radius R (mm)")
    ax_curve.set_ylabel("side-roll feed d (mm)")
    ax_curve.set_title(f"R–d curve: {curve.machine}, {curve.material}, {curve.section.get('kind')}")
    ax_curve.grid(True, alpha=0.3)
    ax_curve.legend()
    residuals = model.residuals()
    ax_res.axhline(0, color="grey", lw=0.8)
    if curve.trials:
        ax_res.bar(range(1, len(residuals) + 1), [0 if math.isnan(r) else r for r in residuals], color="C3")
    finite = [abs(r) for r in residuals if not math.isnan(r)]
    limit = max([0.5, *finite]) * 1.2  # a residual of nothing is drawn as nothing, not scaled up to fill the axes
    ax_res.set_ylim(-limit, limit)
    ax_res.set_xlabel("trial")
    ax_res.set_ylabel("residual (R_model − R) / R (%)")
    ax_res.set_title("residuals")
    ax_res.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


def push(path: str, target: str) -> Curve:
    """A curve file into the database store as a new curve, every trial as it is."""
    return _copy(path, target, target, "push goes to")


def pull(source: str, out: str) -> Curve:
    """A curve of the database store into a new curve file (the file's format, the same trials)."""
    return _copy(source, out, source, "pull comes from")


def _copy(source: str, target: str, database: str, direction: str) -> Curve:
    """``source`` into a new ``target`` (never over an existing one); ``database`` must name the database store."""
    from rbcnc.store import postgres
    from rbcnc.store.curves import is_database

    if not is_database(database):
        raise postgres.StoreError(f"{direction} the database store: postgresql://USER@HOST:PORT/DB#NAME, not {database!r}")
    curve = read_curve(source)
    create_curve(target, curve)
    return curve


def history(path: str, radius: float | None = None) -> dict:
    """Each trial in recorded order with who recorded it (the database store says; a file's trials say what
    they hold) and the feed the curve gave for ``radius`` after it."""
    import statistics

    from rbcnc.store.curves import is_database

    curve = read_curve(path)
    rows: list[dict] = []
    if is_database(path):
        from rbcnc.store import postgres

        for item in postgres.history(path):
            rows.append({**item, "recorded": item["recorded_at"]})
    else:
        for seq, trial in enumerate(curve.trials, 1):
            rows.append({"seq": seq, **trial.to_yaml(), "recorded": trial.at, "user": None, "host": None})
    if radius is None:
        radius = statistics.median([t.R for t in curve.trials]) if curve.trials else 1000.0
    if not (radius > 0 and math.isfinite(radius)):
        raise FormingError(f"--radius must be a positive number of mm, not {radius:g}")
    base = replace(curve, trials=[])
    before = model_for(base).feed_for(radius).value
    changes: list[dict] = []
    out = {"curve": path, "radius": radius, "prior_feed": before, "trials": changes}
    for index, row in enumerate(rows):
        model = model_for(replace(curve, trials=curve.trials[: index + 1]))
        found = model.feed_for(radius)
        changes.append({**{k: v for k, v in row.items() if k != "run_record" or v is not None},
                              "feed_after": found.value, "change_mm": found.value - before, "regime": model.regime,
                              "left_out": model.outliers.get(index)})
        before = found.value
    return out
