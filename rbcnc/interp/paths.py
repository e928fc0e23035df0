"""Where the files a program names may be (MACHINE and CURVE paths).

A program from a pull request must not make rbcnc read files elsewhere on the
machine (``MACHINE "../../secrets/creds.yaml"``).  A named path resolves from
the program's folder, symlinks followed, and must end inside one of: the
program's project root (the nearest folder up holding ``.git``,
``pyproject.toml`` or ``rbcnc.toml``; else the program's own folder), the
installed profile library, or a folder given with ``--allow-path DIR`` or in
``RBCNC_PATH`` (``os.pathsep``-separated).  Anything else is refused before
it is read.

The operator console confines further (``confine``): a program there — an
upload above all — names files only inside the programs folder and the
profile library, and a refusal says nothing of what lies outside (not the
path it resolved to, not whether a file is there).
"""

from __future__ import annotations

import os

from rbcnc.files import packaged

MARKERS = (".git", "pyproject.toml", "rbcnc.toml")


class PathRefused(ValueError):
    """A named file outside the allowed folders; nothing was read."""


def project_root(base_dir: str) -> str:
    folder = os.path.realpath(base_dir)
    probe = folder
    while True:
        if any(os.path.exists(os.path.join(probe, marker)) for marker in MARKERS):
            return probe
        parent = os.path.dirname(probe)
        if parent == probe:
            return folder
        probe = parent


def allowed_roots(base_dir: str, allow: tuple[str, ...] = ()) -> list[str]:
    roots = [project_root(base_dir), os.path.realpath(packaged.folder("rbcnc.machine", "profiles"))]
    extra = list(allow) + [p for p in os.environ.get("RBCNC_PATH", "").split(os.pathsep) if p]
    roots.extend(os.path.realpath(p) for p in extra)
    return roots


def _inside(path: str, root: str) -> bool:
    try:
        return os.path.commonpath([path, root]) == root
    except ValueError:  # another drive (Windows)
        return False


def resolve(named: str, base_dir: str, allow: tuple[str, ...] = (), confine: str | None = None) -> str:
    """The real path of a file a program names, or PathRefused."""
    full = os.path.realpath(named if os.path.isabs(named) else os.path.join(base_dir, named))
    if confine is not None:
        library = os.path.realpath(packaged.folder("rbcnc.machine", "profiles"))
        if not any(_inside(full, root) for root in (os.path.realpath(confine), library)):
            raise PathRefused("the file it names is outside the programs folder; a program in the console names "
                              "files only in that folder (or the profile library)")
        return full
    roots = allowed_roots(base_dir, allow)
    if not any(_inside(full, root) for root in roots):
        raise PathRefused(f"{named!r} is outside the program's project ({roots[0]}); rbcnc reads files a program "
                          "names only there, in the profile library, or in folders given with --allow-path DIR "
                          "or RBCNC_PATH")
    return full
