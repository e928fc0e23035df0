"""Fixtures shared by the test modules, and the suite's one piece of set-up."""

import os
import pathlib

import pytest

from .linkkit import DriveSim


def pytest_configure(config):
    """Give the suite's subprocesses rbcnc's bytecode, compiled once.

    The suite runs the CLI, the drive simulator and the console as real subprocesses, several hundred
    of them. Where PYTHONDONTWRITEBYTECODE is set (this workplace sets it), none of them wrote rbcnc's
    bytecode, so each compiled rbcnc from source at its start: about 0.15 s a run, a minute of the
    suite. The controller compiles rbcnc's own modules once, into their ``__pycache__`` (ignored by
    git), before the workers start. Every process reads them there; the variable stays set, so nothing
    else is written. The standard library's and the installed packages' bytecode are read where pip and
    Python put them. (A private PYTHONPYCACHEPREFIX, tried first, makes every process ignore those: the
    first ``verify`` took 2.4 s instead of 0.7 s, and in one CI run a console page waited out its 30 s.)
    A module changed since is compiled from source as before: its bytecode no longer matches it.
    """
    if not os.environ.get("RBCNC_CONFIG"):  # the OPC UA server's key and users: never the user's own folder
        import tempfile

        os.environ["RBCNC_CONFIG"] = tempfile.mkdtemp(prefix="rbcnc-config-")
    if hasattr(config, "workerinput") or not os.environ.get("PYTHONDONTWRITEBYTECODE"):
        return
    import compileall

    compileall.compile_dir(str(pathlib.Path(__file__).resolve().parent.parent / "rbcnc"), quiet=2)


@pytest.hookimpl(optionalhook=True)  # a hook of pytest-xdist: without it (`-p no:xdist`) the suite still runs
def pytest_xdist_auto_num_workers(config):
    """``-n auto``: two workers a core (at most 16), not one.

    A fifth of the suite's time is spent waiting, not computing: drive watchdogs running out, a console
    answering its Stop, servers starting, a browser loading. With one worker a core the cores sat idle
    a fifth of the time (8 min of CPU in a 5 min 8 s run on 2 cores); with two, the waits overlap
    another worker's work: 4 min 25 s, and 4 min 18 s with three a core, in the same hour. ``-n N`` still
    sets the number itself."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    return min(2 * cores, 16)


@pytest.fixture
def drives(request):
    made = []

    def start(*args, **kwargs):
        sim = DriveSim(*args, **kwargs)
        made.append(sim)
        return sim

    yield start
    for sim in made:
        sim.stop()
