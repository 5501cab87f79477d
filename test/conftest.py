"""Shared fixtures: an isolated DDS domain for every test run; this process's kernels."""

from __future__ import annotations

import os
import random
from typing import Any, Iterator

from hypothesis import settings
import pytest

# This process runs numba's kernels, so that the kernel tests can hold the
# kernels compiled ahead of time to them (compiled.ahead_of_time). The
# processes the tests start take the user's setting again: by default the ones
# compiled ahead of time.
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
CI = bool(os.environ.get('CI'))
if CI:
    settings.load_profile('ci')


def _missing_dependency(excinfo: Any) -> str | None:
    """Give the message of a skip for a module that cannot be imported (importorskip's)."""
    if excinfo is None or not isinstance(excinfo.value, pytest.skip.Exception):
        return None
    message = str(excinfo.value.msg)
    return message if message.startswith('could not import') else None


# Under CI a test (or a test file) skipped for a missing dependency fails: a broken
# installation must not give a green run with skips.
@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: Any, call: Any) -> Iterator[None]:
    outcome = yield
    report = outcome.get_result()
    message = _missing_dependency(call.excinfo) if CI and report.skipped else None
    if message:
        report.outcome = 'failed'
        report.longrepr = f'CI=true and a dependency of this test is missing: {message}'


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector: Any) -> Iterator[None]:
    outcome = yield
    report = outcome.get_result()
    if CI and report.skipped and isinstance(report.longrepr, tuple):
        message = str(report.longrepr[2])
        if 'could not import' in message:
            report.outcome = 'failed'
            report.longrepr = (f'CI=true and a dependency of {collector.nodeid} is missing: '
                               f'{message}')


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


@pytest.fixture
def listener(ros_env: dict[str, str]) -> Iterator[Any]:
    """Give this process's listener to the mapper node (``ros_graph.Listener``)."""
    from ros_graph import Listener
    node = Listener()
    try:
        yield node
    finally:
        node.close()
