"""What rbcnc knows: the forming calculator, the material library, section kinds, machine profiles, help.
"""

from __future__ import annotations

import click

from rbcnc.machine import DEFAULT_MACHINE

from .common import (
    complete_machines,
    complete_materials,
    complete_sections,
    escape,
    examples,
    fail,
    forming_errors,
    print_json,
    terminal,
)


@click.group(short_help='Calculate geometry and springback, no curve.', epilog=examples('rbcnc forming feed --radius 1000 --material 6063-T5 --section "Z H=40 B=20 T=2"', 'rbcnc forming radius --feed 19.234 --material 6063-T5 --section "Z H=40 B=20 T=2" --json'))
def forming() -> None:
    """The physical calculator: geometry and springback, without a curve."""


def _physical_options(func):
    for option in reversed(
        [
            click.option("--machine", default=DEFAULT_MACHINE, show_default=True, shell_complete=complete_machines,
                         help="Machine profile name or YAML path (rbcnc machines lists them)."),
            click.option("--material", "material_name", required=True, shell_complete=complete_materials,
                         help='Library material, e.g. "6063-T5" (rbcnc materials lists them).'),
            click.option("--section", "section_text", required=True, shell_complete=complete_sections,
                         help='Section, e.g. "Z H=40 B=20 T=2" (rbcnc sections lists the kinds).'),
            click.option("--json", "as_json", is_flag=True, help="Machine-readable result on stdout."),
        ]
    ):
        func = option(func)
    return func


def _render_physical(found: dict, as_json: bool) -> None:
    if as_json:
        print_json(found)
        return
    finished = found["finished_radius"]
    click.echo(f"feed d          {found['feed']:.4f} mm")
    click.echo(f"loaded radius   {found['loaded_radius']:.2f} mm")
    click.echo("finished radius " + ("springs back straight" if finished is None else f"{finished:.2f} mm"))
    click.echo(f"material        E {found['modulus_mpa']:g} MPa, yield {found['yield_mpa']:g} MPa, E_t {found['hardening_mpa']:g} MPa")


@forming.command("radius", short_help='The finished radius a feed gives.', epilog=examples('rbcnc forming radius --feed 19.234 --material 6063-T5 --section "Z H=40 B=20 T=2"', 'rbcnc forming radius --feed 5 --material S355 --section "RECT H=10 B=50" --json'))
@click.option("--feed", type=float, required=True, help="Side-roll feed d, mm along the guide.")
@_physical_options
@forming_errors
def forming_radius(feed, machine, material_name, section_text, as_json):
    """Loaded and finished radius for a side-roll feed."""
    from rbcnc.jobs import curves as curve_tools

    _render_physical(curve_tools.physical(machine, material_name, section_text, feed=feed), as_json)


@forming.command("feed", short_help='The feed a finished radius needs.', epilog=examples('rbcnc forming feed --radius 1000 --material 6063-T5 --section "Z H=40 B=20 T=2"', 'rbcnc forming feed --radius 150 --material 6063-T5 --section "Z H=40 B=20 T=2"   # exits 1: out of reach'))
@click.option("--radius", type=float, required=True, help="Finished radius R, mm, at the neutral axis.")
@_physical_options
@forming_errors
def forming_feed(radius, machine, material_name, section_text, as_json):
    """Side-roll feed for a finished radius."""
    from rbcnc.jobs import curves as curve_tools

    _render_physical(curve_tools.physical(machine, material_name, section_text, radius=radius), as_json)


def _listing(fetch, name, as_json):
    """A listing's rows (one row with NAME); printed as JSON (and None returned) with --json."""
    from rbcnc.jobs import listings

    try:
        found = fetch(name)
    except listings.UnknownName as exc:
        fail(str(exc))
    if as_json:
        print_json(found if name is None else found[0])
        return None
    return found


@click.command(short_help="List the material library, or show one material.",
              epilog=examples("rbcnc materials", "rbcnc materials S355", "rbcnc materials --json"))
@click.argument("name", required=False, shell_complete=complete_materials)
@click.option("--json", "as_json", is_flag=True, help="Machine-readable result on stdout.")
def materials(name, as_json):
    """The materials rbcnc knows: Young's modulus, yield, hardening and where each value comes from;
    with NAME, one material in detail (with the simulator's own plant data)."""
    from rich.table import Table

    from rbcnc.jobs import listings

    found = _listing(listings.materials, name, as_json)
    if found is None:
        return
    console = terminal()
    if name is not None:
        m = found[0]
        console.print(f"[bold]{escape(m['name'])}[/bold]", soft_wrap=True)
        for label, value in (("Young's modulus", f"{m['modulus_gpa']:g} GPa"), ("yield (0.2 %)", f"{m['yield_mpa']:g} MPa"),
                             ("hardening modulus", f"{m['hardening_mpa']:g} MPa (bilinear, the compiler's prior)"),
                             ("Poisson's ratio", f"{m['poisson']:g}"),
                             ("plant (simulator)", f"Swift n {m['plant']['swift_n']:g}, e0 {m['plant']['swift_e0']:g}, "
                                                   f"yield scatter {m['plant']['scatter_pct']:g} %"),
                             ("source", m["source"])):
            console.print(f"  {label:<18} {escape(value)}", soft_wrap=True)
        console.print(f'  in a program:      MATERIAL "{m["name"]}"   (or with this batch\'s certificate: '
                      f'MATERIAL "{m["name"]}" YIELD=…)', soft_wrap=True)
        return
    table = Table(title="the material library (MATERIAL \"name\" [YIELD=] [MODULUS=] [HARDENING=])", title_justify="left")
    for column in ("name", "E (GPa)", "yield (MPa)", "hardening (MPa)", "source"):
        table.add_column(column, justify="left" if column in ("name", "source") else "right")
    for m in found:
        table.add_row(m["name"], f"{m['modulus_gpa']:g}", f"{m['yield_mpa']:g}", f"{m['hardening_mpa']:g}", escape(m["source"]))
    console.print(table)


@click.command(short_help="List the section kinds and their dimensions.",
              epilog=examples("rbcnc sections", "rbcnc sections --json"))
@click.option("--json", "as_json", is_flag=True, help="Machine-readable result on stdout.")
def sections(as_json):
    """The section kinds, the dimensions each takes (mm; H is the depth in the bending plane)
    and an example SECTION line."""
    from rich.table import Table

    from rbcnc.jobs import listings

    found = listings.sections()
    if as_json:
        print_json(found)
        return
    table = Table(title="section kinds", title_justify="left")
    for column in ("kind", "dimensions", "example"):
        table.add_column(column)
    for row in found:
        table.add_row(row["kind"], ", ".join(f"{d} {what}" for d, what in row["dimensions"].items()), row["example"])
    terminal().print(table)


@click.command(short_help="List the installed machine profiles, or show one.",
              epilog=examples("rbcnc machines", "rbcnc machines jing2023", "rbcnc machines jing2023 --json"))
@click.argument("name", required=False, shell_complete=complete_machines)
@click.option("--json", "as_json", is_flag=True, help="Machine-readable result on stdout.")
def machines(name, as_json):
    """The built-in machine profiles; with NAME, its rolls, travel and rates, limits, clamp and
    link register map (every field: rbcnc help profile)."""
    from rbcnc.jobs import listings

    found = _listing(listings.machines, name, as_json)
    if found is None:
        return
    console = terminal()
    if name is None:
        for m in found:
            console.print(f"[bold]{escape(m['name'])}[/bold]  {escape(m['description'])}", soft_wrap=True)
        console.print('in a program: MACHINE "name", or MACHINE "path/to/machine.yaml"', soft_wrap=True)
        return
    m = found[0]
    console.print(f"[bold]{escape(m['name'])}[/bold]  {escape(m['description'])}\n  from {escape(m['source'])}",
                  soft_wrap=True)
    for group in ("rolls", "limits", "clamp"):
        console.print(f"  {group}: " + ", ".join(f"{k} {v:g}" for k, v in m[group].items()), soft_wrap=True)
    for axis, lim in m["axes"].items():
        console.print(f"  axis {axis:<2}  {lim['min']:g} … {lim['max']:g}, rate {lim['rate']:g}/s, "
                      f"accel {lim['accel']:g}/s²", soft_wrap=True)
    link = m["link"]
    console.print(f"  link: unit {link['unit']}, {'high' if link['high_word_first'] else 'low'} word first, bases "
                  + " ".join(f"{a}={b}" for a, b in link["bases"].items()), soft_wrap=True)


@click.command("help", short_help="Show a reference: the language, codes, diagnostics, profile.",
              epilog=examples("rbcnc help", "rbcnc help codes", "rbcnc help diagnostics"))
@click.argument("topic", required=False, type=click.Choice(["language", "codes", "diagnostics", "profile"]))
def help_command(topic):
    """A reference from rbcnc's own tables (the same ones the checker uses); the full texts
    are docs/language.md, docs/diagnostics.md and docs/machine-profile.md."""
    from rbcnc.jobs import listings

    click.echo(listings.TOPICS[topic or "language"]())
