"""
The instruction sets the kernels are compiled for, and which of them this processor runs.

The build (``setup.py``, :mod:`dyngrid_ros.core.aot`) compiles the
kernels once per instruction set of :func:`targets`, for the build machine's
architecture and not for its processor: on x86-64, the psABI levels
x86-64-v4 (AVX-512), x86-64-v3 (AVX2, FMA) and the baseline every x86-64
processor runs; on any other architecture, its baseline only. A process
takes the best one its processor runs (:func:`runnable`): a package built on
a buildfarm or in a container runs its compiled kernels on any robot of the
same architecture.

Why three: the cone of a 5 m echo takes 1.6 times as long with the baseline's
SSE2 as with AVX-512, and 1.3 times with AVX2 (docs/speed.md, "Where the
kernels run"). Each level costs the build about 30 s.

This module uses the standard library only: ``setup.py`` loads it by its
path to name the extension modules before anything is built.
"""

from __future__ import annotations

import platform
from typing import NamedTuple

__all__ = ['CPUINFO', 'LEVELS', 'Target', 'cpu_flags', 'module_name', 'runnable', 'targets']

#: Where Linux lists the processor's features (the ``flags`` line on x86).
CPUINFO = '/proc/cpuinfo'

#: The x86-64 levels (the x86-64 psABI's microarchitecture levels) the kernels are
#: compiled for, best first: the name of the extension module's suffix, LLVM's name of
#: the level, and the ``/proc/cpuinfo`` flags a processor needs to run it (``pni`` is
#: SSE3, ``abm`` LZCNT, ``lahf_lm`` LAHF/SAHF).
LEVELS: tuple[tuple[str, str, frozenset[str]], ...] = (
    ('x86_64_v4', 'x86-64-v4', frozenset(
        'avx512f avx512bw avx512cd avx512dq avx512vl avx avx2 bmi1 bmi2 f16c fma abm movbe '
        'xsave cx16 lahf_lm popcnt pni sse4_1 sse4_2 ssse3'.split())),
    ('x86_64_v3', 'x86-64-v3', frozenset(
        'avx avx2 bmi1 bmi2 f16c fma abm movbe xsave cx16 lahf_lm popcnt pni sse4_1 sse4_2 '
        'ssse3'.split())),
)

_X86_64 = ('x86_64', 'amd64')


class Target(NamedTuple):
    """One instruction set of the kernels."""

    #: The extension module's suffix ('' for the architecture's baseline).
    suffix: str
    #: LLVM's name of the instruction set ('' for the baseline: pycc's default).
    cpu: str
    #: The ``/proc/cpuinfo`` flags a processor needs to run it.
    flags: frozenset[str]


def targets(machine: str | None = None) -> list[Target]:
    """Give the instruction sets compiled for an architecture (``platform.machine()``)."""
    machine = (machine or platform.machine()).lower()
    levels = [Target(*level) for level in LEVELS] if machine in _X86_64 else []
    return levels + [Target('', '', frozenset())]


def cpu_flags(path: str | None = None) -> frozenset[str] | None:
    """Give this processor's features (the ``flags`` of ``/proc/cpuinfo``), None where unknown."""
    try:
        with open(path or CPUINFO) as info:
            for line in info:
                key, _, value = line.partition(':')
                if key.strip() == 'flags':
                    return frozenset(value.split())
    except OSError:
        pass
    return None


def runnable(machine: str | None = None, flags: frozenset[str] | None = None) -> list[Target]:
    """
    Give the instruction sets of :func:`targets` this processor runs, best first.

    ``flags`` defaults to :func:`cpu_flags`; where they are unknown (another
    system than Linux), the baseline only.
    """
    flags = cpu_flags() if flags is None else flags
    return [target for target in targets(machine)
            if not target.flags or (flags is not None and target.flags <= flags)]


def module_name(numpy_major: str | int, suffix: str = '') -> str:
    """Give the name of the extension module built against numpy ``numpy_major`` for ``suffix``."""
    return f'_kernels_np{numpy_major}' + (f'_{suffix}' if suffix else '')
