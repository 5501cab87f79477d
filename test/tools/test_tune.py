"""``dyngrid tune``: parameters for the TSO and TSH wanted."""

from __future__ import annotations

import json

from dyngrid_ros.core.config import load_params_file, MapperConfig
from dyngrid_ros.core.params import ParamError
from dyngrid_ros.evaluation.dynamics import analyse
from dyngrid_ros.tools.cli import main
from dyngrid_ros.tools.tune import candidates, crossings, SPACES, tune, tuning_series
import pytest

#: A smaller search than the default, so that the suite keeps its time.
SAMPLES = 40


def _run(capsys, *argv: str) -> tuple[int, str, str]:
    status = main(list(argv))
    out = capsys.readouterr()
    return status, out.out, out.err


def test_tuning_series_puts_a_forgetting_step_after_every_k_readings():
    assert tuning_series('-4 +2', 3) == '-3 f1 -1 +2 f1'
    assert tuning_series('-4 +2', 0) == '-4 +2'
    assert tuning_series('+2 f3 -1', 1) == '+1 f1 +1 f4 -1 f1'
    with pytest.raises(ParamError, match='forget_every=-1'):
        tuning_series('-4', -1)


@pytest.mark.parametrize('rule', list(SPACES))
def test_the_search_stays_within_the_declared_ranges(rule):
    found = candidates(rule, SAMPLES)
    assert len(found) == SAMPLES + 1
    cls = type(found[0])
    assert found[0] == cls()                                         # the defaults first
    for params in found:                         # each one as the node would take it
        assert cls.from_mapping(params.as_dict()) == params
    assert len({tuple(sorted(p.as_dict().items())) for p in found}) == len(found)


@pytest.mark.parametrize('rule,tso,tsh', [('markov', 10, 10), ('differential', 8, 6),
                                          ('histogramic', 6, 12)])
def test_targets_a_rule_meets_are_met_by_what_it_returns(rule, tso, tsh):
    result = tune(rule, tso, tsh, samples=SAMPLES)
    assert result.met and result.front
    for candidate in result.front:
        # Checked by running the dynamics again with the parameters returned.
        check = analyse(rule, result.series, candidate.params.as_dict())
        assert check.tso and None not in check.tso and max(check.tso) <= tso
        assert check.tsh and None not in check.tsh and max(check.tsh) <= tsh
        assert (max(check.tso), max(check.tsh)) == (candidate.tso, candidate.tsh)
    # The best is the most robust of those meeting the targets.
    meeting = [c for c in result.searched if c.meets(tso, tsh)]
    assert result.best.sign_crossings == min(c.sign_crossings for c in meeting)


def test_targets_a_rule_cannot_meet_give_the_plain_message(capsys, tmp_path):
    result = tune('markov', 1, 1, samples=SAMPLES)
    assert not result.met and result.best is None and result.closest is not None
    assert result.message().startswith('markov cannot meet TSO <= 1 and TSH <= 1: none of the '
                                       f'{SAMPLES + 1} parameter sets searched does; closest:')
    yaml = tmp_path / 'tuned.yaml'
    status, out, _ = _run(capsys, 'tune', '--rule', 'markov', '--tso', '1', '--tsh', '1',
                          '--samples', str(SAMPLES), '--yaml', str(yaml))
    assert status == 1
    assert 'markov cannot meet TSO <= 1 and TSH <= 1' in out
    assert 'no parameters written' in out and not yaml.exists()


def test_yaml_is_a_params_file_the_node_takes(capsys, tmp_path):
    yaml = tmp_path / 'tuned.yaml'
    status, out, err = _run(capsys, 'tune', '--rule', 'markov', '--tso', '10', '--tsh', '10',
                            '--samples', str(SAMPLES), '--yaml', str(yaml), '--json')
    assert status == 0, err
    best = json.loads(out)['best']
    config = MapperConfig.from_parameters(load_params_file(yaml))
    assert config.rule == 'markov' and config.rule_params.as_dict() == best['params']


def test_outputs_directories_are_made_before_the_search(capsys, tmp_path):
    yaml = tmp_path / 'new' / 'tuned.yaml'
    status, out, err = _run(capsys, 'tune', '--rule', 'markov', '--tso', '10', '--tsh', '10',
                            '--samples', str(SAMPLES), '--yaml', str(yaml),
                            '--plot', str(tmp_path / 'pictures' / 'front.png'))
    assert status == 0, err
    assert yaml.is_file() and (tmp_path / 'pictures' / 'front.png').is_file()
    (tmp_path / 'file').write_text('not a directory')
    status, out, err = _run(capsys, 'tune', '--rule', 'markov', '--tso', '10', '--tsh', '10',
                            '--yaml', str(tmp_path / 'file' / 'tuned.yaml'))
    assert status == 1 and out == ''            # refused before the search printed anything
    assert err.count('\n') == 1 and err.startswith('dyngrid tune: error: --yaml ')


def test_rule_all_compares_the_rules_at_the_same_targets(capsys):
    status, out, err = _run(capsys, 'tune', '--rule', 'all', '--tso', '8', '--tsh', '8',
                            '--samples', '8', '--json')
    assert status == 0, err
    objects = json.loads(out)
    assert [o['rule'] for o in objects] == list(SPACES)
    assert all((o['tso_target'], o['tsh_target']) == (8, 8) for o in objects)
    assert any(o['met'] for o in objects)


def test_robustness_counts_wrong_side_crossings():
    assert crossings('markov', p_err=0.0) == (0.0, 0.0)
    # A nervous rule crosses more often than a steady one, and 0 more often than theta.
    nervous = crossings('markov', {'transition': 0.3, 'p_occ': 0.95, 'p_free': 0.05})
    steady = crossings('markov', {'transition': 0.01})
    assert nervous[0] > steady[0] and nervous[0] >= nervous[1]
    # Majority of 3 with noise_th 2: wrong once the last three readings are wrong and
    # the one before was right, 0.8 * 0.2 ** 3 per reading, 6.4 per 1000.
    three = {'memory': 3, 'noise_th': 2, 'saturation_th': 3}
    sign, at_theta = crossings('majority', three, p_err=0.2, forget_every=0)
    assert sign == pytest.approx(6.4, abs=1.5) and at_theta == sign
    # A crossing after a reading counts even when a forgetting step follows it.
    assert crossings('majority', three, p_err=0.2, forget_every=3)[0] > 1.0
    with pytest.raises(ParamError, match='p_err=1.5'):
        crossings('markov', p_err=1.5)


@pytest.mark.parametrize('argv,message', [
    (['--rule', 'nav2'], "rule='nav2'"),
    (['--rule', 'markov', '--tso', '0'], 'tso=0'),
])
def test_bad_input_is_one_line_naming_the_value(capsys, argv, message):
    full = ['tune', '--tso', '5', '--tsh', '5', *argv]
    status, _, err = _run(capsys, *full)
    assert status == 2 and message in err and len(err.strip().splitlines()) == 1


@pytest.mark.slow
def test_the_default_search_ends_for_every_rule_and_says_how_long_it_took(capsys):
    # How long is a figure (printed; the README's target is 10 s a rule on an idle
    # machine), not an assertion: a loaded machine takes longer.
    for rule in SPACES:
        result = tune(rule, 8, 8)
        with capsys.disabled():
            print(f'\ndyngrid tune --rule {rule} --tso 8 --tsh 8: {result.seconds:.1f} s, '
                  f'{len(result.searched)} parameter sets')
        assert result.searched and (result.front or result.closest is not None), rule


def test_help_says_what_tso_and_tsh_are(capsys):
    with pytest.raises(SystemExit) as caught:
        main(['tune', '--help'])
    assert caught.value.code == 0
    out = ' '.join(capsys.readouterr().out.split())
    # In words a user has, not a section of the project's SPEC.
    assert 'time to show an obstacle and a hole, in readings' in out and 'SPEC' not in out
