"""Fixtures shared by the test modules."""

import pytest

from .linkkit import DriveSim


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
