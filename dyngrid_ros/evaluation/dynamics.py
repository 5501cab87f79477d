"""
Dynamics of one cell: test series, TSO, TSH and robustness (SPEC §4, paper §2.1).

A *test series* is a sequence of observations on one cell, written as tokens
``+N`` (N surface readings), ``-N`` (N emptiness readings) and ``fN`` (N
forgetting steps). Each reading or forgetting step is one *tick*. Running a
rule over a series gives its belief after every tick; at each change of the
readings' sign the latency is the number of readings of the new sign until the
belief reaches ``+theta`` (time to show an obstacle, TSO) or ``-theta`` (time
to show a hole, TSH).

Pure numpy: no ROS, no plotting (see :mod:`dyngrid_ros.tools.dynamics`).
Only the rules of :data:`~dyngrid_ros.core.rules.CELL_RULES` have a single-cell
update driven by the cone's observations: a baseline with a sensor model of
its own (``nav2``, whose observations are nav2's sensor values) is refused here.
"""

from __future__ import annotations

from dataclasses import dataclass
import re
from typing import Any, Iterable, Mapping, Sequence

from dyngrid_ros.core.params import ParamError, ParamSet
from dyngrid_ros.core.rules import CELL_RULES, make_rule, Rule, rule_class, RULES
import numpy as np

__all__ = [
    'Change', 'DynamicsResult', 'P_ERRS', 'ROBUSTNESS_READINGS', 'ROBUSTNESS_SEED',
    'SeriesError', 'THETA', 'Token', 'analyse', 'check_theta', 'find_changes',
    'cell_rule_class', 'parse_series', 'robustness', 'robustness_table', 'run_series',
    'series_text', 'ticks',
]

#: Default belief threshold of TSO and TSH.
THETA = 0.95
#: Error probabilities at which robustness is reported.
P_ERRS = (0.1, 0.2)
#: Length of the robustness series and the seed of its errors.
ROBUSTNESS_READINGS = 5000
ROBUSTNESS_SEED = 20020101

#: Tick values: a surface reading, an emptiness reading, a forgetting step.
SURFACE, EMPTY, FORGET = 1, -1, 0

_TOKEN = re.compile(r'([+\-fF])(\d+)')


class SeriesError(ParamError):
    """A test series that cannot be parsed; the message names the bad token."""


@dataclass(frozen=True)
class Token:
    """
    One token of a test series.

    :ivar kind: ``'+'`` surface readings, ``'-'`` emptiness readings, ``'f'``
        forgetting steps.
    :ivar count: How many, at least 1.

    """

    kind: str
    count: int

    def __str__(self) -> str:
        return f'{self.kind}{self.count}'


def parse_series(text: str | Sequence[str]) -> tuple[Token, ...]:
    """
    Parse a test series such as ``'-10 +40 f5'``.

    Tokens are separated by white space or commas.

    :param text: The series, or its tokens already split.
    :returns: The tokens.
    :raises SeriesError: Naming the bad token and its position, or when empty.

    """
    words = text.replace(',', ' ').split() if isinstance(text, str) else list(text)
    if not words:
        raise SeriesError('series is empty: expected tokens +N, -N or fN, e.g. "-10 +40"')
    tokens = []
    for position, word in enumerate(words, 1):
        match = _TOKEN.fullmatch(word)
        if match is None or int(match.group(2)) < 1:
            raise SeriesError(
                f'series token {position} of {len(words)}, {word!r}, is not allowed: '
                'expected +N (surface readings), -N (emptiness readings) or fN '
                '(forgetting steps) with N a whole number >= 1')
        tokens.append(Token(match.group(1).lower(), int(match.group(2))))
    return tuple(tokens)


def series_text(tokens: Iterable[Token]) -> str:
    """Write tokens back as text (``'-10 +40'``)."""
    return ' '.join(str(t) for t in tokens)


def ticks(series: str | Sequence[Token]) -> np.ndarray:
    """
    One value per tick: +1 surface reading, -1 emptiness reading, 0 forgetting.

    :param series: Text or parsed tokens.

    """
    tokens = parse_series(series) if isinstance(series, str) else series
    value = {'+': SURFACE, '-': EMPTY, 'f': FORGET}
    return np.concatenate([np.full(t.count, value[t.kind], np.int8) for t in tokens])


def check_theta(theta: float) -> float:
    """Return ``theta`` as a float in (0, 1], or raise :class:`ParamError`."""
    try:
        value = float(theta)
    except (TypeError, ValueError):
        value = float('nan')
    if not 0.0 < value <= 1.0:
        raise ParamError(f'theta={theta!r} is out of range: expected a number in (0, 1]')
    return value


def cell_rule_class(rule: str) -> type[Rule]:
    """Find a rule with a single-cell update by name, or raise :class:`ParamError`."""
    if rule not in CELL_RULES:
        why = ("it takes its own sensor model's observations, not the cone's ones of a "
               'single-cell series; ' if rule in RULES else '')
        raise ParamError(
            f'rule={rule!r} is not allowed: {why}expected one of {", ".join(CELL_RULES)}')
    return rule_class(rule)


def _rule(rule: str | Rule, params: ParamSet | Mapping[str, Any] | None, n_cells: int) -> Rule:
    if isinstance(rule, Rule):
        if params is not None:
            raise TypeError('give params with a rule name, not with a Rule instance')
        return rule
    cell_rule_class(rule)
    return make_rule(rule, n_cells, params)


def run_series(rule: str | Rule, series: str | Sequence[Token] | np.ndarray,
               params: ParamSet | Mapping[str, Any] | None = None) -> np.ndarray:
    """
    Run a rule on one cell, tick by tick.

    :param rule: A rule name (a fresh one-cell rule is built with ``params``),
        or a :class:`Rule` whose cell 0 is used as it is.
    :param series: Text, tokens, or tick values as :func:`ticks` gives them.
    :param params: The rule's parameters (defaults when None).
    :returns: The belief of the cell after each tick (float64).

    """
    steps = series if isinstance(series, np.ndarray) else ticks(series)
    cell = _rule(rule, params, 1)
    index = np.zeros(1, np.intp)
    belief = np.empty(len(steps))
    for i, step in enumerate(steps.tolist()):
        if step == FORGET:
            cell.forget()
        else:
            cell.update(index, float(step))
        belief[i] = cell.belief()[0]
    return belief


@dataclass(frozen=True)
class Change:
    """
    A change of the series' sign and how long the belief took to follow it.

    :ivar tick: Index of the first reading of the new sign.
    :ivar to: ``'occupied'`` (a TSO) or ``'empty'`` (a TSH).
    :ivar latency: Readings of the new sign, counting the first, until the
        belief first reached ``+theta`` (occupied) or ``-theta`` (empty);
        None if it never did before the next change or the end.

    """

    tick: int
    to: str
    latency: int | None

    @property
    def kind(self) -> str:
        """``'TSO'`` or ``'TSH'``."""
        return 'TSO' if self.to == 'occupied' else 'TSH'

    def as_dict(self) -> dict[str, Any]:
        return {'tick': self.tick, 'to': self.to, 'latency': self.latency}


def find_changes(steps: np.ndarray, belief: np.ndarray, theta: float = THETA) -> list[Change]:
    """
    Find the changes of a series and their latencies (SPEC §4).

    The first run of readings is a change from unknown. Forgetting steps
    neither end a run nor count as readings, but the belief after them counts:
    a change is shown once the belief reaches the threshold after any tick of
    its run.

    :param steps: Tick values (+1, -1, 0 for forgetting).
    :param belief: Belief after each tick.
    :param theta: The threshold.

    """
    theta = check_theta(theta)
    steps = np.asarray(steps)
    belief = np.asarray(belief, dtype=np.float64)
    if steps.shape != belief.shape:
        raise ValueError(f'{len(steps)} ticks but {len(belief)} beliefs')
    readings = np.flatnonzero(steps != FORGET)
    if len(readings) == 0:
        return []
    signs = steps[readings]
    starts = readings[np.flatnonzero(np.diff(signs, prepend=0))]
    ends = np.append(starts[1:], len(steps))
    # Readings of the new sign up to and including each tick.
    counted = np.cumsum(steps != FORGET)
    changes = []
    for start, end in zip(starts.tolist(), ends.tolist()):
        occupied = steps[start] == SURFACE
        window = belief[start:end]
        reached = np.flatnonzero(window >= theta if occupied else window <= -theta)
        latency = None
        if len(reached):
            at = start + int(reached[0])
            latency = int(counted[at] - counted[start] + 1)
        changes.append(Change(start, 'occupied' if occupied else 'empty', latency))
    return changes


@dataclass(frozen=True)
class DynamicsResult:
    """
    A rule's run over a test series.

    :ivar rule: Rule name.
    :ivar params: The parameters used.
    :ivar theta: The threshold of the latencies.
    :ivar series: The tokens.
    :ivar steps: Tick values.
    :ivar belief: Belief after each tick.
    :ivar changes: The changes with their latencies.

    """

    rule: str
    params: ParamSet
    theta: float
    series: tuple[Token, ...]
    steps: np.ndarray
    belief: np.ndarray
    changes: tuple[Change, ...]

    @property
    def tso(self) -> list[int | None]:
        """Latencies of the changes to occupied, in order."""
        return [c.latency for c in self.changes if c.to == 'occupied']

    @property
    def tsh(self) -> list[int | None]:
        """Latencies of the changes to empty, in order."""
        return [c.latency for c in self.changes if c.to == 'empty']

    def as_json(self) -> dict[str, Any]:
        """Return the JSON object of ``dyngrid dynamics --json``."""
        return {
            'rule': self.rule,
            'params': self.params.as_dict(),
            'theta': self.theta,
            'belief': [float(b) for b in self.belief],
            'changes': [c.as_dict() for c in self.changes],
        }


def analyse(rule: str, series: str | Sequence[Token],
            params: ParamSet | Mapping[str, Any] | None = None,
            theta: float = THETA) -> DynamicsResult:
    """
    Run ``rule`` over ``series`` and measure every change's latency.

    :param rule: Rule name.
    :param series: Text or tokens.
    :param params: The rule's parameters (defaults when None); a mapping is
        validated like the node's parameters.
    :param theta: Threshold in (0, 1].
    :raises ParamError: For a bad rule, parameter, series or theta.

    """
    theta = check_theta(theta)
    tokens = parse_series(series) if isinstance(series, str) else tuple(series)
    cls = cell_rule_class(rule)
    if params is None:
        params = cls.Params()
    elif not isinstance(params, ParamSet):
        params = cls.Params.from_mapping(params)
    steps = ticks(tokens)
    belief = run_series(rule, steps, params)
    return DynamicsResult(rule, params, theta, tokens, steps, belief,
                          tuple(find_changes(steps, belief, theta)))


def robustness_table(rule: str, params: ParamSet | Mapping[str, Any] | None = None, *,
                     theta: float = THETA, p_errs: Sequence[float] = P_ERRS,
                     readings: int = ROBUSTNESS_READINGS,
                     seed: int = ROBUSTNESS_SEED) -> dict[tuple[str, float], float]:
    """
    Robustness of SPEC §4 for a truly empty and a truly occupied cell.

    Each cell gets ``readings`` readings of its true state, each wrong
    independently with probability ``p_err``; the result is the fraction of
    readings after which the belief sits past the wrong threshold (>= theta
    for the empty cell, <= -theta for the occupied one). 0 means no false
    certainty at all; lower is more robust. The same random numbers serve
    every ``p_err`` (a reading wrong at 0.1 is wrong at 0.2 too), so that the
    values of one rule compare.

    :returns: ``{('empty' | 'occupied', p_err): fraction}``.

    """
    theta = check_theta(theta)
    if readings < 1:
        raise ParamError(f'readings={readings} is out of range: expected an integer >= 1')
    for p_err in p_errs:
        if not 0.0 <= p_err <= 1.0:
            raise ParamError(f'p_err={p_err!r} is out of range: expected a number in [0, 1]')
    keys = [(truth, float(p)) for p in p_errs for truth in ('empty', 'occupied')]
    uniform = np.random.default_rng(seed).random((readings, 2))
    # One cell per (truth, p_err), all run together: the loop is over readings.
    truth = np.array([1.0 if t == 'occupied' else -1.0 for t, _ in keys])
    wrong = uniform[:, [0 if t == 'empty' else 1 for t, _ in keys]] < [p for _, p in keys]
    obs = np.where(wrong, -truth, truth)
    cells = _rule(rule, params, len(keys))
    index = np.arange(len(keys))
    false_certain = np.zeros(len(keys), np.int64)
    for row in obs:
        cells.update(index, row)
        belief = cells.belief()
        false_certain += np.where(truth > 0, belief <= -theta, belief >= theta)
    return {key: float(n) / readings for key, n in zip(keys, false_certain.tolist())}


def robustness(rule: str, params: ParamSet | Mapping[str, Any] | None = None, *,
               p_err: float, truth: str = 'empty', theta: float = THETA,
               readings: int = ROBUSTNESS_READINGS, seed: int = ROBUSTNESS_SEED) -> float:
    """
    One value of :func:`robustness_table`.

    :param truth: ``'empty'`` or ``'occupied'``.

    """
    if truth not in ('empty', 'occupied'):
        raise ParamError(f"truth={truth!r} is not allowed: expected 'empty' or 'occupied'")
    table = robustness_table(rule, params, theta=theta, p_errs=(p_err,), readings=readings,
                             seed=seed)
    return table[(truth, float(p_err))]
