"""Commands on a program's text: check (as CI does), compile (to the canon), dry-run (a timeline), fmt.
"""

from __future__ import annotations

import sys

import click

from .common import (
    EXIT_ERRORS,
    EXIT_OK,
    FILE,
    examples,
    exit_code,
    fail,
    options_for,
    print_json,
    run_options,
    terminal,
)


@click.command(short_help='Check part programs, as CI does.', epilog=examples('rbcnc check programs/*.rbp', 'rbcnc check --format github programs/*.rbp', 'rbcnc check --strict programs/z-frame.rbp   # exits 1: a warning (no curve yet) fails under --strict'))
@click.argument("files", nargs=-1, required=True, type=FILE)
@click.option(
    "--format", "fmt", type=click.Choice(["text", "json", "junit", "github"]), default="text", show_default=True,
    help="text for people; json for scripts; junit for CI test reports; github for pull-request annotations.",
)
@click.option("--strict", is_flag=True, help="Fail on warnings too.")
@click.option("--max-diagnostics", "max_diagnostics", type=click.IntRange(min=0), default=200, show_default=True,
              help="Most diagnostics printed per file in text (the rest are counted by code); 0 prints all. "
                   "JSON, JUnit and GitHub output always hold all.")
@run_options
def check(files, fmt, strict, max_diagnostics, block_delete, max_iterations, curves, max_work, allow_paths):
    """Check part programs: the same run as compiling, stopped before motion."""
    from rbcnc.interp.compile import compile_file
    from rbcnc.report import checks as report

    options = options_for(block_delete, max_iterations, curves, max_work, allow_paths)
    results = [compile_file(path, options) for path in files]
    if fmt == "text":
        report.render_text(results, terminal(), limit=max_diagnostics, strict=strict)
    elif fmt == "json":
        click.echo(report.render_json(results))
    elif fmt == "junit":
        click.echo(report.render_junit(results, strict))
    else:
        text = report.render_github(results)
        if text:
            click.echo(text)
    sys.exit(exit_code(results, strict))


@click.command("compile", short_help='Compile a program to canonical axis moves.', epilog=examples('rbcnc compile programs/z-frame.rbp', 'rbcnc compile --explain programs/three-radius-frame.rbp', 'rbcnc compile --format json programs/ring.rbp'))
@click.argument("file", type=FILE)
@click.option("--format", "fmt", type=click.Choice(["text", "json"]), default="text", show_default=True,
              help="text: one operation per line (a stable, diffable trace); json: every field (docs/canon.md).")
@click.option("--explain", is_flag=True, help="Say, for each move made from a radius, which curve, regime and fit gave its feed.")
@run_options
def compile_command(file, fmt, explain, block_delete, max_iterations, curves, max_work, allow_paths):
    """Compile a program to the canon: one operation per line (text) or JSON."""
    import json

    from rbcnc.canon import format_op
    from rbcnc.interp.compile import compile_file
    from rbcnc.report import checks as report

    result = compile_file(file, options_for(block_delete, max_iterations, curves, max_work, allow_paths))
    if result.diagnostics:
        report.render_text([result], terminal(stderr=True))
    if result.errors:
        sys.exit(exit_code([result], False))
    if fmt == "json":
        moves = []
        for index, op in enumerate(result.ops):
            move = op.to_json()
            if explain and index in result.explanations:
                move["explain"] = result.explanations[index].to_json()
            moves.append(move)
        click.echo(json.dumps({"moves": moves}, indent=2))
        return
    lines = []
    said = None  # a radius's explanation, said under the first of its operations (the side roll's move), not twice
    for index, op in enumerate(result.ops):
        lines.append(format_op(op))
        if explain and index in result.explanations and result.explanations[index] is not said:
            why = said = result.explanations[index]
            spread = why.spread()
            expect = "" if spread is None else (f"; expect R{why.radius:.6g} ± {spread['spread_mm']:.1f} mm "
                                                f"(1 σ: {spread['spread']['fit_basis']} and the yield scatter)")
            lines.append(
                f"      ; {why.what}: R{why.radius:.6g}{_face_note(why)} -> d {why.feed:.3f} mm  [{why.regime}] "
                f"{why.fit}; curve: {why.curve}; "
                f"side roll {why.side_roll_force_kn:.2f} kN, drive {why.drive_torque_nm:.0f} N·m{expect}"
            )
        if explain and op.adjust is not None:
            lines.append("      ; " + _loop_explained(result, op.adjust))
    click.echo("".join(line + "\n" for line in lines), nl=False)


def _face_note(why) -> str:
    """Where a bend was given on a face or by other figures, the radius the curve is asked for is the centre line's."""
    return " at the centre line" if why.figure is not None and why.figure.not_centre_radius else ""


def _loop_explained(result, adjust) -> str:
    """What the loop at the machine will measure at an adjustable feed, and what it may do with it."""
    machine = result.setup.machine
    controller = result.curve.controller() if result.curve is not None else None
    trials = controller.gain_trials if controller is not None else 0
    text = (f"the loop reads {adjust.axis}'s force at rest here and may send {adjust.low:.3f} … {adjust.high:.3f} mm "
            f"(bending.correction_band ±{100 * machine.correction_band:g} %, both ends checked); ")
    text += (f"the machine's force gain rests on {trials} trial(s) with a force" if trials else
             "no trial of the curve carries a force yet: it reads and records, and corrects from the next part")
    if adjust.measure:
        how = "by the gauge" if machine.gauge is not None else "when the operator gives its radius (run --measure ask)"
        text += f"; this pass is measured {how}, and its radius sets the next pass"
    return text


@click.command("dry-run", short_help='Show the axis moves as a timeline with times.', epilog=examples('rbcnc dry-run programs/z-frame.rbp', 'rbcnc dry-run --json programs/z-frame.rbp'))
@click.argument("file", type=FILE)
@click.option("--json", "as_json", is_flag=True, help="Machine-readable result on stdout.")
@run_options
def dry_run(file, as_json, block_delete, max_iterations, curves, max_work, allow_paths):
    """The axis moves as a timeline (no forming), with the estimated cycle time."""
    from rbcnc.jobs import runs
    from rbcnc.report import checks as report

    compiled, rows = runs.timeline(file, options_for(block_delete, max_iterations, curves, max_work, allow_paths))
    if compiled.diagnostics:
        report.render_text([compiled], terminal(stderr=True))
    if compiled.errors:
        sys.exit(EXIT_ERRORS)
    total = sum(duration for _, duration in rows)
    if as_json:
        print_json(runs.timeline_json(compiled, rows))
        return
    from rich.table import Table

    table = Table(title=f"{file}: dry run", title_justify="left")
    for column in ("#", "start s", "dur s", "line", "op", "targets", "F", "what"):
        table.add_column(column, justify="right" if column in ("#", "start s", "dur s", "line", "F") else "left")
    for index, (op, (start, duration)) in enumerate(zip(compiled.ops, rows)):  # 0-based: the journal's numbering
        targets = " ".join(f"{axis}={value:.3f}" for axis, value in op.axes)
        if op.kind == "dwell":
            targets = f"{op.seconds:g} s"
        elif op.message:
            targets = op.message
        table.add_row(str(index), f"{start:.2f}", f"{duration:.2f}", str(op.line), op.kind, targets,
                      "" if op.feed is None else f"{op.feed:g}", op.origin or "")
    console = terminal()
    console.print(table)
    console.print(f"estimated cycle time {total:.1f} s ({len(rows)} operations)", soft_wrap=True)


@click.command("fmt", short_help="Format programs in the one canonical layout.",
              epilog=examples("rbcnc fmt --check programs/*.rbp", "rbcnc fmt --diff programs/z-frame.rbp",
                               "rbcnc fmt programs/z-frame.rbp"))
@click.argument("files", nargs=-1, required=True, type=FILE)
@click.option("--check", "check_only", is_flag=True, help="Change nothing; exit 1 and list the files that would change.")
@click.option("--diff", "show_diff", is_flag=True, help="Change nothing; print what would change as a unified diff.")
def fmt_command(files, check_only, show_diff):
    """Rewrite programs in rbcnc's canonical layout (upper-case codes, words in execution order,
    O-word bodies indented, trailing comments aligned); the canon they compile to never changes."""
    import difflib

    from rbcnc.editor import fmt
    from rbcnc.files.atomic import write_atomic
    from rbcnc.interp.compile import read_program

    changed = []
    refused = 0
    for path in files:
        try:
            data = read_program(path)
        except OSError as exc:
            fail(f"cannot read {path}: {exc.strerror or exc}")
        formatted = fmt.format_file(data)
        if formatted is None:
            click.echo(f"{path}: not UTF-8 text, left alone", err=True)
            continue
        long_line = fmt.too_long(formatted)
        if long_line is not None:  # the checker's limit (E104): such a program is refused, so it is not formatted
            refused += 1
            click.echo(f"{path}:{long_line[0]}: line is {long_line[1]} characters long; the limit is "
                       f"{fmt.MAX_LINE}: left alone (break it into several blocks)", err=True)
            continue
        original = data.decode("utf-8")
        if formatted == original:
            continue
        changed.append(path)
        if show_diff:
            click.echo("".join(difflib.unified_diff(original.splitlines(True), formatted.splitlines(True),
                                                    f"{path} (as it is)", f"{path} (formatted)")), nl=False)
        elif not check_only:
            write_atomic(path, formatted)
    if check_only or show_diff:
        for path in changed:
            click.echo(f"would reformat {path}", err=True)
        sys.exit(EXIT_ERRORS if changed or refused else EXIT_OK)
    click.echo(f"{len(changed)} file(s) reformatted, {len(files) - len(changed)} left as they were", err=True)
    if refused:
        sys.exit(EXIT_ERRORS)
