"""``dyngrid demo``: its options are checked before anything runs."""

from __future__ import annotations

from dyngrid_ros.tools.cli import main
import pytest


@pytest.mark.parametrize('argv, words', [
    (['--duration', '-1'], ['argument --duration', '-1']),
    (['--duration', 'long'], ['argument --duration', "'long'"]),
    (['--rate', '0'], ['argument --rate', '0']),
    (['--seed', '-2'], ['argument --seed', '-2']),
])
def test_a_bad_option_is_one_line_before_anything_runs(argv, words, capsys, tmp_path):
    # They went on to the simulator or the player, which failed in a line of their own
    # and demo in another, after the domain check and the scene's cache.
    with pytest.raises(SystemExit) as exit_:
        main(['demo', '--out', str(tmp_path / 'out'), *argv])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith('dyngrid demo: error: ') and all(w in err for w in words), err
    assert not (tmp_path / 'out').exists()
