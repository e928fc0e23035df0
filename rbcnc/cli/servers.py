"""The long-running servers: the language server (lsp) and the operator console (serve).
"""

from __future__ import annotations

import sys

import click

from .common import complete_machines, examples, fail


def simulated_options(func):
    """The curve store and the simulated machine's physics and time, shared by serve and opcua."""
    func = click.option("--speedup", type=click.FloatRange(min=0.1, max=10_000), default=1.0, show_default=True,
                        help="The simulated machine's time: 1 is real time, 10 ten times faster.")(func)
    func = click.option("--physics", type=click.Choice(["plant", "prior"]), default="plant", show_default=True,
                        help="How the simulated machine forms the part (as in rbcnc run).")(func)
    return click.option("--curves", "curves_dir", type=click.Path(file_okay=False), default=None,
                        help="The curve store (default: RBCNC_CURVES, else curves/ in the programs folder).")(func)


def opcua_options(func):
    """The OPC UA server's options, shared by serve --opcua and opcua."""
    func = click.option("--machine", default=None, shell_complete=complete_machines,
                        help="The machine profile the server shows (default: rbcnc's default machine).")(func)
    func = click.option("--opcua-users", "users_file", type=click.Path(dir_okay=False), default=None,
                        help="The OPC UA users file (default: the private folder's; rbcnc opcua-user adds one).")(func)
    func = click.option("--opcua-security", "security", default=None, metavar="none,sign,encrypt",
                        help="OPC UA security policies offered: None, Basic256Sha256 Sign and SignAndEncrypt "
                             "(default: all three on loopback, sign,encrypt elsewhere).")(func)
    return func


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
@click.option("--sim", "use_sim", is_flag=True, help="Run on the simulated machine (the default).")
@click.option("--link", "link_url", default=None, metavar="modbus://HOST:PORT[/UNIT]",
              help="Also run on the drives at this address.")
@click.option("--token", default=None, help="The access token (default: a new one, printed with the URL).")
@simulated_options
@click.option("--opcua", "opcua_port", type=click.IntRange(1, 65535), default=None, metavar="PORT",
              help="Also serve OPC UA on this port (opc.tcp://HOST:PORT/rbcnc) over the same run: docs/opcua.md.")
@opcua_options
def serve_command(host, port, programs_dir, curves_dir, use_sim, link_url, token, physics, speedup, opcua_port,
                  security, users_file, machine):
    """Serve the operator console: the program folder with each program's check, a program's source with its
    diagnostics, verify plots, Run with live progress, Continue at an M0, Stop, measured radii recorded into the
    curve, stopped parts resumed from their journals, and the history of parts. docs/console.md says more."""
    if use_sim and link_url:
        raise click.UsageError("--sim and --link: choose one (with --link the console runs on the drives)")
    _check_link(link_url)
    if token is not None and len(token) < 16:
        raise click.BadParameter("a token is at least 16 characters (leave it out for a generated one)",
                                 param_hint="--token")
    from rbcnc.console.server import serve, settings_for

    settings = settings_for(host, port, programs_dir, curves_dir, link_url, token, physics, speedup)
    opcua = None if opcua_port is None else _opcua_settings(host, opcua_port, security, users_file, machine)
    _serving(lambda: serve(settings, host, lambda text: click.echo(text, err=True), opcua), host, port, "the console")


@click.command("opcua", short_help="Serve the machine over OPC UA for an MES.",
              epilog=examples("rbcnc opcua --programs programs   # runs until Ctrl-C",
                               "rbcnc opcua --port 4841 --programs programs --link modbus://127.0.0.1:5020"
                               "   # runs until Ctrl-C"))
@click.option("--host", default="127.0.0.1", show_default=True,
              help="Address to listen on; any other than loopback needs a user and a policy other than None.")
@click.option("--port", type=click.IntRange(1, 65535), default=4840, show_default=True, help="TCP port.")
@click.option("--programs", "programs_dir", type=click.Path(file_okay=False, exists=True), default=".",
              show_default=True, help="The folder of part programs Start takes its program from.")
@click.option("--link", "link_url", default=None, metavar="modbus://HOST:PORT[/UNIT]",
              help="Run on the drives at this address (default: the simulated machine).")
@simulated_options
@opcua_options
def opcua_command(host, port, programs_dir, curves_dir, link_url, physics, speedup, security, users_file, machine):
    """Serve the machine over OPC UA: its identification, state, axes, the job (Start a program of the folder,
    Stop, Continue), the last part's results and events for faults, stops and refused starts. Anonymous
    clients read and subscribe; users (rbcnc opcua-user) call methods. docs/opcua.md lists the address space."""
    _check_link(link_url)
    from rbcnc.console.server import serve_opcua, settings_for

    settings = settings_for("127.0.0.1", 1, programs_dir, curves_dir, link_url, None, physics, speedup)
    opcua = _opcua_settings(host, port, security, users_file, machine)
    _serving(lambda: serve_opcua(settings, opcua, lambda text: click.echo(text, err=True)), host, port,
             "the OPC UA server")


@click.command("opcua-user", short_help="Add, list or remove the OPC UA server's users.",
              epilog=examples("rbcnc opcua-user --list", "rbcnc opcua-user --list --users opcua-users"))
@click.argument("name", required=False)
@click.option("--users", "users_file", type=click.Path(dir_okay=False), default=None,
              help="The users file (default: users in rbcnc's private folder, ~/.config/rbcnc/opcua/).")
@click.option("--password-stdin", is_flag=True, help="Read the password from standard input (a script's).")
@click.option("--remove", is_flag=True, help="Remove the user instead.")
@click.option("--list", "list_users", is_flag=True, help="List the users' names.")
def opcua_user(name, users_file, password_stdin, remove, list_users):
    """Add NAME as a user of the OPC UA server (or give it a new password): asked for twice, never taken from
    the command line; the file keeps a salted scrypt hash, mode 0600. A running server reads the file when it
    starts."""
    from rbcnc.console import users

    try:
        if list_users:
            found = users.load(users_file)
            click.echo("\n".join(sorted(found.hashes)) if found.hashes else f"no users in {found.path}")
            return
        if not name:
            raise click.UsageError("name the user (or --list)")
        if remove:
            click.echo(f"removed {name} from {users.remove(name, users_file)}", err=True)
            return
        if password_stdin:
            password = sys.stdin.readline().rstrip("\r\n")
        elif sys.stdin.isatty():
            password = click.prompt(f"password for {name}", hide_input=True, confirmation_prompt=True)
        else:
            raise click.UsageError("no terminal to ask the password on: give it with --password-stdin")
        path, new = users.add(name, password, users_file)
    except (users.UsersError, OSError) as exc:
        fail(str(exc))
    click.echo(f"{'added' if new else 'changed the password of'} {name} in {path}", err=True)


def _check_link(link_url):
    if link_url:
        from rbcnc.machine.link.client import parse_url

        try:
            parse_url(link_url)
        except ValueError as exc:
            raise click.BadParameter(str(exc), param_hint="--link") from None


def _opcua_settings(host, port, security, users_file, machine):
    from rbcnc.console.opcua import POLICIES, OpcUaSettings
    from rbcnc.console.security import is_loopback

    if security is None:  # off loopback, only signed and encrypted channels unless asked otherwise
        policies = POLICIES if is_loopback(host) else ("sign", "encrypt")
    else:
        policies = tuple(dict.fromkeys(part.strip().lower() for part in security.split(",") if part.strip()))
        unknown = [policy for policy in policies if policy not in POLICIES]
        if unknown or not policies:
            raise click.BadParameter(f"choose from {', '.join(POLICIES)} (comma-separated)", param_hint="--opcua-security")
    return OpcUaSettings(host, port, policies, users_file, machine)


def _serving(run, host, port, what):
    from rbcnc.console.opcua import OpcUaRefused
    from rbcnc.console.users import UsersError
    from rbcnc.files.private import NotPrivate
    from rbcnc.machine.profile import ProfileError

    try:
        run()
    except (OpcUaRefused, UsersError, NotPrivate, ProfileError) as exc:
        fail(f"{what} does not start: {exc}")
    except OSError as exc:
        fail(f"cannot serve on {host}:{port}: {exc.strerror or exc}")
    except KeyboardInterrupt:  # Ctrl-C: the run was stopped and the server closed; not click's "Aborted!"
        click.echo(f"{what} stopped (Ctrl-C)", err=True)
        sys.exit(130)
