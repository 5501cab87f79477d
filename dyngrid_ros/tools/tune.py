"""
``dyngrid tune``: the parameters of a rule for the TSO and TSH you want.

Say the latencies you want (readings, SPEC §4) and get the parameters: the
tuner runs a rule over a search of its main parameters (:data:`SPACES`, every
value inside the parameter's declared range), keeps the sets whose TSO and
TSH on the test series are within the targets, and among them prefers the
most robust. It prints the trade-off front it found (TSO, TSH, robustness),
or says plainly that the rule cannot meet the targets and what comes closest.

The series is SPEC §4's, by default the paper table's ``-10 +40 -40``, with a
forgetting step after every ``forget_every`` readings (default 3: a cell in
one sonar's cone gets about three readings per second and the node forgets
once a second), so that the rules whose liveliness is their forgetting
(``markov``'s ``transition``, ``differential``'s ``forgetting``, the
decays) are measured as they run. The series actually run is printed in
``dyngrid dynamics`` syntax, so ``dyngrid dynamics --series`` reproduces any
line of the front.

Robustness (:func:`crossings`): a truly steady cell (empty, and occupied),
each reading wrong with probability ``p_err``, forgetting at the same
cadence; after a burn-in, the expected number of times per 1,000 readings
that the belief crosses to the wrong side of 0 (its sign says the wrong
thing) and the wrong side of +-theta (falsely certain). The tuner optimises
the first and reports the second. Lower is more robust.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import itertools
import json
import math
import pathlib
import sys
import time
from typing import Any, Mapping, Sequence

from dyngrid_ros.core.config import dump_params_yaml, MapperConfig
from dyngrid_ros.core.params import ParamError, ParamSet
from dyngrid_ros.core.rules import CELL_RULES, make_rule
from dyngrid_ros.evaluation.dynamics import (analyse, check_theta, FORGET, parse_series, THETA,
                                             ticks)
import numpy as np

__all__ = ['Candidate', 'DEFAULT_SAMPLES', 'DEFAULT_SERIES', 'FORGET_EVERY', 'P_ERR', 'SPACES',
           'TuneResult', 'candidates', 'crossings', 'register', 'tune', 'tuning_series']

#: The test series, before the forgetting steps: the paper table's.
DEFAULT_SERIES = '-10 +40 -40'
#: Readings between two forgetting steps.
FORGET_EVERY = 3
#: Error probability of the robustness measure.
P_ERR = 0.1
#: Parameter sets measured per rule by the default search (besides the defaults).
DEFAULT_SAMPLES = 200
#: Seed of the search's sample and of the robustness readings.
SEED = 20121007
#: The robustness run: cells per true state, readings per cell, readings of burn-in.
ROBUST_CELLS = 100
ROBUST_READINGS = 400
BURN_IN = 100

_LEVELS_OCC = (0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95)
_LEVELS_FREE = tuple(round(1.0 - p, 2) for p in _LEVELS_OCC)
_DECAYS = (1.0, 0.99, 0.97, 0.95, 0.9, 0.8)

#: The main parameters of every rule and the values searched (within their ranges).
SPACES: dict[str, dict[str, tuple[Any, ...]]] = {
    'probabilistic': {'p_occ': _LEVELS_OCC, 'p_free': _LEVELS_FREE, 'decay': _DECAYS},
    'evidence': {'m_occ': (0.2, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95),
                 'm_emp': (0.2, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95), 'decay': _DECAYS},
    'fuzzy': {'k_occ': (0.2, 0.4, 0.6, 0.7, 0.8, 1.0), 'k_emp': (0.2, 0.4, 0.6, 0.7, 0.8, 1.0),
              'union': ('algebraic_sum', 'bounded_sum', 'max', 'weighted_average'),
              'weight': (0.1, 0.3, 0.5, 0.8), 'decay': (1.0, 0.95, 0.9, 0.8)},
    'histogramic': {'cv_max': (5, 10, 15, 20, 30), 'increment': (1, 2, 3, 4, 6),
                    'decrement': (1, 2, 3, 4), 'decay': (1.0, 0.95, 0.9, 0.8)},
    'differential': {'speed': (0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0),
                     'seq_length': (1, 2, 3, 4, 6, 8), 'forgetting': _DECAYS},
    'majority': {'memory': (3, 5, 7, 10, 14, 20, 30), 'noise_th': (0, 1, 2, 3, 5, 8),
                 'saturation_th': (1, 2, 3, 4, 6, 8, 10, 14, 20)},
    'markov': {'p_occ': _LEVELS_OCC, 'p_free': _LEVELS_FREE,
               'transition': (0.0, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.3),
               'adaptive': (False, True)},
}


def tuning_series(series: str = DEFAULT_SERIES, forget_every: int = FORGET_EVERY) -> str:
    """
    Give ``series`` with a forgetting step after every ``forget_every`` readings (0: none).

    In ``dyngrid dynamics`` syntax: ``tuning_series('-4 +2', 3)`` is ``'-3 f1 -1 +2 f1'``.
    """
    if forget_every < 0:
        raise ParamError(f'forget_every={forget_every} is out of range: expected an integer >= 0')
    steps = ticks(parse_series(series))
    out: list[int] = []
    readings = 0
    for step in steps.tolist():
        out.append(step)
        if step != FORGET:
            readings += 1
            if forget_every and readings % forget_every == 0:
                out.append(FORGET)
    tokens = []
    for value, run in itertools.groupby(out):
        n = len(list(run))
        tokens.append(f'f{n}' if value == FORGET else f'{"+" if value > 0 else "-"}{n}')
    return ' '.join(tokens)


def candidates(rule: str, samples: int = DEFAULT_SAMPLES, seed: int = SEED) -> list[ParamSet]:
    """
    Give the parameter sets searched: the rule's defaults, then a sample of its grid.

    The grid is every combination of :data:`SPACES`' values that the rule
    accepts (combinations its checks refuse, such as ``noise_th >=
    saturation_th``, are left out); with ``samples`` or fewer it is searched
    whole, else a random sample of ``samples`` (fixed ``seed``).
    """
    cls = CELL_RULES[rule].Params
    space = SPACES[rule]
    found: dict[tuple, ParamSet] = {}
    default = cls()
    found[tuple(sorted(default.as_dict().items()))] = default
    grid = []
    for values in itertools.product(*space.values()):
        mapping = dict(zip(space, values))
        if mapping.get('union', 'weighted_average') != 'weighted_average':
            mapping['weight'] = default.as_dict()['weight']     # used by weighted_average only
        try:
            params = cls.from_mapping(mapping)
        except ParamError:
            continue
        key = tuple(sorted(params.as_dict().items()))
        if key not in found:
            found[key] = params
            grid.append(key)
    if len(grid) > samples:
        chosen = np.random.default_rng(seed).choice(len(grid), samples, replace=False)
        keep = {grid[i] for i in chosen.tolist()}
        found = {k: v for i, (k, v) in enumerate(found.items()) if i == 0 or k in keep}
    return list(found.values())


def crossings(rule: str, params: ParamSet | Mapping[str, Any] | None = None, *,
              p_err: float = P_ERR, theta: float = THETA, forget_every: int = FORGET_EVERY,
              cells: int = ROBUST_CELLS, readings: int = ROBUST_READINGS,
              burn_in: int = BURN_IN, seed: int = SEED) -> tuple[float, float]:
    """
    Robustness of a truly steady cell: wrong-side crossings of 0 and of +-theta per 1,000 readings.

    ``cells`` truly empty and ``cells`` truly occupied cells get ``readings``
    readings each, every one wrong with probability ``p_err`` (the same random
    numbers for every rule and parameter set), and a forgetting step after
    every ``forget_every`` readings. After ``burn_in`` readings, a crossing
    is a tick (a reading or a forgetting step) after which the belief is on the wrong
    side (b > 0 for an empty cell, b < 0 for an occupied one; b >= theta,
    b <= -theta) having not been before it. The mean over both true states.
    """
    theta = check_theta(theta)
    if not 0.0 <= p_err <= 1.0:
        raise ParamError(f'p_err={p_err!r} is out of range: expected a number in [0, 1]')
    truth = np.repeat([-1.0, 1.0], cells)
    wrong = np.random.default_rng(seed).random((readings, 2 * cells)) < p_err
    obs = np.where(wrong, -truth, truth)
    grid = make_rule(rule, 2 * cells, params)
    index = np.arange(2 * cells)
    forgets = forget_every > 0 and grid.forgets
    # The belief after every tick, reading or forgetting step, as the series have it.
    belief = []
    start = 0
    for i in range(readings):
        if i == burn_in - 1:
            start = len(belief)
        grid.update(index, obs[i])
        belief.append(grid.belief())
        if forgets and (i + 1) % forget_every == 0:
            grid.forget()
            belief.append(grid.belief())
    signed = np.array(belief[start:]) * truth           # > 0: the right side
    counted = (readings - burn_in) * 2 * cells / 1000.0

    def entered(wrong_side: np.ndarray) -> float:
        return float(np.count_nonzero(wrong_side[1:] & ~wrong_side[:-1])) / counted

    return entered(signed < 0.0), entered(signed <= -theta)


@dataclass(frozen=True)
class Candidate:
    """
    One parameter set measured.

    :ivar params: The parameters.
    :ivar tso: The longest TSO of the series (readings); None if one is never shown.
    :ivar tsh: The same for TSH.
    :ivar sign_crossings: Wrong-side crossings of 0 per 1,000 readings.
    :ivar theta_crossings: Wrong-side crossings of +-theta per 1,000 readings.

    """

    params: ParamSet
    tso: int | None
    tsh: int | None
    sign_crossings: float
    theta_crossings: float

    def meets(self, tso: int, tsh: int) -> bool:
        """Whether both latencies are within the targets."""
        return self.tso is not None and self.tsh is not None and self.tso <= tso and (
            self.tsh <= tsh)

    def shortfall(self, tso: int, tsh: int) -> float:
        """Give the readings beyond the targets, both summed (inf for a change never shown)."""
        if self.tso is None or self.tsh is None:
            return math.inf
        return max(self.tso - tso, 0) + max(self.tsh - tsh, 0)

    def as_json(self) -> dict[str, Any]:
        return {'params': self.params.as_dict(), 'tso': self.tso, 'tsh': self.tsh,
                'sign_crossings_per_1000': self.sign_crossings,
                'theta_crossings_per_1000': self.theta_crossings}


@dataclass(frozen=True)
class TuneResult:
    """
    The search of one rule.

    :ivar rule: The rule.
    :ivar tso: The TSO target (readings).
    :ivar tsh: The TSH target.
    :ivar series: The series run, in ``dyngrid dynamics`` syntax.
    :ivar p_err: The error probability of the robustness.
    :ivar searched: Every parameter set measured.
    :ivar front: The sets meeting the targets that no other one beats in TSO,
        TSH and sign crossings at once, the most robust first; empty when none
        meets them.
    :ivar closest: When none meets them, the one with the smallest shortfall
        (the most robust of those).
    :ivar seconds: The search's time.

    """

    rule: str
    tso: int
    tsh: int
    series: str
    p_err: float
    searched: tuple[Candidate, ...]
    front: tuple[Candidate, ...]
    closest: Candidate | None
    seconds: float

    @property
    def met(self) -> bool:
        """Whether some parameter set meets the targets."""
        return bool(self.front)

    @property
    def best(self) -> Candidate | None:
        """Give the most robust set meeting the targets, or None."""
        return self.front[0] if self.front else None

    def message(self) -> str:
        """One line: the best set, or plainly that the targets cannot be met."""
        if self.best is not None:
            return (f'{self.rule}: TSO {self.best.tso} <= {self.tso} and TSH {self.best.tsh} '
                    f'<= {self.tsh} with {_params_text(self.best.params)} '
                    f'({self.best.sign_crossings:.2f} sign / {self.best.theta_crossings:.2f} '
                    f'theta crossings per 1000 readings at p_err {self.p_err})')
        c = self.closest
        return (f'{self.rule} cannot meet TSO <= {self.tso} and TSH <= {self.tsh}: none of the '
                f'{len(self.searched)} parameter sets searched does; closest: TSO '
                f'{_latency(c.tso)}, TSH {_latency(c.tsh)} with {_params_text(c.params)}')

    def as_json(self) -> dict[str, Any]:
        return {'rule': self.rule, 'tso_target': self.tso, 'tsh_target': self.tsh,
                'series': self.series, 'p_err': self.p_err, 'met': self.met,
                'searched': len(self.searched), 'seconds': round(self.seconds, 3),
                'best': self.best.as_json() if self.best else None,
                'front': [c.as_json() for c in self.front],
                'closest': self.closest.as_json() if self.closest else None,
                'message': self.message()}


def _latency(value: int | None) -> str:
    return 'never' if value is None else str(value)


def _params_text(params: ParamSet) -> str:
    return ' '.join(f'{k}={v:g}' if isinstance(v, float) else f'{k}={v}'
                    for k, v in params.as_dict().items())


def _worst(latencies: Sequence[int | None]) -> int | None:
    if not latencies or any(v is None for v in latencies):
        return None
    return max(latencies)


def _pareto(found: Sequence[Candidate]) -> list[Candidate]:
    def beaten(a: Candidate) -> bool:
        return any(b.tso <= a.tso and b.tsh <= a.tsh and b.sign_crossings <= a.sign_crossings
                   and (b.tso, b.tsh, b.sign_crossings) != (a.tso, a.tsh, a.sign_crossings)
                   for b in found)

    front = [c for c in found if not beaten(c)]
    # One line per point of the trade-off: the most robust at theta of equal ones.
    unique: dict[tuple, Candidate] = {}
    for c in sorted(front, key=lambda c: c.theta_crossings):
        unique.setdefault((c.tso, c.tsh, c.sign_crossings), c)
    return sorted(unique.values(),
                  key=lambda c: (c.sign_crossings, c.theta_crossings, c.tso + c.tsh))


def tune(rule: str, tso: int, tsh: int, *, p_err: float = P_ERR,
         series: str = DEFAULT_SERIES, forget_every: int = FORGET_EVERY,
         theta: float = THETA, samples: int = DEFAULT_SAMPLES) -> TuneResult:
    """
    Search ``rule``'s parameters for TSO <= ``tso`` and TSH <= ``tsh``, the most robust first.

    :raises ParamError: For a rule without single-cell update, or bad targets.

    """
    if rule not in CELL_RULES:
        raise ParamError(f'rule={rule!r} is not allowed: expected one of '
                         f'{", ".join(CELL_RULES)} (or all)')
    for name, value in (('tso', tso), ('tsh', tsh)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ParamError(f'{name}={value!r} is out of range: expected an integer >= 1')
    if samples < 1:
        raise ParamError(f'samples={samples!r} is out of range: expected an integer >= 1')
    start = time.perf_counter()
    run = tuning_series(series, forget_every)
    tokens = parse_series(run)
    measured = []
    for params in candidates(rule, samples):
        result = analyse(rule, tokens, params, theta)
        sign, at_theta = crossings(rule, params, p_err=p_err, theta=theta,
                                   forget_every=forget_every)
        measured.append(Candidate(params, _worst(result.tso), _worst(result.tsh),
                                  sign, at_theta))
    meeting = [c for c in measured if c.meets(tso, tsh)]
    front = _pareto(meeting)
    closest = None
    if not front:
        closest = min(measured, key=lambda c: (c.shortfall(tso, tsh), c.sign_crossings,
                                               c.theta_crossings))
    return TuneResult(rule, tso, tsh, run, p_err, tuple(measured), tuple(front), closest,
                      time.perf_counter() - start)


# -- output ------------------------------------------------------------------

def format_front(result: TuneResult) -> str:
    """Format the front as a table, most robust first, after the one-line verdict."""
    lines = [result.message()]
    if result.front:
        lines.append(f'trade-off front ({len(result.front)} of {len(result.searched)} sets '
                     f'searched in {result.seconds:.1f} s):')
        lines.append(f'  {"TSO":>4} {"TSH":>4} {"sign/1000":>9} {"theta/1000":>10}  params')
        for c in result.front:
            lines.append(f'  {c.tso:>4} {c.tsh:>4} {c.sign_crossings:>9.2f} '
                         f'{c.theta_crossings:>10.2f}  {_params_text(c.params)}')
    return '\n'.join(lines) + '\n'


def plot_front(results: Sequence[TuneResult], path: pathlib.Path) -> pathlib.Path:
    """Draw TSO against TSH of every set searched, the front ringed, the targets dashed."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(figsize=(7, 5))
    for i, result in enumerate(results):
        colour = f'C{i}'
        shown = [c for c in result.searched if c.tso is not None and c.tsh is not None]
        axes.scatter([c.tso for c in shown], [c.tsh for c in shown], s=8, alpha=0.3,
                     color=colour, label=f'{result.rule} ({len(result.searched)} sets)')
        axes.scatter([c.tso for c in result.front], [c.tsh for c in result.front], s=40,
                     facecolors='none', edgecolors=colour)
    axes.axvline(results[0].tso, ls='--', color='k', lw=0.8)
    axes.axhline(results[0].tsh, ls='--', color='k', lw=0.8)
    axes.set_xlabel('TSO (readings)')
    axes.set_ylabel('TSH (readings)')
    axes.set_title(f'dyngrid tune: TSO <= {results[0].tso}, TSH <= {results[0].tsh}; '
                   'ringed: the front')
    axes.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path)
    plt.close(figure)
    return path


# -- the subcommand ----------------------------------------------------------

def register(subparsers: Any) -> None:
    """Add the ``tune`` subcommand."""
    parser = subparsers.add_parser(
        'tune', help="search a rule's parameters for the TSO and TSH you want",
        description=(
            'Search the main parameters of an update rule for those whose TSO and TSH '
            '(time to show an obstacle and a hole, in readings, as dyngrid dynamics measures '
            'them) on the test series are within the targets, the most robust first, and '
            'print the trade-off front; or say plainly that the rule cannot meet '
            f'the targets and what comes closest. The series is "{DEFAULT_SERIES}" with a '
            'forgetting step after every --forget-every readings. Robustness: at --p-err, the '
            'expected wrong-side crossings of 0 (belief sign; optimised) and of +-theta '
            '(reported) per 1000 readings of a truly steady cell.'),
        epilog=('examples:\n'
                '  dyngrid tune --rule markov --tso 10 --tsh 10\n'
                '  dyngrid tune --rule all --tso 8 --tsh 8 --plot front.png\n'
                '  dyngrid tune --rule differential --tso 6 --tsh 6 --yaml tuned.yaml\n'
                '  mapper --ros-args --params-file tuned.yaml'),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--rule', required=True, metavar='RULE|all',
                        help=f'the rule ({", ".join(CELL_RULES)}) or all of them')
    parser.add_argument('--tso', type=int, required=True, metavar='N',
                        help='the longest time to show an obstacle wanted (readings)')
    parser.add_argument('--tsh', type=int, required=True, metavar='M',
                        help='the longest time to show a hole wanted (readings)')
    parser.add_argument('--p-err', type=float, default=P_ERR, metavar='P',
                        help=f'error probability of the robustness (default: {P_ERR})')
    parser.add_argument('--series', default=DEFAULT_SERIES, metavar='TOKENS',
                        help=f'test series before the forgetting steps (default: '
                        f'"{DEFAULT_SERIES}")')
    parser.add_argument('--forget-every', type=int, default=FORGET_EVERY, metavar='K',
                        help='a forgetting step after every K readings, 0 for none '
                        f'(default: {FORGET_EVERY})')
    parser.add_argument('--theta', type=float, default=THETA,
                        help=f'belief threshold in (0, 1] (default: {THETA})')
    parser.add_argument('--samples', type=int, default=DEFAULT_SAMPLES, metavar='N',
                        help=f'parameter sets per rule (default: {DEFAULT_SAMPLES})')
    parser.add_argument('--json', action='store_true', help='print JSON')
    parser.add_argument('--plot', type=pathlib.Path, metavar='FILE.png',
                        help='draw TSO against TSH of the sets searched into this PNG')
    parser.add_argument('--yaml', type=pathlib.Path, metavar='FILE',
                        help='write the best parameters as a ros__parameters file for '
                        'mapper --params-file (with --rule all: of the most robust rule)')
    parser.set_defaults(func=run)


def _order(r: TuneResult) -> tuple[bool, float]:
    # The rules meeting the targets first, the most robust first; then the closest.
    return (not r.met, r.best.sign_crossings if r.met else r.closest.shortfall(r.tso, r.tsh))


def _error(message: str) -> int:
    print(f'dyngrid tune: error: {message}', file=sys.stderr)
    return 1


def run(args: argparse.Namespace) -> int:
    """Run ``dyngrid tune``: 0 when the targets are met, 1 when not."""
    if args.plot is not None or args.yaml is not None:
        # The outputs' directories before the search, as process and compare make theirs.
        from dyngrid_ros.data_io.bagio import BagError
        from dyngrid_ros.tools.process import make_output_directory
        try:
            for option, path in (('--plot', args.plot), ('--yaml', args.yaml)):
                if path is not None:
                    make_output_directory(option, path)
        except BagError as error:
            return _error(str(error))
    rules = list(CELL_RULES) if args.rule == 'all' else [args.rule]
    results = [tune(rule, args.tso, args.tsh, p_err=args.p_err, series=args.series,
                    forget_every=args.forget_every, theta=args.theta, samples=args.samples)
               for rule in rules]
    met = [r for r in results if r.met]
    if args.json:
        objects = [r.as_json() for r in results]
        print(json.dumps(objects[0] if len(objects) == 1 else objects))
    else:
        print(f'series "{results[0].series}", theta {args.theta}, robustness at p_err '
              f'{args.p_err}: wrong-side crossings of 0 / of +-theta per 1000 readings of a '
              'truly steady cell.')
        if len(results) == 1:
            print(format_front(results[0]), end='')
        else:
            print(f'{"rule":<14} {"TSO":>5} {"TSH":>5} {"sign/1000":>9} {"theta/1000":>10}'
                  f' {"sets":>5} {"s":>5}  best (or closest) params')
            for r in sorted(results, key=_order):
                c = r.best or r.closest
                verdict = '' if r.met else '  (cannot meet the targets: closest)'
                print(f'{r.rule:<14} {_latency(c.tso):>5} {_latency(c.tsh):>5} '
                      f'{c.sign_crossings:>9.2f} {c.theta_crossings:>10.2f} '
                      f'{len(r.searched):>5} {r.seconds:>5.1f}  {_params_text(c.params)}'
                      f'{verdict}')
    if args.plot is not None:
        try:
            plot_front(results, args.plot)
        except OSError as error:
            return _error(f'cannot write the plot {str(args.plot)!r}: {error}')
    if args.yaml is not None and met:
        best = min(met, key=lambda r: (r.best.sign_crossings, r.best.theta_crossings))
        text = ('# dyngrid tune --rule {} --tso {} --tsh {} --p-err {}: {}\n'.format(
            args.rule, args.tso, args.tsh, args.p_err, best.message())
            + dump_params_yaml(MapperConfig(rule=best.rule, rule_params=best.best.params)))
        try:
            args.yaml.write_text(text, encoding='utf-8')
        except OSError as error:
            return _error(f'cannot write {str(args.yaml)!r}: {error}')
        if not args.json:
            print(f'parameters: {args.yaml}')
    elif args.yaml is not None and not args.json:
        print(f'no parameters written to {args.yaml}: the targets are not met')
    return 0 if met else 1
