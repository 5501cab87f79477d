"""Shared fixtures: an isolated DDS domain for every test run; this process's kernels."""

from __future__ import annotations

import os
import random
from typing import Any, Iterator

from hypothesis import settings
import pytest

# This process runs numba's kernels, so that the kernel tests can hold them to
# their plain Python (.py_func) and to the kernels compiled ahead of time
# (test_rules.ahead_of_time). The processes the tests start take the user's
# setting again: by default the ones compiled ahead of time.
_USER_KERNELS = os.environ.get('DYNGRID_KERNELS')
os.environ['DYNGRID_KERNELS'] = 'jit'
from dyngrid_ros.core import kernels  # noqa: E402, F401, I100 (decides this process's kernels)
if _USER_KERNELS is None:
    del os.environ['DYNGRID_KERNELS']
else:
    os.environ['DYNGRID_KERNELS'] = _USER_KERNELS

# CI (CI=true) explores the same Hypothesis examples on every run, so that a
# submission's result does not depend on the luck of the draw; runs on a
# developer's machine keep drawing new examples and finding new cases.
settings.register_profile('ci', derandomize=True, database=None)
if os.environ.get('CI'):
    settings.load_profile('ci')


def _domain_id() -> str:
    """
    One ROS_DOMAIN_ID per test run and pytest-xdist worker, in 100..200.

    Not one per test: processes of one run talk to each other. Drawn at random
    so that concurrent runs on this machine do not cross-talk; the workers of
    one run (``-n``) share a random base and add their index, so that they
    never share a domain.
    """
    worker = os.environ.get('PYTEST_XDIST_WORKER', '')
    if not worker.startswith('gw'):
        return str(random.SystemRandom().randint(100, 200))
    count = int(os.environ.get('PYTEST_XDIST_WORKER_COUNT', '1'))
    if count > 101:
        raise pytest.UsageError(f'-n {count}: at most 101 workers get a DDS domain of their own')
    # Every worker derives the same base from the run's id.
    base = random.Random(os.environ.get('PYTEST_XDIST_TESTRUNUID', '')).randint(100, 201 - count)
    return str(base + int(worker[2:]))


_DOMAIN_ID = _domain_id()


@pytest.fixture
def ros_env() -> dict[str, str]:
    """Environment for a child process that joins this run's DDS domain on localhost."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = _DOMAIN_ID
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    env.pop('ROS_LOCALHOST_ONLY', None)
    return env


@pytest.fixture(scope='session', autouse=True)
def _own_domain() -> None:
    """Put this process itself on the run's domain, for tests that use rclpy in-process."""
    os.environ['ROS_DOMAIN_ID'] = _DOMAIN_ID
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'


@pytest.fixture
def context() -> Iterator[Any]:
    """Give a node built in this process an initialised rclpy context of its own."""
    import rclpy
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)
