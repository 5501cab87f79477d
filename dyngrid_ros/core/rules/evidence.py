"""Dempster–Shafer evidence rule: paper §3.2, eq. 6–7."""

from __future__ import annotations

from dataclasses import dataclass

from dyngrid_ros.core.kernels import kernel, njit
from dyngrid_ros.core.params import param, ParamSet
from dyngrid_ros.core.rules.base import (checked_cell, decay_pair, observation, published_value,
                                         Rule)
import numpy as np

__all__ = ['Evidence', 'EvidenceParams', 'step']


@dataclass(frozen=True)
class EvidenceParams(ParamSet):
    """Masses of one reading and the clamp of §3.2.2."""

    prefix = 'evidence'

    m_occ: float = param(0.7, 'm(F) of a surface reading; its m(E) is 0',
                         low=0.0, high=1.0, low_open=True, high_open=True)
    m_emp: float = param(0.7, 'm(E) of an emptiness reading; its m(F) is 0',
                         low=0.0, high=1.0, low_open=True, high_open=True)
    delta: float = param(1e-7, 'stored masses are clamped to [delta, 1 - delta]',
                         low=0.0, high=0.5, low_open=True, high_open=True)
    decay: float = param(1.0, 'forgetting step: both masses *= decay (1 = no forgetting)',
                         low=0.0, high=1.0, low_open=True)


@njit
def step(m_e: float, m_f: float, o: float, m_occ: float, m_emp: float,
         delta: float) -> tuple[float, float]:
    """
    Dempster's rule, eq. 7 and its twin for F, for one observation ``o``.

    The cell holds the masses m(E) = ``m_e`` and m(F) = ``m_f``; the reading's
    are (0, ``m_occ`` |o|) for o > 0, (``m_emp`` |o|, 0) for o < 0. Each
    stored mass is then clamped to [delta, 1 - delta].
    """
    o_e = m_emp * abs(o) if o < 0 else 0.0
    o_f = m_occ * abs(o) if o > 0 else 0.0
    o_ef = 1.0 - o_e - o_f                              # eq. 6, the reading's m(E, F)
    m_ef = 1.0 - m_e - m_f                              # and the cell's
    k = 1.0 - m_e * o_f - m_f * o_e                     # Dempster's normalisation
    new_e = (m_e * o_e + m_e * o_ef + m_ef * o_e) / k   # eq. 7
    new_f = (m_f * o_f + m_f * o_ef + m_ef * o_f) / k
    return min(max(new_e, delta), 1.0 - delta), min(max(new_f, delta), 1.0 - delta)


@kernel(
    'void(intp[::1], float64[::1], float64[::1], float64[::1], int8[::1], '
    'float64, float64, float64)')
def update_cells(cells, obs, m_empty, m_full, published, m_occ, m_emp, delta):
    """Apply ``obs`` to ``cells`` in order (see ``rules.base``)."""
    for i in range(cells.shape[0]):
        c = checked_cell(cells, i, published.shape[0])
        m_empty[c], m_full[c] = step(m_empty[c], m_full[c], observation(obs, i), m_occ, m_emp,
                                     delta)
        published[c] = published_value(m_full[c] - m_empty[c])


class Evidence(Rule):
    """Cell state (m(E), m(F)); m(E, F) = 1 - m(E) - m(F), eq. 6. Belief m(F) - m(E)."""

    name = 'evidence'
    Params = EvidenceParams

    def _allocate(self) -> None:
        self.m_empty = self._state('m_empty', (), np.float64, 0.0)
        self.m_full = self._state('m_full', (), np.float64, 0.0)

    def _update(self, cells: np.ndarray, obs: np.ndarray) -> None:
        p = self.params
        update_cells(cells, obs, self.m_empty, self.m_full, self.published, p.m_occ, p.m_emp,
                     p.delta)

    @property
    def forgets(self) -> bool:
        return self.params.decay < 1.0

    def _forget(self) -> None:
        decay_pair(self.m_empty, self.m_full, self.published, self.params.decay)

    def belief(self) -> np.ndarray:
        return self.m_full - self.m_empty
