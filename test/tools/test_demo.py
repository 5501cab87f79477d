"""``dyngrid demo``: its options are checked before anything runs; a short one runs to success."""

from __future__ import annotations

import json
import subprocess

from dyngrid_ros.core.rules import RULES
from dyngrid_ros.data_io.bagio import bag_info
from dyngrid_ros.sim.drive_scenes import DRIVE_SCENES
from dyngrid_ros.tools.cli import main
from dyngrid_ros.tools.drive import rule_names
from processes import command
import pytest


@pytest.mark.parametrize('argv, words', [
    (['--duration', '-1'], ['argument --duration', '-1']),
    (['--duration', 'long'], ['argument --duration', "'long'"]),
    (['--rate', '0'], ['argument --rate', '0']),
    (['--seed', '-2'], ['argument --seed', '-2']),
    (['--drive-duration', '0'], ['argument --drive-duration', '0']),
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


@pytest.mark.slow
@pytest.mark.tools
def test_a_short_demo_runs_to_success_and_writes_everything(ros_env, tmp_path):
    # The main job, end to end on a 10 s corridor (the node live over DDS, the offline
    # comparison, the paper's figures, the closed loop of 5 s runs): every output there
    # and whole.
    out = tmp_path / 'out'
    done = subprocess.run(command('dyngrid') + ['demo', '--out', str(out), '--duration', '10',
                                                '--drive-seeds', '1', '--drive-duration', '5',
                                                '--rate', '4'],
                          env=ros_env, capture_output=True, text=True, timeout=1800)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert done.stdout.strip().splitlines()[-1].startswith('done in ')
    assert 'Traceback' not in done.stderr
    for picture in ('demo_map.png', 'compare.png', 'demo_map_paper.png'):
        assert (out / picture).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n', picture
    assert (out / 'drive_door.gif').read_bytes()[:6] in (b'GIF87a', b'GIF89a')
    # The live run recorded the node's maps; the offline comparison scored every rule.
    assert bag_info(out / 'demo_live')['message_count'] > 0
    scene_bag, = out.glob('corridor_10s_seed1_*')
    assert bag_info(scene_bag)['message_count'] > 0
    for name in ('compare.json', 'compare_paper.json'):
        scored = json.loads((out / name).read_text())['rules']
        assert set(RULES) <= set(scored), name
        assert all(r['frames'] > 0 and r['cells_evaluated'] > 0 for r in scored.values()), name
    figures = sorted(p.name for p in (out / 'dynamics').iterdir())
    assert 'dynamics_table.json' in figures and len(figures) == 8, figures
    # The closed loop: every rule on every drive scene, one run each.
    drive = json.loads((out / 'drive.json').read_text())
    assert set(drive['summaries']) == set(DRIVE_SCENES)
    for summary in drive['summaries'].values():
        assert set(summary) == set(rule_names())
    assert len(drive['runs']) == len(DRIVE_SCENES) * len(rule_names())
    assert all(run['duration'] <= 5.0 for run in drive['runs'])
