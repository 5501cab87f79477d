"""Majority voting over a limited memory per cell: paper §2.3."""

from __future__ import annotations

from dataclasses import dataclass
import math

from dyngrid_ros.core.kernels import kernel, njit
from dyngrid_ros.core.params import param, ParamSet
from dyngrid_ros.core.rules.base import (checked_cell, observation, published_value, Rule, UNKNOWN)
import numpy as np

__all__ = ['Majority', 'MajorityParams', 'belief_of', 'holds_a_vote', 'push']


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


@njit
def push(votes: np.ndarray, c: int, head: int, vote: int) -> tuple[int, int]:
    """
    Put ``vote`` into the memory of cell ``c`` in place of its oldest vote.

    :param votes: Every cell's memory: ``votes[:, c]`` is the ring of cell
        ``c``'s N votes (-1, 0 or +1), changed in place.
    :param head: The slot of the cell's oldest vote.
    :returns: The new head, and the vote that dropped out.
    """
    oldest = votes[head, c]
    votes[head, c] = vote
    head += 1
    return (head if head < votes.shape[0] else 0), oldest


@njit
def holds_a_vote(votes: np.ndarray, c: int) -> bool:
    """Whether any of cell ``c``'s N votes is not 0."""
    for k in range(votes.shape[0]):
        if votes[k, c] != 0:
            return True
    return False


@njit
def belief_of(total: int, noise_th: int, saturation_th: int) -> float:
    """Shape the accumulated evidence S = ``total`` into a belief (fig. 4)."""
    magnitude = abs(total)
    if magnitude <= noise_th:
        return 0.0
    shaped = min(1.0, (magnitude - noise_th) / (saturation_th - noise_th))
    return math.copysign(shaped, total)


@kernel(
    'void(intp[::1], float64[::1], int8[:, ::1], int32[::1], int32[::1], int8[::1], '
    'int64, int64)')
def update_cells(cells, obs, votes, head, total, published, noise_th, saturation_th):
    """Apply ``obs`` to ``cells`` in order (see ``rules.base``): each votes its sign."""
    for i in range(cells.shape[0]):
        c = checked_cell(cells, i, published.shape[0])
        vote = 1 if observation(obs, i) > 0 else -1
        head[c], oldest = push(votes, c, head[c], vote)
        total[c] += vote - oldest
        published[c] = published_value(belief_of(total[c], noise_th, saturation_th))


@kernel('void(int8[:, ::1], int32[::1], int32[::1], int8[::1], int64, int64)')
def forget_cells(votes, head, total, published, noise_th, saturation_th):
    """Push a neutral vote into every known cell's memory; unknown again once it holds none."""
    for c in range(total.shape[0]):
        if published[c] == UNKNOWN:
            continue
        head[c], oldest = push(votes, c, head[c], 0)
        total[c] -= oldest
        if total[c] == 0 and not holds_a_vote(votes, c):
            head[c], published[c] = 0, UNKNOWN
        else:
            published[c] = published_value(belief_of(total[c], noise_th, saturation_th))


@kernel('float64[::1](int32[::1], int64, int64, float64[::1])')
def beliefs(total, noise_th, saturation_th, out):
    """Compute the belief of every cell into ``out``."""
    for c in range(total.shape[0]):
        out[c] = belief_of(total[c], noise_th, saturation_th)
    return out


class Majority(Rule):
    """The last N votes (signs) per cell in a ring, with their running sum S."""

    name = 'majority'
    Params = MajorityParams

    def _allocate(self) -> None:
        # votes[k, cell]: the cell's memory, a ring; head: its slot of the oldest vote.
        self.votes = self._state('votes', (self.params.memory,), np.int8, 0)
        self.head = self._state('head', (), np.int32, 0)
        # The accumulated evidence S, the sum of the memory: what the belief reads.
        self.total = self._state('total', (), np.int32, 0)

    def _update(self, cells: np.ndarray, obs: np.ndarray) -> None:
        p = self.params
        update_cells(cells, obs, self.votes, self.head, self.total, self.published, p.noise_th,
                     p.saturation_th)

    @property
    def forgets(self) -> bool:
        return True

    def _forget(self) -> None:
        p = self.params
        forget_cells(self.votes, self.head, self.total, self.published, p.noise_th,
                     p.saturation_th)

    def belief(self) -> np.ndarray:
        p = self.params
        return beliefs(self.total, p.noise_th, p.saturation_th, np.empty(self.n_cells))
