"""
One cell of each rule of SPEC §3, written from its table alone, in plain Python.

An independent reference: none of the package's code, one observation at a
time, the equations as the table states them (and "unknown again" after
forgetting). ``reference(rule, params)`` gives a :class:`Cell` with
``update(o)``, ``forget()``, ``belief()`` and ``published()`` (its value in
the grid, SPEC §2); ``params`` are the rule's parameters by name, the
table's defaults where left out. ``latencies`` gives the TSO and TSH of a
test series by SPEC §4, counted here.
"""

from __future__ import annotations

import math
from typing import Any

DEFAULTS: dict[str, dict[str, Any]] = {
    'probabilistic': {'p_occ': 0.7, 'p_free': 0.3, 'delta': 1e-7, 'decay': 1.0},
    'evidence': {'m_occ': 0.7, 'm_emp': 0.7, 'delta': 1e-7, 'decay': 1.0},
    'fuzzy': {'k_occ': 0.7, 'k_emp': 0.7, 'union': 'algebraic_sum', 'weight': 0.3,
              'decay': 1.0},
    'histogramic': {'cv_max': 15, 'increment': 3, 'decrement': 1, 'decay': 1.0},
    'differential': {'speed': 0.4, 'seq_length': 3, 'forgetting': 0.98},
    'majority': {'memory': 10, 'noise_th': 2, 'saturation_th': 8},
}


#: SPEC §3: a cell whose state forgetting brings this close to the initial one is in it again.
UNKNOWN = 1e-3


def _logit(p: float) -> float:
    return math.log(p / (1.0 - p))


class Probabilistic:
    def __init__(self, p: dict[str, Any]) -> None:
        self.p, self.L = p, 0.0

    def update(self, o: float) -> None:
        p = self.p['p_occ'] if o > 0 else self.p['p_free']
        p = 0.5 + abs(o) * (p - 0.5)
        self.L += _logit(p) - _logit(0.5)
        d = self.p['delta']
        self.L = min(max(self.L, _logit(d)), _logit(1.0 - d))

    def forget(self) -> None:
        if self.p['decay'] == 1.0:
            return                          # no forgetting
        self.L *= self.p['decay']
        if abs(self.L) < UNKNOWN:
            self.L = 0.0

    def belief(self) -> float:
        return 2.0 / (1.0 + math.exp(-self.L)) - 1.0

    def at_start(self) -> bool:
        return self.L == 0.0


class Evidence:
    def __init__(self, p: dict[str, Any]) -> None:
        self.p, self.e, self.f = p, 0.0, 0.0

    def update(self, o: float) -> None:
        # Dempster's rule on the frame {E, F}; the rest of each mass is on the whole frame.
        re, rf = (0.0, self.p['m_occ'] * abs(o)) if o > 0 else (self.p['m_emp'] * abs(o), 0.0)
        e, f = self.e, self.f
        u, ru = 1.0 - e - f, 1.0 - re - rf
        conflict = e * rf + f * re
        e, f = (e * re + e * ru + u * re) / (1.0 - conflict), \
            (f * rf + f * ru + u * rf) / (1.0 - conflict)
        d = self.p['delta']
        self.e, self.f = min(max(e, d), 1.0 - d), min(max(f, d), 1.0 - d)

    def forget(self) -> None:
        if self.p['decay'] == 1.0:
            return                          # no forgetting
        self.e *= self.p['decay']
        self.f *= self.p['decay']
        if self.e < UNKNOWN and self.f < UNKNOWN:
            self.e = self.f = 0.0

    def belief(self) -> float:
        return self.f - self.e

    def at_start(self) -> bool:
        return self.e == self.f == 0.0


def _union(kind: str, w: float, a: float, b: float) -> float:
    if kind == 'algebraic_sum':
        return a + b - a * b
    if kind == 'bounded_sum':
        return min(1.0, a + b)
    if kind == 'max':
        return max(a, b)
    return (1.0 - w) * a + w * b


class Fuzzy:
    def __init__(self, p: dict[str, Any]) -> None:
        self.p, self.mu_e, self.mu_o = p, 0.0, 0.0

    def update(self, o: float) -> None:
        kind, w = self.p['union'], self.p['weight']
        if o > 0:
            k = self.p['k_occ'] * abs(o)
            self.mu_o, self.mu_e = _union(kind, w, self.mu_o, k), _union(kind, w, self.mu_e, 0.0)
        else:
            k = self.p['k_emp'] * abs(o)
            self.mu_e, self.mu_o = _union(kind, w, self.mu_e, k), _union(kind, w, self.mu_o, 0.0)

    def forget(self) -> None:
        if self.p['decay'] == 1.0:
            return                          # no forgetting
        self.mu_e *= self.p['decay']
        self.mu_o *= self.p['decay']
        if self.mu_e < UNKNOWN and self.mu_o < UNKNOWN:
            self.mu_e = self.mu_o = 0.0

    def belief(self) -> float:
        return self.mu_o - self.mu_e

    def at_start(self) -> bool:
        return self.mu_e == self.mu_o == 0.0


class Histogramic:
    def __init__(self, p: dict[str, Any]) -> None:
        self.p, self.cv = p, 0

    def update(self, o: float) -> None:
        step = self.p['increment'] if o > 0 else -self.p['decrement']
        self.cv = min(max(self.cv + step, 0), self.p['cv_max'])

    def forget(self) -> None:
        if self.p['decay'] == 1.0:
            return                          # no forgetting
        self.cv = math.floor(self.cv * self.p['decay'])

    def belief(self) -> float:
        return 2.0 * self.cv / self.p['cv_max'] - 1.0

    def at_start(self) -> bool:
        return self.cv == 0


class Differential:
    def __init__(self, p: dict[str, Any]) -> None:
        self.p, self.e, self.run, self.sign = p, 0.0, 0, 0

    def update(self, o: float) -> None:
        sign = 1 if o > 0 else -1
        self.run = self.run + 1 if sign == self.sign else 1
        self.sign = sign
        sat = abs(1.0 - self.e) if o > 0 else abs(-1.0 - self.e)
        seq = min(self.run, self.p['seq_length']) / self.p['seq_length']
        self.e += o * sat * seq * self.p['speed']

    def forget(self) -> None:
        self.e *= self.p['forgetting']
        if abs(self.e) < UNKNOWN:
            self.e, self.run, self.sign = 0.0, 0, 0

    def belief(self) -> float:
        return self.e

    def at_start(self) -> bool:
        return self.e == 0.0 and self.run == 0


class Majority:
    def __init__(self, p: dict[str, Any]) -> None:
        self.p, self.votes = p, [0] * p['memory']

    def update(self, o: float) -> None:
        self.votes = self.votes[1:] + [1 if o > 0 else -1]

    def forget(self) -> None:
        self.votes = self.votes[1:] + [0]

    def belief(self) -> float:
        s, noise, full = sum(self.votes), self.p['noise_th'], self.p['saturation_th']
        if abs(s) <= noise:
            return 0.0
        return math.copysign(min(1.0, (abs(s) - noise) / (full - noise)), s)

    def at_start(self) -> bool:
        return not any(self.votes)


CLASSES = {'probabilistic': Probabilistic, 'evidence': Evidence, 'fuzzy': Fuzzy,
           'histogramic': Histogramic, 'differential': Differential, 'majority': Majority}


class Cell:
    """
    One cell of a rule, and whether it is known (SPEC §2).

    Unknown until its first reading, and again once a forgetting step has
    brought it back to the rule's initial state (SPEC §3).
    """

    def __init__(self, rule: str, params: dict[str, Any]) -> None:
        self.state = CLASSES[rule](params)
        self.known = False

    def update(self, o: float) -> None:
        self.state.update(o)
        self.known = True

    def forget(self) -> None:
        # Differential and majority always forget; the others only with a decay.
        if self.state.p.get('decay', 0.0) == 1.0:
            return
        self.state.forget()
        if self.state.at_start():
            self.known = False

    def belief(self) -> float:
        return self.state.belief()

    def published(self) -> int:
        """Give the cell's value in the published grid: -1 unknown, else round(50 (b + 1))."""
        if not self.known:
            return -1
        return min(max(round(50.0 * (self.belief() + 1.0)), 0), 100)


def reference(rule: str, params: dict[str, Any] | None = None) -> Cell:
    """Give one cell of ``rule`` in its initial state."""
    return Cell(rule, dict(DEFAULTS[rule], **(params or {})))


def steps(series: str) -> list[float | None]:
    """Give a test series (``+N -N fN`` tokens) as observations, None for a forgetting step."""
    out: list[float | None] = []
    for token in series.split():
        n = int(token[1:])
        out += [None] * n if token[0] == 'f' else [1.0 if token[0] == '+' else -1.0] * n
    return out


def beliefs(rule: str, series: str, params: dict[str, Any] | None = None) -> list[float]:
    """Give the belief of one cell after every step of ``series``."""
    cell = reference(rule, params)
    out = []
    for o in steps(series):
        cell.forget() if o is None else cell.update(o)
        out.append(cell.belief())
    return out


def latencies(rule: str, series: str, params: dict[str, Any] | None = None,
              theta: float = 0.95) -> list[int | None]:
    """
    Give the latency of each change of sign of ``series`` (SPEC §4), None for never.

    Counted in readings of the new sign from its first until the belief reaches
    +theta (a change to surface) or -theta (to empty); forgetting steps are no
    readings and end no run.
    """
    out: list[int | None] = []
    sign, count, done = 0, 0, True
    for o, b in zip(steps(series), beliefs(rule, series, params)):
        if o is None:
            continue
        if (o > 0) != (sign > 0) or sign == 0:
            if not done:
                out.append(None)
            sign, count, done = (1 if o > 0 else -1), 0, False
        count += 1
        if not done and b * sign >= theta:
            out.append(count)
            done = True
    if not done:
        out.append(None)
    return out
