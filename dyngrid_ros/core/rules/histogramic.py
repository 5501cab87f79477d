"""Borenstein's histogramic grid: paper §3.4, eq. 11."""

from __future__ import annotations

from dataclasses import dataclass
import math

from dyngrid_ros.core.kernels import kernel, njit
from dyngrid_ros.core.params import param, ParamSet
from dyngrid_ros.core.rules.base import (checked_cell, observation, published_value, Rule, UNKNOWN)
import numpy as np

__all__ = ['Histogramic', 'HistogramicParams', 'belief_of', 'step']


@dataclass(frozen=True)
class HistogramicParams(ParamSet):
    """Certainty-value range and the increments of Borenstein & Koren (1991)."""

    prefix = 'histogramic'

    cv_max: int = param(15, 'largest certainty value CV', low=1, high=10000)
    increment: int = param(3, 'CV increase for a surface reading', low=1, high=10000)
    decrement: int = param(1, 'CV decrease for an emptiness reading', low=1, high=10000)
    decay: float = param(1.0, 'forgetting step: CV = floor(CV * decay) (1 = no forgetting)',
                         low=0.0, high=1.0, low_open=True)


@njit
def step(cv: int, o: float, cv_max: int, increment: int, decrement: int) -> int:
    """Eq. 11: CV up by ``increment`` for surface evidence, down by ``decrement``; clamped."""
    cv = cv + increment if o > 0 else cv - decrement
    return min(max(cv, 0), cv_max)


@njit
def belief_of(cv: int, cv_max: int) -> float:
    """2 CV / cv_max - 1, divided last so that CV = cv_max gives exactly 1."""
    return cv * 2.0 / cv_max - 1.0


@kernel('void(intp[::1], float64[::1], int32[::1], int8[::1], int64, int64, int64)')
def update_cells(cells, obs, cv, published, cv_max, increment, decrement):
    """Apply ``obs`` to ``cells`` in order (see ``rules.base``)."""
    for i in range(cells.shape[0]):
        c = checked_cell(cells, i, published.shape[0])
        cv[c] = step(cv[c], observation(obs, i), cv_max, increment, decrement)
        published[c] = published_value(belief_of(cv[c], cv_max))


@kernel('void(int32[::1], int8[::1], int64, float64)')
def forget_cells(cv, published, cv_max, decay):
    """CV = floor(CV decay) for every known cell (any decay < 1 makes progress); 0 is unknown."""
    for c in range(cv.shape[0]):
        cv[c] = math.floor(cv[c] * decay)       # an unknown cell's 0 stays 0
        known = published[c] != UNKNOWN and cv[c] != 0
        published[c] = published_value(belief_of(cv[c], cv_max)) if known else UNKNOWN


class Histogramic(Rule):
    """Integer certainty value CV in [0, cv_max]; belief 2 CV / cv_max - 1."""

    name = 'histogramic'
    Params = HistogramicParams

    def _allocate(self) -> None:
        self.cv = self._state('cv', (), np.int32, 0)

    def _update(self, cells: np.ndarray, obs: np.ndarray) -> None:
        p = self.params
        update_cells(cells, obs, self.cv, self.published, p.cv_max, p.increment, p.decrement)

    @property
    def forgets(self) -> bool:
        return self.params.decay < 1.0

    def _forget(self) -> None:
        forget_cells(self.cv, self.published, self.params.cv_max, self.params.decay)

    def belief(self) -> np.ndarray:
        return self.cv * 2.0 / self.params.cv_max - 1.0
