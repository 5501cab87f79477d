"""The kernels the tests hold numba's to: compiled ahead of time, and plain Python."""

from __future__ import annotations

import importlib
import types

from dyngrid_ros.core import kernels
from numba.core.registry import CPUDispatcher as Dispatcher
import pytest


def plain(kernel, done=None):
    """
    Give the Python function behind a numba kernel, calling plain versions of the kernels it calls.

    Nothing of it is compiled: every equation runs as the Python it is written in.
    """
    done = {} if done is None else done
    if kernel not in done:
        function = kernel.py_func
        namespace = dict(function.__globals__)
        done[kernel] = types.FunctionType(function.__code__, namespace, function.__name__,
                                          function.__defaults__, function.__closure__)
        for name, value in function.__globals__.items():
            if isinstance(value, Dispatcher):
                namespace[name] = plain(value, done)
    return done[kernel]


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
