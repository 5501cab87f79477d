"""Dempster–Shafer evidence rule: paper §3.2, eq. 6–7."""

from __future__ import annotations

from dataclasses import dataclass

from dyngrid_ros.params import param, ParamSet
from dyngrid_ros.rules.base import Rule, UNKNOWN_TOLERANCE
import numpy as np

__all__ = ['Evidence', 'EvidenceParams']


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


class Evidence(Rule):
    """Cell state (m(E), m(F)); m(E, F) = 1 - m(E) - m(F), eq. 6. Belief m(F) - m(E)."""

    name = 'evidence'
    Params = EvidenceParams

    def _allocate(self) -> None:
        self.m_empty = self._state('m_empty', (), np.float64, 0.0)
        self.m_full = self._state('m_full', (), np.float64, 0.0)

    def _update(self, cells: np.ndarray, obs: float | np.ndarray) -> None:
        p = self.params
        strength = np.abs(obs)
        # The reading's masses (o_e, o_f) and its ignorance o_ef.
        o_e = np.where(obs < 0, p.m_emp * strength, 0.0)
        o_f = np.where(obs > 0, p.m_occ * strength, 0.0)
        o_ef = 1.0 - o_e - o_f
        m_e = self.m_empty[cells]
        m_f = self.m_full[cells]
        m_ef = 1.0 - m_e - m_f
        k = 1.0 - m_e * o_f - m_f * o_e                         # normalisation, eq. 7
        new_e = (m_e * o_e + m_e * o_ef + m_ef * o_e) / k       # eq. 7
        new_f = (m_f * o_f + m_f * o_ef + m_ef * o_f) / k       # its twin for F
        self.m_empty[cells] = np.clip(new_e, p.delta, 1.0 - p.delta)
        self.m_full[cells] = np.clip(new_f, p.delta, 1.0 - p.delta)

    @property
    def forgets(self) -> bool:
        return self.params.decay < 1.0

    def _forget(self) -> None:
        self.m_empty *= self.params.decay
        self.m_full *= self.params.decay

    def _at_initial(self) -> np.ndarray:
        return (self.m_empty < UNKNOWN_TOLERANCE) & (self.m_full < UNKNOWN_TOLERANCE)

    def belief(self) -> np.ndarray:
        return self.m_full - self.m_empty
