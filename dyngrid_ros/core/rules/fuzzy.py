"""Fuzzy-set rule with a choice of union operator: paper §3.3, eq. 8–10."""

from __future__ import annotations

from dataclasses import dataclass

from dyngrid_ros.core.kernels import kernel, njit
from dyngrid_ros.core.params import param, ParamSet
from dyngrid_ros.core.rules.base import (checked_cell, decay_pair, observation, published_value,
                                         Rule)
import numpy as np

__all__ = ['Fuzzy', 'FuzzyParams', 'UNIONS', 'step', 'union']

#: The union operators, in the order of their codes (the kernels take the code).
UNIONS = ('algebraic_sum', 'bounded_sum', 'max', 'weighted_average')
ALGEBRAIC_SUM, BOUNDED_SUM, MAX, WEIGHTED_AVERAGE = range(len(UNIONS))


@dataclass(frozen=True)
class FuzzyParams(ParamSet):
    """Membership of one reading and the union operator."""

    prefix = 'fuzzy'

    k_occ: float = param(0.7, 'occupied membership of a surface reading', low=0.0, high=1.0,
                         low_open=True)
    k_emp: float = param(0.7, 'empty membership of an emptiness reading', low=0.0, high=1.0,
                         low_open=True)
    union: str = param('algebraic_sum', 'fuzzy union operator', choices=UNIONS)
    weight: float = param(0.3, 'weight of the new reading in weighted_average (Oriolo 1998)',
                          low=0.0, high=1.0, low_open=True)
    decay: float = param(1.0, 'forgetting step: both memberships *= decay (1 = no forgetting)',
                         low=0.0, high=1.0, low_open=True)


@njit
def union(a: float, b: float, kind: int, weight: float) -> float:
    """Give A ∪ B of a stored membership ``a`` and the reading's ``b``, by the union ``kind``."""
    if kind == ALGEBRAIC_SUM:
        return a + b - a * b                            # eq. 9
    if kind == BOUNDED_SUM:
        return min(1.0, a + b)                          # eq. 10
    if kind == MAX:
        return max(a, b)
    return (1.0 - weight) * a + weight * b              # weighted_average


@njit
def step(mu_e: float, mu_o: float, o: float, k_occ: float, k_emp: float, kind: int,
         weight: float) -> tuple[float, float]:
    """
    Eq. 8 for one observation ``o``: each set takes the union with the reading's membership.

    The reading's are (mu_E, mu_O) = (0, ``k_occ`` |o|) for o > 0 and
    (``k_emp`` |o|, 0) for o < 0.
    """
    eps_k = k_emp * abs(o) if o < 0 else 0.0
    o_k = k_occ * abs(o) if o > 0 else 0.0
    return union(mu_e, eps_k, kind, weight), union(mu_o, o_k, kind, weight)


@kernel(
    'void(intp[::1], float64[::1], float64[::1], float64[::1], int8[::1], '
    'float64, float64, int64, float64)')
def update_cells(cells, obs, mu_empty, mu_occupied, published, k_occ, k_emp, kind, weight):
    """Apply ``obs`` to ``cells`` in order (see ``rules.base``)."""
    for i in range(cells.shape[0]):
        c = checked_cell(cells, i, published.shape[0])
        mu_empty[c], mu_occupied[c] = step(mu_empty[c], mu_occupied[c], observation(obs, i),
                                           k_occ, k_emp, kind, weight)
        published[c] = published_value(mu_occupied[c] - mu_empty[c])


class Fuzzy(Rule):
    """Memberships (mu_E, mu_O) of the empty and occupied sets; belief mu_O - mu_E."""

    name = 'fuzzy'
    Params = FuzzyParams

    def _allocate(self) -> None:
        self.mu_empty = self._state('mu_empty', (), np.float64, 0.0)
        self.mu_occupied = self._state('mu_occupied', (), np.float64, 0.0)
        self._union = UNIONS.index(self.params.union)

    def _update(self, cells: np.ndarray, obs: np.ndarray) -> None:
        p = self.params
        update_cells(cells, obs, self.mu_empty, self.mu_occupied, self.published, p.k_occ,
                     p.k_emp, self._union, p.weight)

    @property
    def forgets(self) -> bool:
        return self.params.decay < 1.0

    def _forget(self) -> None:
        decay_pair(self.mu_empty, self.mu_occupied, self.published, self.params.decay)

    def belief(self) -> np.ndarray:
        # O - F with O = mu_O (1 - mu_E) and F = mu_E (1 - mu_O).
        return self.mu_occupied - self.mu_empty
