"""Majority voting over a limited memory per cell: paper §2.3."""

from __future__ import annotations

from dataclasses import dataclass

from dyngrid_ros.params import param, ParamSet
from dyngrid_ros.rules.base import Rule
import numpy as np

__all__ = ['Majority', 'MajorityParams']


@dataclass(frozen=True)
class MajorityParams(ParamSet):
    """Memory length N and the two thresholds of the shaping function (fig. 4)."""

    prefix = 'majority'

    memory: int = param(10, 'number N of last observations each cell remembers',
                        low=1, high=1000)
    noise_th: int = param(2, 'accumulated evidence |S| up to which belief is 0',
                          low=0, high=1000)
    saturation_th: int = param(8, 'accumulated evidence |S| from which belief is ±1',
                               low=1, high=1000)

    def _check_together(self) -> None:
        if not self.noise_th < self.saturation_th <= self.memory:
            self._refuse(
                f'majority.noise_th={self.noise_th}, majority.saturation_th='
                f'{self.saturation_th} and majority.memory={self.memory} are not allowed: '
                'expected noise_th < saturation_th <= memory')


class Majority(Rule):
    """Ring buffer of the last N signs per cell, with its running sum S."""

    name = 'majority'
    Params = MajorityParams

    def _allocate(self) -> None:
        n = self.params.memory
        # votes[i, cell]: the memory, a ring buffer per cell; head: the next slot
        # to overwrite (the oldest vote); total: the accumulated evidence S.
        self.votes = self._state('votes', (n,), np.int8, 0)
        self.head = self._state('head', (), np.intp, 0)
        self.total = self._state('total', (), np.int16, 0)
        # A flat view of the memory: slot (head, cell) is head * n_cells + cell.
        self._flat = self.votes.reshape(-1)
        self._all = np.arange(self.n_cells)

    def _push(self, cells: np.ndarray, head: np.ndarray, vote: int | np.ndarray) -> None:
        """Replace the oldest vote of ``cells`` (whose heads are ``head``) by ``vote``."""
        slot = head * self.n_cells
        slot += cells
        oldest = self._flat[slot]
        self._flat[slot] = vote
        self.total[cells] += vote - oldest
        head += 1
        head[head == self.params.memory] = 0

    def _update(self, cells: np.ndarray, obs: float | np.ndarray) -> None:
        if isinstance(obs, float):
            vote = 1 if obs > 0 else -1
        else:
            vote = np.where(np.asarray(obs) > 0, 1, -1).astype(np.int8)
        head = self.head[cells]
        self._push(cells, head, vote)
        self.head[cells] = head

    def update_reading(self, empty: np.ndarray, empty_obs: float | np.ndarray,
                       arc: np.ndarray, arc_obs: float | np.ndarray) -> None:
        # One push for both parts of the reading: the ring buffer's bookkeeping
        # costs per numpy call, far more than per cell.
        if isinstance(empty_obs, np.ndarray) or isinstance(arc_obs, np.ndarray) \
                or len(empty) == 0 or len(arc) == 0:
            super().update_reading(empty, empty_obs, arc, arc_obs)
            return
        cells = np.concatenate((empty, arc))
        vote = np.empty(len(cells), np.int8)
        vote[:len(empty)] = 1 if empty_obs > 0 else -1
        vote[len(empty):] = 1 if arc_obs > 0 else -1
        head = self.head[cells]
        self._push(cells, head, vote)
        self.head[cells] = head
        self.known[cells] = True

    @property
    def forgets(self) -> bool:
        return True

    def _forget(self) -> None:
        # A neutral observation pushed into every cell's memory, over whole
        # arrays (no gather of the cells): the slot of cell c is head * n + c.
        head = self.head
        slot = head * self.n_cells
        slot += self._all
        oldest = self._flat[slot]
        self._flat[slot] = 0
        self.total -= oldest
        head += 1
        head[head == self.params.memory] = 0
        # An unknown cell's memory is all 0 already and must stay initial:
        # its ring position does not move.
        head *= self.known

    def _at_initial(self) -> np.ndarray:
        return ~self.votes.any(axis=0)

    def belief(self) -> np.ndarray:
        p = self.params
        s = self.total.astype(np.float64)
        magnitude = np.abs(s)
        magnitude -= p.noise_th
        magnitude *= 1.0 / (p.saturation_th - p.noise_th)
        np.clip(magnitude, 0.0, 1.0, out=magnitude)
        belief = np.sign(s) * magnitude
        belief += 0.0                          # no -0.0 when |S| <= noise_th
        return belief
