"""The ``rbcnc`` command line: thin, one function per command.

Exit codes: 0 ok; 1 the program has errors (or warnings under --strict);
2 usage error (bad option, missing file); 3 internal error.
"""

from __future__ import annotations

import sys

import click

EXIT_OK, EXIT_ERRORS, EXIT_USAGE, EXIT_INTERNAL = 0, 1, 2, 3

_file = click.Path(exists=True, dir_okay=False, readable=True)


def _options(block_delete: bool, max_iterations: int):
    from rbcnc.interp.interpreter import Options

    return Options(block_delete=block_delete, max_iterations=max_iterations)


def _console(stderr: bool = False):
    from rich.console import Console

    return Console(stderr=stderr, highlight=False)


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
]


def run_options(func):
    for option in reversed(_run_options):
        func = option(func)
    return func


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="rbcnc")
def main() -> None:
    """rbcnc: part programs for four-roll CNC profile bending machines."""


@main.command()
@click.argument("files", nargs=-1, required=True, type=_file)
@click.option(
    "--format", "fmt", type=click.Choice(["text", "json", "junit", "github"]), default="text", show_default=True
)
@click.option("--strict", is_flag=True, help="Fail on warnings too.")
@run_options
def check(files, fmt, strict, block_delete, max_iterations):
    """Check part programs: the same run as compiling, stopped before motion."""
    from rbcnc import report
    from rbcnc.interp.compile import compile_file

    options = _options(block_delete, max_iterations)
    results = [compile_file(path, options) for path in files]
    if fmt == "text":
        report.render_text(results, _console())
    elif fmt == "json":
        click.echo(report.render_json(results))
    elif fmt == "junit":
        click.echo(report.render_junit(results, strict))
    else:
        text = report.render_github(results)
        if text:
            click.echo(text)
    sys.exit(_exit_code(results, strict))


@main.command("compile")
@click.argument("file", type=_file)
@click.option("--format", "fmt", type=click.Choice(["text", "json"]), default="text", show_default=True)
@run_options
def compile_command(file, fmt, block_delete, max_iterations):
    """Compile a program to the canon: one operation per line (text) or JSON."""
    import json

    from rbcnc import report
    from rbcnc.canon import trace
    from rbcnc.interp.compile import compile_file

    result = compile_file(file, _options(block_delete, max_iterations))
    if result.diagnostics:
        report.render_text([result], _console(stderr=True))
    if result.errors:
        sys.exit(_exit_code([result], False))
    if fmt == "json":
        click.echo(json.dumps({"moves": [op.to_json() for op in result.ops]}, indent=2))
    else:
        click.echo(trace(result.ops), nl=False)


def entry() -> None:
    """Console-script entry: a bug becomes an 'internal error' line, exit 3."""
    try:
        main(standalone_mode=True)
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
