"""``dyngrid dynamics``: JSON, table, plots, sweeps, the paper comparison, errors."""

from __future__ import annotations

import json
import pathlib
import subprocess
import sys

from dyngrid_ros.core.rules import CELL_RULES
from dyngrid_ros.tools.cli import main
from dyngrid_ros.tools.dynamics import paper_comparison
import pytest

PNG = b'\x89PNG\r\n\x1a\n'


def _run(capsys, *argv: str) -> tuple[int, str, str]:
    status = main(['dynamics', *argv])
    out, err = capsys.readouterr()
    return status, out, err


def _json(capsys, *argv: str):
    status, out, err = _run(capsys, *argv, '--json')
    assert status == 0, err
    return json.loads(out)


def test_json_for_one_rule(capsys):
    js = _json(capsys, '--rule', 'probabilistic', '--series', '-10 +40')
    assert list(js) == ['rule', 'params', 'theta', 'belief', 'changes']
    assert js['rule'] == 'probabilistic' and js['theta'] == 0.95
    assert js['params'] == {'p_occ': 0.7, 'p_free': 0.3, 'delta': 1e-7, 'decay': 1.0}
    assert len(js['belief']) == 50
    assert js['changes'] == [{'tick': 0, 'to': 'empty', 'latency': 5},
                             {'tick': 10, 'to': 'occupied', 'latency': 15}]


def test_json_for_all_rules_is_a_list_in_the_papers_order(capsys):
    js = _json(capsys, '--rule', 'all', '--series', '+5 f3 -20', '--theta', '0.8')
    assert [o['rule'] for o in js] == list(CELL_RULES)
    for obj in js:
        assert obj['theta'] == 0.8 and len(obj['belief']) == 28
        assert [c['tick'] for c in obj['changes']] == [0, 8]
        assert all(-1 <= b <= 1 for b in obj['belief'])


def test_params_are_typed_and_apply_to_the_rules_that_have_them(capsys):
    js = _json(capsys, '--rule', 'all', '--param', 'memory=12', '--param', 'decay=0.9')
    by_rule = {o['rule']: o['params'] for o in js}
    assert by_rule['majority']['memory'] == 12 and isinstance(by_rule['majority']['memory'],
                                                              int)
    for rule in ('probabilistic', 'evidence', 'fuzzy', 'histogramic'):
        assert by_rule[rule]['decay'] == 0.9
    assert 'decay' not in by_rule['differential']
    js = _json(capsys, '--rule', 'all', '--param', 'histogramic.decay=0.5',
               '--param', 'decay=0.9')
    assert {o['rule']: o['params'].get('decay') for o in js}['histogramic'] == 0.5
    assert {o['rule']: o['params'].get('decay') for o in js}['fuzzy'] == 0.9


def test_sweep_gives_one_object_per_value(capsys):
    js = _json(capsys, '--rule', 'differential', '--param', 'speed=1,0.6,0.4,0.25',
               '--series', '+20 -20 +20')
    assert [o['params']['speed'] for o in js] == [1.0, 0.6, 0.4, 0.25]
    tso = [o['changes'][0]['latency'] for o in js]
    assert tso == sorted(tso) and tso[0] < tso[-1]
    js = _json(capsys, '--rule', 'majority', '--param', 'memory=10,12',
               '--param', 'noise_th=1,2')
    assert [(o['params']['memory'], o['params']['noise_th']) for o in js] == [
        (10, 1), (10, 2), (12, 1), (12, 2)]


def test_table(capsys):
    status, out, err = _run(capsys, '--rule', 'all', '--series', '-10 +40')
    assert status == 0 and err == ''
    for rule in CELL_RULES:
        assert rule in out
    assert 'TSH 5 @0, TSO 15 @10' in out            # probabilistic, figure 2
    assert 'TSO never @10' in out                    # fuzzy blocks
    assert 'robustness p_err=0.1' in out and 'robustness p_err=0.2' in out
    assert 'params: memory=10 noise_th=2 saturation_th=8' in out


def test_plot_writes_a_png(capsys, tmp_path):
    path = tmp_path / 'speed.png'
    status, out, err = _run(capsys, '--rule', 'differential', '--param',
                            'speed=1,0.6,0.4,0.25', '--series', '+20 -20 f5 +20',
                            '--plot', str(path), '--json')
    assert status == 0, err
    assert len(json.loads(out)) == 4
    data = path.read_bytes()
    assert data.startswith(PNG) and len(data) > 10_000
    status, out, err = _run(capsys, '--rule', 'all', '--plot', str(tmp_path / 'all.png'))
    assert status == 0 and (tmp_path / 'all.png').read_bytes().startswith(PNG)
    assert 'all.png' in out


def test_plot_into_a_missing_directory_makes_it_and_one_that_cannot_be_is_one_line(
        capsys, tmp_path):
    status, out, err = _run(capsys, '--plot', str(tmp_path / 'new' / 'dir' / 'x.png'))
    assert status == 0, err
    assert (tmp_path / 'new' / 'dir' / 'x.png').read_bytes().startswith(PNG)
    (tmp_path / 'file').write_text('not a directory')
    status, out, err = _run(capsys, '--plot', str(tmp_path / 'file' / 'x.png'))
    assert status == 1 and out == ''
    assert err.count('\n') == 1 and err.startswith('dyngrid dynamics: error: --plot ')
    assert 'cannot create its directory' in err


def test_paper_comparison(tmp_path, capsys):
    paths = paper_comparison(tmp_path / 'paper')
    names = [p.name for p in paths]
    for fig in (2, 3, 5, 6, 7, 9):
        assert any(n.startswith(f'fig{fig}_') and n.endswith('.png') for n in names)
    assert names[-2:] == ['dynamics_table.md', 'dynamics_table.json']
    for path in paths:
        assert path.is_file() and path.parent == tmp_path / 'paper'
        if path.suffix == '.png':
            assert path.read_bytes().startswith(PNG)
    table = json.loads(paths[-1].read_text())
    assert [r['rule'] for r in table['rules']] == list(CELL_RULES)
    prob = table['rules'][0]
    assert prob['changes'][1] == {'tick': 10, 'to': 'occupied', 'latency': 15}
    assert {(r['truth'], r['p_err']) for r in prob['robustness']} == {
        (t, p) for t in ('empty', 'occupied') for p in (0.1, 0.2)}
    fig3 = next(f for f in table['figures'] if f['figure'].startswith('fig3'))
    assert [line['params']['speed'] for line in fig3['lines']] == [1.0, 0.6, 0.4, 0.25]
    fig7 = next(f for f in table['figures'] if f['figure'].startswith('fig7'))
    assert [(line['params']['p_occ'], line['params']['p_free']) for line in fig7['lines']] == [
        (0.55, 0.45), (0.6, 0.4), (0.7, 0.3), (0.8, 0.2)]
    md = paths[-2].read_text()
    assert md.count('\n| ') >= len(CELL_RULES) + 1 and 'TSO 15 @10' in md
    # The same through the command line, which says where the files are.
    status, out, err = _run(capsys, '--paper', str(tmp_path / 'cli'))
    assert status == 0, err
    assert str(tmp_path / 'cli' / 'dynamics_table.md') in out


def test_help(capsys):
    with pytest.raises(SystemExit) as caught:
        main(['dynamics', '--help'])
    assert caught.value.code == 0
    out = capsys.readouterr().out
    for option in ('--rule', '--param', '--series', '--theta', '--json', '--plot', '--paper'):
        assert option in out
    # It points to what a user has: the node's help, not the project's SPEC.
    assert 'SPEC' not in out and 'mapper --help' in out


@pytest.mark.parametrize('argv,words', [
    (['--param', 'speed=2'], ['differential.speed=2', '(0.0, 1.0]']),
    (['--rule', 'majority', '--param', 'memory=ten'], ["majority.memory='ten'", 'integer']),
    (['--rule', 'majority', '--param', 'speed=1'], ["'speed'", 'memory']),
    (['--param', 'nosuch=1'], ["'nosuch'", 'known are']),
    (['--param', 'speed'], ['NAME=VALUE']),
    (['--param', 'speed=1,,2'], ['NAME=VALUE']),
    (['--param', 'speed=1', '--param', 'speed=2'], ['twice']),
    (['--rule', 'majority', '--param', 'differential.speed=1'], ['not selected']),
    (['--rule', 'majority', '--param', 'memory=5'], ['noise_th < saturation_th <= memory']),
    (['--series', '+3 x4'], ["'x4'", 'token 2 of 2']),
    (['--rule', 'sixth'], ["rule='sixth'", 'majority']),
    (['--theta', '1.5'], ['theta=1.5']),
    (['--rule', 'differential', '--param', 'speed=nan'], ['differential.speed=nan']),
    (['--rule', 'differential', '--param', 'forgetting=inf'], ['differential.forgetting=inf']),
])
def test_bad_input_exits_2_with_one_line(capsys, argv, words):
    status, out, err = _run(capsys, *argv)
    assert status == 2 and out == ''
    assert err.count('\n') == 1 and err.startswith('dyngrid dynamics: error: ')
    for word in words:
        assert word in err


@pytest.mark.parametrize('argv,words', [
    (['--rule', 'sixth'], ["rule='sixth'"]),
    (['--param', 'majoraty.memory=3'], ["--param 'majoraty.memory=3'", "rule='majoraty'"]),
])
def test_an_unknown_rule_lists_only_the_rules_dynamics_runs(capsys, argv, words):
    status, out, err = _run(capsys, *argv)
    assert status == 2 and err.count('\n') == 1
    assert all(w in err for w in words), err
    assert 'markov' in err and 'nav2' not in err    # nav2 has no single-cell update


@pytest.mark.slow
def test_console_script(tmp_path):
    script = pathlib.Path(sys.executable).parent / 'dyngrid'
    done = subprocess.run(
        [str(script), 'dynamics', '--rule', 'histogramic', '--series', '+20 -20', '--json'],
        capture_output=True, text=True, timeout=60, check=False)
    assert done.returncode == 0, done.stderr
    js = json.loads(done.stdout)
    assert [c['latency'] for c in js['changes']] == [5, 15]
    done = subprocess.run([str(script), 'dynamics', '--param', 'memory=0'],
                          capture_output=True, text=True, timeout=60, check=False)
    assert done.returncode == 2 and done.stderr.count('\n') == 1 and done.stdout == ''
