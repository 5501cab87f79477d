"""The kernels compiled ahead of time, which the tests hold numba's to."""

from __future__ import annotations

import importlib

from dyngrid_ros.core import kernels
import pytest


def ahead_of_time():
    """
    Give the extension module of the kernels compiled ahead of time (setup.py's build).

    The one a process of the package takes on this processor (the best
    instruction set it runs). This process runs numba's (conftest.py); a test
    fails here when the package was built without them or before a change of
    their source. test_kernels.py holds the other instruction sets' to the same maps.
    """
    errors = []
    for name in kernels.extension_names():
        try:
            module = importlib.import_module(f'dyngrid_ros.core.{name}')
        except ImportError as error:
            errors.append(str(error))
            continue
        assert module.build_digest() == kernels.build_digest(), (
            f'{module.__file__} is older than its source: make kernels')
        return module
    pytest.fail(f'no kernels compiled ahead of time ({"; ".join(errors)}): make kernels')
