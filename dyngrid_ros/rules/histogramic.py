"""Borenstein's histogramic grid: paper §3.4, eq. 11."""

from __future__ import annotations

from dataclasses import dataclass

from dyngrid_ros.params import param, ParamSet
from dyngrid_ros.rules.base import Rule
import numpy as np

__all__ = ['Histogramic', 'HistogramicParams']


@dataclass(frozen=True)
class HistogramicParams(ParamSet):
    """Certainty-value range and the increments of Borenstein & Koren (1991)."""

    prefix = 'histogramic'

    cv_max: int = param(15, 'largest certainty value CV', low=1, high=10000)
    increment: int = param(3, 'CV increase for a surface reading', low=1, high=10000)
    decrement: int = param(1, 'CV decrease for an emptiness reading', low=1, high=10000)
    decay: float = param(1.0, 'forgetting step: CV = floor(CV * decay) (1 = no forgetting)',
                         low=0.0, high=1.0, low_open=True)


class Histogramic(Rule):
    """Integer certainty value CV in [0, cv_max]; belief 2 CV / cv_max - 1."""

    name = 'histogramic'
    Params = HistogramicParams

    def _allocate(self) -> None:
        # int16 holds cv_max + increment (<= 20000); a 16-bit state is also
        # what the grid publishes through a table of every value.
        self.cv = self._state('cv', (), np.int16, 0)
        self._decayed: np.ndarray | None = None

    def _update(self, cells: np.ndarray, obs: float | np.ndarray) -> bool | None:
        p = self.params
        cv = self.cv[cells]
        if isinstance(obs, float):
            # One sign for all cells: only one end of the range can be crossed.
            if obs > 0:
                cv += p.increment                                       # eq. 11
                np.minimum(cv, p.cv_max, out=cv)
            else:
                cv -= p.decrement
                np.maximum(cv, 0, out=cv)
        else:
            cv += np.where(obs > 0, p.increment, -p.decrement)
            np.clip(cv, 0, p.cv_max, out=cv)
        self.cv[cells] = cv
        # CV = 0 is both the initial state and where empty cells end up: no
        # shortcut for the known mask.
        return None

    @property
    def forgets(self) -> bool:
        return self.params.decay < 1.0

    def _forget(self) -> None:
        # Integer state: floor, so that any decay < 1 makes progress.
        if self._decayed is None:
            self._decayed = np.empty(self.n_cells, np.float64)
        decayed = np.multiply(self.cv, self.params.decay, out=self._decayed)
        np.floor(decayed, out=decayed)
        np.copyto(self.cv, decayed, casting='unsafe')

    def _at_initial(self) -> np.ndarray:
        at_zero = self._masks()[0]
        return np.equal(self.cv, 0, out=at_zero)

    def belief(self) -> np.ndarray:
        # Divide last so that CV = cv_max gives exactly 1.
        return self.cv * 2.0 / self.params.cv_max - 1.0
