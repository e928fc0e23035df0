"""The ``rbcnc`` command line: thin, one function per command.

Exit codes: 0 ok; 1 the program has errors (or warnings under --strict);
2 usage error (bad option, missing file); 3 internal error.
"""

from __future__ import annotations

import contextlib
import os
import sys

import click

from rbcnc.machine import DEFAULT_MACHINE

EXIT_OK, EXIT_ERRORS, EXIT_USAGE, EXIT_INTERNAL = 0, 1, 2, 3

_file = click.Path(exists=True, dir_okay=False, readable=True)


class _CurveRef(click.ParamType):
    """A curve file that exists, or a curve in the database store (postgresql://USER@HOST:PORT/DB#NAME)."""

    name = "CURVE"

    def convert(self, value, param, ctx):
        from rbcnc.forming.store import is_database

        if is_database(value):
            return value
        return _file.convert(value, param, ctx)


_curve_ref = _CurveRef()


def _options(block_delete: bool, max_iterations: int, curves: str | None, max_work: int, allow_paths):
    from rbcnc.interp.interpreter import Options

    return Options(block_delete=block_delete, max_iterations=max_iterations, curves_dir=curves,
                   max_work=max_work, allow_paths=tuple(allow_paths))


def _console(stderr: bool = False):
    """rich's console; piped to a file or another program, tables are not wrapped to 80 columns."""
    from rich.console import Console

    stream = sys.stderr if stderr else sys.stdout
    wide = None if stream.isatty() else 200
    return Console(stderr=stderr, highlight=False, width=wide)


def _exit_code(results, strict: bool) -> int:
    if any(r.internal_error for r in results):
        return EXIT_INTERNAL
    if any(r.errors for r in results) or (strict and any(r.warnings for r in results)):
        return EXIT_ERRORS
    return EXIT_OK


_run_options = [
    click.option("--block-delete", is_flag=True, help="Skip blocks that start with '/'."),
    click.option(
        "--max-iterations",
        type=click.IntRange(min=1),
        default=100_000,
        show_default=True,
        help="Most iterations one loop may run.",
    ),
    click.option(
        "--curves",
        type=click.Path(file_okay=False),
        default=None,
        help="The curve store: a folder, or postgresql://USER@HOST:PORT/DB (default: $RBCNC_CURVES, else curves/ "
             "beside the program).",
    ),
    click.option("--max-work", "max_work", type=click.IntRange(min=1), default=5_000_000, show_default=True,
                 help="Most work one run may do: expression nodes, blocks and operations, all told."),
    click.option("--allow-path", "allow_paths", multiple=True, type=click.Path(file_okay=False),
                 help="A folder outside the program's project that MACHINE and CURVE may name files in (repeatable)."),
]


def _complete_materials(ctx, param, incomplete: str):
    from rbcnc.listings import material_names

    return [name for name in material_names() if name.upper().startswith(incomplete.upper())]


def _complete_sections(ctx, param, incomplete: str):
    from rbcnc.listings import SECTION_EXAMPLES

    return [example[len("SECTION "):] for kind, example in SECTION_EXAMPLES.items()
            if kind.startswith(incomplete.upper())]


def _complete_machines(ctx, param, incomplete: str):
    from rbcnc.listings import machine_names

    return [name for name in machine_names() if name.startswith(incomplete.lower())]


def _examples(*lines: str) -> str:
    """A command's help ends with examples (verbatim: click's \\b); the tests run every one."""
    return "\b\nExamples:\n" + "\n".join(f"  $ {line}" for line in lines)


def run_options(func):
    for option in reversed(_run_options):
        func = option(func)
    return func


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="rbcnc")
def main() -> None:
    """rbcnc: part programs for four-roll CNC profile bending machines."""


@main.command(short_help='Check part programs, as CI does.', epilog=_examples('rbcnc check programs/*.rbp', 'rbcnc check --format github programs/*.rbp', 'rbcnc check --strict programs/z-frame.rbp   # exits 1: a warning (no curve yet) fails under --strict'))
@click.argument("files", nargs=-1, required=True, type=_file)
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
    from rbcnc import report
    from rbcnc.interp.compile import compile_file

    options = _options(block_delete, max_iterations, curves, max_work, allow_paths)
    results = [compile_file(path, options) for path in files]
    if fmt == "text":
        report.render_text(results, _console(), limit=max_diagnostics, strict=strict)
    elif fmt == "json":
        click.echo(report.render_json(results))
    elif fmt == "junit":
        click.echo(report.render_junit(results, strict))
    else:
        text = report.render_github(results)
        if text:
            click.echo(text)
    sys.exit(_exit_code(results, strict))


@main.command("compile", short_help='Compile a program to canonical axis moves.', epilog=_examples('rbcnc compile programs/z-frame.rbp', 'rbcnc compile --explain programs/three-radius-frame.rbp', 'rbcnc compile --format json programs/ring.rbp'))
@click.argument("file", type=_file)
@click.option("--format", "fmt", type=click.Choice(["text", "json"]), default="text", show_default=True,
              help="text: one operation per line (a stable, diffable trace); json: every field (docs/canon.md).")
@click.option("--explain", is_flag=True, help="Say, for each move made from a radius, which curve, regime and fit gave its feed.")
@run_options
def compile_command(file, fmt, explain, block_delete, max_iterations, curves, max_work, allow_paths):
    """Compile a program to the canon: one operation per line (text) or JSON."""
    import json

    from rbcnc import report
    from rbcnc.canon import format_op
    from rbcnc.interp.compile import compile_file

    result = compile_file(file, _options(block_delete, max_iterations, curves, max_work, allow_paths))
    if result.diagnostics:
        report.render_text([result], _console(stderr=True))
    if result.errors:
        sys.exit(_exit_code([result], False))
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
                f"      ; {why.what}: R{why.radius:.6g} -> d {why.feed:.3f} mm  [{why.regime}] {why.fit}; curve: {why.curve}; "
                f"side roll {why.side_roll_force_kn:.2f} kN, drive {why.drive_torque_nm:.0f} N·m{expect}"
            )
        if explain and op.adjust is not None:
            lines.append("      ; " + _loop_explained(result, op.adjust))
    click.echo("".join(line + "\n" for line in lines), nl=False)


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


def _compile_failed(compiled) -> bool:
    """Print a compile's diagnostics (stderr); True when it has errors (nothing runs)."""
    from rbcnc import report

    if compiled.diagnostics:
        report.render_text([compiled], _console(stderr=True))
    return bool(compiled.errors)


def _ask_radius(line: int, aim: float) -> float | None:
    """The operator's radius of the pass just rolled (run --measure ask): a number of mm, or Enter for none.
    One far off the aim is taken when it is entered twice (1100 typed for 1010 is asked again)."""
    from rbcnc.forming.control import far_off, operator_radius

    pending = None
    question = f"line {line}: the pass aimed at R{aim:.1f} is rolled; its measured radius in mm (Enter: none)"
    for _ in range(4):
        text = click.prompt(question, default="", show_default=False, err=True)
        try:
            value = operator_radius(text)
        except ValueError:
            click.echo("a radius in mm, e.g. 1031.5; or Enter for none", err=True)
            continue
        if value is None:
            return None
        if not far_off(value, aim) or value == pending:
            return value
        pending = value
        question = (f"R{value:g} is {100 * (value / aim - 1):+.1f} % off the pass's aim (R{aim:.1f}): enter it again "
                    "to take it, or the right value (Enter: none)")
    return None


def _progress_run(compiled, scatter, seed, physics, quiet, batch=1.0, feedback=True, measure="gauge"):
    """Run on the simulated machine, with a progress bar (block and source line) unless quiet."""
    from rbcnc import runs

    ask = _ask_radius if measure == "ask" else None
    if quiet or compiled.errors or ask is not None:  # a prompt and a live bar do not share a terminal
        return runs.execute(compiled, scatter, seed, physics=physics, batch=batch, feedback=feedback,
                            measure=measure, ask=ask)
    with _block_progress(compiled, "starting") as update:
        return runs.execute(compiled, scatter, seed, lambda index, op, clock: update(index, op, f"machine {clock:6.1f} s"),
                            physics, batch=batch, feedback=feedback, measure=measure)


@contextlib.contextmanager
def _block_progress(compiled, first: str, done: int = 0):
    """A rich progress bar over the program's operations that names each one's block and source line;
    yields ``update(index, op, note="")``."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    lines = _source_lines(compiled.path)
    with Progress(
        TextColumn("[bold]{task.fields[block]}"), BarColumn(), TextColumn("{task.completed}/{task.total} ops"),
        TextColumn("{task.fields[note]}"), TimeElapsedColumn(), console=_console(stderr=True), transient=False,
    ) as bar:
        task = bar.add_task("run", total=len(compiled.ops), completed=done, block=first, note="")

        def update(index, op, note: str = "") -> None:
            text = _source_text(lines, op.line)
            bar.update(task, completed=index + 1, block=f"line {op.line}: {text[:40]}", note=note)

        yield update


def _source_text(lines: list[str], line: int) -> str:
    return lines[line - 1].strip() if 0 < line <= len(lines) else ""


def _source_lines(path) -> list[str]:
    try:
        with open(path, encoding="utf-8", errors="replace") as handle:
            return handle.read().splitlines()
    except OSError:
        return []


def _render_loop(console, applied) -> None:
    """What the force loop did: each correction, and each reason a feed stayed as planned once, with its lines."""
    kept: dict[str, list[str]] = {}
    for a in applied:
        if a.correction.corrected:
            console.print(f"[cyan]force loop[/cyan] line {a.line} {a.axis}: {_escape(a.correction.reason)}",
                          soft_wrap=True)
        else:
            kept.setdefault(a.correction.reason, []).append(str(a.line))
    for reason, lines in kept.items():
        where = "line" if len(set(lines)) == 1 else "lines"
        console.print(f"[yellow]force loop[/yellow] {where} {', '.join(dict.fromkeys(lines))}: {_escape(reason)}",
                      soft_wrap=True)


def _render_outcome(outcome, verify: bool = False) -> None:
    from rich.table import Table

    from rbcnc.forming.reach import shop, signed_pct

    console = _console()
    sim = outcome.sim
    if sim is None:
        return
    if sim.problem is not None:
        console.print(
            f"[bold red]machine stopped[/bold red] at line {sim.failed_op.line} ({sim.failed_op.kind}): "
            f"{_escape(sim.problem.code)} {_escape(sim.problem.message)}", soft_wrap=True)
    for line, text in sim.messages:
        console.print(f"[cyan]message[/cyan] (line {line}): {_escape(text)}", soft_wrap=True)
    for line, optional in sim.stops:
        console.print(f"[yellow]{'optional stop' if optional else 'program stop'}[/yellow] at line {line}: passed (simulated)", soft_wrap=True)
    _render_loop(console, sim.applied)
    inch = outcome.inch
    unit = "in" if inch else "mm"
    scale = 1 / 25.4 if inch else 1.0
    digits = 3 if inch else 1

    def shown(value) -> str:
        return "—" if value is None else shop(value * scale, digits)

    table = Table(title=f"{outcome.compiled.path}: simulated run ({outcome.physics} physics)", title_justify="left")
    for column in ("line", "segment", f"target R ({unit})", f"formed R ({unit})", "error", f"within ±{outcome.tolerance:g} %",
                   "sweep °", f"chord ({unit})", f"rise ({unit})"):
        table.add_column(column, justify="right" if column not in ("segment",) else "left")
    for seg in outcome.segments:
        target = "straight" if seg.target_radius == 0 else shown(seg.target_radius)
        formed = "straight" if seg.radius is None else shop(seg.radius * scale, digits + 1)
        error = "—" if seg.error_pct is None else signed_pct(seg.error_pct)
        verdict = "[green]yes[/green]" if seg.ok else "[red]NO[/red]"
        table.add_row(str(seg.line), seg.kind, target, formed, error, verdict, shop(seg.sweep_deg, 2), shown(seg.chord),
                      shown(seg.rise))
    console.print(table)
    if outcome.stretches:
        parts = []
        for stretch in outcome.stretches:
            what = stretch["kind"] if stretch["asked"] else f"[yellow]{stretch['kind']}[/yellow]"
            if stretch["kind"] == "straight" and not stretch["asked"]:
                what = "[bold yellow]straight, not asked for (W507)[/bold yellow]"
            parts.append(f"{what} {shown(stretch['length'])}")
        total = sum(stretch["length"] for stretch in outcome.stretches)
        console.print(f"the whole part  {' + '.join(parts)} = {shown(total)} {unit}", soft_wrap=True)
    edges = outcome.straight_edges()
    console.print(f"cycle time      {sim.cycle_time:8.1f} s", soft_wrap=True)
    if edges:
        console.print(f"straight edges  leading {shown(edges[0])} {unit}, trailing {shown(edges[1])} {unit}", soft_wrap=True)
    if sim.part is not None:
        part = sim.part.measures()
        text = (f"the part       developed length {shown(part['developed_length'])} {unit}, chord end to end "
                f"{shown(part['chord'])} {unit}, sweep {shop(part['sweep_deg'], 2)}°")
        if part["ring_gap"] is not None:
            text += f", ring gap {shown(part['ring_gap'])} {unit}"
        console.print(text, soft_wrap=True)
    if outcome.yield_factor != 1.0:
        console.print(f"piece yield     {outcome.yield_factor * 100:.2f} % of nominal (scatter)", soft_wrap=True)
    unasked = [st for st in outcome.stretches if st["kind"] == "straight" and not st["asked"]]
    if verify:
        verdict = "[bold green]OK[/bold green]: every segment within" if outcome.ok else "[bold red]FAIL[/bold red]: not every segment within"
        console.print(f"{verdict} ±{outcome.tolerance:g} % (TOLERANCE)"
                      + (f"; {'but' if outcome.ok else 'and'} {len(unasked)} straight{'s' if len(unasked) > 1 else ''} "
                         "no block asks for (see check's W507)" if unasked else ""), soft_wrap=True)
    if not outcome.ok and outcome.segments and any(d.code == "W502" for d in outcome.compiled.diagnostics):
        import shlex

        console.print("[yellow]why[/yellow]: this program's feeds come from the physical prior (no curve yet, W502), "
                      "which is a few per cent off on a real machine: measure the part and record it (rbcnc record "
                      f"{_escape(shlex.quote(outcome.compiled.path))} --radius R --line N), or run --learn on the "
                      "simulator; the next part is bent from what was measured", soft_wrap=True)


_sim_options = [
    click.option("--json", "as_json", is_flag=True, help="Machine-readable result on stdout."),
    click.option("--scatter", type=click.FloatRange(min=0, max=20), default=None, help="Piece-to-piece yield scatter, % (s.d.)."),
    click.option("--seed", type=int, default=None, help="Seed for --scatter: the same seed bends the same piece."),
    click.option("--physics", type=click.Choice(["plant", "prior"]), default="plant", show_default=True,
                 help="How the simulator forms the part: 'plant', its own physics (what a first real part would "
                      "show); 'prior', the compiler's model (what the program intends)."),
    click.option("--batch", "batch", type=click.FloatRange(min=0.5, max=1.5), default=1.0, show_default=True,
                 help="The simulated piece's yield × this: another batch than the material's nominal one."),
    click.option("--measure", type=click.Choice(["gauge", "ask", "off"]), default="gauge", show_default=True,
                 help="How a measured pass is measured: the profile's gauge (where it has one), the operator at a "
                      "prompt (ask), or not at all (off: every pass as planned, from the force)."),
    click.option("--feedback/--no-feedback", default=True, show_default=True,
                 help="Where the machine measures its side-roll force (drive-link v1.1 torque), let the force "
                      "loop correct each feed within bending.correction_band, as the drives would."),
]


def sim_options(func):
    for option in reversed(_sim_options):
        func = option(func)
    return func


@main.command(short_help='Run a program on the simulated machine or the drives.', epilog=_examples('rbcnc run programs/z-frame.rbp', 'rbcnc run --learn --scatter 1 --seed 7 programs/z-frame.rbp', 'rbcnc run programs/z-frame.rbp --link modbus://127.0.0.1:5020'))
@click.argument("file", type=_file)
@sim_options
@click.option("--learn", is_flag=True, help="Record each rolled segment's measured radius into the program's curve.")
@click.option("--link", "link_url", default=None, metavar="modbus://HOST:PORT[/UNIT]", help="Run on real drives instead.")
@click.option("--journal", "journal_path", type=click.Path(dir_okay=False), default=None,
              help="With --link: the journal (default: PROGRAM.journal.jsonl beside the program; an earlier one is kept as .1, .2, …).")
@click.option("--resume", "resume", type=click.Path(dir_okay=False, exists=True), default=None, metavar="JOURNAL",
              help="With --link: finish a stopped part from the first operation JOURNAL does not mark done.")
@click.option("--from-block", "from_block", type=click.IntRange(min=0), default=None, metavar="N",
              help="With --link: start at operation N (the journal's numbering) from the program's state there.")
@click.option("--reset-faults", is_flag=True, help="With --link: reset drive faults before enabling (logged in the journal).")
@click.option("--verbose", is_flag=True, help="With --link: show the Modbus driver's own text on a failure.")
@run_options
def run(file, as_json, scatter, seed, physics, batch, measure, feedback, learn, link_url, journal_path, resume, from_block, reset_faults, verbose,
        block_delete, max_iterations, curves, max_work, allow_paths):
    """Run a program on the simulated machine, or on drives with --link (checked first: a bad program never runs)."""
    from rbcnc import runs
    from rbcnc.interp.compile import compile_file

    options = _options(block_delete, max_iterations, curves, max_work, allow_paths)
    if measure == "ask" and (as_json or not sys.stdin.isatty()):
        raise click.UsageError("--measure ask asks the operator at a terminal: not with --json or without one")
    if link_url is not None:
        _run_on_link(file, link_url, journal_path, options, as_json, resume, from_block, reset_faults, verbose,
                     measure, feedback)
        return
    if resume or from_block is not None or reset_faults or journal_path:
        raise click.UsageError("--resume, --from-block, --reset-faults and --journal go with --link")
    compiled = compile_file(file, options)
    if _compile_failed(compiled):
        sys.exit(EXIT_ERRORS)
    outcome = _progress_run(compiled, scatter, seed, physics, as_json, batch, feedback, measure)
    recorded = None
    from rbcnc.forming.materials import FormingError

    try:
        _, recorded = runs.keep_record(outcome, options, learn)
    except (OSError, FormingError, runs.RecordError) as exc:
        _fail(f"the run is done but its record could not be written: {exc}")
    if as_json:
        data = outcome.to_json()
        if learn:
            data["learned"] = None if recorded is None else recorded.to_json()
        _print_json(data)
    else:
        _render_outcome(outcome)
        if recorded is not None:
            verb = "created and recorded into" if recorded.created else "recorded into"
            for line, feed, radius in recorded.trials:
                click.echo(f"learned: line {line}: d {feed:.3f} mm -> R {radius:.2f} mm, {verb} {recorded.curve_path}")
            if recorded.created:
                click.echo(_new_curve_note(recorded.curve_path))
        elif learn:
            click.echo("learned nothing: the program rolls no radius")
    sys.exit(EXIT_OK if outcome.sim is not None and outcome.sim.problem is None else EXIT_ERRORS)


@main.command(short_help='Simulate a part and judge it against TOLERANCE.', epilog=_examples('rbcnc verify --physics prior programs/z-frame.rbp', 'rbcnc verify programs/z-frame.rbp   # exits 1: the plant is not the prior until the curve learns', 'rbcnc verify --parts 1000 --seed 1 --physics prior --plot parts.png programs/z-frame.rbp'))
@click.argument("file", type=_file)
@sim_options
@click.option("--plot", "plot_file", type=click.Path(dir_okay=False), default=None,
              help="FILE.png or FILE.svg: the part over its target (with --parts: the histograms of the errors).")
@click.option("--parts", type=click.IntRange(min=2, max=1_000_000), default=None, metavar="N",
              help="Simulate N parts, each with its own yield (--scatter, default the material's), and report "
                   "per segment the mean and spread of the error, the share within TOLERANCE and Cpk.")
@click.option("--min-cpk", "min_cpk", type=float, default=1.33, show_default=True,
              help="With --parts: exit 0 only when every bent segment's Cpk is at least this.")
@click.option("--against", "drawing", type=_file, default=None, metavar="DRAWING.dxf",
              help="Judge the simulated centre line against the drawing's (best rigid fit): max and RMS deviation.")
@click.option("--layer", default=None, help="With --against: the drawing's layer that holds the part (default: all).")
@click.option("--units", type=click.Choice(["mm", "cm", "m", "in", "ft"]), default=None,
              help="With --against: what the drawing is drawn in, whatever its header says ($INSUNITS).")
@click.option("--contour", type=click.Choice(["centre", "inner", "outer"]), default="centre", show_default=True,
              help="With --against: what the drawing shows (a face is moved to the neutral axis).")
@click.option("--max-deviation", "max_deviation", type=click.FloatRange(min=0, min_open=True), default=None,
              metavar="MM", help="With --against: exit 1 beyond this (default: TOLERANCE of the part's size, the "
                                 "diagonal of its bounding box).")
@run_options
def verify(file, as_json, scatter, seed, physics, batch, measure, feedback, plot_file, parts, min_cpk, drawing, layer, units, contour, max_deviation,
           block_delete, max_iterations, curves, max_work, allow_paths):
    """Compile, simulate and judge every segment against TOLERANCE (exit 0 when all are within)."""
    from rbcnc import runs
    from rbcnc.interp.compile import compile_file

    compiled = compile_file(file, _options(block_delete, max_iterations, curves, max_work, allow_paths))
    if _compile_failed(compiled):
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
            _fail(_why(exc, plot_file))
    if as_json:
        _print_json(outcome.to_json(with_ok=True))
    else:
        _render_outcome(outcome, verify=True)
        if plot_file:
            click.echo(f"wrote {plot_file}")
    sys.exit(EXIT_OK if outcome.ok else EXIT_ERRORS)


def _verify_parts(compiled, parts, scatter, seed, physics, plot_file, min_cpk, as_json) -> None:
    from rich.table import Table

    from rbcnc import capability
    from rbcnc.forming.reach import shop, signed_pct

    try:
        found = capability.simulate_parts(compiled, parts, scatter, seed, physics)
    except capability.CapabilityError as exc:
        _fail(str(exc))
    if plot_file:
        try:
            capability.plot(found, plot_file, compiled.path)
        except (OSError, ValueError) as exc:
            _fail(_why(exc, plot_file))
    capable = found.capable(min_cpk)
    if as_json:
        _print_json({**found.to_json(), "min_cpk": min_cpk, "ok": capable})
    else:
        console = _console()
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


def _verify_against(compiled, drawing, layer, contour, max_deviation, scatter, seed, physics, plot_file, as_json,
                    units=None, batch=1.0, feedback=True):
    from rich.table import Table

    from rbcnc import runs
    from rbcnc.drawing import compare
    from rbcnc.drawing.reader import DrawingError

    outcome = runs.execute(compiled, scatter, seed, physics=physics, batch=batch, feedback=feedback)
    if outcome.sim is None or outcome.sim.part is None or outcome.sim.problem is not None:
        _fail("the simulated machine did not finish the part: nothing to compare")
    setup = compiled.setup
    _, section, stock = setup.piece()
    try:
        from rbcnc.drawing import reader

        drawn = reader.read(drawing, layer, units)  # the drawing as drawn: the reference is its entities, not the import's
    except DrawingError as exc:
        _fail(str(exc))
    shift = 0.0 if contour == "centre" else section.centroid if contour == "inner" else -(section.depth - section.centroid)
    limit = max_deviation if max_deviation is not None else compare.default_limit(drawn, setup.tolerance)
    machine = setup.machine
    found = compare.compare(outcome.sim.part, drawn, stock, machine.leading_allowance, machine.trailing_allowance,
                            limit, shift)
    if plot_file:
        try:
            compare.plot(found, plot_file, compiled.path)
        except (OSError, ValueError) as exc:
            _fail(_why(exc, plot_file))
    if as_json:
        _print_json({**found.to_json(), "physics": physics, "drawing": drawing})
    else:
        console = _console()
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
            table.add_row(str(index), _escape(f"{entity.kind} {entity.handle}"), f"{entity.length:.1f}",
                          f"{deviation.max_mm:.3f}", f"{deviation.rms_mm:.3f}")
        console.print(table)
        verdict = "[bold green]OK[/bold green]" if found.ok else "[bold red]FAIL[/bold red]"
        console.print(f"{verdict}: max deviation {found.part.max_mm:.3f} mm, RMS {found.part.rms_mm:.3f} mm "
                      f"(limit {found.limit_mm:.3f} mm)", soft_wrap=True)
        if plot_file:
            click.echo(f"wrote {plot_file}")
    sys.exit(EXIT_OK if found.ok else EXIT_ERRORS)


@main.command("import", short_help="Write a part program from a DXF drawing.",
              epilog=_examples("rbcnc import programs/frame.dxf --material 6063-T5 --section \"Z H=40 B=20 T=2\"",
                               "rbcnc import programs/frame.dxf --material 6063-T5 --section \"Z H=40 B=20 T=2\" "
                               "-o frame.rbp",
                               "rbcnc verify frame.rbp --physics prior --against programs/frame.dxf"))
@click.argument("drawing", type=_file)
@click.option("--material", "material_name", required=True, shell_complete=_complete_materials,
              help='Library material, e.g. "6063-T5" (rbcnc materials lists them).')
@click.option("--section", "section_text", required=True, shell_complete=_complete_sections,
              help='Section, e.g. "Z H=40 B=20 T=2" (rbcnc sections lists the kinds).')
@click.option("--machine", default=DEFAULT_MACHINE, show_default=True, shell_complete=_complete_machines,
              help="Machine profile: its handling allowances and reach.")
@click.option("--layer", default=None, help="The layer that holds the part (default: every layer).")
@click.option("--tolerance-mm", "tolerance_mm", type=click.FloatRange(min=0.001), default=0.2, show_default=True,
              help="How far the constant-radius stretches that replace a spline or ellipse may stray from it.")
@click.option("--units", type=click.Choice(["mm", "cm", "m", "in", "ft"]), default=None,
              help="What the drawing is drawn in, whatever its header says ($INSUNITS).")
@click.option("--no-blocks", "no_blocks", is_flag=True, help="Do not read inside blocks (INSERTs are named, not exploded).")
@click.option("--contour", type=click.Choice(["centre", "inner", "outer"]), default="centre", show_default=True,
              help="What the drawing shows: the centre line, or a face of the profile (moved to the neutral axis).")
@click.option("-o", "--output", type=click.Path(dir_okay=False), default=None,
              help="PART.rbp to write (default: the program on standard output).")
def import_command(drawing, material_name, section_text, machine, layer, tolerance_mm, units, no_blocks, contour,
                   output):
    """Read a part's centre line from a DXF drawing (lines, arcs, polylines with bulges, splines,
    ellipses) and write the program that bends it: one G72 per arc, R0 for the straights, pre-bends
    of curved ends, STOCK from the developed length; the program is checked before it is written."""
    from rbcnc.drawing import part, program, reader
    from rbcnc.interp.compile import compile_source

    try:
        found = reader.read(drawing, layer, units, not no_blocks)
        imported = program.write(found, part.segments(found, tolerance_mm), material_name, section_text, machine,
                                 contour, layer)
    except reader.DrawingError as exc:
        _fail(str(exc))
    from rbcnc.fmt import format_text

    text = format_text(imported.text)  # in the project's one layout: an import passes rbcnc fmt --check
    base = os.path.abspath(output) if output else os.path.join(os.path.dirname(os.path.abspath(drawing)), "import.rbp")
    checked = compile_source(text.encode(), base)
    if checked.errors:
        from rbcnc import report

        checked.path = f"{drawing} (the program imported from it, not written)"  # no message cites a file not there
        travel = [d for d in checked.diagnostics if d.code == "E513" and d.message.startswith("Z=")]
        if travel:  # one cause, said once: the part is longer than the machine moves it
            z = checked.setup.machine.axes["Z"] if checked.setup is not None else None
            reach = f" (Z travel {z.min:g} … {z.max:g} mm)" if z is not None else ""
            checked.diagnostics = [d for d in checked.diagnostics if d not in travel[1:]]
            _console(stderr=True).print(
                f"the part with its allowances is {imported.stock_length:.0f} mm long, longer than the machine "
                f"can feed it{reach}: {len(travel)} moves past Z's travel; the first:", soft_wrap=True)
        report.render_text([checked], _console(stderr=True))
        _fail(f"the program for {drawing} does not pass the checker (the comments name the drawing's entities): "
              "nothing was written")
    if output:
        from rbcnc.atomicfile import write_atomic

        try:
            write_atomic(output, text)
        except OSError as exc:
            _fail(f"cannot write {output}: {exc.strerror or exc}")
        click.echo(f"wrote {output}: {len(imported.segments)} segment(s), developed length "
                   f"{imported.developed_length:.1f} mm, stock {imported.stock_length:.1f} mm", err=True)
    else:
        click.echo(text, nl=False)


@main.command("export", short_help="Write the simulated part as DXF or SVG.",
              epilog=_examples("rbcnc export programs/z-frame.rbp -o z-frame.dxf",
                               "rbcnc export programs/ring.rbp --physics prior -o ring.svg"))
@click.argument("file", type=_file)
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="PART.dxf (layers CENTRE, INNER, OUTER) or PART.svg.")
@click.option("--physics", type=click.Choice(["plant", "prior"]), default="plant", show_default=True,
              help="How the simulator forms the part (see verify).")
@run_options
def export(file, output, physics, block_delete, max_iterations, curves, max_work, allow_paths):
    """The simulated part's centre line and its two faces, for the CAD user."""
    from rbcnc import runs
    from rbcnc.drawing import export as exporting
    from rbcnc.interp.compile import compile_file

    compiled = compile_file(file, _options(block_delete, max_iterations, curves, max_work, allow_paths))
    if _compile_failed(compiled):
        sys.exit(EXIT_ERRORS)
    outcome = runs.execute(compiled, physics=physics)
    if outcome.sim is None or outcome.sim.part is None or outcome.sim.problem is not None:
        _fail("the simulated machine did not finish the part: nothing to export")
    try:
        exporting.write(outcome.sim.part, compiled.setup.piece()[1], output)
    except (OSError, ValueError) as exc:
        _fail(_why(exc, output))
    click.echo(f"wrote {output}")


@main.command("dry-run", short_help='Show the axis moves as a timeline with times.', epilog=_examples('rbcnc dry-run programs/z-frame.rbp', 'rbcnc dry-run --json programs/z-frame.rbp'))
@click.argument("file", type=_file)
@click.option("--json", "as_json", is_flag=True, help="Machine-readable result on stdout.")
@run_options
def dry_run(file, as_json, block_delete, max_iterations, curves, max_work, allow_paths):
    """The axis moves as a timeline (no forming), with the estimated cycle time."""
    from rbcnc import report, runs

    compiled, rows = runs.timeline(file, _options(block_delete, max_iterations, curves, max_work, allow_paths))
    if compiled.diagnostics:
        report.render_text([compiled], _console(stderr=True))
    if compiled.errors:
        sys.exit(EXIT_ERRORS)
    total = sum(duration for _, duration in rows)
    if as_json:
        _print_json(runs.timeline_json(compiled, rows))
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
    console = _console()
    console.print(table)
    console.print(f"estimated cycle time {total:.1f} s ({len(rows)} operations)", soft_wrap=True)


@main.command(short_help='Record a radius measured on a bent part.', epilog=_examples('rbcnc run programs/three-radius-frame.rbp', 'rbcnc record programs/three-radius-frame.rbp --line 14 --radius 1512.5 --note "tape, J.S."'))
@click.argument("file", type=_file)
@click.option("--radius", type=float, required=True, help="The radius measured on the part, mm.")
@click.option("--line", "line_no", type=int, default=None, help="Line of the G72 it was measured on.")
@click.option("--note", default=None, help="A note kept with the trial (who measured, with what).")
@click.option("--run", "run_file", type=click.Path(dir_okay=False, exists=True), default=None,
              help="The run record to take the feed from (default: the latest in PROGRAM.runs.jsonl).")
@click.option("--replace", is_flag=True, help="Replace this part's earlier measurement of that line (one part, one trial).")
@run_options
def record(file, radius, line_no, note, run_file, replace, block_delete, max_iterations, curves, max_work, allow_paths):
    """Record a radius measured on a bent part, against the feed its run record says was bent.
    A part is measured once: the same run's line again is refused, naming the first record,
    unless --replace says to replace it."""
    from rbcnc import runs
    from rbcnc.forming.materials import FormingError

    try:
        done = runs.record_measurement(file, radius, line_no, _options(block_delete, max_iterations, curves, max_work,
                                                                       allow_paths), note, run_file, replace)
    except (runs.RecordError, FormingError) as exc:
        _fail(str(exc))
    except OSError as exc:
        _fail(f"cannot record: {exc.filename or ''} {exc.strerror or exc}")
    for line, feed, measured in done.trials:
        verb = "created and recorded into" if done.created else "recorded into"
        if line in done.replaced:
            verb = f"replacing the earlier R {done.replaced[line]:.2f} mm in"
        click.echo(f"line {line}: d {feed:.3f} mm -> R {measured:.2f} mm, {verb} {done.curve_path}")
    if done.created:
        click.echo(_new_curve_note(done.curve_path))


def _new_curve_note(path: str) -> str:
    """Where a curve rbcnc just created lives, and how to choose another place."""
    return (f"note: a new curve was started at {path}, in the curve store beside the program (curves/); "
            "to keep curves elsewhere, pass --curves DIR (or a postgresql:// store) or set RBCNC_CURVES, and "
            "move this file there")


def _run_on_link(file, url, journal_path, options, as_json, resume=None, from_block=None, reset_faults=False,
                 verbose=False, measure="gauge", feedback=True) -> None:
    from rbcnc import linked
    from rbcnc.machine.link.client import parse_url

    try:
        endpoint = parse_url(url)
    except ValueError as exc:
        raise click.BadParameter(str(exc), param_hint="--link") from None
    if resume is not None and (journal_path is not None or from_block is not None):
        raise click.UsageError("--resume goes on with its own journal: give neither --journal nor --from-block with it")
    try:
        prepared = linked.prepare(file, url, options, journal_path, resume, from_block, reset_faults)
    except linked.SetupError as exc:
        if exc.compiled is not None:
            _compile_failed(exc.compiled)
        _fail(str(exc))
    _compile_failed(prepared.compiled)  # the check's warnings (W502: feeds from the prior) before the drives move
    _drive(prepared.compiled, prepared.plan, endpoint, url, file, prepared.journal_path, as_json, verbose, measure,
           feedback, options)


def _drive(compiled, plan, endpoint, url, program, journal_path, as_json, verbose, measure="gauge",
           feedback=True, options=None) -> None:
    """Run on the drives and report; every stop is reported after the link has stopped the machine."""
    import time

    from rbcnc import linked
    from rbcnc.machine.link.client import DriveLink, LinkError

    console = _console(stderr=True)
    lines = _source_lines(program) if program else []
    link = DriveLink(compiled.setup.machine, endpoint, interactive=sys.stdin.isatty() and not as_json,
                     confirm=lambda: click.confirm("continue?", default=True),
                     say=lambda text: console.print(_escape(text), soft_wrap=True),
                     controller=compiled.curve.controller() if compiled.curve is not None and feedback else None,
                     measure=measure, ask=_ask_radius if measure == "ask" else None)
    record = None
    if program:  # what is bent, for `rbcnc record` (a homing run bends nothing): the program as it was checked
        from rbcnc import runrecords

        record = runrecords.build(compiled, url, None, journal_path)
    started = time.monotonic()
    try:
        if as_json:
            link.run(compiled.ops, plan)
        else:
            with _block_progress(compiled, "checking the drives", plan.first) as update:
                shown = [0.0]

                def live(status) -> None:  # the drives' forces, ten times a second
                    now = time.monotonic()
                    if now - shown[0] >= 0.1 and link.op is not None and status["X1"].force is not None:
                        shown[0] = now
                        update(link.index or 0, link.op, "  ".join(
                            f"{axis} {status[axis].force / 1000:.2f} kN" for axis in ("X1", "X2", "P")))

                link.observer = live
                link.run(compiled.ops, plan, lambda index, op: update(index, op))
    except LinkError as exc:
        written = journal_path if link.journal is not None else None
        _report_stop(exc, lines, written, as_json, verbose, linked.stop_advice(exc, program, url, written))
    elapsed = time.monotonic() - started
    record_path = None
    if record is not None:
        try:
            record = runrecords.with_loop(record, compiled, link.applied, link.loop.measured if link.loop else [])
            record_path = runrecords.append(program, record)
        except OSError as exc:
            console.print(f"the part is done, but its run record could not be written: {_escape(str(exc))}",
                          soft_wrap=True)
    passes = None
    if record_path is not None and record is not None and record.get("measured"):
        from rbcnc import runs
        from rbcnc.forming.materials import FormingError

        try:
            passes = runs.record_passes(record, options)
        except (OSError, FormingError, runs.RecordError) as exc:
            console.print(f"the radii measured after passes could not be recorded into the curve: {_escape(str(exc))}",
                          soft_wrap=True)
        if passes is not None and not as_json:
            for line, feed, radius in passes.trials:
                console.print(f"recorded: line {line}, a measured pass: d {feed:.3f} mm -> R {radius:.2f} mm into "
                              f"{_escape(passes.curve_path)}", soft_wrap=True)
    if as_json:
        _print_json({"ok": True, "moves": len(compiled.ops), "first": plan.first, "wall_s": elapsed, "journal": journal_path,
                     "run_record": record_path, "passes_recorded": None if passes is None else passes.to_json()})
    else:
        click.echo(f"done: operations {plan.first} … {len(compiled.ops) - 1} on {endpoint} in {elapsed:.1f} s"
                   + (f"; journal {journal_path}" if journal_path else ""))


def _report_stop(exc, lines, journal_path, as_json, verbose, advice) -> None:
    from rbcnc import linked

    report = linked.stop_report(exc, lines, journal_path, advice, verbose)
    try:
        if as_json:
            _print_json(report.data)
        _fail(report.text, report.exit_code)
    except OSError:  # the output is gone too (a closed pipe): the machine is stopped, the exit code says it
        sys.exit(report.exit_code)


@main.command(short_help='Bring the drives to the start state (G28).', epilog=_examples('rbcnc home --link modbus://127.0.0.1:5020', 'rbcnc home --link modbus://127.0.0.1:5020 --journal home.jsonl --json'))
@click.option("--link", "link_url", required=True, metavar="modbus://HOST:PORT[/UNIT]", help="The drive rack.")
@click.option("--machine", default=DEFAULT_MACHINE, show_default=True, shell_complete=_complete_machines,
              help="Machine profile name or YAML path.")
@click.option("--journal", "journal_path", type=click.Path(dir_okay=False), default=None,
              help="Journal of the homing run (default: none).")
@click.option("--reset-faults", is_flag=True, help="Reset drive faults first (CiA 402 fault reset), logged in the journal.")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable result on stdout.")
@click.option("--verbose", is_flag=True, help="Show the Modbus driver's own text on a failure.")
def home(link_url, machine, journal_path, reset_faults, as_json, verbose):
    """Bring the machine to the start state (G28: side rolls to 0, lower roll open, no clamp force; Z stays).

    \b
    Example:
      rbcnc home --link modbus://127.0.0.1:5020
    """
    from rbcnc import linked
    from rbcnc.machine.link import journal as journals
    from rbcnc.machine.link.client import StartPlan, parse_url

    try:
        endpoint = parse_url(link_url)
    except ValueError as exc:
        raise click.BadParameter(str(exc), param_hint="--link") from None
    try:
        compiled = linked.prepare_home(machine)
        if journal_path:
            journals.prepare(journal_path)
    except (linked.SetupError, journals.JournalError) as exc:
        _fail(str(exc))
    plan = StartPlan(reset_faults=reset_faults, journal_path=journal_path, what="homing",
                     header={"rbcnc_journal": journals.FORMAT, "program": "<home>", "machine": machine})
    _drive(compiled, plan, endpoint, link_url, None, journal_path, as_json, verbose)


@main.group(short_help="Read the drive link's run journals.", epilog=_examples('rbcnc run programs/z-frame.rbp --link modbus://127.0.0.1:5020 --journal z.jsonl', 'rbcnc journal show z.jsonl'))
def journal() -> None:
    """Run journals of the drive link: what was sent and what the drives reached."""


@journal.command("show", short_help='Print a run journal.', epilog=_examples('rbcnc run programs/z-frame.rbp --link modbus://127.0.0.1:5020 --journal z.jsonl', 'rbcnc journal show z.jsonl', 'rbcnc journal show --json z.jsonl'))
@click.argument("path", type=_file)
@click.option("--json", "as_json", is_flag=True, help="The events as JSON (with a note of a cut last line).")
def journal_show(path, as_json):
    """Print a journal; a cut last line (a run that died mid-write) is noted, not an error.

    \b
    Example:
      rbcnc journal show programs/z-frame.journal.jsonl
    """
    from rbcnc import report
    from rbcnc.machine.link import journal as journals

    try:
        record = journals.read(path)
    except journals.JournalError as exc:
        _fail(str(exc))
    if as_json:
        _print_json({"path": path, "events": record.events, "cut_line": record.cut_line, "bad_lines": record.bad_lines,
                     "next_index": record.next_index(), "ended": record.ended(), "finished": record.finished()})
        return
    report.render_journal(record, _console())


@main.command("drive-sim", short_help='Serve a simulated rack of CiA 402 drives.', epilog=_examples('rbcnc drive-sim --port 5020 --speedup 100   # runs until Ctrl-C', 'rbcnc drive-sim --port 5020 --fault X2:3:0x7500 --log drives.log   # runs until Ctrl-C'))
@click.option("--host", default="127.0.0.1", show_default=True, help="Address to listen on (loopback by default).")
@click.option("--port", type=click.IntRange(1, 65535), default=5020, show_default=True, help="Modbus TCP port to listen on.")
@click.option("--speedup", type=click.FloatRange(min=0.001), default=1.0, show_default=True, help="Move K times faster than real time.")
@click.option("--fault", "faults", multiple=True, metavar="AXIS:N[:CODE]", help="Fault AXIS during its Nth set-point (0: at power-up).")
@click.option("--position-error", "offsets", multiple=True, metavar="AXIS:N:OFFSET", help="End AXIS's Nth set-point OFFSET off target.")
@click.option("--machine", default=DEFAULT_MACHINE, show_default=True, shell_complete=_complete_machines,
              help="Profile whose register map to serve.")
@click.option("--strict-reads", is_flag=True, help="Refuse reads of registers that are not readable CiA 402 objects.")
@click.option("--position", "positions", multiple=True, metavar="AXIS=VALUE", help="Start AXIS at VALUE (mm; kN for P).")
@click.option("--log", "log_path", type=click.Path(dir_okay=False), default=None,
              help="Append one JSON line per write request (time, client connection, registers set) to this file.")
@click.option("--material", default=None, help="The piece in the rolls, for the drives' torque readings (with --section).")
@click.option("--section", "section_text", default=None, metavar='"KIND H=… …"', help="The piece's section.")
@click.option("--yield-factor", type=click.FloatRange(0.3, 3.0), default=1.0, show_default=True,
              help="The piece's yield stress against the material library's (0.92: a batch 8 % weaker).")
@click.option("--force-noise", type=click.FloatRange(min=0.0), default=2.0, show_default=True,
              help="Noise on every torque reading, ‰ of rated torque (one sigma).")
@click.option("--seed", type=int, default=None, help="Seed of the torque noise.")
@click.option("--stuck-torque", "stuck", multiple=True, type=click.Choice(["Z", "X1", "X2", "U", "P"]),
              help="Freeze AXIS's torque reading at its first value past 10 ‰ (a stuck sensor).")
def drive_sim(host, port, speedup, faults, offsets, machine, strict_reads, positions, log_path, material, section_text,
              yield_factor, force_noise, seed, stuck):
    """A simulated rack of CiA 402 drives, a Modbus TCP server (loopback by default).  With --material and
    --section a piece is in the rolls: the drives' torque readings are the forces the simulator's plant
    needs to bend it."""
    from rbcnc.forming.materials import FormingError
    from rbcnc.machine.link import drivesim
    from rbcnc.machine.profile import ProfileError, load_profile

    try:
        profile = load_profile(machine)
        if (material is None) != (section_text is None):
            raise ValueError("--material and --section name the piece together: give both, or neither")
        piece = drivesim.Piece(profile, material, section_text, yield_factor) if material else None
        fault_plans = [drivesim.parse_fault(f) for f in faults]
        offset_plans = [drivesim.parse_offset(o) for o in offsets]
        start = dict(drivesim.parse_position(p) for p in positions)
        for axis, value in start.items():
            limits = profile.axes[axis]
            if not limits.min <= value <= limits.max:
                raise ValueError(f"--position {axis}={value:g} is outside its travel {limits.min:g} … {limits.max:g}")
    except (ProfileError, ValueError, FormingError) as exc:
        raise click.BadParameter(str(exc)) from None

    def ready(rack):
        click.echo(f"drive-sim listening on {host}:{port} (unit {rack.map.unit}), speedup {speedup:g}", err=True)

    try:
        drivesim.run_forever(profile, host, port, speedup, fault_plans, offset_plans, ready, strict_reads, start, log_path,
                             piece, force_noise, seed, stuck)
    except (OSError, RuntimeError) as exc:  # pymodbus says RuntimeError when the port is taken
        _fail(f"cannot listen on {host}:{port}: {getattr(exc, 'strerror', None) or exc}")


def _fail(message: str, code: int = EXIT_ERRORS):
    _console(stderr=True).print(f"[bold red]error:[/bold red] {_escape(message)}", soft_wrap=True)
    sys.exit(code)


def _why(exc: Exception, path: str) -> str:
    """What went wrong writing ``path``, without the temporary file's name."""
    if isinstance(exc, OSError):
        return f"cannot write {path}: {exc.strerror or exc}"
    return str(exc)


def _escape(text: str) -> str:
    from rich.markup import escape

    return escape(text)


def _forming_errors(func):
    """Input the forming model cannot use is a message and exit 1, never a traceback."""
    import functools

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        from rbcnc.figures import PlotError
        from rbcnc.forming.materials import FormingError
        from rbcnc.machine.profile import ProfileError

        try:
            return func(*args, **kwargs)
        except (FormingError, ProfileError, PlotError) as exc:
            _fail(str(exc))
        except BrokenPipeError:
            raise  # the reader went away (… | head): click ends quietly, exit 1
        except OSError as exc:
            _fail(f"{exc.filename or ''}: {exc.strerror or exc}".strip(": "))

    return wrapper


def _print_json(data) -> None:
    import json

    click.echo(json.dumps(data, indent=2))


@main.group(short_help='Keep R–d curves: trials, fits, predictions.', epilog=_examples('rbcnc curve new z40.yaml --material 6063-T5 --section "Z H=40 B=20 T=2"', 'rbcnc curve record z40.yaml --feed 19.3 --radius 1004', 'rbcnc curve predict z40.yaml --radius 1000'))
def curve() -> None:
    """R–d curves: trials, fits and predictions (the adaptive loop)."""


@curve.command("new", short_help='Start an empty curve file.', epilog=_examples('rbcnc curve new z40.yaml --material 6063-T5 --section "Z H=40 B=20 T=2"', 'rbcnc curve new s355.yaml --material S355 --section "RECT H=10 B=50" --model powerlaw'))
@click.argument("out", type=click.Path(dir_okay=False))
@click.option("--machine", default=DEFAULT_MACHINE, show_default=True, shell_complete=_complete_machines,
              help="Machine profile name or YAML path (rbcnc machines lists them).")
@click.option("--material", "material_name", required=True, shell_complete=_complete_materials,
              help='Library material, e.g. "6063-T5" (rbcnc materials lists them).')
@click.option("--section", "section_text", required=True, shell_complete=_complete_sections,
              help='Section, e.g. "Z H=40 B=20 T=2" (rbcnc sections lists the kinds).')
@click.option("--model", type=click.Choice(["physics", "local", "powerlaw", "default"]), default="physics",
              show_default=True,
              help="physics: the batch's yield and hardening and the machine's pinch, concentration and feed scale "
                   "fitted to the trials (with the local correction of its residuals on top); local: the prior's shape "
                   "corrected by the trials; powerlaw: the paper's d = a·R^b; default: the same as physics.")
@_forming_errors
def curve_new(out, machine, material_name, section_text, model):
    """Start an empty curve file for one machine, material and section."""
    from rbcnc import curve_tools

    made = curve_tools.new_curve(out, machine, material_name, section_text, model)
    click.echo(f"created {out}: {made.machine}, {made.material}, {section_text} ({made.model} model)")


@curve.command("record", short_help='Record a measured bend into a curve.', epilog=_examples('rbcnc curve new z40.yaml --material 6063-T5 --section "Z H=40 B=20 T=2"', 'rbcnc curve record z40.yaml --feed 19.3 --radius 1004 --note "first part"'))
@click.argument("path", type=_curve_ref)
@click.option("--feed", type=float, required=True, help="Side-roll feed d of the bend, mm.")
@click.option("--radius", type=float, required=True, help="Measured finished radius R, mm.")
@click.option("--program", default=None, help="Program that made the bend.")
@click.option("--note", default=None, help="A note kept with the trial (who measured, with what).")
@click.option("--force", is_flag=True, help="Keep this bend in the fit even if it looks far off the rest.")
@_forming_errors
def curve_record(path, feed, radius, program, note, force):
    """Record a measured bend and refit at once. A bend far off the rest is kept in the file but
    left out of the fit (with a warning), unless --force."""
    from rbcnc import curve_tools

    model = curve_tools.record(path, feed, radius, program, note, force)
    newest = len(model.curve.trials) - 1
    if newest in model.outliers:
        click.echo(f"warning: this bend (d {feed:g} mm, R {radius:g} mm) looks wrong: {model.outliers[newest]}; it is "
                   "kept in the file and left out of the fit (check the measurement; --force keeps such a bend in "
                   "the fit)", err=True)
    _render_fit(curve_tools.fit_summary(model), path)


def _render_fit(fit: dict, path: str) -> None:
    text = f"{path}: {fit['n']} trial(s), {fit['model']} model, regime {fit['regime']}"
    if "a" in fit:
        text += f"; power law d = {fit['a']:.6g}·R^{fit['b']:.6g}, R² = {fit['r2']:.5f}"
    click.echo(text)
    if "physics_text" in fit:
        click.echo(f"  fitted: {fit['physics_text']}")


@curve.command("predict", short_help='Give the feed for a radius, or the radius for a feed.', epilog=_examples('rbcnc curve new z40.yaml --material 6063-T5 --section "Z H=40 B=20 T=2"', 'rbcnc curve predict z40.yaml --radius 1000', 'rbcnc curve predict z40.yaml --radius 150   # exits 1: out of reach, the range is named'))
@click.argument("path", type=_curve_ref)
@click.option("--radius", type=float, default=None, help="Target finished radius, mm: gives the feed.")
@click.option("--feed", type=float, default=None, help="Side-roll feed, mm: gives the radius.")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable result on stdout.")
@_forming_errors
def curve_predict(path, radius, feed, as_json):
    """Feed for a radius (--radius) or radius for a feed (--feed)."""
    from rbcnc import curve_tools

    if (radius is None) == (feed is None):
        raise click.UsageError("give exactly one of --radius and --feed")
    found = curve_tools.predict(path, radius=radius, feed=feed)
    if as_json:
        _print_json(found)
    elif radius is not None:
        click.echo(f"R{radius:g} -> d = {found['d']:.3f} mm  [{found['regime']}: {found['explanation']}]")
        click.echo(f"  expect R{radius:g} ± {found['spread_mm']:.1f} mm (1 σ: {found['spread']['fit_basis']}, and the "
                   f"material's {found['spread']['material_scatter_pct']:g} % yield scatter), {found['regime']}, "
                   f"{found['trials']} trial(s)")
    else:
        click.echo(f"d = {feed:g} mm -> R{found['radius']:.1f}  [{found['regime']}: {found['explanation']}]")


@curve.command("show", short_help="Show a curve's fit and trials.", epilog=_examples('rbcnc curve new z40.yaml --material 6063-T5 --section "Z H=40 B=20 T=2"', 'rbcnc curve record z40.yaml --feed 19.3 --radius 1004', 'rbcnc curve show --json z40.yaml'))
@click.argument("path", type=_curve_ref)
@click.option("--json", "as_json", is_flag=True, help="Machine-readable result on stdout.")
@_forming_errors
def curve_show(path, as_json):
    """The curve's fit and its trials with residuals."""
    from rbcnc import curve_tools
    from rbcnc.forming.reach import signed_pct

    shown = curve_tools.show(path)
    if as_json:
        _print_json(shown)
        return
    from rich.table import Table

    section = " ".join(f"{k}={v:g}" for k, v in shown["section"].items() if k != "kind")
    table = Table(title=f"{path}: {shown['machine']}, {shown['material']}, {shown['section']['kind']} {section}")
    for column in ("#", "d (mm)", "R (mm)", "residual", "at", "program", "note"):
        table.add_column(column, justify="right" if column in ("#", "d (mm)", "R (mm)", "residual") else "left")
    for index, row in enumerate(shown["trials"], 1):
        residual = row["residual_pct"]
        table.add_row(
            str(index), f"{row['d']:.3f}", f"{row['R']:.1f}", "—" if residual is None else signed_pct(residual),
            row.get("at") or "", row.get("program") or "", _escape(row.get("note") or "")
            + (f" [yellow]LEFT OUT of the fit: {_escape(row['left_out'])}[/yellow]" if row.get("left_out") else ""),
        )
    console = _console()
    console.print(table)
    _render_fit(shown["fit"], path)


@curve.command("plot", short_help='Plot a curve with its trials.', epilog=_examples('rbcnc curve new z40.yaml --material 6063-T5 --section "Z H=40 B=20 T=2"', 'rbcnc curve record z40.yaml --feed 19.3 --radius 1004', 'rbcnc curve plot z40.yaml -o z40.svg'))
@click.argument("path", type=_curve_ref)
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False), help="FILE.png or FILE.svg")
@_forming_errors
def curve_plot(path, output):
    """Plot the R–d curve with its trials and fit, and the residuals."""
    from rbcnc import curve_tools

    click.echo(f"wrote {curve_tools.plot(path, output)}")


@curve.command("push", short_help="Copy a curve file into the database store.",
               epilog=_examples('rbcnc curve new z40.yaml --material 6063-T5 --section "Z H=40 B=20 T=2"',
                                'rbcnc curve push z40.yaml postgresql://press4@db.shop:5432/rbcnc#z40',
                                'rbcnc curve push z40.yaml postgresql://press4@127.0.0.1:1/rbcnc#z40   # exits 1: '
                                'nothing listens there'))
@click.argument("path", type=_file)
@click.argument("target", metavar="URL#NAME")
@_forming_errors
def curve_push(path, target):
    """Copy a curve file, every trial as it is, into the database store as a new curve NAME
    (an existing name, or a curve of the same machine, material and section, is refused)."""
    from rbcnc import curve_tools

    done = curve_tools.push(path, target)
    click.echo(f"pushed {path} ({len(done.trials)} trial(s)) to {target}")


@curve.command("pull", short_help="Copy a curve from the database store into a file.",
               epilog=_examples('rbcnc curve new postgresql://press4@db.shop:5432/rbcnc#z40 --material 6063-T5 '
                                '--section "Z H=40 B=20 T=2"',
                                'rbcnc curve pull postgresql://press4@db.shop:5432/rbcnc#z40 z40.yaml'))
@click.argument("source", metavar="URL#NAME")
@click.argument("out", type=click.Path(dir_okay=False))
@_forming_errors
def curve_pull(source, out):
    """Write a curve of the database store into a new curve file (an existing file is never overwritten)."""
    from rbcnc import curve_tools

    done = curve_tools.pull(source, out)
    click.echo(f"pulled {source} ({len(done.trials)} trial(s)) into {out}")


@curve.command("history", short_help="Who changed a curve's fit when, and what each trial did to a feed.",
               epilog=_examples('rbcnc curve new z40.yaml --material 6063-T5 --section "Z H=40 B=20 T=2"',
                                'rbcnc curve record z40.yaml --feed 19.3 --radius 1004',
                                'rbcnc curve history z40.yaml --radius 1000'))
@click.argument("path", type=_curve_ref)
@click.option("--radius", type=float, default=None, help="The radius to follow (default: the trials' median).")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable result on stdout.")
@_forming_errors
def curve_history(path, radius, as_json):
    """Every trial in the order it was recorded — when, by whom and where (the database store keeps the user,
    host and role; a file keeps what its trials say), from which program — and the feed the curve gave for
    --radius before and after it."""
    from rich.table import Table

    from rbcnc import curve_tools

    found = curve_tools.history(path, radius)
    if as_json:
        _print_json(found)
        return
    table = Table(title=f"{path}: the feed for R{found['radius']:g}, trial by trial", title_justify="left")
    for column in ("#", "recorded", "by", "d (mm)", "R (mm)", "program", "feed after", "change", "regime"):
        table.add_column(column, justify="right" if column in ("#", "d (mm)", "R (mm)", "feed after", "change") else "left")
    table.add_row("", "", "", "", "", "(prior)", f"{found['prior_feed']:.3f}", "", "prior")
    for row in found["trials"]:
        who = "@".join(filter(None, [row.get("user"), row.get("host")])) or "—"
        table.add_row(str(row["seq"]), _escape(str(row.get("recorded") or "—")), _escape(who), f"{row['d']:.3f}",
                      f"{row['R']:.1f}", _escape(row.get("program") or ""), f"{row['feed_after']:.3f}",
                      f"{row['change_mm']:+.3f}", row["regime"] + (" (left out)" if row.get("left_out") else ""))
    _console().print(table)


@main.group(short_help="Set up the database curve store.", epilog=_examples(
    "rbcnc db upgrade postgresql://rbcnc_admin@db.shop:5432/rbcnc",
    "rbcnc db upgrade postgresql://rbcnc_admin@127.0.0.1:1/rbcnc   # exits 1: nothing listens there"))
def db() -> None:
    """The PostgreSQL curve store's schema, owned by rbcnc (docs/fleet.md)."""


@db.command("upgrade", short_help="Bring a database to rbcnc's schema.", epilog=_examples(
    "rbcnc db upgrade postgresql://rbcnc_admin@db.shop:5432/rbcnc",
    "rbcnc db upgrade postgresql://rbcnc_admin@db.shop:5432/rbcnc   # again: up to date, nothing done"))
@click.argument("url", metavar="postgresql://USER@HOST:PORT/DB")
@_forming_errors
def db_upgrade(url):
    """Create rbcnc's tables in an empty database, or bring an earlier version to this rbcnc's: versioned, each
    step in its own transaction, idempotent (running it again does nothing), one upgrade at a time. The password
    comes from PGPASSWORD or ~/.pgpass."""
    from rbcnc.forming import pgstore

    start, end = pgstore.upgrade(url)
    where = pgstore.parse(url).store
    if start == end:
        click.echo(f"{where}: schema version {end}, up to date")
    else:
        click.echo(f"{where}: schema version {start} -> {end}")


@main.group(short_help='Calculate geometry and springback, no curve.', epilog=_examples('rbcnc forming feed --radius 1000 --material 6063-T5 --section "Z H=40 B=20 T=2"', 'rbcnc forming radius --feed 19.234 --material 6063-T5 --section "Z H=40 B=20 T=2" --json'))
def forming() -> None:
    """The physical calculator: geometry and springback, without a curve."""


def _physical_options(func):
    for option in reversed(
        [
            click.option("--machine", default=DEFAULT_MACHINE, show_default=True, shell_complete=_complete_machines,
                         help="Machine profile name or YAML path (rbcnc machines lists them)."),
            click.option("--material", "material_name", required=True, shell_complete=_complete_materials,
                         help='Library material, e.g. "6063-T5" (rbcnc materials lists them).'),
            click.option("--section", "section_text", required=True, shell_complete=_complete_sections,
                         help='Section, e.g. "Z H=40 B=20 T=2" (rbcnc sections lists the kinds).'),
            click.option("--json", "as_json", is_flag=True, help="Machine-readable result on stdout."),
        ]
    ):
        func = option(func)
    return func


def _render_physical(found: dict, as_json: bool) -> None:
    if as_json:
        _print_json(found)
        return
    finished = found["finished_radius"]
    click.echo(f"feed d          {found['feed']:.4f} mm")
    click.echo(f"loaded radius   {found['loaded_radius']:.2f} mm")
    click.echo("finished radius " + ("springs back straight" if finished is None else f"{finished:.2f} mm"))
    click.echo(f"material        E {found['modulus_mpa']:g} MPa, yield {found['yield_mpa']:g} MPa, E_t {found['hardening_mpa']:g} MPa")


@forming.command("radius", short_help='The finished radius a feed gives.', epilog=_examples('rbcnc forming radius --feed 19.234 --material 6063-T5 --section "Z H=40 B=20 T=2"', 'rbcnc forming radius --feed 5 --material S355 --section "RECT H=10 B=50" --json'))
@click.option("--feed", type=float, required=True, help="Side-roll feed d, mm along the guide.")
@_physical_options
@_forming_errors
def forming_radius(feed, machine, material_name, section_text, as_json):
    """Loaded and finished radius for a side-roll feed."""
    from rbcnc import curve_tools

    _render_physical(curve_tools.physical(machine, material_name, section_text, feed=feed), as_json)


@forming.command("feed", short_help='The feed a finished radius needs.', epilog=_examples('rbcnc forming feed --radius 1000 --material 6063-T5 --section "Z H=40 B=20 T=2"', 'rbcnc forming feed --radius 150 --material 6063-T5 --section "Z H=40 B=20 T=2"   # exits 1: out of reach'))
@click.option("--radius", type=float, required=True, help="Finished radius R, mm, at the neutral axis.")
@_physical_options
@_forming_errors
def forming_feed(radius, machine, material_name, section_text, as_json):
    """Side-roll feed for a finished radius."""
    from rbcnc import curve_tools

    _render_physical(curve_tools.physical(machine, material_name, section_text, radius=radius), as_json)


@main.command("lsp", short_help="Serve the language server over stdio for editors.",
              epilog=_examples("rbcnc lsp   # runs until Ctrl-C, or until the editor closes it", "rbcnc lsp --help"))
def lsp_command():
    """A language server (LSP over stdio) for .rbp: the checker's diagnostics as you type, hover,
    go to definition, symbols, completion, formatting and quick fixes. docs/editors.md says how to
    use it from VS Code, Neovim and Helix."""
    from rbcnc import lsp

    lsp.main()


@main.command("serve", short_help="Serve the operator console in a web browser.",
              epilog=_examples("rbcnc serve --programs programs   # runs until Ctrl-C",
                               "rbcnc serve --host 0.0.0.0 --port 8081 --programs programs --link modbus://127.0.0.1:5020"
                               "   # runs until Ctrl-C; prints the URL with its token"))
@click.option("--host", default="127.0.0.1", show_default=True,
              help="Address to listen on; any other than loopback needs the token (given, or generated and printed).")
@click.option("--port", type=click.IntRange(1, 65535), default=8080, show_default=True, help="TCP port.")
@click.option("--programs", "programs_dir", type=click.Path(file_okay=False, exists=True), default=".",
              show_default=True, help="The folder of part programs the console shows, runs and takes uploads into.")
@click.option("--curves", "curves_dir", type=click.Path(file_okay=False), default=None,
              help="The curve store (default: RBCNC_CURVES, else curves/ in the programs folder).")
@click.option("--sim", "use_sim", is_flag=True, help="Run on the simulated machine (the default).")
@click.option("--link", "link_url", default=None, metavar="modbus://HOST:PORT[/UNIT]",
              help="Also run on the drives at this address.")
@click.option("--token", default=None, help="The access token (default: a new one, printed with the URL).")
@click.option("--physics", type=click.Choice(["plant", "prior"]), default="plant", show_default=True,
              help="How the simulated machine forms the part (as in rbcnc run).")
@click.option("--speedup", type=click.FloatRange(min=0.1, max=10_000), default=1.0, show_default=True,
              help="The simulated machine's time: 1 is real time, 10 ten times faster.")
def serve_command(host, port, programs_dir, curves_dir, use_sim, link_url, token, physics, speedup):
    """Serve the operator console: the program folder with each program's check, a program's source with its
    diagnostics, verify plots, Run with live progress, Continue at an M0, Stop, measured radii recorded into the
    curve, stopped parts resumed from their journals, and the history of parts. docs/console.md says more."""
    if use_sim and link_url:
        raise click.UsageError("--sim and --link: choose one (with --link the console runs on the drives)")
    if link_url:
        from rbcnc.machine.link.client import parse_url

        try:
            parse_url(link_url)
        except ValueError as exc:
            raise click.BadParameter(str(exc), param_hint="--link") from None
    if token is not None and len(token) < 16:
        raise click.BadParameter("a token is at least 16 characters (leave it out for a generated one)",
                                 param_hint="--token")
    from rbcnc.console.server import serve, settings_for

    settings = settings_for(host, port, programs_dir, curves_dir, link_url, token, physics, speedup)
    try:
        serve(settings, host, lambda text: click.echo(text, err=True))
    except OSError as exc:
        _fail(f"cannot serve on {host}:{port}: {exc.strerror or exc}")
    except KeyboardInterrupt:  # Ctrl-C: the run was stopped and the server closed; not click's "Aborted!"
        click.echo("the console stopped (Ctrl-C)", err=True)
        sys.exit(130)


@main.command("fmt", short_help="Format programs in the one canonical layout.",
              epilog=_examples("rbcnc fmt --check programs/*.rbp", "rbcnc fmt --diff programs/z-frame.rbp",
                               "rbcnc fmt programs/z-frame.rbp"))
@click.argument("files", nargs=-1, required=True, type=_file)
@click.option("--check", "check_only", is_flag=True, help="Change nothing; exit 1 and list the files that would change.")
@click.option("--diff", "show_diff", is_flag=True, help="Change nothing; print what would change as a unified diff.")
def fmt_command(files, check_only, show_diff):
    """Rewrite programs in rbcnc's canonical layout (upper-case codes, words in execution order,
    O-word bodies indented, trailing comments aligned); the canon they compile to never changes."""
    import difflib

    from rbcnc import fmt
    from rbcnc.atomicfile import write_atomic

    changed = []
    for path in files:
        try:
            with open(path, "rb") as handle:
                data = handle.read()
        except OSError as exc:
            _fail(f"cannot read {path}: {exc.strerror or exc}")
        formatted = fmt.format_file(data)
        if formatted is None:
            click.echo(f"{path}: not UTF-8 text, left alone", err=True)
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
        sys.exit(EXIT_ERRORS if changed else EXIT_OK)
    click.echo(f"{len(changed)} file(s) reformatted, {len(files) - len(changed)} left as they were", err=True)


def _listing(fetch, name, as_json):
    """A listing's rows (one row with NAME); printed as JSON (and None returned) with --json."""
    from rbcnc import listings

    try:
        found = fetch(name)
    except listings.UnknownName as exc:
        _fail(str(exc))
    if as_json:
        _print_json(found if name is None else found[0])
        return None
    return found


@main.command(short_help="List the material library, or show one material.",
              epilog=_examples("rbcnc materials", "rbcnc materials S355", "rbcnc materials --json"))
@click.argument("name", required=False, shell_complete=_complete_materials)
@click.option("--json", "as_json", is_flag=True, help="Machine-readable result on stdout.")
def materials(name, as_json):
    """The materials rbcnc knows: Young's modulus, yield, hardening and where each value comes from;
    with NAME, one material in detail (with the simulator's own plant data)."""
    from rich.table import Table

    from rbcnc import listings

    found = _listing(listings.materials, name, as_json)
    if found is None:
        return
    console = _console()
    if name is not None:
        m = found[0]
        console.print(f"[bold]{_escape(m['name'])}[/bold]", soft_wrap=True)
        for label, value in (("Young's modulus", f"{m['modulus_gpa']:g} GPa"), ("yield (0.2 %)", f"{m['yield_mpa']:g} MPa"),
                             ("hardening modulus", f"{m['hardening_mpa']:g} MPa (bilinear, the compiler's prior)"),
                             ("Poisson's ratio", f"{m['poisson']:g}"),
                             ("plant (simulator)", f"Swift n {m['plant']['swift_n']:g}, e0 {m['plant']['swift_e0']:g}, "
                                                   f"yield scatter {m['plant']['scatter_pct']:g} %"),
                             ("source", m["source"])):
            console.print(f"  {label:<18} {_escape(value)}", soft_wrap=True)
        console.print(f'  in a program:      MATERIAL "{m["name"]}"   (or with this batch\'s certificate: '
                      f'MATERIAL "{m["name"]}" YIELD=…)', soft_wrap=True)
        return
    table = Table(title="the material library (MATERIAL \"name\" [YIELD=] [MODULUS=] [HARDENING=])", title_justify="left")
    for column in ("name", "E (GPa)", "yield (MPa)", "hardening (MPa)", "source"):
        table.add_column(column, justify="left" if column in ("name", "source") else "right")
    for m in found:
        table.add_row(m["name"], f"{m['modulus_gpa']:g}", f"{m['yield_mpa']:g}", f"{m['hardening_mpa']:g}", _escape(m["source"]))
    console.print(table)


@main.command(short_help="List the section kinds and their dimensions.",
              epilog=_examples("rbcnc sections", "rbcnc sections --json"))
@click.option("--json", "as_json", is_flag=True, help="Machine-readable result on stdout.")
def sections(as_json):
    """The section kinds, the dimensions each takes (mm; H is the depth in the bending plane)
    and an example SECTION line."""
    from rich.table import Table

    from rbcnc import listings

    found = listings.sections()
    if as_json:
        _print_json(found)
        return
    table = Table(title="section kinds", title_justify="left")
    for column in ("kind", "dimensions", "example"):
        table.add_column(column)
    for row in found:
        table.add_row(row["kind"], ", ".join(f"{d} {what}" for d, what in row["dimensions"].items()), row["example"])
    _console().print(table)


@main.command(short_help="List the installed machine profiles, or show one.",
              epilog=_examples("rbcnc machines", "rbcnc machines jing2023", "rbcnc machines jing2023 --json"))
@click.argument("name", required=False, shell_complete=_complete_machines)
@click.option("--json", "as_json", is_flag=True, help="Machine-readable result on stdout.")
def machines(name, as_json):
    """The built-in machine profiles; with NAME, its rolls, travel and rates, limits, clamp and
    link register map (every field: rbcnc help profile)."""
    from rbcnc import listings

    found = _listing(listings.machines, name, as_json)
    if found is None:
        return
    console = _console()
    if name is None:
        for m in found:
            console.print(f"[bold]{_escape(m['name'])}[/bold]  {_escape(m['description'])}", soft_wrap=True)
        console.print('in a program: MACHINE "name", or MACHINE "path/to/machine.yaml"', soft_wrap=True)
        return
    m = found[0]
    console.print(f"[bold]{_escape(m['name'])}[/bold]  {_escape(m['description'])}\n  from {_escape(m['source'])}",
                  soft_wrap=True)
    for group in ("rolls", "limits", "clamp"):
        console.print(f"  {group}: " + ", ".join(f"{k} {v:g}" for k, v in m[group].items()), soft_wrap=True)
    for axis, lim in m["axes"].items():
        console.print(f"  axis {axis:<2}  {lim['min']:g} … {lim['max']:g}, rate {lim['rate']:g}/s, "
                      f"accel {lim['accel']:g}/s²", soft_wrap=True)
    link = m["link"]
    console.print(f"  link: unit {link['unit']}, {'high' if link['high_word_first'] else 'low'} word first, bases "
                  + " ".join(f"{a}={b}" for a, b in link["bases"].items()), soft_wrap=True)


@main.command("help", short_help="Show a reference: the language, codes, diagnostics, profile.",
              epilog=_examples("rbcnc help", "rbcnc help codes", "rbcnc help diagnostics"))
@click.argument("topic", required=False, type=click.Choice(["language", "codes", "diagnostics", "profile"]))
def help_command(topic):
    """A reference from rbcnc's own tables (the same ones the checker uses); the full texts
    are docs/language.md, docs/diagnostics.md and docs/machine-profile.md."""
    from rbcnc import listings

    click.echo(listings.TOPICS[topic or "language"]())


def entry() -> None:
    """Console-script entry: a bug becomes an 'internal error' line, exit 3."""
    try:
        main(standalone_mode=True, prog_name="rbcnc", complete_var="_RBCNC_COMPLETE")
    except SystemExit:
        raise
    except KeyboardInterrupt:
        click.echo("interrupted", err=True)
        sys.exit(130)
    except Exception as exc:  # pragma: no cover - the last line of defence
        click.echo(f"rbcnc: internal error: {type(exc).__name__}: {exc} (this is a bug; please report it)", err=True)
        sys.exit(EXIT_INTERNAL)


if __name__ == "__main__":
    entry()
