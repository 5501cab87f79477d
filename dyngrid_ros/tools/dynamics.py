"""
``dyngrid dynamics``: the dynamics lab of paper §2.1 (SPEC §4).

Runs update rules over a test series on one cell, prints TSO and TSH for every
change of the series and the robustness against wrong readings, as a table or
as JSON, and draws belief against tick the way the paper's figures do. With
``--paper OUTDIR`` it writes the paper's comparison (:func:`paper_comparison`).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import itertools
import json
import pathlib
import sys
from typing import Any, Sequence

from dyngrid_ros.core.params import ParamError, ParamSet
from dyngrid_ros.core.rules import CELL_RULES, RULES
from dyngrid_ros.evaluation.dynamics import (analyse, cell_rule_class, check_theta, DynamicsResult,
                                             P_ERRS, parse_series, ROBUSTNESS_READINGS,
                                             robustness_table, series_text, THETA)

__all__ = ['Line', 'format_table', 'paper_comparison', 'plot_lines', 'register', 'run',
           'sweep_params']

DEFAULT_SERIES = '-10 +40'
#: The series of the TSO/TSH table of the paper comparison: figure 2's, then a hole.
TABLE_SERIES = '-10 +40 -40'


@dataclass(frozen=True)
class Line:
    """One rule with one set of parameters over the series: a line of a plot or table."""

    label: str
    result: DynamicsResult


# -- parameters -------------------------------------------------------------

def _split_param(item: str) -> tuple[str, list[str]]:
    name, sep, values = item.partition('=')
    name = name.strip()
    parts = [v.strip() for v in values.split(',')]
    if not sep or not name or not all(parts):
        raise ParamError(f'--param {item!r} is not allowed: expected NAME=VALUE or '
                         'NAME=VALUE,VALUE,... (e.g. memory=12 or speed=1,0.6,0.4)')
    return name, parts


def sweep_params(items: Sequence[str], rules: Sequence[str]) -> dict[str, list[ParamSet]]:
    """
    Turn ``--param`` arguments into validated parameter sets for each rule.

    ``NAME=VALUE`` sets a parameter of every rule in ``rules`` that has one of
    that name; ``RULE.NAME=VALUE`` only that rule's. Several comma-separated
    values make a sweep: one parameter set per combination, in order.

    :returns: For each rule, its parameter sets (one, the defaults changed by
        the given values, without a sweep).
    :raises ParamError: For a malformed item, a name that no selected rule
        has, a name given twice, or a bad value (named with its range).

    """
    given: dict[tuple[str | None, str], list[str]] = {}
    for item in items:
        name, values = _split_param(item)
        scope: str | None = None
        if '.' in name:
            scope, name = name.split('.', 1)
            try:
                cell_rule_class(scope)
            except ParamError as error:
                raise ParamError(f'--param {item!r}: {error}') from None
            if scope not in rules:
                raise ParamError(f'--param {item!r}: rule {scope!r} is not selected '
                                 f'(selected: {", ".join(rules)})')
        if (scope, name) in given:
            raise ParamError(f'--param {name!r} is given twice: give several values '
                             'as NAME=VALUE,VALUE')
        given[(scope, name)] = values
    for scope, name in given:
        owners = [r for r in rules if (scope in (None, r)) and name in RULES[r].Params.specs()]
        if not owners:
            known = sorted({n for r in rules for n in RULES[r].Params.specs()})
            which = scope or ', '.join(rules)
            raise ParamError(f'--param {name!r}: no such parameter of {which}; known are '
                             + ', '.join(known))
    out: dict[str, list[ParamSet]] = {}
    for rule in rules:
        cls = RULES[rule].Params
        mine: dict[str, list[str]] = {}
        for (scope, name), values in given.items():
            if name in cls.specs() and scope in (None, rule):
                if scope is not None or name not in mine:
                    mine[name] = values
        names = list(mine)
        out[rule] = [_param_set(cls, dict(zip(names, combo)))
                     for combo in itertools.product(*(mine[n] for n in names))]
    return out


def _param_set(cls: type[ParamSet], values: dict[str, str]) -> ParamSet:
    try:
        return cls.from_mapping(values)
    except ParamError:
        raise
    except (ValueError, OverflowError):
        # A value that cannot even be described (nan, inf): still one clear line.
        shown = ', '.join(f'{cls.qualified(k)}={v}' for k, v in values.items())
        raise ParamError(f'{shown} is not allowed: expected finite values in the ranges '
                         'of mapper --help') from None


def _fmt(value: Any) -> str:
    return f'{value:g}' if isinstance(value, float) else str(value)


def _params_text(params: ParamSet) -> str:
    return ' '.join(f'{k}={_fmt(v)}' for k, v in params.as_dict().items())


def _label(rule: str, params: ParamSet, swept: Sequence[str], with_rule: bool) -> str:
    parts = [rule] if with_rule or not swept else []
    parts += [f'{n}={_fmt(getattr(params, n))}' for n in swept]
    return ' '.join(parts)


def _swept(sets: Sequence[ParamSet]) -> list[str]:
    """Names of the parameters whose values differ between ``sets``."""
    if len(sets) < 2:
        return []
    first = sets[0].as_dict()
    return [n for n in first if any(s.as_dict()[n] != first[n] for s in sets[1:])]


# -- table ------------------------------------------------------------------

def _changes_text(result: DynamicsResult) -> str:
    if not result.changes:
        return '(no readings)'
    return ', '.join(f'{c.kind} {"never" if c.latency is None else c.latency} @{c.tick}'
                     for c in result.changes)


def _rob_text(table: dict[tuple[str, float], float], p_err: float) -> str:
    return f'{table[("empty", p_err)]:.4f} / {table[("occupied", p_err)]:.4f}'


def format_table(lines: Sequence[Line], robust: Sequence[dict[tuple[str, float], float]], *,
                 markdown: bool = False, p_errs: Sequence[float] = P_ERRS) -> str:
    """
    Format the readable table: rule, parameters, TSO/TSH per change, robustness.

    :param lines: The runs.
    :param robust: For each line, its :func:`robustness_table`.
    :param markdown: A Markdown table instead of aligned text.

    """
    rob_heads = [f'robustness p_err={p:g} (empty / occupied)' for p in p_errs]
    if markdown:
        head = ['rule', 'parameters', 'TSO/TSH per change (readings @ tick)'] + rob_heads
        rows = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
        for line, table in zip(lines, robust):
            cells = [line.label, f'`{_params_text(line.result.params)}`',
                     _changes_text(line.result)] + [_rob_text(table, p) for p in p_errs]
            rows.append('| ' + ' | '.join(cells) + ' |')
        return '\n'.join(rows) + '\n'
    width = max([len('rule')] + [len(line.label) for line in lines]) + 2
    changes = [_changes_text(line.result) for line in lines]
    cwidth = max([len('TSO/TSH per change (readings @ tick)')] + [len(c) for c in changes]) + 2
    rwidth = max(len(h) for h in rob_heads) + 2
    out = ['rule'.ljust(width) + 'TSO/TSH per change (readings @ tick)'.ljust(cwidth)
           + ''.join(h.ljust(rwidth) for h in rob_heads).rstrip()]
    for line, text, table in zip(lines, changes, robust):
        out.append(line.label.ljust(width) + text.ljust(cwidth)
                   + ''.join(_rob_text(table, p).ljust(rwidth) for p in p_errs).rstrip())
        out.append(' ' * width + 'params: ' + _params_text(line.result.params))
    return '\n'.join(out) + '\n'


def _table_preamble(series: str, theta: float) -> str:
    return (f'series "{series}", theta {theta:g}; TSO/TSH: readings of the new sign until '
            f'the belief reaches +-theta ("never" if it does not before the next change).\n'
            f'robustness: fraction of {ROBUSTNESS_READINGS} readings of a truly empty / '
            'occupied cell, each wrong with probability p_err, after which the belief is '
            'falsely past the threshold (0 = never fooled; lower is more robust).\n')


# -- plots ------------------------------------------------------------------

def plot_lines(lines: Sequence[Line], path: pathlib.Path, *, title: str = '') -> pathlib.Path:
    """
    Draw belief against tick, one line per run, observations as +-0.1 bars.

    As in the paper's figures: each tick is one observation; a bar of +0.1 is
    a surface reading, -0.1 an emptiness reading; forgetting steps are grey
    marks on the axis. The thresholds +-theta are dashed, and a dot marks where
    each line first reached the threshold after a change.

    :returns: ``path``.

    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    import numpy as np

    first = lines[0].result
    steps = first.steps
    x = np.arange(len(steps))
    figure = Figure(figsize=(10, 4.8), dpi=110)
    FigureCanvasAgg(figure)
    ax = figure.add_subplot()
    reading = steps != 0
    ax.bar(x[reading], 0.1 * steps[reading], width=0.8, color='0.55', label='observation')
    if (~reading).any():
        ax.plot(x[~reading], np.zeros((~reading).sum()), linestyle='none', marker='|',
                markersize=9, color='0.3', label='forgetting step')
    for theta in sorted({line.result.theta for line in lines}):
        ax.axhline(theta, color='0.6', linestyle='--', linewidth=0.8)
        ax.axhline(-theta, color='0.6', linestyle='--', linewidth=0.8)
    ax.axhline(0.0, color='0.3', linewidth=0.6)
    for line in lines:
        result = line.result
        (drawn,) = ax.plot(x, result.belief, linewidth=1.6, label=line.label)
        for change in result.changes:
            if change.latency is not None:
                target = result.theta if change.to == 'occupied' else -result.theta
                seg = result.belief[change.tick:]
                hit = change.tick + int(np.flatnonzero(
                    seg >= target if target > 0 else seg <= target)[0])
                ax.plot([hit], [result.belief[hit]], marker='o', markersize=4,
                        color=drawn.get_color())
    ax.set_xlim(-1, len(steps))
    ax.set_ylim(-1.1, 1.1)
    ax.set_xlabel('tick (one observation or forgetting step each)')
    ax.set_ylabel('belief (-1 empty, +1 occupied)')
    ax.set_title(title or f'series "{series_text(first.series)}"', fontsize=11)
    ax.grid(True, alpha=0.25)
    ax.legend(loc='upper left', bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    figure.tight_layout()
    path = pathlib.Path(path)
    figure.savefig(path, format='png')
    return path


# -- the paper's comparison --------------------------------------------------

@dataclass(frozen=True)
class _Figure:
    stem: str
    title: str
    rule: str
    series: str
    sweep: tuple[tuple[str, tuple[dict[str, Any], ...]], ...] = ()
    note: str = ''


def _paper_figures() -> list[_Figure]:
    alternating = '+20 -20 +20 -20 +20'
    symmetric = tuple({'p_occ': p, 'p_free': round(1.0 - p, 10)} for p in (0.55, 0.6, 0.7, 0.8))
    return [
        _Figure('fig2_probabilistic', 'Fig. 2: TSO and TSH, probabilistic p(occ|obs) = 0.7 / 0.3',
                'probabilistic', '-10 +40',
                note='the paper: the obstacle shows in 15 readings, tick 10 to 25'),
        _Figure('fig3_differential_speed', 'Fig. 3: latency of the differential rule by speed',
                'differential', alternating,
                (('speed', tuple({'speed': s} for s in (1.0, 0.6, 0.4, 0.25))),),
                note='five fixed alternating intervals; the text gives no length, 20 here'),
        _Figure('fig5_majority', 'Fig. 5: latency in majority voting (N=10, noise 2, sat. 8)',
                'majority', alternating, note='same five alternating intervals'),
        _Figure('fig6_probabilistic_inertia',
                'Fig. 6: probabilistic inertia grows with the supporting evidence',
                'probabilistic', '+5 -10 +15 -20 +25 -30 +35',
                note='alternating periods, progressively longer; the text gives no lengths'),
        _Figure('fig7_probabilistic_models',
                'Fig. 7: probabilistic with symmetric models p(occ|obs) = 0.55 ... 0.8',
                'probabilistic', '-15 +15 -15 +15 -15', (('p_occ', symmetric),),
                note='period of 15: only 0.8 reaches the delta clamp (12 readings)'),
        _Figure('fig9_histogramic', 'Fig. 9: latency in the histogramic rule (+3 / -1)',
                'histogramic', '+10 -20 +10 -20',
                note='TSH is three times TSO'),
    ]


def paper_comparison(outdir: pathlib.Path, *, theta: float = THETA) -> list[pathlib.Path]:
    """
    Write the paper's comparison into ``outdir``.

    PNG plots for the series of the paper's figures 2, 3, 5, 6, 7 and 9 (as
    far as the text describes them), and the TSO/TSH table of all rules with
    their default parameters on the series ``-10 +40 -40`` (figure 2's, then a
    hole) as Markdown (``dynamics_table.md``) and JSON
    (``dynamics_table.json``), with the latencies of every figure's lines.

    :returns: The paths written, plots first.

    """
    outdir = pathlib.Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    theta = check_theta(theta)
    written: list[pathlib.Path] = []
    figures_json = []
    figures_md = []
    for fig in _paper_figures():
        cls = cell_rule_class(fig.rule)
        variants = [dict(v) for v in fig.sweep[0][1]] if fig.sweep else [{}]
        lines = []
        for values in variants:
            params = cls.Params.from_mapping(values)
            label = ' '.join(f'{k}={_fmt(v)}' for k, v in values.items()) or fig.rule
            lines.append(Line(label, analyse(fig.rule, fig.series, params, theta)))
        path = plot_lines(lines, outdir / f'{fig.stem}.png',
                          title=f'{fig.title}\nseries "{fig.series}"')
        written.append(path)
        figures_json.append({
            'figure': fig.stem, 'title': fig.title, 'rule': fig.rule, 'series': fig.series,
            'note': fig.note, 'png': path.name,
            'lines': [dict(line.result.as_json(), label=line.label) for line in lines]})
        figures_md.append(f'### {fig.title}\n\n`{path.name}`, series `{fig.series}`'
                          + (f' ({fig.note})' if fig.note else '') + '\n\n'
                          + '\n'.join(f'- {line.label}: {_changes_text(line.result)}'
                                      for line in lines) + '\n')
    lines = [Line(rule, analyse(rule, TABLE_SERIES, None, theta)) for rule in CELL_RULES]
    robust = [robustness_table(line.result.rule, line.result.params, theta=theta)
              for line in lines]
    md = outdir / 'dynamics_table.md'
    md.write_text(
        '# Dynamics of the update rules (paper §2.1, SPEC §4)\n\n'
        '## TSO and TSH of every rule, default parameters\n\n'
        + _table_preamble(TABLE_SERIES, theta).replace('\n', '\n\n')
        + format_table(lines, robust, markdown=True)
        + "\n## The series of the paper's figures\n\n" + '\n'.join(figures_md),
        encoding='utf-8')
    js = outdir / 'dynamics_table.json'
    js.write_text(json.dumps({
        'series': TABLE_SERIES, 'theta': theta, 'robustness_readings': ROBUSTNESS_READINGS,
        'rules': [dict(line.result.as_json(), robustness=[
            {'p_err': p, 'truth': t, 'fraction': table[(t, p)]}
            for p in P_ERRS for t in ('empty', 'occupied')])
            for line, table in zip(lines, robust)],
        'figures': figures_json}, indent=1) + '\n', encoding='utf-8')
    return written + [md, js]


# -- the subcommand ----------------------------------------------------------

def register(subparsers: Any) -> None:
    """Add the ``dynamics`` subcommand."""
    rules = ', '.join(CELL_RULES)
    parser = subparsers.add_parser(
        'dynamics', help='TSO, TSH and robustness of the update rules on a test series',
        description=(
            'Run update rules on one cell over a test series and measure how fast the '
            'belief follows each change (TSO: time to show an obstacle, TSH: time to show '
            'a hole, in readings) and how often wrong readings fool it (robustness). '
            "Paper §2.1. The nav2 baseline (nav2 RangeSensorLayer's model, "
            'ported) is not here: it has its own sensor model and no single-cell update '
            '(run it on a bag with dyngrid process or compare).'),
        epilog=(
            'examples:\n'
            '  dyngrid dynamics --rule probabilistic --series "-10 +40"\n'
            '  dyngrid dynamics --rule differential --param speed=1,0.6,0.4,0.25 '
            '--series "+20 -20 +20" --plot speed.png\n'
            '  dyngrid dynamics --rule all --series "+30 f20 -30" --json\n'
            '  dyngrid dynamics --paper out/dynamics'),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--rule', default='all', metavar='RULE|all',
                        help=f'the rule ({rules}) or all of them (default: all)')
    parser.add_argument('--param', action='append', default=[], metavar='NAME=VALUE',
                        help='set a rule parameter by its name in the rule (memory=12: '
                        'majority.memory of mapper --help, which gives its range); '
                        'repeat for several; comma-separated values sweep it '
                        '(speed=1,0.6,0.4); RULE.NAME=VALUE for one rule of --rule all')
    parser.add_argument('--series', default=DEFAULT_SERIES, metavar='TOKENS',
                        help='test series: +N surface readings, -N emptiness readings, '
                        f'fN forgetting steps (default: "{DEFAULT_SERIES}")')
    parser.add_argument('--theta', type=float, default=THETA,
                        help=f'belief threshold of TSO/TSH in (0, 1] (default: {THETA})')
    parser.add_argument('--json', action='store_true',
                        help='print JSON: one object, or a list for several rules or a sweep')
    parser.add_argument('--plot', type=pathlib.Path, metavar='FILE.png',
                        help='draw belief against tick into this PNG')
    parser.add_argument('--paper', type=pathlib.Path, metavar='OUTDIR',
                        help="write the paper's comparison (plots of figures 2, 3, 5, 6, 7, "
                        '9 and the TSO/TSH table) into OUTDIR; uses only --theta')
    parser.set_defaults(func=run)


def _error(message: str) -> int:
    print(f'dyngrid dynamics: error: {message}', file=sys.stderr)
    return 1


def run(args: argparse.Namespace) -> int:
    """Run ``dyngrid dynamics``; returns the exit status."""
    theta = check_theta(args.theta)
    if args.plot is not None:
        # The plot's directory now, as process and compare make theirs.
        from dyngrid_ros.data_io.bagio import BagError
        from dyngrid_ros.tools.process import make_output_directory
        try:
            make_output_directory('--plot', args.plot)
        except BagError as error:
            return _error(str(error))
    if args.paper is not None:
        try:
            paths = paper_comparison(args.paper, theta=theta)
        except OSError as error:
            return _error(f'cannot write the comparison into {str(args.paper)!r}: {error}')
        print(f'wrote the paper comparison ({len(paths)} files):')
        for path in paths:
            print(f'  {path}')
        return 0
    rules = list(CELL_RULES) if args.rule == 'all' else [cell_rule_class(args.rule).name]
    tokens = parse_series(args.series)
    sets = sweep_params(args.param, rules)
    lines = []
    for rule in rules:
        swept = _swept(sets[rule])
        for params in sets[rule]:
            label = _label(rule, params, swept, with_rule=len(rules) > 1)
            lines.append(Line(label, analyse(rule, tokens, params, theta)))
    if args.plot is not None:
        title = (f'{args.rule if len(rules) == 1 else "all rules"}: '
                 f'series "{series_text(tokens)}"')
        try:
            plot_lines(lines, args.plot, title=title)
        except OSError as error:
            return _error(f'cannot write the plot {str(args.plot)!r}: {error}')
    if args.json:
        objects = [line.result.as_json() for line in lines]
        single = args.rule != 'all' and len(objects) == 1
        print(json.dumps(objects[0] if single else objects))
    else:
        robust = [robustness_table(line.result.rule, line.result.params, theta=theta)
                  for line in lines]
        print(_table_preamble(series_text(tokens), theta))
        print(format_table(lines, robust), end='')
        if args.plot is not None:
            print(f'\nplot: {args.plot}')
    return 0
