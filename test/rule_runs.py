"""
Seeded series of readings through every rule, as this process's kernels run them.

What the kernel tests compare between processes that run the kernels in
different ways (``DYNGRID_KERNELS``), through the rules' public surface: the
belief and the known mask after every event. Run as a script, it writes
them to an ``.npz`` file::

    DYNGRID_KERNELS=aot python test/rule_runs.py out.npz
"""

from __future__ import annotations

import sys

from dyngrid_ros.core.rules import CELL_RULES, make_rule
import numpy as np
from rule_cases import N_CELLS, VARIANTS


def seeded_series(seed: int = 3, length: int = 60) -> list:
    """Give a random series of readings (cells, obs) and forgetting steps (None)."""
    rng = np.random.default_rng(seed)
    series = []
    for _ in range(length):
        if rng.random() < 0.2:
            series.append(None)
            continue
        cells = rng.permutation(N_CELLS)[:rng.integers(1, N_CELLS + 1)].astype(np.intp)
        if rng.random() < 0.5:
            obs = float(rng.choice([-1.0, 1.0]))
        else:
            obs = rng.uniform(-1.0, 1.0, len(cells))
            obs[np.abs(obs) < 1e-3] = 0.5
        series.append((cells, obs))
    return series


def runs() -> dict[str, np.ndarray]:
    """Give, for every rule and parameter set, the belief and known mask after every event."""
    out = {}
    series = seeded_series()
    for rule in CELL_RULES:
        for k, values in enumerate(VARIANTS[rule]):
            cell = make_rule(rule, N_CELLS, values)
            beliefs, known = [], []
            for event in series:
                if event is None:
                    cell.forget()
                else:
                    cell.update(*event)
                beliefs.append(cell.belief().copy())
                known.append(cell.known.copy())
            out[f'{rule}.{k}.belief'] = np.array(beliefs)
            out[f'{rule}.{k}.known'] = np.array(known)
    return out


if __name__ == '__main__':
    from dyngrid_ros.core import kernels
    np.savez(sys.argv[1], mode=np.array(kernels.MODE), **runs())
