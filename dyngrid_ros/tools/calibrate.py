"""
``dyngrid calibrate``: fit the sonar model and a rule to a robot's own log.

No ground truth needed: the map published before each fresh echo is a
prediction of it, scored by the echo test (supported, contradicted and
phantom echoes, and echoes whose axis the map shows free; see
:mod:`dyngrid_ros.evaluation.calibration` and docs/calibration.md). The
search runs on the ``--fit`` span of every bag (fractions of its duration)
and the result is reported on ``--test``, beside the shipped defaults' and
the nav2 baseline's figures on the same spans, so that overfitting shows.
The searched parameters are the sonar model's (``sonar.*``) and the rule's
own, within their declared ranges (``--space`` narrows or widens them).
Optuna's TPE sampler searches; its study lives in a storage (an SQLite file
beside the output by default, a database URL for many machines), so that
``--jobs`` processes on one machine or many machines on one study share
their trials, and a rerun with the same ``--study`` continues it. Ctrl-C
stops the search and keeps the study (every finished trial), prints the best
so far and writes no output file; every output is complete or absent.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import multiprocessing
import os
from pathlib import Path
import signal
import sys
import time
from typing import Any, Sequence

from dyngrid_ros.core.config import dump_params_yaml, MapperConfig
from dyngrid_ros.core.params import ParamError
from dyngrid_ros.core.rules import CELL_RULES, RULES
from dyngrid_ros.data_io.bagio import BagError
from dyngrid_ros.evaluation.calibration import (apply_values, default_space, default_values,
                                                Dimension, evaluate, Figures, load_space,
                                                OBJECTIVE, parse_span, ReplayCache,
                                                USE_LIKELIHOOD)
from dyngrid_ros.tools.process import add_config_arguments, build_config, cloud_options

__all__ = ['DEFAULT_TRIALS', 'Log', 'calibrate_rule', 'load_logs', 'register', 'run']

#: Trials per rule and run when --trials is not given.
DEFAULT_TRIALS = 100
#: The baseline printed beside.
BASELINE = 'nav2'

# The logs, set before the worker processes fork (they inherit them).
_LOGS: list[Log] = []


class Log:
    """One bag in memory: its messages, topic plan and the fit and test spans (ns)."""

    def __init__(self, path: str, messages: list, plan: Any, fit_ns: tuple[int, int],
                 test_ns: tuple[int, int], duration: float, truth: bool) -> None:
        self.path, self.messages, self.plan = path, messages, plan
        self.fit_ns, self.test_ns = fit_ns, test_ns
        self.duration, self.truth = duration, truth
        # What every replay of this log computes alike (kept per process).
        self.cache = ReplayCache()


def load_logs(bags: Sequence[str], config: MapperConfig, args: argparse.Namespace,
              fit: tuple[float, float], test: tuple[float, float]) -> list[Log]:
    """Read every bag's replayed topics into memory, with its spans."""
    from dataclasses import replace
    from dyngrid_ros.data_io.bagio import normalize_topic, open_bag
    from dyngrid_ros.data_io.replay import load_messages
    from dyngrid_ros.tools.process import sonar_plan
    logs = []
    for bag in bags:
        with open_bag(bag) as source:
            info = source.info()
            if info['message_count'] == 0:
                raise BagError(f'bag {bag} is empty (no messages)')
            plan = sonar_plan(config, info, sonar=cloud_options(args))
            truth = normalize_topic(args.truth_topic) if args.truth_topic else None
            truth = truth if truth in info['topics'] else None
            plan = replace(plan, truth=truth)
            messages = load_messages(source, plan)
        start, end = info['start_ns'], info['end_ns']

        def span(a: float, b: float) -> tuple[int, int]:
            return (start + int(a * (end - start)),
                    end + 1 if b >= 1.0 else start + int(b * (end - start)))
        logs.append(Log(str(bag), messages, plan, span(*fit), span(*test), info['duration'],
                        truth is not None))
    return logs


def merge(figures: Sequence[Figures]) -> dict[str, Any]:
    """Merge the figures of several bags into one set, each bag weighted by its echoes."""
    n = sum(f.echoes for f in figures)
    out: dict[str, Any] = {'echoes': n}
    for key in ('supported', 'contradicted', 'phantom', 'uncertain', 'axis_contradicted',
                'log_likelihood', 'objective'):
        pairs = [(getattr(f, key), f.echoes) for f in figures if getattr(f, key) is not None]
        weight = sum(w for _, w in pairs)
        out[key] = sum(v * w for v, w in pairs) / weight if weight else None
    truths = [f.truth for f in figures if f.truth]
    if truths:
        out['truth'] = {k: _mean([t[k] for t in truths]) for k in truths[0]}
    return out


def _mean(values: Sequence[Any]) -> Any:
    values = [v for v in values if v is not None]
    return sum(values) / len(values) if values else None


def score(config: MapperConfig, logs: Sequence[Log], *, spans: Sequence[str] = ('fit', 'test'),
          truth: bool = True, likelihood: bool = True) -> dict[str, dict[str, Any]]:
    """Replay every log through ``config``: the merged figures of each span."""
    per: dict[str, list[Figures]] = {s: [] for s in spans}
    for log in logs:
        figures = evaluate(log.messages, config, log.plan,
                           [getattr(log, f'{s}_ns') for s in spans], truth=truth and log.truth,
                           cache=log.cache, likelihood=likelihood)
        for s, f in zip(spans, figures):
            per[s].append(f)
    return {s: merge(f) for s, f in per.items()}


def fit_objective(config: MapperConfig, logs: Sequence[Log]) -> tuple[float, dict[str, Any]]:
    """Give the objective on the fit spans (the mean over the bags) and the merged figures."""
    figures = score(config, logs, spans=('fit',), truth=False,
                    likelihood=OBJECTIVE in USE_LIKELIHOOD)['fit']
    return figures['objective'], figures


# -- the search ---------------------------------------------------------------------


def _suggest(trial: Any, dim: Dimension) -> Any:
    if dim.choices:
        return trial.suggest_categorical(dim.name, list(dim.choices))
    if dim.kind is int:
        return trial.suggest_int(dim.name, int(dim.low), int(dim.high), log=dim.log)
    return trial.suggest_float(dim.name, dim.low, dim.high, log=dim.log)


def _distribution(dim: Dimension) -> Any:
    """Give the Optuna distribution that :func:`_suggest` draws ``dim`` from."""
    from optuna.distributions import (CategoricalDistribution, FloatDistribution,
                                      IntDistribution)
    if dim.choices:
        return CategoricalDistribution(list(dim.choices))
    if dim.kind is int:
        return IntDistribution(int(dim.low), int(dim.high), log=dim.log)
    return FloatDistribution(dim.low, dim.high, log=dim.log)


def _objective(base: MapperConfig, space: Sequence[Dimension]) -> Any:
    import optuna

    def objective(trial: Any) -> float:
        values = {dim.name: _suggest(trial, dim) for dim in space}
        try:
            config = apply_values(base, values)
        except ParamError as error:
            trial.set_user_attr('refused', str(error))
            raise optuna.TrialPruned(str(error)) from None
        value, figures = fit_objective(config, _LOGS)
        trial.set_user_attr('fit', figures)
        if value is None or not math.isfinite(value):
            raise optuna.TrialPruned('nothing scored')
        return value
    return objective


def _sqlite_pragmas(connection: Any, record: Any) -> None:
    """Write-ahead log, synced at checkpoints: a commit does not wait for the disk."""
    cursor = connection.cursor()
    cursor.execute('PRAGMA journal_mode=WAL')
    cursor.execute('PRAGMA synchronous=NORMAL')
    cursor.close()


def _storage(url: str) -> Any:
    import optuna
    import sqlalchemy.event
    import sqlalchemy.exc
    sqlite = url.startswith('sqlite')
    kwargs = {'connect_args': {'timeout': 120}} if sqlite else {}
    for attempt in range(5):
        try:
            storage = optuna.storages.RDBStorage(url, engine_kwargs=kwargs)
            break
        except (sqlalchemy.exc.OperationalError, sqlalchemy.exc.IntegrityError):
            # Another process created the tables of a new storage at the same time
            # (a locked file, or its schema version row first): they are there now.
            if attempt == 4:
                raise
            time.sleep(1.0)
    if sqlite:
        # Every suggested value is a commit: with SQLite's default (a sync of the
        # file at each) the storage took longer than the trials on a busy disk.
        sqlalchemy.event.listen(storage.engine, 'connect', _sqlite_pragmas)
        storage.engine.dispose()    # the connections made so far reconnect with them
    return storage


def _finished(study: Any) -> int:
    import optuna
    states = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED,
              optuna.trial.TrialState.FAIL)
    return len(study.get_trials(deepcopy=False, states=states))


def _worker(url: str, name: str, base: MapperConfig, space: Sequence[Dimension],
            count: Any, stop: Any, trials: int, timeout: float | None,
            best: Any = None) -> None:
    """
    Run trials on the shared study until this run's have finished ``trials`` or ``stop``.

    ``best`` (a shared double) gets the best objective this run found, for the
    parent's progress bar: the parent then never queries the storage while a
    Ctrl-C may come.
    """
    import optuna
    optuna.logging.set_verbosity(optuna.logging.ERROR)
    # Ctrl-C is the parent's: it sets ``stop``, and each worker ends after its trial.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    study = optuna.load_study(study_name=name, storage=_storage(url), sampler=_sampler(None))

    def tick(study: Any, trial: Any) -> None:
        if best is not None and trial.value is not None:
            with best.get_lock():
                best.value = max(best.value, trial.value)
        with count.get_lock():
            count.value += 1
            done = count.value
        if done >= trials or stop.value:
            study.stop()
    end = None if timeout is None else time.monotonic() + timeout
    while not (count.value >= trials or stop.value):
        left = None if end is None else end - time.monotonic()
        if left is not None and left <= 0:
            return
        try:
            study.optimize(_objective(base, space), timeout=left, callbacks=[tick],
                           catch=(BagError,))
            return
        except ValueError as error:
            # Two processes took the same waiting trial (one enqueued in a shared
            # study; SQLite has no row locks) and the other told it first: go on.
            if 'Cannot tell a COMPLETE trial' not in str(error):
                raise


def _sampler(seed: int | None) -> Any:
    import optuna
    return optuna.samplers.TPESampler(multivariate=True, constant_liar=True, seed=seed,
                                      n_startup_trials=12)


def search(base: MapperConfig, space: Sequence[Dimension], *, url: str, name: str,
           trials: int, timeout: float | None, jobs: int, quiet: bool = False) -> tuple[Any, bool]:
    """
    Run ``trials`` more trials of study ``name`` on ``jobs`` processes.

    :returns: The study and whether the search was interrupted (Ctrl-C).
    """
    import optuna
    from tqdm import tqdm
    optuna.logging.set_verbosity(optuna.logging.ERROR)
    study = optuna.create_study(study_name=name, storage=_storage(url), direction='maximize',
                                sampler=_sampler(None), load_if_exists=True)
    first, best = 0, -math.inf
    if not study.trials:
        # The defaults first, run here and told to the study: a trial left
        # waiting in the storage can be taken by two workers at once.
        values = default_values(base, space)
        value, figures = fit_objective(apply_values(base, values), _LOGS)
        if value is not None and math.isfinite(value):
            study.add_trial(optuna.trial.create_trial(
                params=values, distributions={d.name: _distribution(d) for d in space},
                value=value, user_attrs={'fit': figures}))
            first, best = 1, value
    bar = tqdm(total=trials, desc=f'{base.rule} trials', unit='trial', disable=quiet,
               file=sys.stderr, dynamic_ncols=True)
    bar.update(first)
    interrupted = False
    if jobs == 1:
        finished = [first]      # this run's (the bar counts nothing when it is off)
        found = [best]          # no storage query where a Ctrl-C may come

        def tick(study: Any, trial: Any) -> None:
            finished[0] += 1
            bar.update(1)
            if trial.value is not None:
                found[0] = max(found[0], trial.value)
            if math.isfinite(found[0]):
                bar.set_postfix(best=f'{found[0]:.3f}')
            if finished[0] >= trials:
                study.stop()
        try:
            if finished[0] < trials:
                study.optimize(_objective(base, space), timeout=timeout, callbacks=[tick],
                               catch=(BagError,))
        except KeyboardInterrupt:
            interrupted = True
        bar.close()
        return study, interrupted
    # Each worker process runs trials on the study (its own connection to the
    # storage), until this run's have finished ``trials`` between them.
    context = multiprocessing.get_context('fork')
    count, stop = context.Value('i', first), context.Value('i', 0)
    found = context.Value('d', best)
    workers = [context.Process(target=_worker, args=(url, name, base, space, count, stop,
                                                     trials, timeout, found), daemon=True)
               for _ in range(jobs)]
    for w in workers:
        w.start()
    try:
        shown = first
        while any(w.is_alive() for w in workers):
            time.sleep(0.25)
            now = min(count.value, trials)
            bar.update(now - shown)
            shown = now
            if math.isfinite(found.value):
                bar.set_postfix(best=f'{found.value:.3f}')
    except KeyboardInterrupt:
        interrupted = True
        stop.value = 1
        if not quiet:
            print('\nstopping: the running trials finish first', file=sys.stderr)
        for w in workers:
            w.join()
    bar.close()
    return study, interrupted


# -- the command --------------------------------------------------------------------


def study_name(rule: str, logs: Sequence[Log], space: Sequence[Dimension],
               base: MapperConfig, fit: tuple[float, float]) -> str:
    """Name the study the same for the same bags, span, space and base parameters."""
    text = json.dumps([rule, [os.path.abspath(log.path) for log in logs], fit,
                       [d.describe() for d in space], base.to_parameters()], default=str)
    return f'calibrate-{rule}-{hashlib.sha1(text.encode()).hexdigest()[:10]}'


def default_storage(args: argparse.Namespace) -> str:
    """Give an SQLite file beside the first output (``--yaml``, else ``--plot``, else here)."""
    output = args.yaml or args.plot
    path = (Path(output).with_suffix('.optuna.db') if output
            else Path('dyngrid-calibrate.optuna.db'))
    return f'sqlite:///{path.absolute()}'


def calibrate_rule(rule: str, logs: Sequence[Log], base: MapperConfig, args: argparse.Namespace,
                   fit: tuple[float, float], url: str) -> tuple[dict[str, Any] | None, Any]:
    """Search ``rule``; give the result (None if interrupted before the first trial) and study."""
    base = MapperConfig.from_parameters({'rule': rule}, base=base)
    space = load_space(args.space, rule) if args.space else default_space(rule)
    name = args.study or study_name(rule, logs, space, base, fit)
    if args.study and args.rule == 'all':
        name = f'{args.study}-{rule}'
    say = (lambda *a: print(*a, file=sys.stderr)) if args.json else print
    say(f'{rule}: searching {len(space)} parameters, {args.trials} trials on '
        f'{args.jobs} job{"s" if args.jobs > 1 else ""} (study {name} in {url}):')
    for dim in space:
        say(f'  {dim.describe()}')
    defaults = MapperConfig.from_parameters({'rule': rule}, base=base)
    # The defaults first, in this process: what the calibration must beat, and the
    # logs' caches filled before the workers fork (each trial looks them up).
    scored_defaults = score(defaults, logs)
    study, interrupted = search(base, space, url=url, name=name, trials=args.trials,
                                timeout=args.timeout, jobs=args.jobs,
                                quiet=not sys.stderr.isatty())
    if interrupted:
        import optuna
        # A fresh connection: the interrupted one may be in the middle of a query.
        study = optuna.load_study(study_name=name, storage=_storage(url))
    try:
        best = study.best_trial
    except ValueError:
        best = None
    if interrupted:
        if best is not None:
            say(f'{rule}: interrupted: the best so far (trial {best.number}, objective '
                f'{best.value:.4f}) is kept in study {name}:')
            for key, value in best.params.items():
                say(f'  {key}: {value}')
        return None, study
    floor = scored_defaults['fit']['objective']
    kept = best is None or best.value is None or (floor is not None and best.value <= floor)
    if kept:
        # Nothing beat the defaults on the fit span: the calibration keeps them.
        say(f'{rule}: no trial beat the defaults on the fit span (objective '
            f'{_fmt(floor)}): keeping the defaults')
        values = defaults.to_parameters()
        params = {dim.name: values[dim.name] for dim in space}
        config = defaults
    else:
        params = dict(best.params)
        config = apply_values(base, params)
    baseline = MapperConfig.from_parameters({'rule': BASELINE}, base=base)
    result = {'rule': rule, 'params': params, 'fit': {}, 'test': {},
              'defaults': scored_defaults, BASELINE: {}}
    result.update(scored_defaults if kept else score(config, logs))
    result[BASELINE] = score(baseline, logs)
    result['study'] = {'name': name, 'storage': url, 'trials': len(study.trials),
                       'best_trial': None if kept else best.number, 'kept_defaults': kept,
                       'objective': OBJECTIVE}
    result['history'] = [t.value for t in study.trials if t.value is not None]
    result['config'] = config
    return result, study


def _line(label: str, f: dict[str, Any]) -> str:
    def pct(v: float | None) -> str:
        return '    -' if v is None else f'{v:5.1f}'
    loglik = math.nan if f['log_likelihood'] is None else f['log_likelihood']
    text = (f'  {label:22s} {pct(f["contradicted"])} {pct(f["phantom"])} {pct(f["supported"])}'
            f' {f["echoes"]:7d} {loglik:8.3f}')
    t = f.get('truth')
    if t:
        text += (f'   face recall {_fmt(t["face_recall"])}, false-free '
                 f'{_fmt(t["face_false_free"])}')
    return text


def _fmt(value: float | None) -> str:
    return '-' if value is None else f'{value:.3f}'


def print_result(result: dict[str, Any], fit: str, test: str) -> None:
    study = result['study']
    which = ('the defaults: no trial beat them' if study['kept_defaults']
             else f'trial {study["best_trial"]}')
    print(f'{result["rule"]}: best of {study["trials"]} trials ({which}):')
    for key, value in result['params'].items():
        print(f'  {key}: {value}')
    print(f'  {"":22s} {"contr":>5s} {"phant":>5s} {"supp%":>5s} {"echoes":>7s} {"loglik":>8s}')
    for who, label in (('', 'calibrated'), ('defaults', 'defaults'), (BASELINE, BASELINE)):
        for span, text in (('fit', fit), ('test', test)):
            figures = result[span] if not who else result[who][span]
            print(_line(f'{label} {span} {text}', figures))


def _write(path: str, write: Any) -> Path:
    """Write ``path`` under a temporary name, then rename it into place."""
    from dyngrid_ros.tools.process import make_output_directory
    target = Path(path)
    make_output_directory('--yaml' if target.suffix in ('.yaml', '.yml') else '--plot', path)
    tmp = target.with_name(f'.{target.stem}.partial-{os.getpid()}{target.suffix}')
    try:
        write(tmp)
        return tmp
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def plot(path: Path, results: Sequence[dict[str, Any]]) -> None:
    """Draw each rule's search history and the echo test of best, defaults and nav2."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(len(results), 2, figsize=(12, 3.6 * len(results)), squeeze=False)
    for (left, right), r in zip(axes, results):
        history = r['history']
        left.plot(range(len(history)), history, '.', color='0.6', label='trial')
        best = [max(history[:i + 1]) for i in range(len(history))]
        left.plot(range(len(history)), best, '-', color='C0', label='best so far')
        left.set_xlabel('trial')
        left.set_ylabel(f'fit objective ({OBJECTIVE})')
        left.set_title(f'{r["rule"]}: search')
        left.legend(loc='lower right')
        labels, bars = [], {'supported': [], 'contradicted': [], 'phantom': []}
        for who, name in (('calibrated', None), ('defaults', 'defaults'), (BASELINE, BASELINE)):
            for span in ('fit', 'test'):
                f = r[span] if name is None else r[name][span]
                labels.append(f'{who}\n{span}')
                for key in bars:
                    bars[key].append(f[key] or 0.0)
        for k, (key, color) in enumerate((('supported', 'C2'), ('contradicted', 'C3'),
                                          ('phantom', 'C1'))):
            right.bar([i + (k - 1) * 0.27 for i in range(len(labels))], bars[key], width=0.27,
                      color=color, label=f'{key} %')
        right.set_xticks(list(range(len(labels))), labels, fontsize=8)
        right.set_yscale('symlog', linthresh=10.0)
        right.set_ylabel('% of fresh echoes')
        right.set_title(f'{r["rule"]}: echo test')
        right.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, format=path.suffix.lstrip('.') or 'png')
    plt.close(fig)


def _yaml_path(path: str, rule: str, many: bool) -> str:
    if not many:
        return path
    p = Path(path)
    return str(p.with_name(f'{p.stem}-{rule}{p.suffix}'))


def run(args: argparse.Namespace) -> int:
    try:
        import optuna  # noqa: F401
        import tqdm  # noqa: F401
    except ModuleNotFoundError as error:
        print(f'dyngrid calibrate: error: {error.name} is not installed: pip install '
              f'-e ".[tools]" (optuna)', file=sys.stderr)
        return 1
    # Ctrl-C keeps the study and writes nothing, also when started with SIGINT
    # ignored (a background job of a shell without job control).
    signal.signal(signal.SIGINT, signal.default_int_handler)
    fit = parse_span(args.fit, '--fit')
    test = parse_span(args.test, '--test')
    if args.trials < 1:
        raise ParamError(f'--trials={args.trials} is out of range: expected at least 1')
    if args.jobs < 1:
        raise ParamError(f'--jobs={args.jobs} is out of range: expected at least 1')
    if args.timeout is not None and not args.timeout > 0:
        raise ParamError(f'--timeout={args.timeout} is out of range: expected seconds > 0')
    rules = list(CELL_RULES) if args.rule == 'all' else [args.rule]
    for path in [args.plot] + ([_yaml_path(args.yaml, r, len(rules) > 1) for r in rules]
                               if args.yaml else []):
        if path and Path(path).exists() and not args.overwrite:
            raise ParamError(f'output {path} exists already (use --overwrite)')
    from dyngrid_ros.tools.process import make_output_directory
    for option in ('yaml', 'plot'):
        if getattr(args, option):
            make_output_directory(f'--{option}', getattr(args, option))
    base = build_config(params=args.param, params_file=args.params_file,
                        sonar_topics=args.sonar_topics, odom_topic=args.odom_topic)
    try:
        logs = load_logs(args.bag, base, args, fit, test)
    except BagError as error:
        print(f'dyngrid calibrate: error: {error}', file=sys.stderr)
        return 1
    _LOGS[:] = logs
    url = args.storage or default_storage(args)
    results = []
    for rule in rules:
        result, _ = calibrate_rule(rule, logs, base, args, fit, url)
        if result is None:
            print('dyngrid calibrate: interrupted: nothing written (rerun with the same '
                  'options to continue the study)', file=sys.stderr)
            return 130
        results.append(result)
        if not args.json:
            print_result(result, args.fit, args.test)
    temps = []
    try:
        if args.yaml:
            for r in results:
                path = _yaml_path(args.yaml, r['rule'], len(rules) > 1)
                text = (f'# dyngrid calibrate: {r["rule"]} fitted on {args.fit} of '
                        f'{", ".join(args.bag)}\n' + dump_params_yaml(r['config']))
                temps.append((_write(path, lambda tmp, t=text: tmp.write_text(t)), path))
        if args.plot:
            temps.append((_write(args.plot, lambda tmp: plot(tmp, results)), args.plot))
    except BaseException:
        for tmp, _ in temps:
            tmp.unlink(missing_ok=True)
        raise
    for tmp, path in temps:
        os.replace(tmp, path)
        if not args.json:
            print(f'{path}: written')
    if args.json:
        out = [{k: v for k, v in r.items() if k not in ('config', 'history')} for r in results]
        print(json.dumps(out if args.rule == 'all' else out[0], indent=2))
    return 0


def _positive_int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not an integer: {text!r}') from None


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        'calibrate', help="fit the sonar model and a rule to a robot's own log",
        description=' '.join(__doc__.split('\n\n')[1].split()),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('bag', nargs='+', metavar='BAG',
                        help='rosbag2 directories or ROS 1 bags of the robot (no ground truth '
                             'needed)')
    parser.add_argument('--rule', choices=[*RULES, 'all'], default='differential',
                        help='the rule to fit, or all (each cell rule in turn) (default '
                             'differential)')
    parser.add_argument('--fit', default='0:0.5', metavar='A:B',
                        help="fractions of each bag's duration searched on (default 0:0.5)")
    parser.add_argument('--test', default='0.5:1', metavar='A:B',
                        help="fractions of each bag's duration reported on (default 0.5:1)")
    parser.add_argument('--trials', type=_positive_int, default=DEFAULT_TRIALS, metavar='N',
                        help=f'parameter sets tried per rule in this run (default '
                             f'{DEFAULT_TRIALS})')
    parser.add_argument('--timeout', type=float, default=None, metavar='S',
                        help='stop searching a rule after S seconds (default: no limit)')
    parser.add_argument('--jobs', type=_positive_int, default=os.cpu_count() or 1,
                        metavar='J', help='processes searching in parallel on one study '
                                          '(default the cores, here %(default)s)')
    parser.add_argument('--storage', metavar='URL',
                        help='the Optuna study storage (default sqlite:/// a file beside '
                             '--yaml, else --plot, else dyngrid-calibrate.optuna.db here); '
                             'a database server URL lets many machines share one study')
    parser.add_argument('--study', metavar='NAME',
                        help='the study name (default: one derived from the bags, --fit, the '
                             'space and the parameters, so a rerun continues it)')
    parser.add_argument('--space', metavar='FILE',
                        help='a YAML file of searched ranges, e.g. "sonar.arc_width: [0.05, '
                             '0.3]", "sonar.beam: [cone]", "sonar.echo_hold: null" (not '
                             'searched)')
    parser.add_argument('--yaml', metavar='FILE',
                        help='write the calibrated parameters as a ros__parameters file for '
                             'the node and --params-file (with --rule all: FILE-RULE.yaml)')
    parser.add_argument('--json', action='store_true',
                        help="print the result as JSON (the search's messages go to stderr)")
    parser.add_argument('--plot', metavar='FILE.png',
                        help='draw the search and the echo test of the best, the defaults and '
                             'nav2 on both spans')
    parser.add_argument('--overwrite', action='store_true', help='replace existing outputs')
    add_config_arguments(parser, with_rule=False)
    parser.set_defaults(func=run)
