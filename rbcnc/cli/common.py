"""What every command module shares: exit codes, file and curve arguments, the run options, the terminal,
failing with a message (never a traceback), progress over a program's operations, and the operator's prompt.
"""

from __future__ import annotations

import contextlib
import os
import sys

import click

EXIT_OK, EXIT_ERRORS, EXIT_USAGE, EXIT_INTERNAL = 0, 1, 2, 3  # ok; errors (or warnings under --strict); usage; internal


FILE = click.Path(exists=True, dir_okay=False, readable=True)


class CurveRef(click.ParamType):
    """A curve file that exists, or a curve in the database store (postgresql://USER@HOST:PORT/DB#NAME)."""

    name = "CURVE"

    def convert(self, value, param, ctx):
        from rbcnc.store.curves import is_database

        if is_database(value):
            return value
        return FILE.convert(value, param, ctx)


CURVE_REF = CurveRef()


def options_for(block_delete: bool, max_iterations: int, curves: str | None, max_work: int, allow_paths):
    from rbcnc.interp.interpreter import Options

    return Options(block_delete=block_delete, max_iterations=max_iterations, curves_dir=curves,
                   max_work=max_work, allow_paths=tuple(allow_paths))


def terminal(stderr: bool = False):
    """rich's console; piped to a file or another program, tables are not wrapped to 80 columns."""
    from rich.console import Console

    stream = sys.stderr if stderr else sys.stdout
    wide = None if stream.isatty() else 200
    return Console(stderr=stderr, highlight=False, width=wide)


def exit_code(results, strict: bool) -> int:
    if any(r.internal_error for r in results):
        return EXIT_INTERNAL
    if any(r.errors for r in results) or (strict and any(r.warnings for r in results)):
        return EXIT_ERRORS
    return EXIT_OK


RUN_OPTIONS = [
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


def complete_materials(ctx, param, incomplete: str):
    from rbcnc.jobs.listings import material_names

    return [name for name in material_names() if name.upper().startswith(incomplete.upper())]


def complete_sections(ctx, param, incomplete: str):
    from rbcnc.jobs.listings import SECTION_EXAMPLES

    return [example[len("SECTION "):] for kind, example in SECTION_EXAMPLES.items()
            if kind.startswith(incomplete.upper())]


def complete_machines(ctx, param, incomplete: str):
    from rbcnc.jobs.listings import machine_names

    return [name for name in machine_names() if name.startswith(incomplete.lower())]


def examples(*lines: str) -> str:
    """A command's help ends with examples (verbatim: click's \\b); the tests run every one."""
    return "\b\nExamples:\n" + "\n".join(f"  $ {line}" for line in lines)


def run_options(func):
    for option in reversed(RUN_OPTIONS):
        func = option(func)
    return func


def compile_failed(compiled) -> bool:
    """Print a compile's diagnostics (stderr); True when it has errors (nothing runs)."""
    from rbcnc.report import checks as report

    if compiled.diagnostics:
        report.render_text([compiled], terminal(stderr=True))
    return bool(compiled.errors)


def ask_radius(line: int, aim: float) -> float | None:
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


@contextlib.contextmanager
def block_progress(compiled, first: str, done: int = 0):
    """A rich progress bar over the program's operations that names each one's block and source line;
    yields ``update(index, op, note="")``."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    lines = source_lines(compiled.path)
    with Progress(
        TextColumn("[bold]{task.fields[block]}"), BarColumn(), TextColumn("{task.completed}/{task.total} ops"),
        TextColumn("{task.fields[note]}"), TimeElapsedColumn(), console=terminal(stderr=True), transient=False,
    ) as bar:
        task = bar.add_task("run", total=len(compiled.ops), completed=done, block=first, note="")

        def update(index, op, note: str = "") -> None:
            text = source_text(lines, op.line)
            bar.update(task, completed=index + 1, block=f"line {op.line}: {text[:40]}", note=note)

        update.console = bar.console  # type: ignore[attr-defined]  # what is said while it runs goes above the bar
        yield update


def source_text(lines: list[str], line: int) -> str:
    return lines[line - 1].strip() if 0 < line <= len(lines) else ""


def source_lines(path) -> list[str]:
    from rbcnc.interp.compile import read_program

    try:
        return read_program(path).decode("utf-8", errors="replace").splitlines()
    except OSError:
        return []


def fail(message: str, code: int = EXIT_ERRORS, at_once: bool = False):
    """Say what went wrong and exit with ``code``.  ``at_once``: without Python's shutdown, for a process
    one of whose threads still waits on the terminal (that thread holds stdin's lock, and the shutdown
    would abort on it: "Fatal Python error", exit 134)."""
    terminal(stderr=True).print(f"[bold red]error:[/bold red] {escape(message)}", soft_wrap=True)
    if at_once:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(code)
    sys.exit(code)


def why_not_written(exc: Exception, path: str) -> str:
    """What went wrong writing ``path``, without the temporary file's name."""
    if isinstance(exc, OSError):
        return f"cannot write {path}: {exc.strerror or exc}"
    return str(exc)


def escape(text: str) -> str:
    """``text`` shown as it is, not read as rich's markup (a path or a message may hold [brackets])."""
    from rich.markup import escape as markup

    return markup(text)


def forming_errors(func):
    """Input the forming model cannot use is a message and exit 1, never a traceback."""
    import functools

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        from rbcnc.forming.materials import FormingError
        from rbcnc.machine.profile import ProfileError
        from rbcnc.report.figures import PlotError

        try:
            return func(*args, **kwargs)
        except (FormingError, ProfileError, PlotError) as exc:
            fail(str(exc))
        except BrokenPipeError:
            raise  # the reader went away (… | head): click ends quietly, exit 1
        except OSError as exc:
            fail(f"{exc.filename or ''}: {exc.strerror or exc}".strip(": "))

    return wrapper


def print_json(data) -> None:
    import json

    click.echo(json.dumps(data, indent=2))
