"""Fixtures shared by the test modules, and the suite's one piece of set-up."""

import os
import shutil
import tempfile

import pytest

from .linkkit import DriveSim

_PYCACHE = "RBCNC_TEST_PYCACHE"


def pytest_configure(config):
    """Let the suite's subprocesses keep their bytecode in a private folder of the suite's own.

    The suite runs the CLI, the drive simulator and the console as real subprocesses, several hundred
    of them. Where PYTHONDONTWRITEBYTECODE is set (this workplace sets it), each compiled rbcnc from
    source at its start: about 0.15 s a run, a minute of the suite. The controller gives every process
    it starts (workers and their subprocesses alike) one pycache folder, made private by mkdtemp (mode
    0700, nothing read back from a folder others can write) and removed when the run ends; nothing is
    written into the source tree. A run without PYTHONDONTWRITEBYTECODE keeps Python's own bytecode.
    """
    if hasattr(config, "workerinput") or os.environ.get(_PYCACHE) or not os.environ.get("PYTHONDONTWRITEBYTECODE"):
        return
    folder = tempfile.mkdtemp(prefix="rbcnc-suite-pycache-")
    config._rbcnc_pycache = folder
    os.environ[_PYCACHE] = folder
    os.environ["PYTHONPYCACHEPREFIX"] = folder
    del os.environ["PYTHONDONTWRITEBYTECODE"]


def pytest_unconfigure(config):
    folder = getattr(config, "_rbcnc_pycache", None)
    if folder:
        shutil.rmtree(folder, ignore_errors=True)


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
