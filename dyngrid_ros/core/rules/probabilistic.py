"""Probabilistic (Bayes) rule in log-odds form: paper §3.1, eq. 3–5."""

from __future__ import annotations

from dataclasses import dataclass
import math

from dyngrid_ros.core.kernels import kernel, njit
from dyngrid_ros.core.params import param, ParamSet
from dyngrid_ros.core.rules.base import (checked_cell, observation, published_value, Rule, UNKNOWN,
                                         UNKNOWN_TOLERANCE)
import numpy as np

__all__ = ['Probabilistic', 'ProbabilisticParams', 'belief_of', 'odds', 'observation_odds',
           'step']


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


#: rho_prior of eq. 5: the ratio of p = 0.5, every cell's before its first reading.
RHO_PRIOR = 1.0


@njit
def odds(p: float) -> float:
    """Give the probability ratio rho = p / (1 - p), eq. 4."""
    return p / (1.0 - p)


@njit
def observation_odds(o: float, p_occ: float, p_free: float, delta: float) -> float:
    """
    rho_obs of an observation ``o``: the ratio of p(occ | o), clamped to [delta, 1 - delta].

    Gradual evidence: p = 0.5 + |o| (p - 0.5), written to be exact for |o| = 1.
    """
    strength = abs(o)
    p = (p_occ if o > 0 else p_free) * strength + 0.5 * (1.0 - strength)
    return odds(min(max(p, delta), 1.0 - delta))


@njit
def step(rho: float, rho_obs: float, delta: float) -> float:
    """
    Apply the incremental Bayes rule, eq. 5, then clamp p to [delta, 1 - delta].

    rho_prior = 1 (p = 0.5 before any reading).
    """
    rho = rho_obs / RHO_PRIOR * rho                             # eq. 5
    return min(max(rho, odds(delta)), odds(1.0 - delta))


@njit
def belief_of(rho: float) -> float:
    """2 p - 1 with p = rho / (1 + rho)."""
    return (rho - 1.0) / (rho + 1.0)


@kernel('void(intp[::1], float64[::1], float64[::1], int8[::1], float64, float64, float64)')
def update_cells(cells, obs, rho, published, p_occ, p_free, delta):
    """Apply ``obs`` to ``cells`` in order (see ``rules.base``)."""
    for i in range(cells.shape[0]):
        c = checked_cell(cells, i, published.shape[0])
        rho[c] = step(rho[c], observation_odds(observation(obs, i), p_occ, p_free, delta), delta)
        published[c] = published_value(belief_of(rho[c]))


@kernel('void(float64[::1], int8[::1], float64)')
def forget_cells(rho, published, decay):
    """Decay the log-odds L = log rho of every known cell, L *= decay; unknown again near 0."""
    for c in range(rho.shape[0]):
        if published[c] == UNKNOWN:
            continue
        log_odds = math.log(rho[c]) * decay
        if abs(log_odds) < UNKNOWN_TOLERANCE:
            rho[c], published[c] = RHO_PRIOR, UNKNOWN
        else:
            rho[c] = math.exp(log_odds)
            published[c] = published_value(belief_of(rho[c]))


@kernel('float64[::1](float64[::1], float64[::1])')
def beliefs(rho, out):
    """Compute the belief of every cell into ``out``."""
    for c in range(rho.shape[0]):
        out[c] = belief_of(rho[c])
    return out


class Probabilistic(Rule):
    """
    Incremental Bayes rule on the probability ratio rho = p / (1 - p), eq. 5; belief 2p - 1.

    The same as the log-odds L = log rho of SPEC §3 (L = 0 is rho = 1), kept
    as the ratio so that neither the update nor the belief takes a logarithm.
    """

    name = 'probabilistic'
    Params = ProbabilisticParams

    def _allocate(self) -> None:
        self.rho = self._state('rho', (), np.float64, RHO_PRIOR)

    @property
    def log_odds(self) -> np.ndarray:
        """Give the log-odds L = log rho per cell (a new array)."""
        return np.log(self.rho)

    def _update(self, cells: np.ndarray, obs: np.ndarray) -> None:
        p = self.params
        update_cells(cells, obs, self.rho, self.published, p.p_occ, p.p_free, p.delta)

    @property
    def forgets(self) -> bool:
        return self.params.decay < 1.0

    def _forget(self) -> None:
        forget_cells(self.rho, self.published, self.params.decay)

    def belief(self) -> np.ndarray:
        return beliefs(self.rho, np.empty(self.n_cells))
