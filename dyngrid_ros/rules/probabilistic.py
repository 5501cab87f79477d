"""Probabilistic (Bayes) rule in log-odds form: paper §3.1, eq. 3–5."""

from __future__ import annotations

from dataclasses import dataclass

from dyngrid_ros.params import param, ParamSet
from dyngrid_ros.rules.base import Rule
import numpy as np

__all__ = ['Probabilistic', 'ProbabilisticParams']


def logit(p: float | np.ndarray) -> float | np.ndarray:
    """Log of the probability ratio rho = p / (1 - p), eq. 4."""
    return np.log(p / (1.0 - p))


@dataclass(frozen=True)
class ProbabilisticParams(ParamSet):
    """Sensor model p(occ | obs) and the practical clamp of §3.1.2."""

    prefix = 'probabilistic'

    p_occ: float = param(0.7, 'p(occ | surface reading)', low=0.0, high=1.0,
                         low_open=True, high_open=True)
    p_free: float = param(0.3, 'p(occ | emptiness reading)', low=0.0, high=1.0,
                          low_open=True, high_open=True)
    delta: float = param(1e-7, 'probabilities are clamped to [delta, 1 - delta]',
                         low=0.0, high=0.5, low_open=True, high_open=True)
    decay: float = param(1.0, 'forgetting step: log-odds *= decay (1 = no forgetting)',
                         low=0.0, high=1.0, low_open=True)

    def _check_together(self) -> None:
        if not self.p_occ > 0.5 > self.p_free:
            self._refuse(f'probabilistic.p_occ={self.p_occ} and probabilistic.p_free='
                         f'{self.p_free} are not allowed: expected p_occ > 0.5 > p_free')


class Probabilistic(Rule):
    """Incremental Bayes rule on the log-odds L = logit(p); belief 2p - 1."""

    name = 'probabilistic'
    Params = ProbabilisticParams
    gives_belief = True

    def _allocate(self) -> None:
        p = self.params
        self.log_odds = self._state('log_odds', (), np.float64, 0.0)
        # rho_obs / rho_prior of eq. 5 in log form (rho_prior = 1 for p = 0.5),
        # with the reading's p clamped to [delta, 1 - delta] as well.
        self._l_max = float(logit(1.0 - p.delta))
        self._l_occ = min(float(logit(p.p_occ)), self._l_max)
        self._l_free = max(float(logit(p.p_free)), -self._l_max)
        # The step of each observation value seen alone (a scalar), by value.
        self._steps = {1.0: self._l_occ, -1.0: self._l_free}

    def _gradual_step(self, obs: float | np.ndarray) -> np.ndarray:
        """Log-odds step of gradual observations, clamped like the log-odds."""
        p = self.params
        obs = np.asarray(obs, dtype=np.float64)
        strength = np.abs(obs)
        # Gradual: p = 0.5 + |o| (p - 0.5), written to be exact for |o| = 1.
        prob = np.where(obs > 0, p.p_occ, p.p_free) * strength
        prob += 0.5 * (1.0 - strength)
        step = logit(prob)
        return np.clip(step, -self._l_max, self._l_max)

    def _update(self, cells: np.ndarray, obs: float | np.ndarray) -> bool | None:
        l_max = self._l_max
        value = self.log_odds[cells]
        if isinstance(obs, float):
            step = self._steps.get(obs)
            if step is None:
                step = float(self._gradual_step(obs))
                if len(self._steps) < 64:
                    self._steps[obs] = step
            # L != 0 (the initial state) everywhere: every cell is known already.
            known = np.count_nonzero(value) == len(value)
            value += step                                     # eq. 5
            # p in [delta, 1 - delta]: a step of one sign can only cross that end.
            if step > 0:
                np.minimum(value, l_max, out=value)
            else:
                np.maximum(value, -l_max, out=value)
            self.log_odds[cells] = value
            self._belief_now = self._belief_of(value)
            return known
        value += self._gradual_step(obs)
        # minimum and maximum cost half of np.clip.
        np.minimum(value, l_max, out=value)
        np.maximum(value, -l_max, out=value)
        self.log_odds[cells] = value
        self._belief_now = self._belief_of(value)
        return None

    @property
    def forgets(self) -> bool:
        return self.params.decay < 1.0

    def _forget(self) -> None:
        self.log_odds *= self.params.decay

    def _at_initial(self) -> np.ndarray:
        return self._near_zero(self.log_odds)

    def belief(self) -> np.ndarray:
        return self._belief_of(self.log_odds)

    @staticmethod
    def _belief_of(log_odds: np.ndarray) -> np.ndarray:
        # 2 p - 1 with p = 1 / (1 + exp(-L)) is tanh(L / 2).
        belief = np.multiply(log_odds, 0.5)
        return np.tanh(belief, out=belief)
