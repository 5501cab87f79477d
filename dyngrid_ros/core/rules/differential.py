"""Differential-equation rule: paper §2.2, eq. 1–2."""

from __future__ import annotations

from dataclasses import dataclass

from dyngrid_ros.core.kernels import kernel, njit
from dyngrid_ros.core.params import param, ParamSet
from dyngrid_ros.core.rules.base import (checked_cell, observation, published_value, Rule, UNKNOWN,
                                         UNKNOWN_TOLERANCE)
import numpy as np

__all__ = ['Differential', 'DifferentialParams', 'step']


@dataclass(frozen=True)
class DifferentialParams(ParamSet):
    """Speed, the sequence term's run length, and the forgetting factor."""

    prefix = 'differential'

    speed: float = param(0.4, 'speed term: fraction of the way to certainty per reading',
                         low=0.0, high=1.0, low_open=True)
    seq_length: int = param(3, 'run of same-sign readings after which seq(t) = 1',
                            low=1, high=1000)
    forgetting: float = param(0.98, 'forgetting step: e *= forgetting', low=0.0, high=1.0,
                              low_open=True)


@njit
def step(e: float, run: int, o: float, speed: float, seq_length: int) -> tuple[float, int]:
    """
    One observation ``o`` on a cell with belief ``e`` and signed run length ``run``.

    ``run`` counts the consecutive observations of one sign ending with the
    last (its sign is theirs; 0 before the first), capped at ``seq_length``.
    """
    sign = 1 if o > 0 else -1
    length = min(abs(run) + 1, seq_length) if run * sign > 0 else 1
    seq = length / seq_length
    sat = abs(1.0 - e) if o > 0 else abs(-1.0 - e)      # eq. 2, |E_max - e| or |E_min - e|
    e = e + o * sat * seq * speed                       # eq. 1
    return min(max(e, -1.0), 1.0), sign * length


@kernel('void(intp[::1], float64[::1], float64[::1], int32[::1], int8[::1], float64, int64)')
def update_cells(cells, obs, e, run, published, speed, seq_length):
    """Apply ``obs`` to ``cells`` in order (see ``rules.base``)."""
    for i in range(cells.shape[0]):
        c = checked_cell(cells, i, published.shape[0])
        e[c], run[c] = step(e[c], run[c], observation(obs, i), speed, seq_length)
        published[c] = published_value(e[c])


@kernel('void(float64[::1], int32[::1], int8[::1], float64)')
def forget_cells(e, run, published, forgetting):
    """Apply e *= forgetting to every known cell; unknown again once |e| < tolerance."""
    for c in range(e.shape[0]):
        known = published[c] != UNKNOWN
        e[c] *= forgetting                      # an unknown cell's e = 0 stays 0
        if known and abs(e[c]) < UNKNOWN_TOLERANCE:
            e[c], run[c], known = 0.0, 0, False
        published[c] = published_value(e[c]) if known else UNKNOWN


class Differential(Rule):
    """Belief e in [-1, 1] (E_max = 1) with saturation and sequence terms."""

    name = 'differential'
    Params = DifferentialParams

    def _allocate(self) -> None:
        self.e = self._state('e', (), np.float64, 0.0)
        # The sequence term's memory: the signed length of the current run.
        self.run = self._state('run', (), np.int32, 0)

    def _update(self, cells: np.ndarray, obs: np.ndarray) -> None:
        p = self.params
        update_cells(cells, obs, self.e, self.run, self.published, p.speed, p.seq_length)

    @property
    def forgets(self) -> bool:
        return self.params.forgetting < 1.0

    def _forget(self) -> None:
        forget_cells(self.e, self.run, self.published, self.params.forgetting)

    def belief(self) -> np.ndarray:
        return self.e.copy()
