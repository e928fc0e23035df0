"""R–d curves (curve new, record, predict, show, plot, push, pull, history) and the database store (db upgrade).
"""

from __future__ import annotations

import click

from rbcnc.machine import DEFAULT_MACHINE

from .common import (
    CURVE_REF,
    FILE,
    complete_machines,
    complete_materials,
    complete_sections,
    escape,
    examples,
    forming_errors,
    print_json,
    terminal,
)


@click.group(short_help='Keep R–d curves: trials, fits, predictions.', epilog=examples('rbcnc curve new z40.yaml --material 6063-T5 --section "Z H=40 B=20 T=2"', 'rbcnc curve record z40.yaml --feed 19.3 --radius 1004', 'rbcnc curve predict z40.yaml --radius 1000'))
def curve() -> None:
    """R–d curves: trials, fits and predictions (the adaptive loop)."""


@curve.command("new", short_help='Start an empty curve file.', epilog=examples('rbcnc curve new z40.yaml --material 6063-T5 --section "Z H=40 B=20 T=2"', 'rbcnc curve new s355.yaml --material S355 --section "RECT H=10 B=50" --model powerlaw'))
@click.argument("out", type=click.Path(dir_okay=False))
@click.option("--machine", default=DEFAULT_MACHINE, show_default=True, shell_complete=complete_machines,
              help="Machine profile name or YAML path (rbcnc machines lists them).")
@click.option("--material", "material_name", required=True, shell_complete=complete_materials,
              help='Library material, e.g. "6063-T5" (rbcnc materials lists them).')
@click.option("--section", "section_text", required=True, shell_complete=complete_sections,
              help='Section, e.g. "Z H=40 B=20 T=2" (rbcnc sections lists the kinds).')
@click.option("--model", type=click.Choice(["physics", "local", "powerlaw", "default"]), default="physics",
              show_default=True,
              help="physics: the batch's yield and hardening and the machine's pinch, concentration and feed scale "
                   "fitted to the trials (with the local correction of its residuals on top); local: the prior's shape "
                   "corrected by the trials; powerlaw: the paper's d = a·R^b; default: the same as physics.")
@forming_errors
def curve_new(out, machine, material_name, section_text, model):
    """Start an empty curve file for one machine, material and section."""
    from rbcnc.jobs import curves as curve_tools

    made = curve_tools.new_curve(out, machine, material_name, section_text, model)
    click.echo(f"created {out}: {made.machine}, {made.material}, {section_text} ({made.model} model)")


@curve.command("record", short_help='Record a measured bend into a curve.', epilog=examples('rbcnc curve new z40.yaml --material 6063-T5 --section "Z H=40 B=20 T=2"', 'rbcnc curve record z40.yaml --feed 19.3 --radius 1004 --note "first part"'))
@click.argument("path", type=CURVE_REF)
@click.option("--feed", type=float, required=True, help="Side-roll feed d of the bend, mm.")
@click.option("--radius", type=float, required=True, help="Measured finished radius R, mm.")
@click.option("--program", default=None, help="Program that made the bend.")
@click.option("--note", default=None, help="A note kept with the trial (who measured, with what).")
@click.option("--force", is_flag=True, help="Keep this bend in the fit even if it looks far off the rest.")
@forming_errors
def curve_record(path, feed, radius, program, note, force):
    """Record a measured bend and refit at once. A bend far off the rest is kept in the file but
    left out of the fit (with a warning), unless --force."""
    from rbcnc.jobs import curves as curve_tools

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


@curve.command("predict", short_help='Give the feed for a radius, or the radius for a feed.', epilog=examples('rbcnc curve new z40.yaml --material 6063-T5 --section "Z H=40 B=20 T=2"', 'rbcnc curve predict z40.yaml --radius 1000', 'rbcnc curve predict z40.yaml --radius 150   # exits 1: out of reach, the range is named'))
@click.argument("path", type=CURVE_REF)
@click.option("--radius", type=float, default=None, help="Target finished radius, mm: gives the feed.")
@click.option("--feed", type=float, default=None, help="Side-roll feed, mm: gives the radius.")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable result on stdout.")
@forming_errors
def curve_predict(path, radius, feed, as_json):
    """Feed for a radius (--radius) or radius for a feed (--feed)."""
    from rbcnc.jobs import curves as curve_tools

    if (radius is None) == (feed is None):
        raise click.UsageError("give exactly one of --radius and --feed")
    found = curve_tools.predict(path, radius=radius, feed=feed)
    if as_json:
        print_json(found)
    elif radius is not None:
        click.echo(f"R{radius:g} -> d = {found['d']:.3f} mm  [{found['regime']}: {found['explanation']}]")
        click.echo(f"  expect R{radius:g} ± {found['spread_mm']:.1f} mm (1 σ: {found['spread']['fit_basis']}, and the "
                   f"material's {found['spread']['material_scatter_pct']:g} % yield scatter), {found['regime']}, "
                   f"{found['trials']} trial(s)")
    else:
        click.echo(f"d = {feed:g} mm -> R{found['radius']:.1f}  [{found['regime']}: {found['explanation']}]")


@curve.command("show", short_help="Show a curve's fit and trials.", epilog=examples('rbcnc curve new z40.yaml --material 6063-T5 --section "Z H=40 B=20 T=2"', 'rbcnc curve record z40.yaml --feed 19.3 --radius 1004', 'rbcnc curve show --json z40.yaml'))
@click.argument("path", type=CURVE_REF)
@click.option("--json", "as_json", is_flag=True, help="Machine-readable result on stdout.")
@forming_errors
def curve_show(path, as_json):
    """The curve's fit and its trials with residuals."""
    from rbcnc.jobs import curves as curve_tools
    from rbcnc.text.numbers import signed_pct

    shown = curve_tools.show(path)
    if as_json:
        print_json(shown)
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
            row.get("at") or "", row.get("program") or "", escape(row.get("note") or "")
            + (f" [yellow]LEFT OUT of the fit: {escape(row['left_out'])}[/yellow]" if row.get("left_out") else ""),
        )
    console = terminal()
    console.print(table)
    _render_fit(shown["fit"], path)


@curve.command("plot", short_help='Plot a curve with its trials.', epilog=examples('rbcnc curve new z40.yaml --material 6063-T5 --section "Z H=40 B=20 T=2"', 'rbcnc curve record z40.yaml --feed 19.3 --radius 1004', 'rbcnc curve plot z40.yaml -o z40.svg'))
@click.argument("path", type=CURVE_REF)
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False), help="FILE.png or FILE.svg")
@forming_errors
def curve_plot(path, output):
    """Plot the R–d curve with its trials and fit, and the residuals."""
    from rbcnc.jobs import curves as curve_tools

    click.echo(f"wrote {curve_tools.plot(path, output)}")


@curve.command("push", short_help="Copy a curve file into the database store.",
               epilog=examples('rbcnc curve new z40.yaml --material 6063-T5 --section "Z H=40 B=20 T=2"',
                                'rbcnc curve push z40.yaml postgresql://press4@db.shop:5432/rbcnc#z40',
                                'rbcnc curve push z40.yaml postgresql://press4@127.0.0.1:1/rbcnc#z40   # exits 1: '
                                'nothing listens there'))
@click.argument("path", type=FILE)
@click.argument("target", metavar="URL#NAME")
@forming_errors
def curve_push(path, target):
    """Copy a curve file, every trial as it is, into the database store as a new curve NAME
    (an existing name, or a curve of the same machine, material and section, is refused)."""
    from rbcnc.jobs import curves as curve_tools

    done = curve_tools.push(path, target)
    click.echo(f"pushed {path} ({len(done.trials)} trial(s)) to {target}")


@curve.command("pull", short_help="Copy a curve from the database store into a file.",
               epilog=examples('rbcnc curve new postgresql://press4@db.shop:5432/rbcnc#z40 --material 6063-T5 '
                                '--section "Z H=40 B=20 T=2"',
                                'rbcnc curve pull postgresql://press4@db.shop:5432/rbcnc#z40 z40.yaml'))
@click.argument("source", metavar="URL#NAME")
@click.argument("out", type=click.Path(dir_okay=False))
@forming_errors
def curve_pull(source, out):
    """Write a curve of the database store into a new curve file (an existing file is never overwritten)."""
    from rbcnc.jobs import curves as curve_tools

    done = curve_tools.pull(source, out)
    click.echo(f"pulled {source} ({len(done.trials)} trial(s)) into {out}")


@curve.command("history", short_help="Who changed a curve's fit when, and what each trial did to a feed.",
               epilog=examples('rbcnc curve new z40.yaml --material 6063-T5 --section "Z H=40 B=20 T=2"',
                                'rbcnc curve record z40.yaml --feed 19.3 --radius 1004',
                                'rbcnc curve history z40.yaml --radius 1000'))
@click.argument("path", type=CURVE_REF)
@click.option("--radius", type=float, default=None, help="The radius to follow (default: the trials' median).")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable result on stdout.")
@forming_errors
def curve_history(path, radius, as_json):
    """Every trial in the order it was recorded — when it was bent, when recorded, by whom and where (the database store keeps the user,
    host and role; a file keeps what its trials say), from which program — and the feed the curve gave for
    --radius before and after it."""
    from rich.table import Table

    from rbcnc.jobs import curves as curve_tools

    found = curve_tools.history(path, radius)
    if as_json:
        print_json(found)
        return
    table = Table(title=f"{path}: the feed for R{found['radius']:g}, trial by trial", title_justify="left")
    for column in ("#", "bent", "recorded", "by", "d (mm)", "R (mm)", "program", "feed after", "change", "regime"):
        table.add_column(column, justify="right" if column in ("#", "d (mm)", "R (mm)", "feed after", "change") else "left")
    table.add_row("", "", "", "", "", "", "(prior)", f"{found['prior_feed']:.3f}", "", "prior")
    for row in found["trials"]:
        who = "@".join(filter(None, [row.get("user"), row.get("host")])) or "—"
        bent = row.get("at") or "—"  # when the part was bent, kept through push and pull; recorded: when stored
        table.add_row(str(row["seq"]), escape(str(bent)), escape(str(row.get("recorded") or "—")), escape(who),
                      f"{row['d']:.3f}",
                      f"{row['R']:.1f}", escape(row.get("program") or ""), f"{row['feed_after']:.3f}",
                      f"{row['change_mm']:+.3f}", row["regime"] + (" (left out)" if row.get("left_out") else ""))
    terminal().print(table)


@click.group(short_help="Set up the database curve store.", epilog=examples(
    "rbcnc db upgrade postgresql://rbcnc_admin@db.shop:5432/rbcnc",
    "rbcnc db upgrade postgresql://rbcnc_admin@127.0.0.1:1/rbcnc   # exits 1: nothing listens there"))
def db() -> None:
    """The PostgreSQL curve store's schema, owned by rbcnc (docs/fleet.md)."""


@db.command("upgrade", short_help="Bring a database to rbcnc's schema.", epilog=examples(
    "rbcnc db upgrade postgresql://rbcnc_admin@db.shop:5432/rbcnc",
    "rbcnc db upgrade postgresql://rbcnc_admin@db.shop:5432/rbcnc   # again: up to date, nothing done"))
@click.argument("url", metavar="postgresql://USER@HOST:PORT/DB")
@forming_errors
def db_upgrade(url):
    """Create rbcnc's tables in an empty database, or bring an earlier version to this rbcnc's: versioned, each
    step in its own transaction, idempotent (running it again does nothing), one upgrade at a time. The password
    comes from PGPASSWORD or ~/.pgpass."""
    from rbcnc.store import postgres

    start, end = postgres.upgrade(url)
    where = postgres.parse(url).store
    if start == end:
        click.echo(f"{where}: schema version {end}, up to date")
    else:
        click.echo(f"{where}: schema version {start} -> {end}")
