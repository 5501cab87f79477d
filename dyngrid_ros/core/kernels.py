"""
The compiled kernels: built ahead of time with the package, or by numba at run time.

Every loop over cells (a rule's update, forgetting and belief loops, the
sonar model's cone) is a *kernel*: a plain Python function decorated with
:func:`kernel` and its exact signature. The small per-cell functions it
calls (a rule's equations) are decorated with :func:`njit`. One source, two
ways to compile it:

- **ahead of time**: ``setup.py`` compiles every kernel with ``numba.pycc``
  (:mod:`dyngrid_ros.core.aot`) when the package is built (``pip install``,
  ``colcon build``, ``make setup``), once per instruction set of the architecture
  (:mod:`dyngrid_ros.core.cpu`: on x86-64, x86-64-v4, x86-64-v3 and the
  baseline), into the extension modules ``dyngrid_ros.core._kernels_np<N>``
  (the baseline) and ``_kernels_np<N>_<level>`` (N the major version of the
  numpy it is built against: numpy 1's does not load in numpy 2). A process
  takes the best one its processor runs, so a package built on one machine
  runs them on any other of the same architecture. It never imports numba,
  whose code generator is most of a JIT process's memory; the per-cell
  functions are then plain Python (only the kernels run, compiled).
- **just in time**: numba compiles each kernel for its signature when its
  module is imported and keeps the code in its cache (:func:`cache_dir`).

``DYNGRID_KERNELS`` picks: ``auto`` (the default) takes the extension when
it was built from this very source (a digest of it is compiled into it,
:func:`build_digest`), else numba, with a one-line
warning if the extension is there but stale; ``aot`` requires the
extension; ``jit`` takes numba. :data:`MODE` says which one this process
uses. A bad value, or ``aot`` without a current extension, ends the process
with one line (SystemExit) when this module is imported.

A kernel takes exactly the types of its signature, either way: C-contiguous
arrays of the stated dtype and dimensions, int64 and float64 numbers and
booleans (numba's JIT refuses others with a TypeError; the extension would
misread an array of another dtype of the same size).
"""

from __future__ import annotations

import hashlib
import importlib
import os
import sys
import tempfile
from typing import Any, Callable

from dyngrid_ros.core import cpu
import numpy as np

__all__ = ['ENV', 'KERNELS', 'MODE', 'MODES', 'build_digest', 'cache_dir', 'describe',
           'extension_name', 'extension_names', 'kernel', 'njit', 'source_files']

#: The environment variable that picks the kernels, and its values.
ENV = 'DYNGRID_KERNELS'
MODES = ('auto', 'aot', 'jit')

_PACKAGE = os.path.dirname(os.path.abspath(__file__))

#: Every kernel defined so far, by its exported name (``<module>__<function>``):
#: numba's function for it (JIT) or its Python function, and its signature. What
#: :func:`dyngrid_ros.core.aot.build` compiles.
KERNELS: dict[str, tuple[Callable[..., Any], str]] = {}


def source_files() -> list[str]:
    """
    Give the modules a build compiles: those that define kernels, and how it compiles them.

    This one, ``sonar.py``, every one of ``rules/``, ``aot.py`` (the build)
    and ``cpu.py`` (the instruction sets compiled for).
    """
    rules = os.path.join(_PACKAGE, 'rules')
    names = ('kernels.py', 'aot.py', 'cpu.py', 'sonar.py')
    return [os.path.join(_PACKAGE, name) for name in names] + [
        os.path.join(rules, name) for name in sorted(os.listdir(rules)) if name.endswith('.py')]


def build_digest() -> int:
    """
    Give a digest (63 bits) of :func:`source_files`: of the source alone.

    Any change to one of the files makes an extension built before it stale.
    Nothing of the build machine goes in: an extension built on one machine
    is current on any other.
    """
    digest = hashlib.sha256()
    for path in source_files():
        with open(path, 'rb') as source:
            digest.update(os.path.relpath(path, _PACKAGE).encode() + b'\0' + source.read())
    return int.from_bytes(digest.digest()[:8], 'little') >> 1


def extension_name(numpy_version: str = np.__version__, suffix: str = '') -> str:
    """Give the name of the extension built against numpy ``numpy_version`` for ``suffix``."""
    return cpu.module_name(numpy_version.split('.')[0], suffix)


def extension_names() -> list[str]:
    """
    Give the extension modules this process may take, best first.

    For each instruction set this processor runs (:func:`cpu.runnable`), the
    build against this numpy, and on numpy 1 the build against numpy 2
    after them (numpy 2's loads in numpy 1 too).
    """
    versions = [np.__version__] + (['2'] if int(np.__version__.split('.')[0]) < 2 else [])
    return [extension_name(version, target.suffix)
            for version in versions for target in cpu.runnable()]


def _extension() -> tuple[Any, str, bool]:
    """
    Give the best extension module this processor runs, if built from this source.

    Else None and why not, and whether one is there but stale.
    """
    for name in extension_names():
        try:
            module = importlib.import_module(f'dyngrid_ros.core.{name}')
        except ImportError:
            continue
        if module.build_digest() != build_digest():
            return None, (f'the compiled kernels ({os.path.basename(module.__file__)}) are '
                          'older than their source: rebuild the package (make kernels, pip '
                          'install, colcon build)'), True
        return module, '', False
    return None, 'the package was built without its compiled kernels', False


def _mode() -> tuple[str, Any, str]:
    # A bad setting ends the process with one line: nothing could run without kernels.
    requested = os.environ.get(ENV) or 'auto'
    if requested not in MODES:
        raise SystemExit(f'dyngrid_ros: error: {ENV}={requested!r} is not allowed: expected '
                         f'one of {", ".join(MODES)}')
    if requested == 'jit':
        return 'jit', None, f'{ENV}=jit'
    module, why, stale = _extension()
    if module is not None:
        return 'aot', module, ''
    if requested == 'aot':
        raise SystemExit(f'dyngrid_ros: error: {ENV}=aot but {why}')
    if stale:
        print(f'dyngrid_ros: {why}; running them with numba JIT', file=sys.stderr)
    return 'jit', None, why


#: ``'aot'`` or ``'jit'``: how this process runs its kernels.
MODE, _AOT, _WHY = _mode()
# False while aot.build() defines the kernels: pycc compiles them, not the JIT.
_compile_at_import = True


def describe() -> str:
    """Say in a few words which kernels this process runs (for the node's log)."""
    if MODE == 'aot':
        return f'compiled ahead of time ({_AOT.__name__})'
    return f'numba JIT ({_WHY})'


def cache_dir() -> str:
    """
    Give the directory where numba keeps the kernels it compiles (JIT).

    Under ``NUMBA_CACHE_DIR`` if set, else under ``dyngrid_ros/numba`` in the
    user's cache directory (``XDG_CACHE_HOME``, default ``~/.cache``), or the
    temporary directory if that cannot be written; never in the package, so a
    read-only installation works. The last part of the path is numba's
    version and :func:`build_digest`: numba checks only the file of a
    compiled function, not those of the functions it calls (``rules.base``'s
    ``published_value``), so a change of any module with kernels starts a
    fresh cache.
    """
    import numba
    key = f'{numba.__version__}-{build_digest():016x}'
    roots = [os.environ.get('NUMBA_CACHE_DIR')]
    if not roots[0]:
        user = os.environ.get('XDG_CACHE_HOME') or os.path.join(os.path.expanduser('~'), '.cache')
        roots = [os.path.join(user, 'dyngrid_ros', 'numba'),
                 os.path.join(tempfile.gettempdir(), f'dyngrid_ros-numba-{os.getuid()}')]
    for root in roots:
        path = os.path.join(root, key)
        try:
            os.makedirs(path, exist_ok=True)
        except OSError:
            continue
        if os.access(path, os.W_OK):
            return path
    return os.path.join(roots[-1], key)


_numba = None


def _jit() -> Any:
    """Give numba, its cache pointed at :func:`cache_dir` (before any function is compiled)."""
    global _numba
    if _numba is None:
        import numba
        numba.config.CACHE_DIR = cache_dir()
        _numba = numba
    return _numba


if MODE == 'jit':
    _jit()


def njit(function: Callable[..., Any] | None = None, **options: Any) -> Any:
    """
    Decorate a per-cell function that kernels call: numba compiles it, with its cache.

    The function stays as it is when the kernels are compiled ahead of time.
    ``options`` go to numba (``error_model='numpy'``).
    """
    def decorate(f: Callable[..., Any]) -> Any:
        return f if MODE == 'aot' else _jit().njit(cache=True, **options)(f)
    return decorate if function is None else decorate(function)


def kernel(signature: str, **options: Any) -> Callable[[Callable[..., Any]], Any]:
    """
    Decorate a kernel: a loop that Python calls, with its exact numba ``signature``.

    Gives the extension's compiled function when the kernels are compiled
    ahead of time, else numba's, compiled (or loaded from the cache) now for
    ``signature`` only. ``options`` go to numba (``error_model='numpy'``).
    """
    def decorate(f: Callable[..., Any]) -> Any:
        name = f'{f.__module__.rsplit(".", 1)[-1]}__{f.__name__}'
        if MODE == 'aot':
            KERNELS[name] = (f, signature)
            return getattr(_AOT, name)
        dispatcher = _jit().njit(cache=True, **options)(f)
        KERNELS[name] = (dispatcher, signature)
        if _compile_at_import:
            dispatcher.compile(signature)
            dispatcher.disable_compile()
        return dispatcher
    return decorate


if __name__ == '__main__':
    print(f'dyngrid_ros kernels: {describe()}')
