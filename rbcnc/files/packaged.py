"""Files that ship inside rbcnc (the grammar and its tables, the built-in machine profiles, the materials),
found by the folder of the package that holds them.

``importlib.resources`` finds them in any kind of archive, and costs pathlib, zipfile and urllib at import:
12 ms of every ``rbcnc check``'s start-up, a tenth of it.  rbcnc is installed as files (a wheel, an sdist
or an editable install), so a package's folder is where its files are.
"""

from __future__ import annotations

import importlib
import os


def folder(package: str, *parts: str) -> str:
    """The folder of ``package`` (a dotted name of rbcnc's), or of ``parts`` inside it."""
    module = importlib.import_module(package)
    assert module.__file__ is not None  # a regular package, installed as files
    return os.path.join(os.path.dirname(module.__file__), *parts)


def read_bytes(package: str, name: str) -> bytes:
    with open(folder(package, name), "rb") as handle:
        return handle.read()


def read_text(package: str, name: str) -> str:
    return read_bytes(package, name).decode("utf-8")
