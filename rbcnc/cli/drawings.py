"""Drawings: import (a DXF drawing to a checked program) and export (the simulated part as DXF or SVG).
"""

from __future__ import annotations

import os
import sys

import click

from rbcnc.machine import DEFAULT_MACHINE

from .common import (
    EXIT_ERRORS,
    FILE,
    compile_failed,
    complete_machines,
    complete_materials,
    complete_sections,
    examples,
    fail,
    options_for,
    run_options,
    terminal,
    why_not_written,
)


@click.command("import", short_help="Write a part program from a DXF drawing.",
              epilog=examples("rbcnc import programs/frame.dxf --material 6063-T5 --section \"Z H=40 B=20 T=2\"",
                               "rbcnc import programs/frame.dxf --material 6063-T5 --section \"Z H=40 B=20 T=2\" "
                               "-o frame.rbp",
                               "rbcnc verify frame.rbp --physics prior --against programs/frame.dxf"))
@click.argument("drawing", type=FILE)
@click.option("--material", "material_name", required=True, shell_complete=complete_materials,
              help='Library material, e.g. "6063-T5" (rbcnc materials lists them).')
@click.option("--section", "section_text", required=True, shell_complete=complete_sections,
              help='Section, e.g. "Z H=40 B=20 T=2" (rbcnc sections lists the kinds).')
@click.option("--machine", default=DEFAULT_MACHINE, show_default=True, shell_complete=complete_machines,
              help="Machine profile: its handling allowances and reach.")
@click.option("--layer", default=None, help="The layer that holds the part (default: every layer).")
@click.option("--tolerance-mm", "tolerance_mm", type=click.FloatRange(min=0.001), default=0.2, show_default=True,
              help="How far the constant-radius stretches that replace a spline or ellipse may stray from it.")
@click.option("--units", type=click.Choice(["mm", "cm", "m", "in", "ft"]), default=None,
              help="What the drawing is drawn in, whatever its header says ($INSUNITS).")
@click.option("--no-blocks", "no_blocks", is_flag=True, help="Do not read inside blocks (INSERTs are named, not exploded).")
@click.option("--contour", type=click.Choice(["centre", "inner", "outer"]), default="centre", show_default=True,
              help="What the drawing shows: the centre line, or a face of the profile (RADIUS INNER|OUTER).")
@click.option("--join", "join_mm", type=click.FloatRange(min=0.01, max=5.0), default=0.01, show_default=True,
              metavar="MM", help="Join ends closer than MM (each gap joined is listed).")
@click.option("-o", "--output", type=click.Path(dir_okay=False), default=None,
              help="PART.rbp to write (default: the program on standard output).")
def import_command(drawing, material_name, section_text, machine, layer, tolerance_mm, units, no_blocks, contour,
                   join_mm, output):
    """Read a part's centre line from a DXF drawing (lines, arcs, polylines with bulges, splines,
    ellipses) and write the program that bends it: one G72 per arc, R0 for the straights, pre-bends
    of curved ends, STOCK from the developed length; the program is checked before it is written."""
    from rbcnc.drawing import part, program, reader
    from rbcnc.interp.compile import compile_source

    try:
        found = reader.without_held_ends(reader.read(drawing, layer, units, not no_blocks, join_mm))
        imported = program.write(found, part.segments(found, tolerance_mm), material_name, section_text, machine,
                                 contour, layer, tolerance_mm)
    except reader.DrawingError as exc:
        fail(str(exc))
    for gap in found.joined:
        click.echo(f"joined: {gap}", err=True)
    if found.ignored:
        click.echo(f"left out: {reader.left_out(found.ignored)} (not lines of the part)", err=True)
    from rbcnc.editor.fmt import format_text

    text = format_text(imported.text)  # in the project's one layout: an import passes rbcnc fmt --check
    base = os.path.abspath(output) if output else os.path.join(os.path.dirname(os.path.abspath(drawing)), "import.rbp")
    checked = compile_source(text.encode(), base)
    if checked.errors:
        from rbcnc.report import checks as report

        checked.path = f"{drawing} (the program imported from it, not written)"  # no message cites a file not there
        travel = [d for d in checked.diagnostics if d.code == "E513" and d.message.startswith("Z=")]
        if travel:  # one cause, said once: the part is longer than the machine moves it
            z = checked.setup.machine.axes["Z"] if checked.setup is not None else None
            reach = f" (Z travel {z.min:g} … {z.max:g} mm)" if z is not None else ""
            checked.diagnostics = [d for d in checked.diagnostics if d not in travel[1:]]
            terminal(stderr=True).print(
                f"the part with its allowances is {imported.stock_length:.0f} mm long, longer than the machine "
                f"can feed it{reach}: {len(travel)} moves past Z's travel; the first:", soft_wrap=True)
        report.render_text([checked], terminal(stderr=True))
        fail(f"the program for {drawing} does not pass the checker (the comments name the drawing's entities): "
              "nothing was written")
    if output:
        from rbcnc.files.atomic import write_atomic

        try:
            write_atomic(output, text)
        except OSError as exc:
            fail(f"cannot write {output}: {exc.strerror or exc}")
        click.echo(f"wrote {output}: {len(imported.segments)} segment(s), developed length "
                   f"{imported.developed_length:.1f} mm, stock {imported.stock_length:.1f} mm", err=True)
    else:
        click.echo(text, nl=False)


@click.command("export", short_help="Write the simulated part as DXF or SVG.",
              epilog=examples("rbcnc export programs/z-frame.rbp -o z-frame.dxf",
                               "rbcnc export programs/ring.rbp --physics prior -o ring.svg"))
@click.argument("file", type=FILE)
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="PART.dxf (layers CENTRE, INNER, OUTER) or PART.svg.")
@click.option("--physics", type=click.Choice(["plant", "prior"]), default="plant", show_default=True,
              help="How the simulator forms the part (see verify).")
@run_options
def export(file, output, physics, block_delete, max_iterations, curves, max_work, allow_paths):
    """The simulated part's centre line and its two faces, for the CAD user."""
    from rbcnc.drawing import export as exporting
    from rbcnc.interp.compile import compile_file
    from rbcnc.jobs import runs

    compiled = compile_file(file, options_for(block_delete, max_iterations, curves, max_work, allow_paths))
    if compile_failed(compiled):
        sys.exit(EXIT_ERRORS)
    outcome = runs.execute(compiled, physics=physics)
    if outcome.sim is None or outcome.sim.part is None or outcome.sim.problem is not None:
        fail("the simulated machine did not finish the part: nothing to export")
    try:
        machine = compiled.setup.machine
        exporting.write(outcome.sim.part, compiled.setup.piece()[1], output,
                        (machine.leading_allowance, machine.trailing_allowance))
    except (OSError, ValueError) as exc:
        fail(why_not_written(exc, output))
    click.echo(f"wrote {output}")
