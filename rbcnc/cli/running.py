"""rbcnc run and rbcnc record: a program on the simulated machine (or, with --link, the drives: drives.py),
its outcome at the terminal, and a radius measured on the part recorded into the curve.
"""

from __future__ import annotations

import sys

import click

from .common import (
    EXIT_ERRORS,
    EXIT_OK,
    FILE,
    ask_radius,
    block_progress,
    compile_failed,
    escape,
    examples,
    fail,
    options_for,
    print_json,
    run_options,
    terminal,
)
from .drives import run_on_link


def _progress_run(compiled, scatter, seed, physics, quiet, batch=1.0, feedback=True, measure="gauge"):
    """Run on the simulated machine, with a progress bar (block and source line) unless quiet."""
    from rbcnc.jobs import runs

    ask = ask_radius if measure == "ask" else None
    if quiet or compiled.errors or ask is not None:  # a prompt and a live bar do not share a terminal
        return runs.execute(compiled, scatter, seed, physics=physics, batch=batch, feedback=feedback,
                            measure=measure, ask=ask)
    with block_progress(compiled, "starting") as update:
        return runs.execute(compiled, scatter, seed, lambda index, op, clock: update(index, op, f"machine {clock:6.1f} s"),
                            physics, batch=batch, feedback=feedback, measure=measure)


def _render_loop(console, applied) -> None:
    """What the force loop did: each correction, and each reason a feed stayed as planned once, with its lines."""
    kept: dict[str, list[str]] = {}
    for a in applied:
        if a.correction.corrected:
            console.print(f"[cyan]force loop[/cyan] line {a.line} {a.axis}: {escape(a.correction.reason)}",
                          soft_wrap=True)
        else:
            kept.setdefault(a.correction.reason, []).append(str(a.line))
    for reason, lines in kept.items():
        where = "line" if len(set(lines)) == 1 else "lines"
        console.print(f"[yellow]force loop[/yellow] {where} {', '.join(dict.fromkeys(lines))}: {escape(reason)}",
                      soft_wrap=True)


def render_outcome(outcome, verify: bool = False, learned: bool = False) -> None:
    from rich.table import Table

    from rbcnc.text.numbers import shop, signed_pct

    console = terminal()
    sim = outcome.sim
    if sim is None:
        return
    if sim.problem is not None:
        console.print(
            f"[bold red]machine stopped[/bold red] at line {sim.failed_op.line} ({sim.failed_op.kind}): "
            f"{escape(sim.problem.code)} {escape(sim.problem.message)}", soft_wrap=True)
    for line, text, kind in sim.messages:  # in the order they ran: messages, and DEBUG and PRINT with their values
        label = "message" if kind == "MSG" else kind
        console.print(f"[cyan]{label}[/cyan] (line {line}): {escape(text)}", soft_wrap=True)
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
    faces = {"INNER": "inner", "OUTER": "outer"}
    for seg in outcome.segments:
        target = "straight" if seg.target_radius == 0 else shown(seg.target_radius)
        formed = "straight" if seg.radius is None else shop(seg.radius * scale, digits + 1)
        chord, rise = shown(seg.chord), shown(seg.rise)
        if seg.face_target is not None and seg.face_radius is not None:  # said on the face the program gave
            face = faces.get(seg.face, "")
            target = f"{shown(seg.face_target)} {face}"
            formed = f"{shop(seg.face_radius * scale, digits + 1)} {face}"
        if seg.face_chord is not None and seg.face_rise is not None:
            chord, rise = shown(seg.face_chord), shown(seg.face_rise)
        if seg.target_chord is not None and seg.target_rise is not None:  # given by chord and rise: judged by them
            chord = f"{chord} of {shown(seg.target_chord)} ({signed_pct(seg.chord_error_pct or 0.0)})"
            rise = f"{rise} of {shown(seg.target_rise)} ({signed_pct(seg.rise_error_pct or 0.0)})"
        error = "—" if seg.error_pct is None else signed_pct(seg.error_pct)
        verdict = "[green]yes[/green]" if seg.ok else "[red]NO[/red]"
        table.add_row(str(seg.line), seg.kind, target, formed, error, verdict, shop(seg.sweep_deg, 2), chord, rise)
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
        if part["ring_gap"] is not None:  # its ends apart (a gap) or past each other (an overlap: cut it)
            gap = part["ring_gap"]
            text += (f", ring gap {shown(gap)} {unit}" if gap >= 0 else
                     f", ring overlap {shown(-gap)} {unit} (its ends run past each other: cut that off to close it)")
        console.print(text, soft_wrap=True)
        if part["ring_gap"] is not None and edges:  # a ring: what its flats are, and the stock they need
            console.print(f"ring flats     the straight edges, leading {shown(edges[0])} and trailing "
                          f"{shown(edges[1])} {unit}, are not part of the circle: cut them off to close the ring, "
                          "and give the stock their length on top of the circle's (STOCK LENGTH = 2πR + the flats)",
                          soft_wrap=True)
    if outcome.yield_factor != 1.0:
        console.print(f"piece yield     {outcome.yield_factor * 100:.2f} % of nominal (scatter)", soft_wrap=True)
    unasked = [st for st in outcome.stretches if st["kind"] == "straight" and not st["asked"]]
    first_part = not outcome.ok and outcome.segments and any(d.code == "W502" for d in outcome.compiled.diagnostics)
    if verify:
        verdict = "[bold green]OK[/bold green]: every segment within" if outcome.ok else \
            "[bold yellow]NOT YET MEASURED[/bold yellow]: the machine has no curve yet, and not every segment is within" \
            if first_part else "[bold red]FAIL[/bold red]: not every segment within"
        console.print(f"{verdict} ±{outcome.tolerance:g} % (TOLERANCE)"
                      + (f"; {'but' if outcome.ok else 'and'} {len(unasked)} straight{'s' if len(unasked) > 1 else ''} "
                         "no block asks for (see check's W507)" if unasked else ""), soft_wrap=True)
    if first_part:
        import shlex

        worst = max((abs(s.error_pct) for s in outcome.segments if s.error_pct is not None), default=0.0)
        learn = "" if learned else ", or run --learn on the simulator"
        console.print("[yellow]why[/yellow]: this program's feeds come from the physical prior (no curve yet, W502), "
                      f"which is a few per cent off on a real machine (here up to {worst:.1f} %): the part is not "
                      "wrong, the machine is not yet measured. The one step that fixes it: measure the part and "
                      f"record it (rbcnc record {escape(shlex.quote(outcome.compiled.path))} --radius R --line N){learn};"
                      " the next part is bent from what was measured (verify still exits 1, as CI expects of a part "
                      "not within TOLERANCE)", soft_wrap=True)


SIM_OPTIONS = [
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
    for option in reversed(SIM_OPTIONS):
        func = option(func)
    return func


@click.command(short_help='Run a program on the simulated machine or the drives.', epilog=examples('rbcnc run programs/z-frame.rbp', 'rbcnc run --learn --scatter 1 --seed 7 programs/z-frame.rbp', 'rbcnc run programs/z-frame.rbp --link modbus://127.0.0.1:5020'))
@click.argument("file", type=FILE)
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
    from rbcnc.interp.compile import compile_file
    from rbcnc.jobs import runs

    options = options_for(block_delete, max_iterations, curves, max_work, allow_paths)
    if measure == "ask" and (as_json or not sys.stdin.isatty()):
        raise click.UsageError("--measure ask asks the operator at a terminal: not with --json or without one")
    if link_url is not None:
        run_on_link(file, link_url, journal_path, options, as_json, resume, from_block, reset_faults, verbose,
                     measure, feedback)
        return
    if resume or from_block is not None or reset_faults or journal_path:
        raise click.UsageError("--resume, --from-block, --reset-faults and --journal go with --link")
    compiled = compile_file(file, options)
    if compile_failed(compiled):
        sys.exit(EXIT_ERRORS)
    outcome = _progress_run(compiled, scatter, seed, physics, as_json, batch, feedback, measure)
    recorded = None
    from rbcnc.forming.materials import FormingError

    try:
        _, recorded = runs.keep_record(outcome, options, learn)
    except (OSError, FormingError, runs.RecordError) as exc:
        fail(f"the run is done but its record could not be written: {exc}")
    if as_json:
        data = outcome.to_json()
        if learn:
            data["learned"] = None if recorded is None else recorded.to_json()
        print_json(data)
    else:
        render_outcome(outcome, learned=learn)
        if recorded is not None:
            verb = "created and recorded into" if recorded.created else "recorded into"
            for line, feed, radius in recorded.trials:
                click.echo(f"learned: line {line}: d {feed:.3f} mm -> R {radius:.2f} mm, {verb} {recorded.curve_path}")
            if recorded.created:
                click.echo(_new_curve_note(recorded.curve_path))
        elif learn:
            click.echo("learned nothing: the program rolls no radius")
    sys.exit(EXIT_OK if outcome.sim is not None and outcome.sim.problem is None else EXIT_ERRORS)


@click.command(short_help='Record a radius measured on a bent part.', epilog=examples('rbcnc run programs/three-radius-frame.rbp', 'rbcnc record programs/three-radius-frame.rbp --line 14 --radius 1512.5 --note "tape, J.S."'))
@click.argument("file", type=FILE)
@click.option("--radius", type=float, required=True,
              help="The radius measured on the part, mm: on the face the program's RADIUS names (the centre line "
                   "by default).")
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
    from rbcnc.forming.materials import FormingError
    from rbcnc.jobs import runs

    try:
        done = runs.record_measurement(file, radius, line_no, options_for(block_delete, max_iterations, curves, max_work,
                                                                       allow_paths), note, run_file, replace)
    except (runs.RecordError, FormingError) as exc:
        fail(str(exc))
    except OSError as exc:
        fail(f"cannot record: {exc.filename or ''} {exc.strerror or exc}")
    for line, feed, measured in done.trials:
        verb = "created and recorded into" if done.created else "recorded into"
        if line in done.replaced:
            verb = f"replacing the earlier R {done.replaced[line]:.2f} mm in"
        face = done.on_faces.get(line)
        said = "" if face is None else f" at the centre line (R {face[1]:g} measured on the {face[0]} face)"
        click.echo(f"line {line}: d {feed:.3f} mm -> R {measured:.2f} mm{said}, {verb} {done.curve_path}")
    if done.created:
        click.echo(_new_curve_note(done.curve_path))


def _new_curve_note(path: str) -> str:
    """Where a curve rbcnc just created lives, and how to choose another place."""
    return (f"note: a new curve was started at {path}, in the curve store beside the program (curves/); "
            "to keep curves elsewhere, pass --curves DIR (or a postgresql:// store) or set RBCNC_CURVES, and "
            "move this file there")
