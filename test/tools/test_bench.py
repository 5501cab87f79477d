"""``dyngrid bench``: the figures are there and sane (no timed assertions)."""

from __future__ import annotations

import json
import math

from dyngrid_ros.tools.bench import bench_rule, missed_targets, TARGETS
from dyngrid_ros.tools.cli import main

KEYS = ('readings_per_s', 'reading_us_p50', 'reading_us_p99', 'scroll_us', 'forget_us',
        'publish_us', 'update_2600_us_p50', 'forget_200x200_us')


def test_bench_json_has_every_figure_per_rule(capsys):
    assert main(['bench', '--json', '--rules', 'majority', 'fuzzy', '--readings', '100']) == 0
    result = json.loads(capsys.readouterr().out)
    assert list(result) == ['majority', 'fuzzy']
    for figures in result.values():
        for key in KEYS:
            assert math.isfinite(figures[key]) and figures[key] > 0, key
        assert figures['reading_us_p50'] <= figures['reading_us_p99']
        assert 100 < figures['cells_per_reading'] < 2700      # a 30 degree cone to 5 m


def test_bench_rule_measures_the_whole_pipeline():
    figures = bench_rule('histogramic', readings=100, rounds=1)
    for key in KEYS:
        assert math.isfinite(figures[key]) and figures[key] > 0, key
    assert figures['recentre_every'] >= 1 and figures['recentre_us'] > 0


def test_bench_refuses_an_unknown_rule_in_one_line(capsys):
    assert main(['bench', '--rules', 'bayes']) == 2
    err = capsys.readouterr().err
    assert 'bayes' in err and len(err.strip().splitlines()) == 1
    # The rules it lists are those bench measures: not the nav2 baseline.
    assert 'markov' in err and 'nav2' not in err


def test_missed_targets_names_each_figure_on_the_wrong_side():
    met = {key: value for key, (_, value) in TARGETS.items()}      # each exactly at its target
    assert missed_targets({'fuzzy': met}) == []
    slow = dict(met, readings_per_s=19999.0, publish_us=501.0)
    assert missed_targets({'fuzzy': met, 'majority': slow}) == [
        'majority readings_per_s=19999 (target >= 20000)',
        'majority publish_us=501 (target <= 500)']


def test_bench_table_says_which_targets_it_missed(capsys, monkeypatch):
    # Real figures of one rule, with one of them put past its target: the
    # table's last line names exactly that one; within every target, it says so.
    import dyngrid_ros.tools.bench as bench

    figures = bench_rule('probabilistic', readings=100, rounds=1)
    within = dict(figures, **{key: value for key, (_, value) in TARGETS.items()})
    for given, last in ((within, 'all targets met'),
                        (dict(within, publish_us=501.0),
                         'missed: probabilistic publish_us=501 (target <= 500)')):
        monkeypatch.setattr(bench, 'bench_rule', lambda name, **kwargs: dict(given))
        assert main(['bench', '--rules', 'probabilistic', '--readings', '100']) == 0
        out = capsys.readouterr().out
        assert 'probabilistic' in out and 'targets:' in out
        assert out.strip().splitlines()[-1] == last
