"""The kernels compiled ahead of time, which the tests hold numba's to."""

from __future__ import annotations

import importlib

from dyngrid_ros.core import kernels
import pytest


def ahead_of_time():
    """
    Give the extension module of the kernels compiled ahead of time (setup.py's build).

    This process runs numba's (conftest.py); a test fails here when the
    package was built without them or before a change of their source.
    """
    name = f'dyngrid_ros.core.{kernels.extension_name()}'
    try:
        module = importlib.import_module(name)
    except ImportError as error:
        pytest.fail(f'no kernels compiled ahead of time ({error}): make kernels')
    assert module.build_digest() == kernels.build_digest(), (
        f'{module.__file__} is stale (another source or processor): make kernels')
    return module
