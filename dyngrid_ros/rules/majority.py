"""Majority voting over a limited memory per cell: paper §2.3."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

from dyngrid_ros.params import param, ParamSet
from dyngrid_ros.rules.base import Rule
import numpy as np

__all__ = ['Majority', 'MajorityParams']

#: The longest memory kept as one base-3 number per cell (3 ** 10 < 2 ** 16);
#: a longer one is a ring buffer of votes.
CODED_MEMORY = 10

#: The base-3 digits of a coded memory: no vote (forgetting, or none yet), +1, -1.
NO_VOTE, PLUS, MINUS = 0, 1, 2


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


@lru_cache(maxsize=None)
def _tables(memory: int) -> tuple[tuple[np.ndarray, ...], np.ndarray, tuple[np.ndarray, ...]]:
    """
    Tables of the base-3 memory of ``memory`` <= :data:`CODED_MEMORY` votes.

    A memory is the number whose base-3 digits are the votes (see :data:`PLUS`),
    the oldest the most significant. ``push[d][h]`` is memory ``h`` after a vote
    of digit ``d``: the oldest digit drops out, ``d`` comes in last. ``sums[h]``
    is the accumulated evidence S of memory ``h`` (int16), and
    ``push_sums[d][h]`` is ``sums[push[d][h]]``.
    """
    size = 3 ** memory
    h = np.arange(size, dtype=np.int64)
    kept = h % (size // 3) * 3
    push = tuple((kept + d).astype(np.uint16) for d in range(3))
    sums = np.zeros(size, np.int16)
    digits = h.copy()
    for _ in range(memory):
        digit = digits % 3
        sums += digit == PLUS
        sums -= digit == MINUS
        digits //= 3
    push_sums = tuple(sums[table] for table in push)
    for table in push + (sums,) + push_sums:
        table.flags.writeable = False
    return push, sums, push_sums


class Majority(Rule):
    """
    The last N votes (signs) per cell, with their running sum S.

    Up to :data:`CODED_MEMORY` votes a cell's memory is one base-3 number
    (``history``, uint16), updated by table; a longer memory is a ring buffer
    (``votes``, with the slot to overwrite next in ``head``). Either way S is
    kept in ``total`` (int16), the one array the belief reads.
    """

    name = 'majority'
    Params = MajorityParams

    def _allocate(self) -> None:
        n = self.params.memory
        self._coded = n <= CODED_MEMORY
        if self._coded:
            self.history = self._state('history', (), np.uint16, 0)
            self._push_table, self._sums, self._push_sums = _tables(n)
            # Forgetting: the place value of the oldest digit, and scratch arrays.
            self._place = np.uint16(3 ** (n - 1))
            self._oldest = np.empty(self.n_cells, np.uint16)
            self._scratch = np.empty(self.n_cells, np.uint16)
            self._moved = np.empty(self.n_cells, bool)
        else:
            # votes[i, cell]: the memory, a ring buffer per cell; head: the next slot
            # to overwrite (the oldest vote).
            self.votes = self._state('votes', (n,), np.int8, 0)
            self.head = self._state('head', (), np.intp, 0)
            # A flat view of the memory: slot (head, cell) is head * n_cells + cell.
            self._flat = self.votes.reshape(-1)
            self._all = np.arange(self.n_cells)
        # The accumulated evidence S: the sum of the memory.
        self.total = self._state('total', (), np.int16, 0)

    # -- coded memory ------------------------------------------------------

    def _vote(self, cells: np.ndarray, digit: int) -> bool:
        # One vote for all cells: the new memories and their sums, by table
        # from the old memories (made indices once for both tables).
        history = self.history[cells]
        old = history.astype(np.intp)
        self.history[cells] = self._push_table[digit].take(old)
        self.total[cells] = self._push_sums[digit].take(old)
        # A memory holding a vote is a known cell's.
        return np.count_nonzero(history) == len(history)

    def _votes(self, cells: np.ndarray, obs: np.ndarray) -> None:
        # One vote per cell: push no vote, then add each cell's digit.
        history = self._push_table[NO_VOTE].take(self.history[cells])
        history += MINUS
        history -= np.asarray(obs) > 0          # MINUS - 1 is PLUS
        self.history[cells] = history
        self.total[cells] = self._sums.take(history)

    # -- ring buffer --------------------------------------------------------

    def _push(self, cells: np.ndarray, head: np.ndarray, vote: int | np.ndarray) -> None:
        """Replace the oldest vote of ``cells`` (whose heads are ``head``) by ``vote``."""
        slot = head * self.n_cells
        slot += cells
        oldest = self._flat[slot]
        self._flat[slot] = vote
        self.total[cells] += vote - oldest
        head += 1
        head[head == self.params.memory] = 0

    # -- update -------------------------------------------------------------

    def _update(self, cells: np.ndarray, obs: float | np.ndarray) -> bool | None:
        if self._coded:
            if isinstance(obs, float):
                return self._vote(cells, PLUS if obs > 0 else MINUS)
            self._votes(cells, obs)
            return None
        if isinstance(obs, float):
            vote = 1 if obs > 0 else -1
        else:
            vote = np.where(np.asarray(obs) > 0, 1, -1).astype(np.int8)
        head = self.head[cells]
        self._push(cells, head, vote)
        self.head[cells] = head
        return None

    def update_reading(self, empty: np.ndarray, empty_obs: float | np.ndarray,
                       arc: np.ndarray, arc_obs: float | np.ndarray) -> None:
        if self._coded:
            # Two table votes, each a few numpy calls on its cells.
            super().update_reading(empty, empty_obs, arc, arc_obs)
            return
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

    # -- forgetting ---------------------------------------------------------

    @property
    def forgets(self) -> bool:
        return True

    def forget(self) -> None:
        if not self._coded:
            super().forget()
            return
        # NO_VOTE pushed into every cell's memory, by arithmetic over the whole
        # arrays: the oldest digit d = h // 3^(N-1) drops out, h = (h - d 3^(N-1)) 3,
        # and S loses its vote: S -= d, then S += 3 (d >> 1), so that PLUS (1)
        # takes 1 and MINUS (2) gives 1 back. An unknown cell's memory, 0, stays 0.
        history, oldest, scratch = self.history, self._oldest, self._scratch
        np.floor_divide(history, self._place, out=oldest)
        np.multiply(oldest, self._place, out=scratch)
        history -= scratch
        history *= 3
        digit = oldest.view(np.int16)           # NO_VOTE, PLUS or MINUS
        self.total -= digit
        np.right_shift(digit, 1, out=scratch.view(np.int16))
        scratch *= 3
        self.total += scratch.view(np.int16)
        # Cells whose memory is empty again are unknown (their state is initial).
        np.not_equal(history, 0, out=self._moved)
        self.known &= self._moved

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
