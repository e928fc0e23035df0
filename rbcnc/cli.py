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


def _fail(message: str, code: int = EXIT_ERRORS):
    _console(stderr=True).print(f"[bold red]error:[/bold red] {_escape(message)}", soft_wrap=True)
    sys.exit(code)


def _escape(text: str) -> str:
    from rich.markup import escape

    return escape(text)


def _forming_errors(func):
    """Input the forming model cannot use is a message and exit 1, never a traceback."""
    import functools

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        from rbcnc.forming.materials import FormingError
        from rbcnc.machine.profile import ProfileError

        try:
            return func(*args, **kwargs)
        except (FormingError, ProfileError) as exc:
            _fail(str(exc))
        except OSError as exc:
            _fail(f"{exc.filename or ''}: {exc.strerror or exc}".strip(": "))

    return wrapper


def _print_json(data) -> None:
    import json

    click.echo(json.dumps(data, indent=2))


@main.group()
def curve() -> None:
    """R–d curves: trials, fits and predictions (the adaptive loop)."""


@curve.command("new")
@click.argument("out", type=click.Path(dir_okay=False))
@click.option("--machine", default="jing2023", show_default=True, help="Machine profile name or YAML path.")
@click.option("--material", "material_name", required=True, help='Library material, e.g. "6063-T5".')
@click.option("--section", "section_text", required=True, help='Section, e.g. "Z H=40 B=20 T=2".')
@click.option("--model", type=click.Choice(["default", "powerlaw"]), default="default", show_default=True)
@_forming_errors
def curve_new(out, machine, material_name, section_text, model):
    """Start an empty curve file for one machine, material and section."""
    from rbcnc import curve_tools

    made = curve_tools.new_curve(out, machine, material_name, section_text, model)
    click.echo(f"created {out}: {made.machine}, {made.material}, {section_text} ({model} model)")


@curve.command("record")
@click.argument("path", type=_file)
@click.option("--feed", type=float, required=True, help="Side-roll feed d of the bend, mm.")
@click.option("--radius", type=float, required=True, help="Measured finished radius R, mm.")
@click.option("--program", default=None, help="Program that made the bend.")
@click.option("--note", default=None)
@_forming_errors
def curve_record(path, feed, radius, program, note):
    """Record a measured bend and refit at once."""
    from rbcnc import curve_tools

    model = curve_tools.record(path, feed, radius, program, note)
    _render_fit(curve_tools.fit_summary(model), path)


def _render_fit(fit: dict, path: str) -> None:
    text = f"{path}: {fit['n']} trial(s), {fit['model']} model, regime {fit['regime']}"
    if "a" in fit:
        text += f"; power law d = {fit['a']:.6g}·R^{fit['b']:.6g}, R² = {fit['r2']:.5f}"
    click.echo(text)


@curve.command("predict")
@click.argument("path", type=_file)
@click.option("--radius", type=float, default=None, help="Target finished radius, mm: gives the feed.")
@click.option("--feed", type=float, default=None, help="Side-roll feed, mm: gives the radius.")
@click.option("--json", "as_json", is_flag=True)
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
    else:
        click.echo(f"d = {feed:g} mm -> R{found['radius']:.1f}  [{found['regime']}: {found['explanation']}]")


@curve.command("show")
@click.argument("path", type=_file)
@click.option("--json", "as_json", is_flag=True)
@_forming_errors
def curve_show(path, as_json):
    """The curve's fit and its trials with residuals."""
    from rbcnc import curve_tools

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
            str(index), f"{row['d']:.3f}", f"{row['R']:.1f}", "—" if residual is None else f"{residual:+.3f} %",
            row.get("at") or "", row.get("program") or "", row.get("note") or "",
        )
    console = _console()
    console.print(table)
    _render_fit(shown["fit"], path)


@curve.command("plot")
@click.argument("path", type=_file)
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False), help="FILE.png or FILE.svg")
@_forming_errors
def curve_plot(path, output):
    """Plot the R–d curve with its trials and fit, and the residuals."""
    from rbcnc import curve_tools

    click.echo(f"wrote {curve_tools.plot(path, output)}")


@main.group()
def forming() -> None:
    """The physical calculator: geometry and springback, without a curve."""


def _physical_options(func):
    for option in reversed(
        [
            click.option("--machine", default="jing2023", show_default=True),
            click.option("--material", "material_name", required=True),
            click.option("--section", "section_text", required=True),
            click.option("--json", "as_json", is_flag=True),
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


@forming.command("radius")
@click.option("--feed", type=float, required=True)
@_physical_options
@_forming_errors
def forming_radius(feed, machine, material_name, section_text, as_json):
    """Loaded and finished radius for a side-roll feed."""
    from rbcnc import curve_tools

    _render_physical(curve_tools.physical(machine, material_name, section_text, feed=feed), as_json)


@forming.command("feed")
@click.option("--radius", type=float, required=True)
@_physical_options
@_forming_errors
def forming_feed(radius, machine, material_name, section_text, as_json):
    """Side-roll feed for a finished radius."""
    from rbcnc import curve_tools

    _render_physical(curve_tools.physical(machine, material_name, section_text, radius=radius), as_json)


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
