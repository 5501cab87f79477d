"""
Markov-chain occupancy rule: each cell a two-state chain (beyond the paper).

After Saarinen et al., "Independent Markov chain occupancy grid maps" (IROS
2012) and Meyer-Delius, Beinhofer and Burgard (AAAI 2012). Fixed rates: one
symmetric transition probability lambda for every cell.

- Observation ``o``: Bayes in log-odds, L += |o| logit(p_occ) for o > 0,
  |o| logit(p_free) for o < 0, then p clamped to [delta, 1 - delta].
- Forgetting step: the chain's prediction p <- lambda + (1 - 2 lambda) p, so a
  cell left alone returns to p = 0.5 (unknown); its belief 2p - 1 shrinks by
  (1 - 2 lambda) per step.

With lambda = 0 it is the ``probabilistic`` rule (for digital observations;
gradual ones are weighted in log-odds here, in probability there).

Adaptive rates (``adaptive`` true): every cell estimates its own entry rate
(free to occupied) and exit rate (occupied to free) from the state changes it
has shown, with the counting estimator of Saarinen et al.: the rate out of a
state is (changes out of it + a) / (forgetting steps spent in it + b), the
prior a = ``prior_steps`` lambda, b = ``prior_steps`` giving a cell with no
history the fixed rate lambda. The cell's state is the side its belief last
reached: occupied at b >= ``state_threshold``, free at b <= -``state_threshold``.
A forgetting step predicts with the rate out of the side the cell is on, p <-
0.5 + (1 - 2 lambda_side) (p - 0.5), so that it still returns to unknown: a
doorway cell, which has changed often, forgets fast, a wall cell slowly.

State per cell (adaptive): p (float64), the state (int8: -1 free, 0 none yet,
+1 occupied), the changes into occupied and into free and the forgetting
steps spent free and occupied (float64 each): 42 bytes with the published
value, 1.7 MB for the node's default 200 x 200 cells (fixed rates: 9 bytes). The history
goes with the cell when it is unknown again (SPEC §3: back in the initial
state).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from dyngrid_ros.core.kernels import kernel, njit
from dyngrid_ros.core.params import param, ParamSet
from dyngrid_ros.core.rules.base import (checked_cell, observation, published_value, Rule, UNKNOWN,
                                         UNKNOWN_TOLERANCE)
import numpy as np

__all__ = ['Markov', 'MarkovParams', 'MAX_RATE', 'P_PRIOR', 'belief_of', 'logit', 'predict',
           'rate', 'side_of', 'step']


@dataclass(frozen=True)
class MarkovParams(ParamSet):
    """Sensor model p(occ | obs), the clamp, and the chain's transition probability."""

    prefix = 'markov'

    p_occ: float = param(0.7, 'p(occ | surface reading)', low=0.0, high=1.0,
                         low_open=True, high_open=True)
    p_free: float = param(0.3, 'p(occ | emptiness reading)', low=0.0, high=1.0,
                          low_open=True, high_open=True)
    delta: float = param(1e-7, 'probabilities are clamped to [delta, 1 - delta]',
                         low=0.0, high=0.5, low_open=True, high_open=True)
    transition: float = param(0.05, 'forgetting step: p <- transition + (1 - 2 transition) p '
                              '(0 = no forgetting)', low=0.0, high=0.5, high_open=True)
    adaptive: bool = param(False, "estimate every cell's entry and exit rates from the state "
                           'changes it has shown (transition is the prior)')
    prior_steps: float = param(20.0, 'adaptive: weight of the prior rate, in forgetting steps',
                               low=0.0, low_open=True)
    state_threshold: float = param(0.5, "adaptive: belief at which a cell's state is "
                                   'occupied (or, negated, free)', low=0.0, high=1.0,
                                   low_open=True)

    def _check_together(self) -> None:
        if not self.p_occ > 0.5 > self.p_free:
            self._refuse(f'markov.p_occ={self.p_occ} and markov.p_free={self.p_free} '
                         'are not allowed: expected p_occ > 0.5 > p_free')


#: p = P(occupied) of a cell before its first reading: unknown.
P_PRIOR = 0.5
#: The largest adaptive rate learned (transition itself may be larger, up to 0.5).
MAX_RATE = 0.45


@njit
def logit(p: float) -> float:
    """Give the log-odds ln(p / (1 - p))."""
    return math.log(p / (1.0 - p))


@njit
def step(p: float, o: float, p_occ: float, p_free: float, delta: float) -> float:
    """One observation ``o`` on a cell with P(occupied) = ``p``: Bayes in log-odds, clamped."""
    evidence = logit(p_occ) if o > 0 else logit(p_free)
    log_odds = logit(p) + abs(o) * evidence
    log_odds = min(max(log_odds, logit(delta)), logit(1.0 - delta))
    return 1.0 / (1.0 + math.exp(-log_odds))


@njit
def predict(p: float, transition: float) -> float:
    """One forgetting step, the chain's prediction: p <- lambda + (1 - 2 lambda) p."""
    return transition + (1.0 - 2.0 * transition) * p


@njit
def rate(changes: float, steps: float, transition: float, prior_steps: float) -> float:
    """Give the counting estimate of a rate, (changes + a) / (steps + b), a / b = transition."""
    estimate = (changes + prior_steps * transition) / (steps + prior_steps)
    return min(estimate, max(MAX_RATE, transition))


@njit
def side_of(p: float, state: int, state_threshold: float) -> int:
    """Give the cell's state after p: the side its belief last reached, else ``state``."""
    belief = belief_of(p)
    if belief >= state_threshold:
        return 1
    if belief <= -state_threshold:
        return -1
    return state


@njit
def belief_of(p: float) -> float:
    """Give the belief 2 p - 1."""
    return 2.0 * p - 1.0


@kernel('void(intp[::1], float64[::1], float64[::1], int8[::1], float64, float64, float64)')
def update_cells(cells, obs, p, published, p_occ, p_free, delta):
    """Apply ``obs`` to ``cells`` in order (see ``rules.base``)."""
    for i in range(cells.shape[0]):
        c = checked_cell(cells, i, published.shape[0])
        p[c] = step(p[c], observation(obs, i), p_occ, p_free, delta)
        published[c] = published_value(belief_of(p[c]))


@kernel('void(float64[::1], int8[::1], float64)')
def forget_cells(p, published, transition):
    """Predict one step for every cell; a known cell now within tolerance of 0.5 is unknown."""
    for c in range(p.shape[0]):
        known = published[c] != UNKNOWN
        p[c] = predict(p[c], transition)        # an unknown cell's 0.5 stays 0.5
        if known and abs(p[c] - P_PRIOR) < UNKNOWN_TOLERANCE:
            p[c], known = P_PRIOR, False
        published[c] = published_value(belief_of(p[c])) if known else UNKNOWN


@kernel(
    'void(intp[::1], float64[::1], float64[::1], int8[::1], float64[::1], '
    'float64[::1], int8[::1], float64, float64, float64, float64)')
def update_cells_adaptive(cells, obs, p, state, entries, exits, published, p_occ, p_free, delta,
                          state_threshold):
    """Apply ``obs`` to ``cells`` in order, counting the changes of state."""
    for i in range(cells.shape[0]):
        c = checked_cell(cells, i, published.shape[0])
        p[c] = step(p[c], observation(obs, i), p_occ, p_free, delta)
        side = side_of(p[c], state[c], state_threshold)
        if side > 0 > state[c]:
            entries[c] += 1.0
        elif side < 0 < state[c]:
            exits[c] += 1.0
        state[c] = side
        published[c] = published_value(belief_of(p[c]))


@kernel(
    'void(float64[::1], int8[::1], float64[::1], float64[::1], float64[::1], '
    'float64[::1], int8[::1], float64, float64)')
def forget_cells_adaptive(p, state, entries, exits, free_steps, occupied_steps, published,
                          transition, prior_steps):
    """Predict one step with the rate out of each cell's side; unknown again near 0.5."""
    for c in range(p.shape[0]):
        if published[c] == UNKNOWN:
            continue
        if state[c] > 0:
            occupied_steps[c] += 1.0
        elif state[c] < 0:
            free_steps[c] += 1.0
        if p[c] > P_PRIOR:                      # occupied side: it leaves by an exit
            out = rate(exits[c], occupied_steps[c], transition, prior_steps)
        else:
            out = rate(entries[c], free_steps[c], transition, prior_steps)
        p[c] = P_PRIOR + (1.0 - 2.0 * out) * (p[c] - P_PRIOR)
        if abs(p[c] - P_PRIOR) < UNKNOWN_TOLERANCE:
            p[c], state[c], published[c] = P_PRIOR, 0, UNKNOWN
            entries[c] = exits[c] = free_steps[c] = occupied_steps[c] = 0.0
        else:
            published[c] = published_value(belief_of(p[c]))


@kernel(
    'float64[:, ::1](int8[::1], float64[::1], float64[::1], float64[::1], float64[::1], '
    'float64, float64, float64[:, ::1])')
def rates(state, entries, exits, free_steps, occupied_steps, transition, prior_steps, out):
    """Give every cell's entry and exit rate into ``out`` (2 x cells)."""
    for c in range(state.shape[0]):
        out[0, c] = rate(entries[c], free_steps[c], transition, prior_steps)
        out[1, c] = rate(exits[c], occupied_steps[c], transition, prior_steps)
    return out


@kernel('float64[::1](float64[::1], float64[::1])')
def beliefs(p, out):
    """Compute the belief of every cell into ``out``."""
    for c in range(p.shape[0]):
        out[c] = belief_of(p[c])
    return out


class Markov(Rule):
    """P(occupied) p per cell, a two-state Markov chain with fixed rates; belief 2p - 1."""

    name = 'markov'
    Params = MarkovParams

    def _allocate(self) -> None:
        self.p = self._state('p', (), np.float64, P_PRIOR)
        if self.params.adaptive:
            self.state = self._state('state', (), np.int8, 0)
            self.entries = self._state('entries', (), np.float64, 0.0)
            self.exits = self._state('exits', (), np.float64, 0.0)
            self.free_steps = self._state('free_steps', (), np.float64, 0.0)
            self.occupied_steps = self._state('occupied_steps', (), np.float64, 0.0)

    def _update(self, cells: np.ndarray, obs: np.ndarray) -> None:
        q = self.params
        if q.adaptive:
            update_cells_adaptive(cells, obs, self.p, self.state, self.entries, self.exits,
                                  self.published, q.p_occ, q.p_free, q.delta,
                                  q.state_threshold)
        else:
            update_cells(cells, obs, self.p, self.published, q.p_occ, q.p_free, q.delta)

    @property
    def forgets(self) -> bool:
        return self.params.transition > 0.0 or self.params.adaptive

    def _forget(self) -> None:
        q = self.params
        if q.adaptive:
            forget_cells_adaptive(self.p, self.state, self.entries, self.exits, self.free_steps,
                                  self.occupied_steps, self.published, q.transition,
                                  q.prior_steps)
        else:
            forget_cells(self.p, self.published, q.transition)

    def rates(self) -> np.ndarray:
        """
        Give every cell's (entry, exit) rate per forgetting step, shape (2, cells).

        Fixed rates: ``transition`` for both. Adaptive: the estimates.
        """
        q = self.params
        if not q.adaptive:
            return np.full((2, self.n_cells), q.transition)
        return rates(self.state, self.entries, self.exits, self.free_steps,
                     self.occupied_steps, q.transition, q.prior_steps,
                     np.empty((2, self.n_cells)))

    def belief(self) -> np.ndarray:
        return beliefs(self.p, np.empty(self.n_cells))
