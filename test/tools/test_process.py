"""``dyngrid process`` and ``dyngrid compare``: outputs, read-back, options, every bad bag."""

from __future__ import annotations

import json
from pathlib import Path
import shutil

from dyngrid_ros.core.config import MapperConfig
from dyngrid_ros.data_io.bagio import BagError, BagWriter, ODOMETRY, odometry_msg, RANGE, range_msg
from dyngrid_ros.data_io.replay import MapFrame, replay
from dyngrid_ros.tools.cli import main
from dyngrid_ros.tools.process import process
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
from PIL import Image
import pytest
from scene_bags import scene_bag


def _run(capsys, *argv: str) -> tuple[int, str, str]:
    capsys.readouterr()  # drop what came before (e.g. simulating a scene)
    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


def _leftovers(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir() if '.partial' in p.name)


def _read_with_mcap(bag: Path) -> list[tuple[int, object]]:
    """Read /local_map with the independent mcap + mcap_ros2 reader."""
    [storage] = list(bag.glob('*.mcap'))
    out = []
    with open(storage, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _schema, channel, message, decoded in reader.iter_decoded_messages():
            assert channel.topic == '/local_map'
            out.append((message.log_time, decoded))
    return out


def test_output_reads_back_with_mcap_to_the_replayed_grids(capsys, tmp_path, tmp_path_factory):
    bag = scene_bag(tmp_path_factory, 'arrive_leave')
    out = tmp_path / 'maps'
    status, stdout, err = _run(capsys, 'process', str(bag), '--rule', 'majority', '--out',
                               str(out))
    assert status == 0, err
    assert err == '' and 'maps over' in stdout
    config = MapperConfig.from_parameters({'rule': 'majority'})
    frames = [(f.stamp_ns, f.header_ns, f.grid.origin_x, f.grid.origin_y, f.grid.data.copy())
              for f in replay(bag, config) if isinstance(f, MapFrame)]
    written = _read_with_mcap(out)
    assert len(written) == len(frames) > 0
    for (stamp, header, ox, oy, data), (log_time, msg) in zip(frames, written):
        assert log_time == stamp
        assert msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec == header
        assert msg.header.frame_id == 'odom'
        assert (msg.info.width, msg.info.height) == (200, 200)
        assert msg.info.resolution == pytest.approx(0.05)
        assert (msg.info.origin.position.x, msg.info.origin.position.y) == \
            pytest.approx((ox, oy))
        assert np.array_equal(np.asarray(msg.data, dtype=np.int8), data)
    assert (out / 'metadata.yaml').exists()


def test_metrics_and_pictures(capsys, tmp_path, tmp_path_factory):
    bag = scene_bag(tmp_path_factory, 'arrive_leave')
    status, stdout, err = _run(capsys, 'process', str(bag), '--rule', 'differential', '--out',
                               str(tmp_path / 'a'), '--metrics', str(tmp_path / 'm.json'),
                               '--render', str(tmp_path / 'final.png'))
    assert status == 0, err
    metrics = json.loads((tmp_path / 'm.json').read_text())
    assert metrics['rule'] == 'differential'
    assert 0 < metrics['occupied_precision'] <= 1 and metrics['tsh']['events'] > 0
    with Image.open(tmp_path / 'final.png') as image:
        assert image.format == 'PNG' and image.width > image.height  # map beside the truth
    # The same metrics as compare gives for that rule.
    status, stdout, err = _run(capsys, 'compare', str(bag), '--rules', 'differential,majority',
                               '--json')
    assert status == 0, err
    compared = json.loads(stdout)
    assert list(compared['rules']) == ['differential', 'majority']
    same = {k: v for k, v in metrics.items() if k not in ('rule', 'bag')}
    assert compared['rules']['differential'] == same
    status, _, err = _run(capsys, 'process', str(bag), '--rule', 'majority', '--out',
                          str(tmp_path / 'b'), '--render', str(tmp_path / 'run.gif'),
                          '--gif-interval', '4')
    assert status == 0, err
    with Image.open(tmp_path / 'run.gif') as image:
        assert image.format == 'GIF' and image.n_frames >= 8  # 40 s at one frame per 4 s
    assert _leftovers(tmp_path) == []


def test_compare_table_and_plot(capsys, tmp_path, tmp_path_factory):
    bag = scene_bag(tmp_path_factory, 'static')
    status, stdout, err = _run(capsys, 'compare', str(bag), '--plot', str(tmp_path / 'c.png'),
                               '--json', str(tmp_path / 'c.json'))
    assert status == 0, err
    lines = stdout.splitlines()
    header = next(i for i, line in enumerate(lines) if line.startswith('rule'))
    rows = [line.split()[0] for line in lines[header + 2:header + 10]]
    assert rows == ['probabilistic', 'evidence', 'fuzzy', 'histogramic', 'differential',
                    'majority', 'markov', 'nav2']        # the baseline's row in every compare
    assert set(json.loads((tmp_path / 'c.json').read_text())['rules']) == set(rows)
    with Image.open(tmp_path / 'c.png') as image:
        assert image.format == 'PNG'
    status, _, err = _run(capsys, 'compare', str(bag), '--rules', 'majority,nope')
    assert status == 2 and 'nope' in err and len(err.strip().splitlines()) == 1


def _refused_in_one_line(capsys, command, cases):
    """Run ``dyngrid COMMAND OPTION TARGET`` for each case: exit 1, one line with ``words``."""
    for option, target, words in cases:
        status, _, err = _run(capsys, *command, option, str(target))
        lines = err.strip().splitlines()
        assert status == 1 and len(lines) == 1, err
        assert lines[0].startswith(f'dyngrid {command[0]}: error: ')
        assert all(w in lines[0] for w in words), lines[0]


def test_compare_outputs_that_cannot_be_written_are_one_line(capsys, tmp_path,
                                                             tmp_path_factory):
    bag = scene_bag(tmp_path_factory, 'static')
    (tmp_path / 'file').write_text('not a directory')
    long_name = 'c' * 250 + '.json'    # a valid name, too long for its temporary name
    _refused_in_one_line(capsys, ['compare', str(bag), '--rules', 'majority'], (
        ('--json', tmp_path / 'file' / 'c.json', ['--json', 'file', 'directory']),
        ('--plot', tmp_path / 'file' / 'c.png', ['--plot', 'file', 'directory']),
        ('--json', tmp_path / long_name, ['cannot write', long_name])))
    assert _leftovers(tmp_path) == []
    status, _, err = _run(capsys, 'compare', str(bag), '--rules', 'majority', '--json',
                          str(tmp_path / 'new' / 'c.json'))
    assert status == 0 and (tmp_path / 'new' / 'c.json').exists(), err


def test_compare_plot_without_ground_truth_says_it_is_the_plot_that_needs_it(
        capsys, tmp_path, tmp_path_factory):
    bag = scene_bag(tmp_path_factory, 'static')
    args = ['compare', str(bag), '--rules', 'majority', '--truth-topic', '/no_truth']
    status, _, err = _run(capsys, *args, '--plot', str(tmp_path / 'c.png'))
    lines = err.strip().splitlines()
    assert status == 1 and len(lines) == 1, err
    assert '/no_truth' in lines[0] and '--plot' in lines[0], lines[0]
    status, stdout, err = _run(capsys, *args)
    assert status == 0 and 'path metrics' in stdout, err


def test_compare_by_kind_of_event(capsys, tmp_path_factory):
    bag = scene_bag(tmp_path_factory, 'corridor')
    status, stdout, err = _run(capsys, 'compare', str(bag), '--rules', 'markov,majority')
    assert status == 0, err
    lines = stdout.splitlines()
    start = next(i for i, line in enumerate(lines) if 'per kind of event' in line)
    header = lines[start + 1]
    assert [line.split()[0] for line in lines[start + 3:start + 5]] == ['markov', 'majority']
    status, stdout, err = _run(capsys, 'compare', str(bag), '--rules', 'markov', '--json')
    markov = json.loads(stdout)['rules']['markov']
    # In 60 s the robot sees the door open (its leaf leaves the doorway: TSH) but is far
    # away when it closes, and the person crosses in front of it: a column per kind and
    # side that has events, and only those.
    assert set(markov['kinds']) <= {'door', 'person', 'other'}
    assert markov['kinds']['door']['tsh']['events'] > 0 and 'door TSH' in header
    assert 'person' in markov['kinds'] and 'person TSH' in header
    for kind, sides in markov['kinds'].items():
        for side, stats in sides.items():
            assert (f'{kind} {side.upper()}' in header) == (stats['events'] > 0)
    for side in ('tso', 'tsh'):     # every event under one kind
        assert sum(k[side]['events'] for k in markov['kinds'].values()) == \
            markov[side]['events']


def test_parameters_as_for_the_node(capsys, tmp_path, tmp_path_factory):
    bag = scene_bag(tmp_path_factory, 'static')
    status, _, err = _run(capsys, 'process', str(bag), '--rule', 'majority', '--param',
                          'resolution=0.1', '--param', 'majority.memory=12', '--out',
                          str(tmp_path / 'coarse'))
    assert status == 0, err
    _, msg = _read_with_mcap(tmp_path / 'coarse')[-1]
    assert msg.info.resolution == pytest.approx(0.1) and msg.info.width == 100
    params = tmp_path / 'p.yaml'
    params.write_text('dyngrid_mapper:\n  ros__parameters:\n    size: 6.0\n    rule: fuzzy\n')
    status, stdout, err = _run(capsys, 'process', str(bag), '--params-file', str(params),
                               '--out', str(tmp_path / 'small'))
    assert status == 0, err
    assert 'rule fuzzy' in stdout
    assert _read_with_mcap(tmp_path / 'small')[-1][1].info.width == 120
    for bad, name in (('majority.memory=0', 'majority.memory'), ('nope=1', 'nope'),
                      ('resolution', 'NAME=VALUE')):
        status, _, err = _run(capsys, 'process', str(bag), '--rule', 'majority', '--param',
                              bad, '--out', str(tmp_path / 'bad'))
        assert status == 2 and name in err and len(err.strip().splitlines()) == 1
        assert not (tmp_path / 'bad').exists()


def _bag_with(path: Path, topics: dict[str, str], messages) -> Path:
    with BagWriter(path) as writer:
        for topic, msgtype in topics.items():
            writer.add_topic(topic, msgtype)
        for topic, stamp, msg in messages:
            writer.write(topic, stamp, msg)
    return path


def _bad_bags(tmp_path: Path, good: Path) -> dict[str, tuple[Path, str]]:
    """Each bad bag and a word its error must contain."""
    bags = {'missing': (tmp_path / 'no_such_bag', 'not found')}
    empty = tmp_path / 'empty_dir'
    empty.mkdir()
    bags['empty directory'] = (empty, 'empty')
    text = tmp_path / 'notes.txt'
    text.write_text('not a bag\n')
    bags['not a bag'] = (text, 'not a bag')
    for name, damage in (('truncated', 'truncate'), ('corrupt', 'scribble')):
        copy = tmp_path / name
        shutil.copytree(good, copy)
        [storage] = list(copy.glob('*.mcap'))
        raw = bytearray(storage.read_bytes())
        if damage == 'truncate':
            raw = raw[:len(raw) // 2]
        else:
            middle = len(raw) // 2
            raw[middle:middle + 4096] = bytes(range(256)) * 16
        storage.write_bytes(bytes(raw))
        bags[name] = (copy, 'corrupt')
    t = 1_000_000_000_000
    bags['no messages'] = (_bag_with(tmp_path / 'no_messages', {'/odom': ODOMETRY}, []),
                           'empty')
    bags['missing sonar topics'] = (_bag_with(
        tmp_path / 'only_odom', {'/odom': ODOMETRY},
        [('/odom', t + k, odometry_msg(t + k, 0, 0, 0, 0, 0)) for k in range(5)]), 'sonar')
    bags['missing odometry'] = (_bag_with(
        tmp_path / 'only_sonar', {'/sonar_0': RANGE},
        [('/sonar_0', t + k, range_msg(t + k, 's', 1, 0.5, 0.1, 5)) for k in range(5)]),
        '/odom')
    bags['wrong type'] = (_bag_with(
        tmp_path / 'wrong_type', {'/odom': RANGE, '/sonar_0': RANGE},
        [('/odom', t, range_msg(t, 's', 1, 0.5, 0.1, 5)),
         ('/sonar_0', t, range_msg(t, 's', 1, 0.5, 0.1, 5))]), 'type')
    return bags


def test_a_params_file_the_node_wrote_maps_as_the_node_does(capsys, tmp_path, tmp_path_factory):
    # What `ros2 param dump /dyngrid_mapper` writes: rclpy's own parameters and
    # the cloud's at their defaults beside the mapper's. They were unknown here.
    bag = scene_bag(tmp_path_factory, 'static')
    dump = tmp_path / 'dump.yaml'
    dump.write_text('/dyngrid_mapper:\n  ros__parameters:\n    rule: majority\n'
                    '    use_sim_time: false\n    start_type_description_service: true\n'
                    '    qos_overrides:\n      /parameter_events:\n        publisher:\n'
                    "          depth: 1000\n    sonar_cloud_topic: ''\n"
                    '    sonar_max_range: 5.0\n')
    status, stdout, err = _run(capsys, 'process', str(bag), '--out', str(tmp_path / 'a'),
                               '--params-file', str(dump))
    assert status == 0 and 'rule majority' in stdout, err
    # A cloud parameter that would change something says which option does it here.
    status, _, err = _run(capsys, 'process', str(bag), '--out', str(tmp_path / 'b'),
                          '--param', 'sonar_max_range=3.0')
    assert status == 2 and err.strip().splitlines() == [
        'dyngrid process: error: sonar_max_range=3.0 (--param) is a parameter of the node '
        'only: here the option --max-range gives it']


def test_every_bad_bag_gives_one_line_and_leaves_nothing(capsys, tmp_path, tmp_path_factory):
    good = scene_bag(tmp_path_factory, 'static')
    bad_dir = tmp_path / 'bad'
    bad_dir.mkdir()
    outputs = tmp_path / 'outputs'
    outputs.mkdir()
    for what, (bag, word) in _bad_bags(bad_dir, good).items():
        out = outputs / 'out'
        status, stdout, err = _run(capsys, 'process', str(bag), '--rule', 'majority', '--out',
                                   str(out), '--metrics', str(outputs / 'm.json'), '--render',
                                   str(outputs / 'r.png'))
        assert status == 1, what
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith('dyngrid process: error: '), (what, err)
        assert word in lines[0], (what, lines[0])
        assert 'Traceback' not in err
        assert list(outputs.iterdir()) == [], (what, list(outputs.iterdir()))
    # No ground truth: --metrics would give the path metrics, but this
    # bag is too short for a single map: refused, nothing written.
    no_truth = _bag_with(bad_dir / 'no_truth', {'/odom': ODOMETRY, '/sonar_0': RANGE}, [
        ('/odom', 10 ** 12, odometry_msg(10 ** 12, 0, 0, 0, 0, 0)),
        ('/sonar_0', 10 ** 12, range_msg(10 ** 12, 's', 1, 0.5, 0.1, 5))])
    status, _, err = _run(capsys, 'process', str(no_truth), '--out', str(outputs / 'out'),
                          '--metrics', str(outputs / 'm.json'))
    assert status == 1 and 'too short' in err
    assert list(outputs.iterdir()) == []


def test_a_bag_with_other_topic_names_is_refused_naming_its_topics(capsys, tmp_path):
    t = 10 ** 12
    odom, reading = odometry_msg(t, 0, 0, 0, 0, 0), range_msg(t, 's', 1, 0.5, 0.1, 5)
    for topics, words in (
            ({'/odom': ODOMETRY, '/robot1/sonar_0': RANGE},
             ['/sonar_0 ... /sonar_15', 'its topics: /odom, /robot1/sonar_0', '--sonar-topics']),
            ({'/robot1/odom': ODOMETRY, '/sonar_0': RANGE},
             ['topic /odom', 'its topics: /robot1/odom, /sonar_0', '--odom-topic'])):
        name = '_'.join(t.strip('/').replace('/', '_') for t in topics)
        bag = _bag_with(tmp_path / name, topics, [
            (topic, t, odom if kind == ODOMETRY else reading) for topic, kind in topics.items()])
        status, _, err = _run(capsys, 'process', str(bag), '--out', str(tmp_path / 'out'))
        lines = err.strip().splitlines()
        assert status == 1 and len(lines) == 1, err
        assert all(w in lines[0] for w in words), lines[0]


def test_bad_odometry_is_counted_and_does_not_stall_the_replay(capsys, tmp_path):
    # One odometry stamped 1000 s ahead of its log time (accepted, every later
    # pose would be out of order and every reading dropped) and one with a zero
    # quaternion: dropped as the node drops them, counted, and said.
    t0, messages = 10 ** 12, []
    for k in range(80):                                     # 4 s at 20 Hz
        t = t0 + k * 50_000_000
        odom = odometry_msg(t + (10 ** 12 if k == 20 else 0), 0.01 * k, 0, 0, 0.2, 0)
        if k == 30:
            odom.pose.pose.orientation.z = odom.pose.pose.orientation.w = 0.0
        messages.append(('/odom', t, odom))
        messages.append(('/sonar_0', t + 1_000_000, range_msg(t + 1_000_000, 's', 1.5, 0.5,
                                                              0.1, 5.0)))
    bag = _bag_with(tmp_path / 'odd_odometry', {'/odom': ODOMETRY, '/sonar_0': RANGE}, messages)
    status, stdout, err = _run(capsys, 'process', str(bag), '--rule', 'majority', '--out',
                               str(tmp_path / 'out'))
    assert status == 0, err
    assert 'messages used (of which 0 jumps that reset the grid), dropped 2 ' \
           '(odom_bad_quaternion 1, odom_future 1)' in stdout
    assert 'readings applied 80, dropped 0' in stdout
    summary = process(bag, MapperConfig(), tmp_path / 'again')
    assert summary['odometry'] == {'odom': 78, 'odom_bad_quaternion': 1, 'odom_future': 1}


def test_existing_outputs_are_refused_unless_overwrite(capsys, tmp_path, tmp_path_factory):
    bag = scene_bag(tmp_path_factory, 'static')
    out = tmp_path / 'out'
    out.mkdir()
    (out / 'keep').write_text('mine')
    status, _, err = _run(capsys, 'process', str(bag), '--out', str(out))
    assert status == 1 and 'exists' in err
    assert (out / 'keep').read_text() == 'mine'
    status, _, err = _run(capsys, 'process', str(bag), '--out', str(out), '--overwrite')
    assert status == 0, err
    assert (out / 'metadata.yaml').exists() and _leftovers(tmp_path) == []


def test_side_outputs_in_a_new_directory_or_one_that_cannot_be_had(
        capsys, tmp_path, tmp_path_factory):
    bag = scene_bag(tmp_path_factory, 'static')
    status, _, err = _run(capsys, 'process', str(bag), '--out', str(tmp_path / 'a'),
                          '--metrics', str(tmp_path / 'new' / 'm.json'),
                          '--render', str(tmp_path / 'pictures' / 'r.png'))
    assert status == 0, err            # made as the output bag's directory is
    assert (tmp_path / 'new' / 'm.json').exists() and (tmp_path / 'pictures' / 'r.png').exists()
    (tmp_path / 'file').write_text('not a directory')
    long_name = 'm' * 250 + '.json'    # a valid name, too long for its temporary name
    _refused_in_one_line(capsys, ['process', str(bag), '--out', str(tmp_path / 'b')], (
        ('--metrics', tmp_path / 'file' / 'm.json', ['--metrics', 'file', 'directory']),
        ('--render', tmp_path / 'file' / 'r.gif', ['--render', 'file', 'directory']),
        ('--metrics', tmp_path / long_name, ['cannot write', long_name])))
    assert not (tmp_path / 'b').exists() and _leftovers(tmp_path) == []


@pytest.mark.parametrize('interval', ['-1', '0', 'nan', 'often'])
def test_a_gif_interval_that_is_not_a_positive_number_is_refused(interval, capsys, tmp_path):
    with pytest.raises(SystemExit) as exit_:
        main(['process', str(tmp_path / 'bag'), '--out', str(tmp_path / 'out'),
              '--render', str(tmp_path / 'r.gif'), '--gif-interval', interval])
    assert exit_.value.code == 2
    assert 'argument --gif-interval: ' in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_an_interrupt_leaves_nothing_behind(tmp_path, tmp_path_factory):
    bag = scene_bag(tmp_path_factory, 'arrive_leave')
    calls = []

    def progress(now_ns: int) -> None:
        calls.append(now_ns)
        if len(calls) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        process(bag, MapperConfig(), tmp_path / 'out', metrics=tmp_path / 'm.json',
                render=tmp_path / 'r.gif', progress=progress)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(BagError, match='must end in'):
        process(bag, MapperConfig(), tmp_path / 'out', render=tmp_path / 'r.jpg')
    assert list(tmp_path.iterdir()) == []


def test_bench_prints_the_figures_as_json(capsys, tmp_path_factory):
    bag = scene_bag(tmp_path_factory, 'static')
    status, stdout, err = _run(capsys, 'process', str(bag), '--bench', '--rule', 'majority',
                               '--json', '--repeat', '2')
    assert status == 0, err
    figures = json.loads(stdout)
    assert figures['duration_s'] == pytest.approx(20.0, abs=0.1) and figures['read_s'] > 0
    # Both read times are figures, not a race between them (no timed assertions).
    assert figures['read_all_topics_s'] > 0 and figures['repeat'] == 2
    majority = figures['rules']['majority']
    assert majority['maps'] == 199 or majority['maps'] == 200
    assert len(majority['process_runs_s']) == 2
    assert majority['process_s'] == min(majority['process_runs_s'])
    assert majority['realtime_factor'] == pytest.approx(
        figures['duration_s'] / majority['process_s'])
    assert majority['read_ratio'] == pytest.approx(
        majority['process_s'] / figures['read_all_topics_s'])
    assert majority['read_ratio_replayed'] == pytest.approx(
        majority['process_s'] / figures['read_s'])


def test_bench_stages_time_every_stage(capsys, tmp_path_factory):
    bag = scene_bag(tmp_path_factory, 'static')
    status, stdout, err = _run(capsys, 'process', str(bag), '--bench', '--rule', 'differential',
                               '--json', '--repeat', '1', '--stages')
    assert status == 0, err
    stages = json.loads(stdout)['rules']['differential']['stages']
    for label in ('read bag', 'readings', 'publish', 'odometry + scroll', 'forgetting',
                  'write bag'):
        assert stages[label] > 0, label          # every stage ran, and was timed
    parts = sum(v for k, v in stages.items() if k not in ('other', 'total'))
    assert parts + stages['other'] == pytest.approx(stages['total'])
    assert 0 < parts < stages['total']


def test_a_stage_timer_adds_up_what_it_times():
    from dyngrid_ros.data_io.replay import StageTimer

    timer = StageTimer()
    double = timer.timed('double', lambda x: 2 * x)
    assert [double(k) for k in range(3)] == [0, 2, 4]
    assert list(timer.timed_items('items', iter('ab'))) == ['a', 'b']
    assert set(timer.seconds) == {'double', 'items'}
    assert all(seconds > 0 for seconds in timer.seconds.values())


def test_bench_refuses_a_repeat_below_one(capsys, tmp_path_factory):
    bag = scene_bag(tmp_path_factory, 'static')
    status, _, err = _run(capsys, 'process', str(bag), '--bench', '--repeat', '0')
    assert status == 2 and '--repeat=0' in err and len(err.strip().splitlines()) == 1
