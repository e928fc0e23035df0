"""The long-running servers: the language server (lsp) and the operator console (serve).
"""

from __future__ import annotations

import sys

import click

from .common import examples, fail


@click.command("lsp", short_help="Serve the language server over stdio for editors.",
              epilog=examples("rbcnc lsp   # runs until Ctrl-C, or until the editor closes it", "rbcnc lsp --help"))
def lsp_command():
    """A language server (LSP over stdio) for .rbp: the checker's diagnostics as you type, hover,
    go to definition, symbols, completion, formatting and quick fixes. docs/editors.md says how to
    use it from VS Code, Neovim and Helix."""
    from rbcnc.editor import lsp

    lsp.main()


@click.command("serve", short_help="Serve the operator console in a web browser.",
              epilog=examples("rbcnc serve --programs programs   # runs until Ctrl-C",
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
        fail(f"cannot serve on {host}:{port}: {exc.strerror or exc}")
    except KeyboardInterrupt:  # Ctrl-C: the run was stopped and the server closed; not click's "Aborted!"
        click.echo("the console stopped (Ctrl-C)", err=True)
        sys.exit(130)
