"""
Compile the kernels ahead of time: what ``setup.py``'s ``build_ext`` runs.

``python -m dyngrid_ros.core.aot PATHS`` (``PATHS`` a JSON object: the file
of each extension module by the suffix of its instruction set,
:func:`dyngrid_ros.core.cpu.targets`) compiles every kernel of the package
into each, with ``DYNGRID_KERNELS=jit`` and before any module with kernels
is imported. numba.pycc compiles each kernel for its signature through
numba's function for it, so that the options (``error_model``) are the
JIT's.

numba has announced the removal of numba.pycc (it warns at import):
``test/core/test_kernels.py`` fails, naming it, on a numba without it, and
:func:`build` says so in one line.
"""

from __future__ import annotations

import json
import os
import sys
from typing import Any, Callable
import warnings

from dyngrid_ros.core import cpu, kernels

__all__ = ['BuildError', 'build']


class BuildError(RuntimeError):
    """The kernels cannot be compiled here: one line that says why and what to do."""


def build(paths: dict[str, str]) -> None:
    """
    Compile every kernel ahead of time into an extension module per instruction set.

    ``paths`` gives the file of each one, by the suffix of its
    :func:`cpu.targets` ('' the architecture's baseline). Each module also
    gives :func:`kernels.build_digest` back at import. Raises BuildError
    when numba has no numba.pycc or ``paths`` names another architecture's
    instruction set; numba's own errors (no C compiler) as numba raises them.
    """
    if kernels.MODE != 'jit' or 'dyngrid_ros.core.sonar' in sys.modules:
        raise BuildError(f'build() needs {kernels.ENV}=jit, before any kernel is defined')
    by_suffix = {target.suffix: target for target in cpu.targets()}
    unknown = sorted(set(paths) - set(by_suffix))
    if unknown:
        raise BuildError(f'no instruction set {unknown[0]!r} on this architecture: expected '
                         f'one of {sorted(by_suffix)}')
    import numba
    try:
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')     # numba's notice that pycc will go
            from numba.pycc import CC
    except ImportError as error:
        raise BuildError(
            f'numba {numba.__version__} has no numba.pycc ({error}) to compile the kernels '
            'ahead of time: install a numba that has it (pyproject.toml), or build with '
            f'{kernels.ENV}=jit') from None
    from numba.core import sigutils

    kernels._compile_at_import = False
    import dyngrid_ros.core.rules  # noqa: F401 (every rule's kernels)
    import dyngrid_ros.core.sonar  # noqa: F401
    namespace: dict[str, Any] = {}
    exec(f'def build_digest():\n    return {kernels.build_digest()}\n', namespace)
    for suffix, path in paths.items():
        module = CC(os.path.basename(path).split('.')[0])
        module.output_dir, module.output_file = os.path.split(path)
        # An instruction set named, not this processor's: the module runs on any
        # processor that has it (cpu.runnable), wherever it was built.
        module.target_cpu = by_suffix[suffix].cpu
        for exported, (dispatcher, signature) in sorted(kernels.KERNELS.items()):
            args, _ = sigutils.normalize_signature(signature)
            module.export(exported, signature)(_forward(dispatcher, len(args)))
        module.export('build_digest', 'int64()')(namespace['build_digest'])
        module.compile()


def _forward(dispatcher: Any, n_args: int) -> Callable[..., Any]:
    """Give a function of ``n_args`` arguments that calls ``dispatcher`` with them."""
    args = ', '.join(f'a{i}' for i in range(n_args))
    namespace = {'dispatcher': dispatcher}
    exec(f'def forward({args}):\n    return dispatcher({args})\n', namespace)
    return namespace['forward']


if __name__ == '__main__':
    try:
        build(json.loads(sys.argv[1]))
    except BuildError as error:
        raise SystemExit(f'dyngrid_ros: error: {error}') from None
