"""
The study that chose ``dyngrid calibrate``'s objective: does it rank maps as the truth does.

Run as ``python -m dyngrid_ros.tools.calibration_study [--sets N] [--search N
[--searched NAME ...]] [--out FILE.json]``. It simulates the scenes (``dyngrid
simulate``, fixed seeds), draws ``--sets`` parameter sets of the default rule
from the calibration space (fixed seed; besides the shipped defaults, the
paper's model and two that hide: a slow rule that leaves echoes uncertain,
and a cone that touches only its axis), adds the trials of a ``--search``-trial
TPE search on each ``--searched`` objective (where a calibration really goes),
replays each scene with each set and prints, per scene, Spearman's rank
correlation of every candidate objective
(:data:`~dyngrid_ros.evaluation.calibration.OBJECTIVES`) with the ground
truth (:func:`~dyngrid_ros.evaluation.calibration.truth_score`, and each of
visible-face recall and false-free, TSO and TSH apart), and where the hiding
sets rank. Not a ``dyngrid`` subcommand: it documents a design decision.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import sys
import tempfile
import time
from typing import Any, Sequence

#: The scenes of the study: (name, scene, duration s, seed, extra simulate options).
SCENES = (('corridor', 'corridor', 60.0, 1, ()),
          ('arrive_leave', 'arrive_leave', 60.0, 1, ()),
          ('corridor_rosaria_front', 'corridor', 60.0, 2, ('--rosaria', '--front-only')))
SEED = 20260101


def _simulate(directory: Path, scene: str, duration: float, seed: int,
              extra: Sequence[str]) -> Path:
    from dyngrid_ros.tools.cli import main
    out = directory / f'{scene}_{seed}_{"_".join(e.strip("-") for e in extra)}'
    status = main(['simulate', '--scene', scene, '--duration', f'{duration:g}', '--seed',
                   str(seed), *extra, '--out', str(out)])
    if status != 0:
        raise SystemExit(f'dyngrid simulate --scene {scene} failed with status {status}')
    return out


def parameter_sets(count: int, seed: int = SEED) -> list[tuple[str, dict[str, Any]]]:
    """Give the study's sets: named ones, then ``count`` drawn from the space."""
    import numpy as np
    from dyngrid_ros.core.config import MapperConfig
    from dyngrid_ros.core.sonar import SonarParams
    from dyngrid_ros.evaluation.calibration import default_space, sample_values
    paper = {f'sonar.{k}': v for k, v in SonarParams.paper().as_dict().items()}
    base = MapperConfig()
    sets = [('defaults', {}), ('paper', paper),
            ('hiding: slow rule', {'differential.speed': 0.02, 'differential.seq_length': 40}),
            ('hiding: axis only', {'sonar.beam': 'axis', 'sonar.no_echo_range': 0.5})]
    space = default_space(base.rule)
    rng = np.random.default_rng(seed)
    while len(sets) < count + 4:
        values = sample_values(space, rng)
        try:
            MapperConfig.from_parameters(values)
        except Exception:      # noqa: B902 (a combination the rule refuses)
            continue
        sets.append((f'sample {len(sets) - 3}', values))
    return sets


def search_sets(objective: str, trials: int, run: Any) -> None:
    """
    Run a TPE search on ``objective`` (as ``dyngrid calibrate`` does), each trial by ``run``.

    ``run(name, values)`` replays the scene with the trial's values and gives
    its row, whose ``objectives[objective]`` is the trial's value: the study
    then also holds the sets a search on that objective goes to.
    """
    import optuna
    from dyngrid_ros.core.config import MapperConfig
    from dyngrid_ros.evaluation.calibration import default_space, default_values
    from dyngrid_ros.tools.calibrate import _suggest
    optuna.logging.set_verbosity(optuna.logging.ERROR)
    base = MapperConfig()
    space = default_space(base.rule)
    study = optuna.create_study(direction='maximize', sampler=optuna.samplers.TPESampler(
        multivariate=True, seed=SEED, n_startup_trials=12))
    study.enqueue_trial(default_values(base, space))

    def value(trial: Any) -> float:
        values = {dim.name: _suggest(trial, dim) for dim in space}
        try:
            MapperConfig.from_parameters(values)
        except Exception:      # noqa: B902 (a combination the rule refuses)
            raise optuna.TrialPruned() from None
        found = run(f'search {trial.number}', values)['objectives'][objective]
        if found is None:
            raise optuna.TrialPruned()
        return found
    study.optimize(value, n_trials=trials)


def run_study(count: int, directory: Path, *, search: int = 0,
              searched: Sequence[str] = ()) -> dict[str, Any]:
    """
    Simulate the scenes, replay each with every set, give the rows and correlations.

    With ``search``, each scene also gets the sets of a ``search``-trial TPE
    search on every objective of ``searched``.
    """
    from dyngrid_ros.core.config import MapperConfig
    from dyngrid_ros.data_io.bagio import open_bag
    from dyngrid_ros.data_io.replay import load_messages
    from dyngrid_ros.evaluation.calibration import (evaluate_all, OBJECTIVES, ReplayCache,
                                                    spearman, truth_score)
    from dyngrid_ros.tools.process import sonar_plan
    sets = parameter_sets(count)
    out: dict[str, Any] = {'sets': [name for name, _ in sets], 'scenes': {}}
    for label, scene, duration, seed, extra in SCENES:
        bag = _simulate(directory, scene, duration, seed, extra)
        base = MapperConfig()
        with open_bag(bag) as source:
            info = source.info()
            plan = sonar_plan(base, info)
        from dataclasses import replace
        plan = replace(plan, truth='/ground_truth')
        messages = load_messages(bag, plan)
        start, end = info['start_ns'], info['end_ns']
        span = (start + int(0.1 * (end - start)), end + 1)
        rows = []
        began = time.monotonic()
        cache = ReplayCache()

        def run(name: str, values: dict[str, Any]) -> dict[str, Any]:
            config = MapperConfig.from_parameters(values)
            objectives, figures = evaluate_all(messages, config, plan, span, cache=cache)
            row = {'set': name, 'values': values, 'objectives': objectives,
                   'truth': figures.truth, 'truth_score': truth_score(figures.truth),
                   'echo': {k: getattr(figures, k) for k in
                            ('supported', 'contradicted', 'phantom', 'uncertain',
                             'axis_contradicted')}}
            rows.append(row)
            return row
        for name, values in sets:
            run(name, values)
        drawn = len(rows)
        for objective in searched:
            search_sets(objective, search, lambda n, v, o=objective: run(f'{o} {n}', v))
        seconds = time.monotonic() - began
        truths = {'truth_score': [r['truth_score'] for r in rows],
                  'face_coverage': [r['truth']['face_coverage'] or 0.0 for r in rows],
                  'face_recall': [r['truth']['face_recall'] or 0.0 for r in rows],
                  'face_false_free (neg)': [-(r['truth']['face_false_free'] or 0.0)
                                            for r in rows],
                  'occupied_precision': [r['truth']['occupied_precision'] or 0.0 for r in rows],
                  'TSO median (neg)': [-_latency(r['truth']['tso_median']) for r in rows],
                  'TSH median (neg)': [-_latency(r['truth']['tsh_median']) for r in rows]}
        table = {}
        for objective in [*OBJECTIVES, 'likelihood_cone', 'likelihood_rays']:
            values = [r['objectives'][objective] for r in rows]
            values = [-math.inf if v is None else v for v in values]
            order = sorted(range(len(rows)), key=lambda i: -values[i])
            table[objective] = {
                'spearman': {t: spearman(values, v) for t, v in truths.items()},
                'spearman_drawn': spearman(values[:drawn], truths['truth_score'][:drawn]),
                'spearman_searched': (spearman(values[drawn:], truths['truth_score'][drawn:])
                                      if len(rows) > drawn + 2 else None),
                'rank_of': {rows[i]['set']: order.index(i) + 1 for i in range(4)}}
        out['scenes'][label] = {'bag': f'{scene} {duration:g} s seed {seed} {" ".join(extra)}',
                                'seconds': seconds, 'rows': rows, 'table': table}
    return out


def _latency(value: float | None) -> float:
    return 60.0 if value is None else value


def print_study(study: dict[str, Any]) -> None:
    """Print each scene's table of correlations."""
    n = len(study['sets'])
    for label, scene in study['scenes'].items():
        print(f'{label} ({scene["bag"]}; {n} parameter sets, {scene["seconds"]:.0f} s):')
        truths = list(next(iter(scene['table'].values()))['spearman'])
        print(f'  {"objective":16s} ' + ' '.join(f'{t[:12]:>12s}' for t in truths)
              + '   drawn searched   rank of: defaults, paper, hiding x2')
        for objective, row in scene['table'].items():
            ranks = ', '.join(str(r) for r in row['rank_of'].values())
            searched = row['spearman_searched']
            print(f'  {objective:16s} ' + ' '.join(f'{row["spearman"][t]:12.2f}' for t in truths)
                  + f'   {row["spearman_drawn"]:5.2f} '
                  + ('       -' if searched is None else f'{searched:8.2f}') + f'   {ranks}')


def main(argv: Sequence[str] | None = None) -> int:
    from dyngrid_ros.evaluation.calibration import OBJECTIVE
    parser = argparse.ArgumentParser(prog='python -m dyngrid_ros.tools.calibration_study',
                                     description=__doc__.split('\n\n')[0])
    parser.add_argument('--sets', type=int, default=32, help='sets drawn (default 32)')
    parser.add_argument('--search', type=int, default=0, metavar='N',
                        help='also add the N trials of a TPE search on each --searched '
                             'objective (default 0)')
    parser.add_argument('--searched', nargs='*', default=['combined', OBJECTIVE],
                        metavar='NAME', help='the objectives searched (default combined and '
                                             'the chosen one)')
    parser.add_argument('--out', metavar='FILE.json', help='also write every row as JSON')
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix='calibration_study_') as tmp:
        study = run_study(args.sets, Path(tmp), search=args.search,
                          searched=list(dict.fromkeys(args.searched)))
    print_study(study)
    if args.out:
        Path(args.out).write_text(json.dumps(study, indent=1) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
