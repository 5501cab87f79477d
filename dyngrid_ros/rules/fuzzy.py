"""Fuzzy-set rule with a choice of union operator: paper §3.3, eq. 8–10."""

from __future__ import annotations

from dataclasses import dataclass

from dyngrid_ros.params import param, ParamSet
from dyngrid_ros.rules.base import Rule
import numpy as np

__all__ = ['Fuzzy', 'FuzzyParams', 'UNIONS']

UNIONS = ('algebraic_sum', 'bounded_sum', 'max', 'weighted_average')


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


class Fuzzy(Rule):
    """Memberships (mu_E, mu_O) of the empty and occupied sets; belief mu_O - mu_E."""

    name = 'fuzzy'
    Params = FuzzyParams
    gives_belief = True

    def _allocate(self) -> None:
        self.mu_empty = self._state('mu_empty', (), np.float64, 0.0)
        self.mu_occupied = self._state('mu_occupied', (), np.float64, 0.0)
        self._union = getattr(self, '_' + self.params.union)
        self._union_into = getattr(self, '_' + self.params.union + '_into')

    # Union operators A ∪ B on memberships a (stored) and b (the reading's).
    @staticmethod
    def _algebraic_sum(a: np.ndarray, b: float | np.ndarray) -> np.ndarray:
        return a + b - a * b                                    # eq. 9

    @staticmethod
    def _bounded_sum(a: np.ndarray, b: float | np.ndarray) -> np.ndarray:
        return np.minimum(1.0, a + b)                           # eq. 10

    @staticmethod
    def _max(a: np.ndarray, b: float | np.ndarray) -> np.ndarray:
        return np.maximum(a, b)

    def _weighted_average(self, a: np.ndarray, b: float | np.ndarray) -> np.ndarray:
        w = self.params.weight
        return (1.0 - w) * a + w * b

    # The same for one value b, computed with fewer temporaries in a (a
    # gathered copy, overwritten): the same operations in the same order.
    @staticmethod
    def _algebraic_sum_into(a: np.ndarray, b: float) -> np.ndarray:
        union = a + b
        a *= b
        union -= a                                              # eq. 9
        return union

    @staticmethod
    def _bounded_sum_into(a: np.ndarray, b: float) -> np.ndarray:
        a += b
        return np.minimum(a, 1.0, out=a)                        # eq. 10

    @staticmethod
    def _max_into(a: np.ndarray, b: float) -> np.ndarray:
        return np.maximum(a, b, out=a)

    def _weighted_average_into(self, a: np.ndarray, b: float) -> np.ndarray:
        w = self.params.weight
        a *= 1.0 - w
        a += w * b
        return a

    def _update(self, cells: np.ndarray, obs: float | np.ndarray) -> bool | None:
        p = self.params
        if isinstance(obs, float):
            if obs > 0:
                grows, other, k = self.mu_occupied, self.mu_empty, p.k_occ * abs(obs)
            else:
                grows, other, k = self.mu_empty, self.mu_occupied, p.k_emp * abs(obs)
            membership = grows[cells]
            # A membership > 0 is a known cell's.
            known = np.count_nonzero(membership) == len(membership)
            grown = self._union_into(membership, k)                         # eq. 8
            grows[cells] = grown
            if p.union == 'weighted_average':
                # The other set gets membership 0; only this union moves it.
                kept = self._union_into(other[cells], 0.0)
                other[cells] = kept
            else:
                kept = other[cells]
            # The belief mu_O - mu_E of the cells now.
            self._belief_now = grown - kept if obs > 0 else kept - grown
            return known
        obs = np.asarray(obs, dtype=np.float64)
        strength = np.abs(obs)
        k_o = np.where(obs > 0, p.k_occ * strength, 0.0)       # o^k, the reading's sets
        k_e = np.where(obs < 0, p.k_emp * strength, 0.0)       # eps^k
        occupied = self._union(self.mu_occupied[cells], k_o)                # eq. 8
        empty = self._union(self.mu_empty[cells], k_e)
        self.mu_occupied[cells] = occupied
        self.mu_empty[cells] = empty
        self._belief_now = occupied - empty
        return None

    @property
    def forgets(self) -> bool:
        return self.params.decay < 1.0

    def _forget(self) -> None:
        self.mu_empty *= self.params.decay
        self.mu_occupied *= self.params.decay

    def _at_initial(self) -> np.ndarray:
        return self._near_zero(self.mu_empty, self.mu_occupied, nonnegative=True)

    def belief(self) -> np.ndarray:
        # O - F with O = mu_O (1 - mu_E) and F = mu_E (1 - mu_O).
        return self.mu_occupied - self.mu_empty
