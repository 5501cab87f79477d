"""Differential-equation rule: paper §2.2, eq. 1–2."""

from __future__ import annotations

from dataclasses import dataclass

from dyngrid_ros.params import param, ParamSet
from dyngrid_ros.rules.base import Rule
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
    gives_belief = True

    def _allocate(self) -> None:
        self.e = self._state('e', (), np.float64, 0.0)
        # The sequence term's memory: the signed length of the current run of
        # same-sign observations, capped at +-seq_length (0 before the first).
        # Kept as float64, not int16: mixed-type numpy calls cost twice as much
        # on the hot path, and small integers are exact in a double.
        self.run = self._state('run', (), np.float64, 0.0)
        self._n = float(self.params.seq_length)
        # The factor |obs| speed / n of each observation value seen alone, by value.
        self._gains: dict[float, float] = {}

    def _update(self, cells: np.ndarray, obs: float | np.ndarray) -> bool | None:
        p = self.params
        n = p.seq_length
        run = self.run[cells]
        e = self.e[cells]
        if isinstance(obs, float):
            # A run (|run| >= 1 after any reading) is a known cell's.
            known = np.count_nonzero(run) == len(run)
            self._step(e, run, obs)
            self.e[cells] = e
            self.run[cells] = run
            self._belief_now = e
            return known
        obs = np.asarray(obs, dtype=np.float64)
        positive = obs > 0
        same = np.where(positive, run > 0, run < 0)
        length = np.where(same, np.minimum(np.abs(run) + 1, n), 1)
        run = np.where(positive, length, -length).astype(np.float64)
        sat = np.where(positive, 1.0 - e, 1.0 + e)              # eq. 2
        e += obs * sat * length * (p.speed / n)                 # eq. 1
        np.minimum(e, 1.0, out=e)
        np.maximum(e, -1.0, out=e)
        self.e[cells] = e
        self.run[cells] = run
        self._belief_now = e
        return None

    def _step(self, e: np.ndarray, run: np.ndarray, obs: float) -> None:
        """Eq. 1–2 in place on gathered states, for one observation value."""
        n = self._n
        gain = self._gains.get(obs)
        if gain is None:
            gain = abs(obs) * self.params.speed / self.params.seq_length
            if len(self._gains) < 64:
                self._gains[obs] = gain
        # seq = |run| / n; the sign of run equals the sign of obs, so
        # obs |run| = |obs| run.
        if obs > 0:
            np.maximum(run, 0.0, out=run)                       # a contradiction restarts
            run += 1.0
            np.minimum(run, n, out=run)
            sat = np.subtract(1.0, e)                           # eq. 2, |E_max - e|
        else:
            np.minimum(run, 0.0, out=run)
            run -= 1.0
            np.maximum(run, -n, out=run)
            sat = np.add(e, 1.0)                                # |E_min - e|
        sat *= run
        sat *= gain
        e += sat                                                # eq. 1
        # e moves towards the bound of obs's sign by at most the distance to it.
        if obs > 0:
            np.minimum(e, 1.0, out=e)
        else:
            np.maximum(e, -1.0, out=e)

    @property
    def forgets(self) -> bool:
        return self.params.forgetting < 1.0

    def _forget(self) -> None:
        self.e *= self.params.forgetting

    def _at_initial(self) -> np.ndarray:
        return self._near_zero(self.e)

    def belief(self) -> np.ndarray:
        return self.e.copy()
