"""``python -m rbcnc.cli``: the same as the ``rbcnc`` command."""

from rbcnc.cli.main import entry

entry()
