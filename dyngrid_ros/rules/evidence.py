"""Dempster–Shafer evidence rule: paper §3.2, eq. 6–7."""

from __future__ import annotations

from dataclasses import dataclass

from dyngrid_ros.params import param, ParamSet
from dyngrid_ros.rules.base import Rule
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
    gives_belief = True

    def _allocate(self) -> None:
        self.m_empty = self._state('m_empty', (), np.float64, 0.0)
        self.m_full = self._state('m_full', (), np.float64, 0.0)

    def _update(self, cells: np.ndarray, obs: float | np.ndarray) -> bool | None:
        p = self.params
        m_e = self.m_empty[cells]
        m_f = self.m_full[cells]
        if isinstance(obs, float):
            # m(E) > 0 (it is >= delta after any reading) is a known cell's.
            known = np.count_nonzero(m_e) == len(m_e)
            self._step(m_e, m_f, obs)
            self.m_empty[cells] = m_e
            self.m_full[cells] = m_f
            self._belief_now = m_f - m_e
            return known
        obs = np.asarray(obs, dtype=np.float64)
        positive = obs > 0
        # The reading's masses (o_e, o_f), one of them 0; o = o_e + o_f.
        o = np.abs(obs)
        o *= np.where(positive, p.m_occ, p.m_emp)
        o_f = np.where(positive, o, 0.0)
        o_e = o - o_f
        # Eq. 7 and its twin, with m(E, F) = 1 - m(E) - m(F) substituted:
        # numerator m_e (1 - o) + o_e (1 - m_f), denominator 1 - m_e o_f - m_f o_e.
        k = 1.0 - m_e * o_f - m_f * o_e
        keep = 1.0 - o
        new_e = (m_e * keep + o_e * (1.0 - m_f)) / k
        new_f = (m_f * keep + o_f * (1.0 - m_e)) / k
        self._clamp(new_e)
        self._clamp(new_f)
        self.m_empty[cells] = new_e
        self.m_full[cells] = new_f
        self._belief_now = new_f - new_e
        return None

    def _step(self, m_e: np.ndarray, m_f: np.ndarray, obs: float) -> None:
        """Dempster's rule and the clamp, in place on gathered masses, for one value."""
        p = self.params
        # One of the reading's masses is 0: eq. 7 and its twin simplify.
        if obs > 0:
            o, m_for, m_against = p.m_occ * abs(obs), m_f, m_e
        else:
            o, m_for, m_against = p.m_emp * abs(obs), m_e, m_f
        self._combine(m_for, m_against, o)
        if o >= p.delta:
            # The supported mass only grows and stays >= o, the other only
            # shrinks: each can cross one end of [delta, 1 - delta] only.
            np.minimum(m_for, 1.0 - p.delta, out=m_for)
            np.maximum(m_against, p.delta, out=m_against)
        else:
            self._clamp(m_for)
            self._clamp(m_against)

    def _clamp(self, mass: np.ndarray) -> None:
        # [delta, 1 - delta]; minimum and maximum cost half of np.clip.
        np.minimum(mass, 1.0 - self.params.delta, out=mass)
        np.maximum(mass, self.params.delta, out=mass)

    @staticmethod
    def _combine(m_for: np.ndarray, m_against: np.ndarray, o: float) -> None:
        """
        Apply Dempster's rule in place for a reading with mass ``o`` on one label.

        The reading's mass on the other label is 0.

        :param m_for: Stored mass of the label the reading supports.
        :param m_against: Stored mass of the other label.
        :param o: The reading's mass on the supported label.
        """
        # With k = 1 - o m_against (eq. 7's denominator) and t = (1 - o) / k:
        # m_against' = m_against t, and m_for' = (m_for (1 - o) + o (1 - m_against)) / k
        # = 1 - (1 - m_for) t, since o (1 - m_against) = k - (1 - o).
        t = m_against * -o
        t += 1.0
        np.divide(1.0 - o, t, out=t)
        m_against *= t
        m_for -= 1.0
        m_for *= t
        m_for += 1.0

    @property
    def forgets(self) -> bool:
        return self.params.decay < 1.0

    def _forget(self) -> None:
        self.m_empty *= self.params.decay
        self.m_full *= self.params.decay

    def _at_initial(self) -> np.ndarray:
        return self._near_zero(self.m_empty, self.m_full, nonnegative=True)

    def belief(self) -> np.ndarray:
        return self.m_full - self.m_empty
