"""The drives: a run over the drive link with its journal and stop report, home, journal show, drive-sim.
"""

from __future__ import annotations

import os
import sys

import click

from rbcnc.machine import DEFAULT_MACHINE

from .common import (
    EXIT_INTERNAL,
    FILE,
    ask_radius,
    block_progress,
    compile_failed,
    complete_machines,
    escape,
    examples,
    fail,
    print_json,
    source_lines,
    terminal,
)


def run_on_link(file, url, journal_path, options, as_json, resume=None, from_block=None, reset_faults=False,
                 verbose=False, measure="gauge", feedback=True) -> None:
    from rbcnc.jobs import linked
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
            compile_failed(exc.compiled)
        fail(str(exc))
    compile_failed(prepared.compiled)  # the check's warnings (W502: feeds from the prior) before the drives move
    _drive(prepared.compiled, prepared.plan, endpoint, url, file, prepared.journal_path, as_json, verbose, measure,
           feedback, options)


def _drive(compiled, plan, endpoint, url, program, journal_path, as_json, verbose, measure="gauge",
           feedback=True, options=None) -> None:
    """Run on the drives and report; every stop is reported after the link has stopped the machine."""
    import time

    from rbcnc.jobs import linked
    from rbcnc.machine.link.client import DriveLink, LinkError

    console = terminal(stderr=True)
    lines = source_lines(program) if program else []
    speaker = [console]  # the progress bar's console while it runs: a message goes above the bar, not into it
    link = DriveLink(compiled.setup.machine, endpoint, interactive=sys.stdin.isatty() and not as_json,
                     confirm=lambda: click.confirm("continue?", default=True),
                     say=lambda text: speaker[0].print(escape(text), soft_wrap=True),
                     controller=compiled.curve.controller() if compiled.curve is not None and feedback else None,
                     measure=measure, ask=ask_radius if measure == "ask" else None)
    record = None
    if program:  # what is bent, for `rbcnc record` (a homing run bends nothing): the program as it was checked
        from rbcnc.jobs import run_records

        record = run_records.build(compiled, url, None, journal_path)
    started = time.monotonic()
    try:
        if as_json:
            link.run(compiled.ops, plan)
        else:
            with block_progress(compiled, "checking the drives", plan.first) as update:
                speaker[0] = getattr(update, "console", console)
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
        _report_stop(exc, lines, written, as_json, verbose, linked.stop_advice(exc, program, url, written),
                     link.operator_waiting)
    elapsed = time.monotonic() - started
    record_path = None
    if record is not None:
        try:
            record = run_records.with_loop(record, compiled, link.applied, link.loop.measured if link.loop else [])
            record_path = run_records.append(program, record)
        except OSError as exc:
            console.print(f"the part is done, but its run record could not be written: {escape(str(exc))}",
                          soft_wrap=True)
    passes = None
    if record_path is not None and record is not None and record.get("measured"):
        from rbcnc.forming.materials import FormingError
        from rbcnc.jobs import runs

        try:
            passes = runs.record_passes(record, options)
        except (OSError, FormingError, runs.RecordError) as exc:
            console.print(f"the radii measured after passes could not be recorded into the curve: {escape(str(exc))}",
                          soft_wrap=True)
        if passes is not None and not as_json:
            for line, feed, radius in passes.trials:
                console.print(f"recorded: line {line}, a measured pass: d {feed:.3f} mm -> R {radius:.2f} mm into "
                              f"{escape(passes.curve_path)}", soft_wrap=True)
    speaker[0] = console
    nxt = next_step(program, compiled) if record_path is not None else None
    if as_json:
        print_json({"ok": True, "moves": len(compiled.ops), "first": plan.first, "wall_s": elapsed, "journal": journal_path,
                     "run_record": record_path, "passes_recorded": None if passes is None else passes.to_json(),
                     "next_step": nxt})
    else:
        click.echo(f"done: operations {plan.first} … {len(compiled.ops) - 1} on {endpoint} in {elapsed:.1f} s"
                   + (f"; journal {journal_path}" if journal_path else ""))
        if nxt:
            click.echo(f"next: {nxt}")


def next_step(program: str, compiled) -> str | None:
    """What the operator does after a part, said with the exact command: measure each rolled segment and record
    it (the curve learns it, and the next part is bent from it), then run the next part."""
    import shlex

    lines = [s.line for s in compiled.segments if s.kind == "G72" and s.target_radius > 0]
    if not lines:
        return None
    face = {"INNER": " on its inner face", "OUTER": " on its outer face"}
    faces = {face.get(s.figure.face, "") for s in compiled.segments
             if s.kind == "G72" and s.target_radius > 0 and s.figure is not None}
    said = faces.pop() if len(faces) == 1 else ""
    quoted = shlex.quote(program)
    commands = "; ".join(f"rbcnc record {quoted} --line {line} --radius R" for line in lines[:4])
    more = f" (and lines {', '.join(str(n) for n in lines[4:])})" if len(lines) > 4 else ""
    return (f"measure the radius of each rolled segment{said} and record it: {commands}{more}; then run the "
            "next part, which is bent from what was measured")


def _report_stop(exc, lines, journal_path, as_json, verbose, advice, operator_waiting=False) -> None:
    from rbcnc.jobs import linked

    report = linked.stop_report(exc, lines, journal_path, advice, verbose)
    try:
        if as_json:
            print_json(report.data)
        fail(report.text, report.exit_code, at_once=operator_waiting)
    except OSError:  # the output is gone too (a closed pipe): the machine is stopped, the exit code says it
        if operator_waiting:
            os._exit(report.exit_code)
        sys.exit(report.exit_code)


@click.command(short_help='Bring the drives to the start state (G28).', epilog=examples('rbcnc home --link modbus://127.0.0.1:5020', 'rbcnc home --link modbus://127.0.0.1:5020 --journal home.jsonl --json'))
@click.option("--link", "link_url", required=True, metavar="modbus://HOST:PORT[/UNIT]", help="The drive rack.")
@click.option("--machine", default=DEFAULT_MACHINE, show_default=True, shell_complete=complete_machines,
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
    from rbcnc.jobs import linked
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
        fail(str(exc))
    plan = StartPlan(reset_faults=reset_faults, journal_path=journal_path, what="homing",
                     header={"rbcnc_journal": journals.FORMAT, "program": "<home>", "machine": machine})
    _drive(compiled, plan, endpoint, link_url, None, journal_path, as_json, verbose)


@click.group(short_help="Read the drive link's run journals.", epilog=examples('rbcnc run programs/z-frame.rbp --link modbus://127.0.0.1:5020 --journal z.jsonl', 'rbcnc journal show z.jsonl'))
def journal() -> None:
    """Run journals of the drive link: what was sent and what the drives reached."""


@journal.command("show", short_help='Print a run journal.', epilog=examples('rbcnc run programs/z-frame.rbp --link modbus://127.0.0.1:5020 --journal z.jsonl', 'rbcnc journal show z.jsonl', 'rbcnc journal show --json z.jsonl'))
@click.argument("path", type=FILE)
@click.option("--json", "as_json", is_flag=True, help="The events as JSON (with a note of a cut last line).")
def journal_show(path, as_json):
    """Print a journal; a cut last line (a run that died mid-write) is noted, not an error.

    \b
    Example:
      rbcnc journal show programs/z-frame.journal.jsonl
    """
    from rbcnc.machine.link import journal as journals
    from rbcnc.report import checks as report

    try:
        record = journals.read(path)
    except journals.JournalError as exc:
        fail(str(exc))
    if as_json:
        print_json({"path": path, "events": record.events, "cut_line": record.cut_line, "bad_lines": record.bad_lines,
                     "next_index": record.next_index(), "ended": record.ended(), "finished": record.finished()})
        return
    report.render_journal(record, terminal())


@click.command("drive-sim", short_help='Serve a simulated rack of CiA 402 drives.', epilog=examples('rbcnc drive-sim --port 5020 --speedup 100   # runs until Ctrl-C', 'rbcnc drive-sim --port 5020 --fault X2:3:0x7500 --log drives.log   # runs until Ctrl-C'))
@click.option("--host", default="127.0.0.1", show_default=True, help="Address to listen on (loopback by default).")
@click.option("--port", type=click.IntRange(1, 65535), default=5020, show_default=True, help="Modbus TCP port to listen on.")
@click.option("--speedup", type=click.FloatRange(min=0.001), default=1.0, show_default=True, help="Move K times faster than real time.")
@click.option("--fault", "faults", multiple=True, metavar="AXIS:N[:CODE]", help="Fault AXIS during its Nth set-point (0: at power-up).")
@click.option("--position-error", "offsets", multiple=True, metavar="AXIS:N:OFFSET", help="End AXIS's Nth set-point OFFSET off target.")
@click.option("--machine", default=DEFAULT_MACHINE, show_default=True, shell_complete=complete_machines,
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
@click.option("--ignore-quick-stop", "deaf", multiple=True, type=click.Choice(["Z", "X1", "X2", "U", "P"]),
              help="AXIS answers a quick stop and does not take it (a write rewritten on its way); its watchdog "
                   "still stops it.")
def drive_sim(host, port, speedup, faults, offsets, machine, strict_reads, positions, log_path, material, section_text,
              yield_factor, force_noise, seed, stuck, deaf):
    """A simulated rack of CiA 402 drives, a Modbus TCP server (loopback by default).  With --material and
    --section a piece is in the rolls: the drives' torque readings are the forces the simulator's plant
    needs to bend it."""
    from rbcnc.forming.materials import FormingError
    from rbcnc.machine.link import drivesim, mbap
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
                             piece, force_noise, seed, stuck, deaf)
    except mbap.DeviceFailed as exc:
        fail(f"drive-sim stopped: it could not serve a request ({exc}); the drives it simulates answer nothing "
             "now: this is a bug in rbcnc, please report it", EXIT_INTERNAL)
    except OSError as exc:
        fail(f"cannot listen on {host}:{port}: {exc.strerror or exc}")
