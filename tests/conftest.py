"""Fixtures shared by test files."""

import contextlib
import os
import signal
import subprocess

import pytest

from teleop_mj.physics import geometry as G


@pytest.fixture
def thin_plate():
    """A hook that plants the 5 mm body plate of before (tests/test_contact_depth.py) in a plant: under a
    heavy body the slave's tip goes through it and the body contact is lost."""
    def plant_it(plant):
        g = plant.model.geom("body_underside")
        g.size[2], g.pos[2] = 0.005, 0.335
        plant.depth_holds["body"] = G.depth_holds(tuple(g.size))
        plant.reset()
    return plant_it


@pytest.fixture
def started():
    """The processes a test starts (append each Popen, started with start_new_session=True so that it leads
    its own process group): killed with everything they started (workers, resource tracker) whatever the
    test's outcome, and reaped."""
    procs: list[subprocess.Popen] = []
    yield procs
    for proc in procs:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
