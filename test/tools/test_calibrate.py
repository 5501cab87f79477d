"""``dyngrid calibrate``: the search, its study storage, its outputs, Ctrl-C."""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path
import re
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from types import SimpleNamespace

from dyngrid_ros.core.config import MapperConfig
from dyngrid_ros.evaluation.calibration import Dimension
from dyngrid_ros.tools import calibrate
from dyngrid_ros.tools.cli import main
from dyngrid_ros.tools.process import build_config
from processes import command, stop
import pytest
from scene_bags import scene_bag

#: The synthetic problem: its optimum.
OPTIMUM = {'sonar.arc_width': 0.22, 'differential.speed': 0.3}
SPACE = [Dimension('sonar.arc_width', float, low=0.0, high=0.4),
         Dimension('differential.speed', float, low=0.05, high=1.0)]


def synthetic(config, logs):
    """Score minus the squared distance of the two parameters to OPTIMUM (a known optimum)."""
    x = config.sonar.arc_width - OPTIMUM['sonar.arc_width']
    y = config.rule_params.speed - OPTIMUM['differential.speed']
    return -(x * x + y * y), {}


@pytest.mark.parametrize('jobs', [1, 2])
def test_the_search_finds_the_optimum_of_a_synthetic_problem(monkeypatch, tmp_path, jobs):
    monkeypatch.setattr(calibrate, 'fit_objective', synthetic)
    url = f'sqlite:///{tmp_path / "study.db"}'
    study, interrupted = calibrate.search(MapperConfig(), SPACE, url=url, name='synthetic',
                                          trials=60, timeout=None, jobs=jobs, quiet=True)
    assert not interrupted
    assert 60 <= len(study.trials) <= 61
    best = study.best_params
    assert best['sonar.arc_width'] == pytest.approx(0.22, abs=0.05)
    assert best['differential.speed'] == pytest.approx(0.3, abs=0.1)
    # The defaults were tried first, once, and every trial finished.
    assert study.trials[0].params == {'sonar.arc_width': 0.15, 'differential.speed': 0.4}
    assert study.trials[0].value == pytest.approx(-(0.07 ** 2 + 0.1 ** 2))
    assert sum(t.params == study.trials[0].params for t in study.trials) == 1
    assert {t.state.name for t in study.trials} == {'COMPLETE'}


def test_a_worker_goes_on_when_another_told_its_trial_first(monkeypatch, tmp_path):
    # SQLite has no row locks: two workers may both take the waiting trial of the
    # defaults, and the second to finish it is refused. The worker goes on with the next.
    import multiprocessing
    import optuna

    url = f'sqlite:///{tmp_path / "race.db"}'
    study = optuna.create_study(study_name='race', storage=url, direction='maximize')
    study.enqueue_trial({'sonar.arc_width': 0.15, 'differential.speed': 0.4})
    told = []

    def objective(base, space):
        def run(trial):
            params = {d.name: trial.suggest_float(d.name, d.low, d.high) for d in space}
            if not told:                # "the other process" completes this trial first
                told.append(trial.number)
                trial.study._storage.set_trial_state_values(
                    trial._trial_id, optuna.trial.TrialState.COMPLETE, [0.0])
            return -abs(params['sonar.arc_width'] - 0.2)
        return run

    monkeypatch.setattr(calibrate, '_objective', objective)
    count, stop = multiprocessing.Value('i', 0), multiprocessing.Value('i', 0)
    calibrate._worker(url, 'race', MapperConfig(), SPACE, count, stop, 4, None)
    assert told == [0] and count.value == 4
    assert calibrate._finished(optuna.load_study(study_name='race', storage=url)) == 5


_SHARED = textwrap.dedent("""
    import sys, time
    from dyngrid_ros.core.config import MapperConfig
    from dyngrid_ros.evaluation.calibration import Dimension
    from dyngrid_ros.tools import calibrate

    calibrate.fit_objective = lambda config, logs: (-abs(config.sonar.arc_width - 0.2), {})
    url, total = sys.argv[1], int(sys.argv[2])
    space = [Dimension('sonar.arc_width', float, low=0.0, high=0.4)]
    study, _ = calibrate.search(MapperConfig(), space, url=url, name='shared', trials=5,
                                timeout=None, jobs=1, quiet=True)
    # Wait for the other process's trials to show in this process's study (a loaded
    # machine may start the other one minutes later).
    deadline = time.monotonic() + 600
    while calibrate._finished(study) < total and time.monotonic() < deadline:
        time.sleep(0.2)
    print(calibrate._finished(study))
""")


def test_two_processes_on_one_sqlite_study_see_each_others_trials(tmp_path):
    url = f'sqlite:///{tmp_path / "shared.db"}'
    script = tmp_path / 'worker.py'
    script.write_text(_SHARED)
    env = dict(os.environ)
    procs = [subprocess.Popen([sys.executable, str(script), url, '10'], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    outputs = [p.communicate(timeout=900) for p in procs]
    # Both made the new storage at once, and neither failed for it.
    assert [p.returncode for p in procs] == [0, 0], [err for _, err in outputs]
    for p, (out, err) in zip(procs, outputs):
        # Each ran 5 and sees the 10 of both.
        assert out.split() == ['10'], (out, err)
    import optuna
    study = optuna.load_study(study_name='shared', storage=url)
    assert len(study.trials) == 10


def _calibrate(bag, tmp_path, *extra):
    return main(['calibrate', str(bag), '--trials', '3', '--jobs', '1',
                 '--storage', f'sqlite:///{tmp_path / "s.db"}', *extra])


@pytest.mark.slow
def test_the_json_has_the_figures_of_best_defaults_and_nav2(tmp_path_factory, tmp_path, capsys):
    bag = scene_bag(tmp_path_factory, 'static')
    capsys.readouterr()
    yaml_path = tmp_path / 'out' / 'robot.yaml'
    plot_path = tmp_path / 'out' / 'robot.png'
    assert _calibrate(bag, tmp_path, '--json', '--yaml', str(yaml_path),
                      '--plot', str(plot_path)) == 0
    result = json.loads(capsys.readouterr().out)
    assert result['rule'] == 'differential'
    for figures in (result['fit'], result['test'], result['defaults']['test'],
                    result['nav2']['test']):
        assert {'supported', 'contradicted', 'phantom', 'echoes'} <= set(figures)
        assert figures['echoes'] > 100
        assert 0 <= figures['supported'] <= 100
    assert set(result['params']) >= {'sonar.arc_width', 'differential.speed'}
    assert plot_path.stat().st_size > 10_000
    # The YAML is what dyngrid process takes, with the calibrated values.
    config = build_config(params_file=str(yaml_path))
    assert config.rule == 'differential'
    assert config.sonar.arc_width == pytest.approx(result['params']['sonar.arc_width'])
    assert config.rule_params.speed == pytest.approx(result['params']['differential.speed'])
    status = main(['process', str(bag), '--out', str(tmp_path / 'replayed'),
                   '--params-file', str(yaml_path)])
    assert status == 0


def test_bad_options_are_one_line(tmp_path, capsys):
    status = main(['calibrate', str(tmp_path / 'none'), '--fit', '0.5:0.2'])
    assert status == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and '--fit' in err[0], err


@pytest.mark.slow
def test_the_yaml_is_taken_by_the_node(tmp_path_factory, tmp_path, ros_env, context):
    bag = scene_bag(tmp_path_factory, 'static')
    yaml_path = tmp_path / 'robot.yaml'
    assert _calibrate(bag, tmp_path, '--yaml', str(yaml_path)) == 0
    expected = build_config(params_file=str(yaml_path)).to_parameters()
    log = tmp_path / 'node.log'
    with open(log, 'w') as out:
        proc = subprocess.Popen([*command('mapper'), '--ros-args', '--params-file',
                                 str(yaml_path)], env=ros_env, stdout=out,
                                stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while not re.search(r'publishing \S*local_map at', log.read_text()):
            assert proc.poll() is None and time.monotonic() < deadline, log.read_text()
            time.sleep(0.1)
        names = ['rule', 'sonar.arc_width', 'sonar.arc_behind', 'sonar.beam',
                 'differential.speed', 'differential.seq_length']
        values = _get_parameters(context, names)
    finally:
        stop(proc)
    for name in names:
        want = expected[name]
        assert values[name] == (pytest.approx(want) if isinstance(want, float) else want), name


def _get_parameters(context, names):
    import rclpy
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python
    node = rclpy.create_node('calibrate_test_client', context=context)
    try:
        client = node.create_client(GetParameters, '/dyngrid_mapper/get_parameters')
        assert client.wait_for_service(timeout_sec=30)
        future = client.call_async(GetParameters.Request(names=names))
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(node)
        executor.spin_until_future_complete(future, timeout_sec=30)
        assert future.done()
        return {n: parameter_value_to_python(v) for n, v in zip(names, future.result().values)}
    finally:
        node.destroy_node()


def _complete(db):
    # Read the storage without Optuna (which would create its tables, racing the tool).
    try:
        with contextlib.closing(sqlite3.connect(f'file:{db}?mode=ro', uri=True)) as c:
            return c.execute("SELECT count(*) FROM trials WHERE state = 'COMPLETE'").fetchone()[0]
    except sqlite3.Error:
        return 0


@pytest.mark.slow
def test_ctrl_c_writes_nothing_and_keeps_the_study(tmp_path_factory, tmp_path):
    bag = scene_bag(tmp_path_factory, 'static')
    yaml_path, plot_path = tmp_path / 'robot.yaml', tmp_path / 'robot.png'
    db = tmp_path / 'robot.optuna.db'
    err = tmp_path / 'err.txt'
    with open(err, 'w') as stream:
        proc = subprocess.Popen([*command('dyngrid'), 'calibrate', str(bag), '--trials', '500',
                                 '--jobs', '2', '--yaml', str(yaml_path), '--plot',
                                 str(plot_path)], stdout=subprocess.PIPE, stderr=stream,
                                text=True, cwd=tmp_path)
    try:
        import optuna
        deadline = time.monotonic() + 240
        while True:
            assert proc.poll() is None and time.monotonic() < deadline, err.read_text()
            if db.exists() and _complete(db) >= 3:
                break
            time.sleep(0.3)
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err.read_text()
    assert not yaml_path.exists() and not plot_path.exists()
    assert not [p for p in tmp_path.iterdir() if 'partial' in p.name]
    text = err.read_text()
    assert 'interrupted: nothing written' in text, text
    assert 'Traceback' not in text, text
    assert 'the best so far' in out, out
    assert optuna.get_all_study_summaries(f'sqlite:///{db}')[0].n_trials >= 3
    assert Path(db).exists()


def _study_of(value, params):
    """Give an in-memory study holding one finished trial of ``value`` at ``params``."""
    import optuna
    from optuna.distributions import FloatDistribution
    study = optuna.create_study(direction='maximize')
    study.add_trial(optuna.trial.create_trial(
        params=params, value=value,
        distributions={k: FloatDistribution(0.0, 1.0) for k in params}))
    return study


@pytest.mark.parametrize('found, kept', [(0.4, True), (0.5, True), (0.6, False)])
def test_a_calibration_that_does_not_beat_the_defaults_keeps_them(monkeypatch, found, kept):
    # The defaults score 0.5 on the fit span; the search's best is worse, as good,
    # or better: only a better one replaces them.
    figures = {'supported': 70.0, 'contradicted': 1.0, 'phantom': 3.0, 'echoes': 100,
               'log_likelihood': -2.0, 'objective': 0.5}
    monkeypatch.setattr(calibrate, 'score',
                        lambda config, logs, **kw: {'fit': dict(figures), 'test': dict(figures)})
    params = {'sonar.arc_width': 0.31, 'differential.speed': 0.77}
    monkeypatch.setattr(calibrate, 'search',
                        lambda *a, **kw: (_study_of(found, params), False))
    args = SimpleNamespace(space=None, study='s', rule='differential', json=True, trials=1,
                           jobs=1, timeout=None)
    result, _ = calibrate.calibrate_rule('differential', [], MapperConfig(), args, (0.0, 0.5),
                                         'sqlite://')
    assert result['study']['kept_defaults'] is kept
    if kept:
        assert result['params']['sonar.arc_width'] == MapperConfig().sonar.arc_width
        assert result['config'].sonar.arc_width == MapperConfig().sonar.arc_width
        assert result['study']['best_trial'] is None
    else:
        assert result['params'] == params
        assert result['config'].sonar.arc_width == pytest.approx(0.31)
