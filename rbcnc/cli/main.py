"""The ``rbcnc`` command line: the group, and where each command lives.

Exit codes: 0 ok; 1 the program has errors (or warnings under --strict);
2 usage error (bad option, missing file); 3 internal error.

A command's module is imported when that command is asked for (``rbcnc check`` never imports
the drive link's or the console's commands); ``rbcnc --help`` and completion import them all.
"""

from __future__ import annotations

import importlib
import sys

import click

from .common import EXIT_INTERNAL

COMMANDS = {  # name: (module in rbcnc.cli, the command's function)
    "check": ("programs", "check"),
    "compile": ("programs", "compile_command"),
    "dry-run": ("programs", "dry_run"),
    "fmt": ("programs", "fmt_command"),
    "run": ("running", "run"),
    "record": ("running", "record"),
    "verify": ("verify", "verify"),
    "home": ("drives", "home"),
    "journal": ("drives", "journal"),
    "drive-sim": ("drives", "drive_sim"),
    "import": ("drawings", "import_command"),
    "export": ("drawings", "export"),
    "curve": ("curves", "curve"),
    "db": ("curves", "db"),
    "forming": ("reference", "forming"),
    "materials": ("reference", "materials"),
    "sections": ("reference", "sections"),
    "machines": ("reference", "machines"),
    "help": ("reference", "help_command"),
    "lsp": ("servers", "lsp_command"),
    "serve": ("servers", "serve_command"),
    "opcua": ("servers", "opcua_command"),
    "opcua-user": ("servers", "opcua_user"),
}


class Commands(click.Group):
    """A group whose commands are imported when asked for (click's documented lazy-loading pattern)."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(COMMANDS)

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        found = COMMANDS.get(cmd_name)
        if found is None:
            return None
        module, name = found
        command = getattr(importlib.import_module(f"rbcnc.cli.{module}"), name)
        assert isinstance(command, click.Command), f"rbcnc.cli.{module}.{name} is not a command"
        return command


@click.group(cls=Commands, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="rbcnc")
def main() -> None:
    """rbcnc: part programs for four-roll CNC profile bending machines."""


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
