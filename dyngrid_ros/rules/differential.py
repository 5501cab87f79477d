"""Differential-equation rule: paper §2.2, eq. 1–2."""

from __future__ import annotations

from dataclasses import dataclass

from dyngrid_ros.params import param, ParamSet
from dyngrid_ros.rules.base import Rule, UNKNOWN_TOLERANCE
import numpy as np

__all__ = ['Differential', 'DifferentialParams']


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


class Differential(Rule):
    """Belief e in [-1, 1] (E_max = 1) with saturation and sequence terms."""

    name = 'differential'
    Params = DifferentialParams

    def _allocate(self) -> None:
        self.e = self._state('e', (), np.float64, 0.0)
        # Run length, capped at seq_length, and sign of the last observation.
        self.run = self._state('run', (), np.int16, 0)
        self.last = self._state('last', (), np.int8, 0)

    def _update(self, cells: np.ndarray, obs: float | np.ndarray) -> None:
        p = self.params
        positive = obs > 0
        sign = np.where(positive, 1, -1).astype(np.int8)
        run = np.where(self.last[cells] == sign, self.run[cells] + 1, 1)
        np.minimum(run, p.seq_length, out=run)
        e = self.e[cells]
        sat = np.where(positive, np.abs(1.0 - e), np.abs(-1.0 - e))     # eq. 2
        seq = run * (1.0 / p.seq_length)
        e += obs * sat * seq * p.speed                                   # eq. 1
        np.clip(e, -1.0, 1.0, out=e)
        self.e[cells] = e
        self.run[cells] = run
        self.last[cells] = sign

    @property
    def forgets(self) -> bool:
        return True

    def _forget(self) -> None:
        self.e *= self.params.forgetting

    def _at_initial(self) -> np.ndarray:
        return np.abs(self.e) < UNKNOWN_TOLERANCE

    def belief(self) -> np.ndarray:
        return self.e
