"""rbcnc verify: a simulated part judged against TOLERANCE, over many parts (capability), or against a drawing.
"""

from __future__ import annotations

import math
import sys

import click

from .common import (
    EXIT_ERRORS,
    EXIT_OK,
    FILE,
    compile_failed,
    escape,
    examples,
    fail,
    options_for,
    print_json,
    run_options,
    terminal,
    why_not_written,
)
from .running import render_outcome, sim_options


@click.command(short_help='Simulate a part and judge it against TOLERANCE.', epilog=examples('rbcnc verify --physics prior programs/z-frame.rbp', 'rbcnc verify programs/z-frame.rbp   # exits 1: the plant is not the prior until the curve learns', 'rbcnc verify --parts 1000 --seed 1 --physics prior --plot parts.png programs/z-frame.rbp'))
@click.argument("file", type=FILE)
@sim_options
@click.option("--plot", "plot_file", type=click.Path(dir_okay=False), default=None,
              help="FILE.png or FILE.svg: the part over its target (with --parts: the histograms of the errors).")
@click.option("--parts", type=click.IntRange(min=2, max=1_000_000), default=None, metavar="N",
              help="Simulate N parts, each with its own yield (--scatter, default the material's), and report "
                   "per segment the mean and spread of the error, the share within TOLERANCE and Cpk.")
@click.option("--min-cpk", "min_cpk", type=float, default=1.33, show_default=True,
              help="With --parts: exit 0 only when every bent segment's Cpk is at least this.")
@click.option("--against", "drawing", type=FILE, default=None, metavar="DRAWING.dxf",
              help="Judge the simulated centre line against the drawing's (best rigid fit): max and RMS deviation.")
@click.option("--layer", default=None, help="With --against: the drawing's layer that holds the part (default: all).")
@click.option("--units", type=click.Choice(["mm", "cm", "m", "in", "ft"]), default=None,
              help="With --against: what the drawing is drawn in, whatever its header says ($INSUNITS).")
@click.option("--contour", type=click.Choice(["centre", "inner", "outer"]), default=None,
              help="With --against: what the drawing shows (a face is moved to the neutral axis); default: the face "
                   "the program's RADIUS names for its bends, else the centre line.")
@click.option("--max-deviation", "max_deviation", type=click.FloatRange(min=0, min_open=True), default=None,
              metavar="MM", help="With --against: exit 1 beyond this (default: TOLERANCE of the part's size, the "
                                 "diagonal of its bounding box).")
@run_options
def verify(file, as_json, scatter, seed, physics, batch, measure, feedback, plot_file, parts, min_cpk, drawing, layer, units, contour, max_deviation,
           block_delete, max_iterations, curves, max_work, allow_paths):
    """Compile, simulate and judge every segment against TOLERANCE (exit 0 when all are within)."""
    from rbcnc.interp.compile import compile_file
    from rbcnc.jobs import runs

    compiled = compile_file(file, options_for(block_delete, max_iterations, curves, max_work, allow_paths))
    if compile_failed(compiled):
        sys.exit(EXIT_ERRORS)
    if parts is not None:
        _verify_parts(compiled, parts, scatter, seed, physics, plot_file, min_cpk, as_json)
        return
    if drawing is not None:
        _verify_against(compiled, drawing, layer, contour, max_deviation, scatter, seed, physics, plot_file, as_json,
                        units, batch, feedback)
        return
    if measure == "ask":
        raise click.UsageError("--measure ask goes with rbcnc run: verify measures with the gauge, or not at all")
    outcome = runs.execute(compiled, scatter, seed, physics=physics, batch=batch, feedback=feedback, measure=measure)
    if plot_file and outcome.sim is not None and outcome.sim.part is not None:
        try:
            runs.plot_part(outcome, plot_file)
        except (OSError, ValueError) as exc:
            fail(why_not_written(exc, plot_file))
    if as_json:
        print_json(outcome.to_json(with_ok=True))
    else:
        render_outcome(outcome, verify=True)
        if plot_file:
            click.echo(f"wrote {plot_file}")
    sys.exit(EXIT_OK if outcome.ok else EXIT_ERRORS)


def _verify_parts(compiled, parts, scatter, seed, physics, plot_file, min_cpk, as_json) -> None:
    from rich.table import Table

    from rbcnc.jobs import capability
    from rbcnc.text.numbers import shop, signed_pct

    try:
        found = capability.simulate_parts(compiled, parts, scatter, seed, physics)
    except capability.CapabilityError as exc:
        fail(str(exc))
    if plot_file:
        try:
            capability.plot(found, plot_file, compiled.path)
        except (OSError, ValueError) as exc:
            fail(why_not_written(exc, plot_file))
    capable = found.capable(min_cpk)
    if as_json:
        print_json({**found.to_json(), "min_cpk": min_cpk, "ok": capable})
    else:
        console = terminal()
        table = Table(title=f"{compiled.path}: {found.parts} parts ({found.physics} physics, "
                            f"{found.scatter_pct:g} % yield scatter)", title_justify="left")
        for column in ("line", "segment", "target R", "mean error", "sd", f"within ±{found.tolerance:g} %", "Cpk"):
            table.add_column(column, justify="left" if column == "segment" else "right")
        for segment in found.segments:
            row = segment.summary(found.tolerance)
            table.add_row(str(segment.line), segment.kind,
                          "straight" if segment.target_radius == 0 else shop(segment.target_radius, 1),
                          "—" if row["mean_error_pct"] is None else signed_pct(row["mean_error_pct"]),
                          "—" if row["sd_error_pct"] is None else f"{row['sd_error_pct']:.3f} %",
                          f"{row['within_pct']:.1f} %", capability.describe(row["cpk"], 2))
        console.print(table)
        verdict = "[bold green]capable[/bold green]" if capable else "[bold red]NOT capable[/bold red]"
        console.print(f"part yield {found.part_yield_pct:.1f} % (every segment within ±{found.tolerance:g} %); "
                      f"{verdict}: Cpk ≥ {min_cpk:g} on every bent segment is the bar", soft_wrap=True)
        if plot_file:
            click.echo(f"wrote {plot_file}")
    sys.exit(EXIT_OK if capable else EXIT_ERRORS)


def _program_face(compiled) -> str:
    """The face the program gives its bends on (RADIUS), where it gives them all on one: what its drawing shows."""
    faces = {segment.figure.face for segment in compiled.segments if segment.target_radius and segment.figure}
    return faces.pop().lower() if len(faces) == 1 else "centre"


def _verify_against(compiled, drawing, layer, contour, max_deviation, scatter, seed, physics, plot_file, as_json,
                    units=None, batch=1.0, feedback=True):
    from rich.table import Table

    from rbcnc.drawing import compare
    from rbcnc.drawing.reader import DrawingError
    from rbcnc.jobs import runs

    outcome = runs.execute(compiled, scatter, seed, physics=physics, batch=batch, feedback=feedback)
    if outcome.sim is None or outcome.sim.part is None or outcome.sim.problem is not None:
        fail("the simulated machine did not finish the part: nothing to compare")
    setup = compiled.setup
    _, section, stock = setup.piece()
    from rbcnc.drawing.program import read_header

    read_with = read_header(compiled.program.lines if compiled.program is not None else [])  # what the import read
    try:
        from rbcnc.drawing import reader

        if layer is None:
            layer = read_with.get("layer")
        if units is None and read_with.get("units") in ("mm", "cm", "m", "in", "ft"):
            units = read_with["units"]
        try:
            join = float(read_with.get("join_mm", "0.01"))
        except ValueError:
            join = 0.01
        join = min(max(join, 0.01), 5.0) if math.isfinite(join) else 0.01
        drawn = reader.read(drawing, layer, units, join=join)  # the drawing as drawn: its entities, not the import's
    except DrawingError as exc:
        fail(str(exc))
    if contour is None:
        contour = read_with.get("contour") if read_with.get("contour") in ("centre", "inner", "outer") else \
            _program_face(compiled)
    shift = 0.0 if contour == "centre" else section.centroid if contour == "inner" else -(section.depth - section.centroid)
    limit = max_deviation if max_deviation is not None else compare.default_limit(drawn, setup.tolerance)
    machine = setup.machine
    found = compare.compare(outcome.sim.part, drawn, stock, machine.leading_allowance, machine.trailing_allowance,
                            limit, shift, contour)
    if plot_file:
        try:
            compare.plot(found, plot_file, compiled.path)
        except (OSError, ValueError) as exc:
            fail(why_not_written(exc, plot_file))
    if as_json:
        print_json({**found.to_json(), "physics": physics, "drawing": drawing})
    else:
        console = terminal()
        table = Table(title=f"{compiled.path} against {drawing}, its own entities ({physics} physics)",
                      title_justify="left")
        for column in ("", "entity", "length (mm)", "max (mm)", "RMS (mm)"):
            table.add_column(column, justify="right" if "mm" in column else "left")
        rows = list(enumerate(found.segments, 1))
        if len(rows) > 12:  # a polyline of short straights: the worst entities, in drawing order
            worst = sorted(rows, key=lambda row: -row[1][1].max_mm)[:10]
            rows = sorted(worst, key=lambda row: row[0])
            table.caption = f"the 10 of {len(found.segments)} entities farthest from the part (all in --json)"
        for index, (entity, deviation) in rows:
            table.add_row(str(index), escape(f"{entity.kind} {entity.handle}"), f"{entity.length:.1f}",
                          f"{deviation.max_mm:.3f}", f"{deviation.rms_mm:.3f}")
        console.print(table)
        verdict = "[bold green]OK[/bold green]" if found.ok else "[bold red]FAIL[/bold red]"
        console.print(f"{verdict}: max deviation {found.part.max_mm:.3f} mm, RMS {found.part.rms_mm:.3f} mm "
                      f"(limit {found.limit_mm:.3f} mm)", soft_wrap=True)
        if plot_file:
            click.echo(f"wrote {plot_file}")
    sys.exit(EXIT_OK if found.ok else EXIT_ERRORS)
