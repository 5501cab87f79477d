"""Bag I/O: round trips through our reader and an independent one, and every bad bag."""

from __future__ import annotations

import math
from pathlib import Path
import re
import shutil
import subprocess
import sys

from dyngrid_ros.data_io.bagio import (bag_info, BagError, BagWriter, FIELDS, MAP_QOS,
                                       normalize_topic, normalize_type, OCCUPANCY_GRID,
                                       occupancy_grid_msg, ODOMETRY, odometry_fields, odometry_msg,
                                       open_bag, RANGE, range_fields, range_msg, read_messages,
                                       SENSOR_QOS, stamp_to_ns, TYPESTORE)
from hypothesis import given, settings, strategies as st
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores
import yaml

T0 = 1_700_000_000 * 1_000_000_000


def _messages() -> list[tuple[str, int, object]]:
    """Make a little log of every type we write: sonars (REP 117 specials too), odom, grids."""
    rng = np.random.default_rng(7)
    out = []
    ranges = [1.5, math.inf, -math.inf, 0.1234, 4.999]
    for k in range(20):
        t = T0 + k * 50_000_000
        out.append(('/odom', t, odometry_msg(t, 0.01 * k, -0.02 * k, 0.1 * k - 1.0, 0.3, -0.2)))
        for s in (0, 15):
            ts = t + 5_000_000 + s
            out.append((f'/sonar_{s}', ts, range_msg(ts, f'sonar_{s}', ranges[k % 5], 0.5236,
                                                     0.1, 5.0, variance=0.001 * k)))
        if k % 5 == 0:
            data = rng.choice(np.array([-1, 0, 100], dtype=np.int8), 30 * 20)
            out.append(('/ground_truth', t, occupancy_grid_msg(t, 'odom', -0.75 + k, 2.5, 0.05,
                                                               30, 20, data)))
    return out


def _write(path: Path, messages: list[tuple[str, int, object]], **kwargs) -> None:
    with BagWriter(path, **kwargs) as bag:
        bag.add_topic('/odom', ODOMETRY)
        bag.add_topic('/sonar_0', RANGE)
        bag.add_topic('sonar_15', 'sensor_msgs/Range')
        bag.add_topic('/ground_truth', OCCUPANCY_GRID)
        for topic, stamp, msg in messages:
            bag.write(topic, stamp, msg)


def _same(a: object, b: object) -> bool:
    """Compare two messages field by field (arrays by value, floats NaN-aware)."""
    if hasattr(a, '__dataclass_fields__'):
        names = [n for n in a.__dataclass_fields__ if not n.isupper() and n != '__msgtype__']
        return type(a) is type(b) and all(_same(getattr(a, n), getattr(b, n)) for n in names)
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(np.asarray(a), np.asarray(b))
    if isinstance(a, float) or isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or a == b
    return a == b


def _float32(value: float) -> float:
    return float(np.float32(value))


@pytest.fixture(scope='module')
def good_bag(tmp_path_factory) -> tuple[Path, list]:
    path = tmp_path_factory.mktemp('bags') / 'good'
    messages = _messages()
    _write(path, messages)
    return path, messages


def test_round_trip_equal_messages(good_bag):
    path, written = good_bag
    with read_messages(path) as messages:
        read = list(messages)
    expected = sorted(written, key=lambda m: m[1])
    assert [(t, s) for t, s, _ in read] == [(t, s) for t, s, _ in expected]
    for (_, _, got), (topic, _, want) in zip(read, expected):
        # Float32 fields come back rounded to float32; the builders keep Python floats.
        if topic.startswith('/sonar'):
            for name in ('field_of_view', 'min_range', 'max_range', 'range', 'variance'):
                assert getattr(got, name) == _float32(getattr(want, name))
            assert got.header == want.header and got.radiation_type == got.ULTRASOUND
        elif topic == '/ground_truth':
            assert got.info.resolution == _float32(want.info.resolution)
            got.info.resolution = want.info.resolution
            assert _same(got, want)
        else:
            assert _same(got, want)


def test_log_time_is_header_stamp_and_time_ordered(good_bag):
    path, _ = good_bag
    with read_messages(path) as messages:
        stamps = [(log_time, stamp_to_ns(msg.header.stamp)) for _, log_time, msg in messages]
    assert all(a == b for a, b in stamps)
    assert [a for a, _ in stamps] == sorted(a for a, _ in stamps)


def test_independent_reader_sees_the_same_values(good_bag):
    path, written = good_bag
    expected = sorted(written, key=lambda m: m[1])
    files = list(path.glob('*.mcap'))
    assert len(files) == 1
    with files[0].open('rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        decoded = [(channel.topic, message.log_time, schema.name, msg)
                   for schema, channel, message, msg in reader.iter_decoded_messages()]
        summary = reader.get_summary()
    assert {c.message_encoding for c in summary.channels.values()} == {'cdr'}
    assert len(decoded) == len(expected)
    for (topic, log_time, schema, got), (w_topic, w_time, want) in zip(decoded, expected):
        assert (topic, log_time) == (w_topic, w_time)
        assert schema == want.__msgtype__
        assert (got.header.stamp.sec, got.header.stamp.nanosec) == (
            want.header.stamp.sec, want.header.stamp.nanosec)
        assert got.header.frame_id == want.header.frame_id
        if topic.startswith('/sonar'):
            assert _float32(got.range) == _float32(want.range)
            assert _float32(got.field_of_view) == _float32(want.field_of_view)
            assert (got.min_range, got.max_range) == (_float32(0.1), 5.0)
        elif topic == '/odom':
            assert got.child_frame_id == 'base_link'
            assert got.pose.pose.position.x == want.pose.pose.position.x
            assert got.pose.pose.orientation.z == want.pose.pose.orientation.z
            assert got.twist.twist.angular.z == want.twist.twist.angular.z
            assert list(got.pose.covariance) == list(want.pose.covariance)
        else:
            assert (got.info.width, got.info.height) == (30, 20)
            assert got.info.origin.position.x == want.info.origin.position.x
            assert np.array_equal(np.asarray(got.data, dtype=np.int8), want.data)


def test_raw_mode_gives_cdr_of_the_same_messages(good_bag):
    path, _ = good_bag
    with read_messages(path) as messages:
        plain = list(messages)
    with read_messages(path, raw=True) as messages:
        raw = list(messages)
    assert len(raw) == len(plain)
    for (topic, stamp, msgtype, data), (p_topic, p_stamp, msg) in zip(raw, plain):
        assert (topic, stamp, msgtype) == (p_topic, p_stamp, msg.__msgtype__)
        assert isinstance(data, bytes)
        assert _same(TYPESTORE.deserialize_cdr(data, msgtype), msg)


def test_topic_selection_and_optional_topics(good_bag):
    path, _ = good_bag
    with read_messages(path, {'odom': 'nav_msgs/Odometry'},
                       optional={'/ground_truth': OCCUPANCY_GRID, '/not_there': RANGE}) as it:
        topics = [topic for topic, _, _ in it]
    assert set(topics) == {'/odom', '/ground_truth'}
    assert topics.count('/odom') == 20 and topics.count('/ground_truth') == 4


def test_bag_info(good_bag):
    path, written = good_bag
    info = bag_info(path)
    stamps = [s for _, s, _ in written]
    assert info['message_count'] == len(written)
    assert info['topics']['/sonar_15'] == {'type': RANGE, 'count': 20}
    assert info['topics']['/ground_truth']['type'] == OCCUPANCY_GRID
    assert (info['start_ns'], info['end_ns']) == (min(stamps), max(stamps))
    assert info['duration'] == pytest.approx((max(stamps) - min(stamps)) * 1e-9)


def test_metadata_is_what_rosbag2_reads(good_bag):
    path, written = good_bag
    meta = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap'
    assert [(path / f).is_file() for f in meta['relative_file_paths']] == [True]
    assert meta['message_count'] == len(written)
    topics = {t['topic_metadata']['name']: t for t in meta['topics_with_message_count']}
    assert set(topics) == {'/odom', '/sonar_0', '/sonar_15', '/ground_truth'}
    for name, entry in topics.items():
        meta_topic = entry['topic_metadata']
        assert meta_topic['serialization_format'] == 'cdr'
        assert meta_topic['type_description_hash'].startswith('RIHS01_')
        (qos,) = meta_topic['offered_qos_profiles']
        assert {'history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan',
                'liveliness', 'liveliness_lease_duration'} <= set(qos)
        want = MAP_QOS if name == '/ground_truth' else SENSOR_QOS
        assert qos['durability'] == want.durability.name.lower()
        assert qos['depth'] == want.depth
        assert entry['message_count'] == sum(1 for t, _, _ in written if t == name)


def test_custom_data_round_trip(tmp_path, good_bag):
    with BagWriter(tmp_path / 'tagged', custom_data={'origin': 'test', 'seed': '3'}) as bag:
        bag.add_topic('/odom', ODOMETRY)
        bag.write('/odom', T0, odometry_msg(T0, 0, 0, 0, 0, 0))
    assert bag_info(tmp_path / 'tagged')['custom_data'] == {'origin': 'test', 'seed': '3'}
    assert bag_info(good_bag[0])['custom_data'] == {}


def test_compression_makes_bags_smaller(tmp_path):
    messages = _messages()
    _write(tmp_path / 'small', messages)
    _write(tmp_path / 'big', messages, compression=False)
    small = sum(f.stat().st_size for f in (tmp_path / 'small').iterdir())
    big = sum(f.stat().st_size for f in (tmp_path / 'big').iterdir())
    assert small < big
    with read_messages(tmp_path / 'big') as a, read_messages(tmp_path / 'small') as b:
        assert all(_same(x[2], y[2]) for x, y in zip(a, b))


def test_one_open_bag_gives_what_the_functions_give(tmp_path):
    messages = _messages()
    path = tmp_path / 'bag'
    _write(path, messages)
    with open_bag(path) as bag:
        info = bag.info()
        plain = list(bag.messages())
        raw = list(bag.messages(raw=True))                 # read twice, one open
        with read_messages(bag, {'/odom': ODOMETRY}) as stream:
            odometry = list(stream)
        assert open_bag(bag) is bag
    assert info == bag_info(path)
    with read_messages(path) as stream:
        assert [(t, s) for t, s, _ in stream] == [(t, s) for t, s, _ in plain]
    assert len(plain) == len(raw) == len(messages)
    odometry_plain = [m for m in plain if m[0] == '/odom']
    assert [m[1] for m in odometry_plain] == [m[1] for m in odometry]
    assert all(_same(a[2], b[2]) for a, b in zip(odometry_plain, odometry, strict=True))


def test_many_chunks_come_back_in_order(tmp_path):
    # Grids of 40,000 cells fill a 1 MiB chunk every 26 messages: 200 of them make
    # 8 chunks; every message must come back, in order, to both readers, and the
    # summary must count them.
    rng = np.random.default_rng(5)
    grids = [rng.integers(-1, 101, 40_000).astype(np.int8) for _ in range(4)]
    with BagWriter(tmp_path / 'out') as bag:
        bag.add_topic('/local_map', OCCUPANCY_GRID)
        for i in range(200):
            bag.write('/local_map', 1_000 + i, occupancy_grid_msg(
                1_000 + i, 'odom', 0.0, 0.0, 0.05, 200, 200, grids[i % 4]))
    with read_messages(tmp_path / 'out') as messages:
        got = [(stamp, msg) for _, stamp, msg in messages]
    assert [stamp for stamp, _ in got] == [1_000 + i for i in range(200)]
    assert all(np.array_equal(np.asarray(msg.data, np.int8), grids[i % 4])
               for i, (_, msg) in enumerate(got))
    with open(next((tmp_path / 'out').glob('*.mcap')), 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary.statistics.message_count == 200
        assert len(summary.chunk_indexes) >= 7
        # In the file's own order, not sorted by time by the reader.
        stamps = [m.log_time for _, _, m, _ in reader.iter_decoded_messages(
            log_time_order=False)]
    assert stamps == [1_000 + i for i in range(200)]
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    assert [c.message_start_time for c in chunks] == sorted(
        c.message_start_time for c in chunks)


# --------------------------------------------------------------------------- writer safety


def _leftovers(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir())


@pytest.mark.parametrize('error', [RuntimeError('boom'), KeyboardInterrupt()])
def test_interrupted_writer_leaves_nothing(tmp_path, error):
    messages = _messages()
    with pytest.raises(type(error)):
        with BagWriter(tmp_path / 'out') as bag:
            bag.add_topic('/odom', ODOMETRY)
            for topic, stamp, msg in messages:
                if topic == '/odom':
                    bag.write(topic, stamp, msg)
            raise error
    assert _leftovers(tmp_path) == []


def test_existing_output_is_refused_unless_overwrite(tmp_path, good_bag):
    target = tmp_path / 'out'
    target.mkdir()
    (target / 'keep').write_text('mine')
    with pytest.raises(BagError, match=r'exists already'):
        _write(target, _messages())
    assert (target / 'keep').read_text() == 'mine'
    # An interrupted overwrite keeps the old contents too.
    with pytest.raises(RuntimeError):
        with BagWriter(target, overwrite=True) as bag:
            bag.add_topic('/odom', ODOMETRY)
            raise RuntimeError('stop')
    assert _leftovers(target) == ['keep'] and _leftovers(tmp_path) == ['out']
    _write(target, _messages(), overwrite=True)
    assert _leftovers(tmp_path) == ['out']
    assert bag_info(target)['message_count'] == len(_messages())


def test_an_output_directory_that_cannot_be_made_is_one_line_and_leaves_nothing(tmp_path):
    (tmp_path / 'a_file').write_text('mine')
    with pytest.raises(BagError) as error:
        _write(tmp_path / 'a_file' / 'sub' / 'out', _messages())
    assert str(error.value) == (f'cannot create output directory {tmp_path}/a_file/sub: '
                                'Not a directory')
    assert _leftovers(tmp_path) == ['a_file'] and (tmp_path / 'a_file').read_text() == 'mine'


#: Run ``dyngrid`` with files limited to 20 kB: the disk refuses a bigger write (EFBIG), as
#: a full disk would (ENOSPC); a root user writes a read-only directory all the same.
_SMALL_DISK = (
    'import resource, signal, sys\n'
    'signal.signal(signal.SIGXFSZ, signal.SIG_IGN)\n'
    'resource.setrlimit(resource.RLIMIT_FSIZE, (20000, 20000))\n'
    'from dyngrid_ros.tools.cli import main\n'
    'sys.exit(main(sys.argv[1:]))\n')


def test_a_disk_that_refuses_a_write_is_one_line_and_leaves_nothing(tmp_path):
    out = tmp_path / 'bags' / 'static'
    done = subprocess.run([sys.executable, '-c', _SMALL_DISK, 'simulate', '--scene', 'static',
                           '--duration', '10', '--out', str(out)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode != 0
    # (Besides the kernels' own notice, when the compiled ones are older than the source.)
    said = [line for line in done.stderr.strip().splitlines()
            if not line.startswith('dyngrid_ros: the compiled kernels')]
    assert said == [f'dyngrid simulate: error: cannot write bag {out}: File too large'], said
    assert _leftovers(tmp_path / 'bags') == []


def test_an_output_that_appears_while_writing_is_refused_and_kept(tmp_path):
    target = tmp_path / 'out'
    with pytest.raises(BagError) as error:
        with BagWriter(target) as bag:
            bag.add_topic('/odom', ODOMETRY)
            for topic, stamp, msg in _messages():
                if topic == '/odom':
                    bag.write(topic, stamp, msg)
            target.mkdir()
            (target / 'theirs').write_text('theirs')
    assert str(error.value) == f'output {target} appeared while writing (not overwriting)'
    assert _leftovers(tmp_path) == ['out'] and _leftovers(target) == ['theirs']


def test_writer_refuses_unknown_topics_and_types(tmp_path):
    with BagWriter(tmp_path / 'out') as bag:
        with pytest.raises(BagError, match=r'unknown message type foo_msgs/msg/Bar'):
            bag.add_topic('/x', 'foo_msgs/Bar')
        with pytest.raises(BagError, match=r'topic /y was not added'):
            bag.write('y', 0, range_msg(0, 's', 1.0, 0.5, 0.1, 5.0))
        bag.add_topic('/odom', ODOMETRY)
        with pytest.raises(BagError, match=r'added twice'):
            bag.add_topic('odom', ODOMETRY)
        bag.write('/odom', 1, odometry_msg(1, 0, 0, 0, 0, 0))


# --------------------------------------------------------------------------- bad bags


def _copy_with(src: Path, dst: Path, mutate) -> Path:
    dst.mkdir()
    for f in src.iterdir():
        data = f.read_bytes()
        (dst / f.name).write_bytes(mutate(data) if f.suffix == '.mcap' else data)
    return dst


def _bad_bags(tmp_path: Path, good: Path) -> dict[str, tuple[Path, str]]:
    empty_dir = tmp_path / 'empty_dir'
    empty_dir.mkdir()
    no_meta = tmp_path / 'no_meta'
    no_meta.mkdir()
    (no_meta / 'notes.txt').write_text('hello')
    text_file = tmp_path / 'notes.txt'
    text_file.write_text('not a bag')
    no_messages = tmp_path / 'no_messages'
    with BagWriter(no_messages) as bag:
        bag.add_topic('/odom', ODOMETRY)
    mcap_size = next(good.glob('*.mcap')).stat().st_size

    def corrupt(data: bytes) -> bytes:
        # Overwrite the middle of the first compressed chunk.
        start = data.index(b'zstd') + 20
        return data[:start] + bytes(range(256)) * 8 + data[start + 2048:]

    return {
        'missing': (tmp_path / 'nowhere', r'^bag not found: .*nowhere$'),
        'empty_dir': (empty_dir, r'^not a bag: .*empty_dir is an empty directory$'),
        'no_metadata': (no_meta, r'^not a bag: .*no_meta has no metadata\.yaml$'),
        'text_file': (text_file, r'^not a bag: .*notes\.txt is a file'),
        'no_messages': (no_messages, r'^bag .*no_messages is empty \(no messages\)$'),
        'truncated': (_copy_with(good, tmp_path / 'truncated', lambda d: d[:mcap_size // 2]),
                      r'^cannot read bag .*truncated: truncated or corrupt \(.+\)$'),
        'zero_length': (_copy_with(good, tmp_path / 'zero_length', lambda d: b''),
                        r'^cannot read bag .*zero_length: truncated or corrupt'),
        'corrupt': (_copy_with(good, tmp_path / 'corrupt', corrupt),
                    r'^cannot read bag .*corrupt: truncated or corrupt \(.+\)$'),
    }


@pytest.mark.parametrize('case', ['missing', 'empty_dir', 'no_metadata', 'text_file',
                                  'no_messages', 'truncated', 'zero_length', 'corrupt'])
def test_bad_bag_gives_one_line_error(tmp_path, good_bag, case):
    path, pattern = _bad_bags(tmp_path, good_bag[0])[case]
    with pytest.raises(BagError) as error:
        with read_messages(path) as messages:
            for _ in messages:
                pass
    text = str(error.value)
    assert '\n' not in text and len(text) < 400
    assert re.search(pattern, text), text


def test_missing_topic_and_wrong_type(good_bag):
    path, _ = good_bag
    with pytest.raises(BagError, match=r'^bag .* has no topic /scan \(topics: /ground_truth, '
                                       r'/odom, /sonar_0, /sonar_15\)$'):
        with read_messages(path, {'/odom': ODOMETRY, 'scan': 'sensor_msgs/msg/LaserScan'}):
            pass
    with pytest.raises(BagError, match=r'^topic /odom has type nav_msgs/msg/Odometry, expected '
                                       r'sensor_msgs/msg/Range$'):
        with read_messages(path, {'/sonar_0': RANGE, 'odom': RANGE}):
            pass
    # A wrong type among the optional topics is an error too.
    with pytest.raises(BagError, match=r'topic /ground_truth has type'):
        with read_messages(path, {'/odom': ODOMETRY}, optional={'/ground_truth': ODOMETRY}):
            pass


def test_bag_info_errors(tmp_path, good_bag):
    cases = _bad_bags(tmp_path, good_bag[0])
    for case in ('missing', 'empty_dir', 'truncated'):
        with pytest.raises(BagError, match=cases[case][1]):
            bag_info(cases[case][0])


# --------------------------------------------------------------------------- other formats


def test_reads_sqlite3_rosbag2(tmp_path):
    path = tmp_path / 'sqlite'
    writer = Writer(path, version=8, storage_plugin=StoragePlugin.SQLITE3)
    with writer:
        conn = writer.add_connection('/sonar_0', RANGE, typestore=TYPESTORE)
        for k in range(3):
            msg = range_msg(T0 + k, 'sonar_0', 1.0 + k, 0.5, 0.1, 5.0)
            writer.write(conn, T0 + k, TYPESTORE.serialize_cdr(msg, RANGE))
    with read_messages(path, {'sonar_0': RANGE}) as messages:
        got = [(t, float(m.range)) for _, t, m in messages]
    assert got == [(T0, 1.0), (T0 + 1, 2.0), (T0 + 2, 3.0)]


def test_reads_ros1_bag_into_jazzy_messages(tmp_path):
    ros1 = get_typestore(Stores.ROS1_NOETIC)
    header = ros1.types['std_msgs/msg/Header']
    stamp = ros1.types['builtin_interfaces/msg/Time']
    ros1_range = ros1.types[RANGE]
    path = tmp_path / 'old.bag'
    with Writer1(path) as writer:
        conn = writer.add_connection('/sonar_3', RANGE, typestore=ros1)
        msg = ros1_range(header=header(seq=9, stamp=stamp(sec=12, nanosec=34), frame_id='s3'),
                         radiation_type=0, field_of_view=0.26, min_range=0.1, max_range=5.0,
                         range=2.5)
        writer.write(conn, 12_000_000_034, ros1.serialize_ros1(msg, RANGE))
    with read_messages(path, {'/sonar_3': RANGE}) as messages:
        ((topic, log_time, got),) = list(messages)
    assert (topic, log_time) == ('/sonar_3', 12_000_000_034)
    assert isinstance(got, TYPESTORE.types[RANGE])
    assert (got.range, got.header.frame_id, stamp_to_ns(got.header.stamp)) == (
        2.5, 's3', 12_000_000_034)
    assert got.variance == 0.0
    with read_messages(path, raw=True) as messages:
        ((_, _, msgtype, data),) = list(messages)
    assert _same(TYPESTORE.deserialize_cdr(data, msgtype), got)


def test_names_and_builders():
    assert normalize_topic('odom') == '/odom' and normalize_topic('/a/b') == '/a/b'
    assert normalize_type('nav_msgs/Odometry') == ODOMETRY == normalize_type(ODOMETRY)
    msg = odometry_msg(T0 + 5, 1.0, 2.0, math.pi / 2, 0.5, 0.25)
    q = msg.pose.pose.orientation
    assert 2 * math.atan2(q.z, q.w) == pytest.approx(math.pi / 2)
    assert stamp_to_ns(msg.header.stamp) == T0 + 5
    assert (msg.header.frame_id, msg.child_frame_id) == ('odom', 'base_link')
    with pytest.raises(ValueError, match=r'has 5 values, expected 6 \(3 x 2\)'):
        occupancy_grid_msg(0, 'odom', 0, 0, 0.1, 3, 2, np.zeros(5))


frame_ids = st.text(st.characters(min_codepoint=32, max_codepoint=0x2FF), max_size=13)
numbers = st.floats(allow_nan=False, width=32)


@given(frame=frame_ids, child=frame_ids, little=st.booleans(),
       stamp=st.integers(0, 2**31 * 10**9 - 1), values=st.lists(numbers, min_size=8, max_size=8))
@settings(max_examples=200, deadline=None)
def test_fields_read_from_the_bytes_are_the_deserialised_ones(frame, child, little, stamp,
                                                              values):
    rng, fov, lo, hi, x, y, z, w = values
    msg = range_msg(stamp, frame, rng, fov, lo, hi, variance=0.25)
    cdr = bytes(TYPESTORE.serialize_cdr(msg, RANGE, little_endian=little))
    back = TYPESTORE.deserialize_cdr(cdr, RANGE)
    assert range_fields(cdr) == (stamp, back.range, back.field_of_view, back.min_range,
                                 back.max_range)
    assert range_fields(cdr[:-1]) is None                  # truncated: not read
    odom = odometry_msg(stamp, x, y, 0.0, 0.5, 0.1, frame=frame, child=child)
    odom.pose.pose.orientation.z, odom.pose.pose.orientation.w = z, w
    cdr = bytes(TYPESTORE.serialize_cdr(odom, ODOMETRY, little_endian=little))
    back = TYPESTORE.deserialize_cdr(cdr, ODOMETRY)
    p = back.pose.pose
    assert odometry_fields(cdr) == (stamp, p.position.x, p.position.y, p.orientation.x,
                                    p.orientation.y, p.orientation.z, p.orientation.w)
    assert odometry_fields(cdr[:-1]) is None
    assert range_fields(b'\x00\x07' + cdr[2:]) is None          # not plain CDR
    assert odometry_fields(b'\x00\x07' + cdr[2:]) is None


def test_read_messages_with_fields_gives_the_same_values(tmp_path):
    path = tmp_path / 'bag'
    _write(path, _messages())
    with read_messages(path) as whole, read_messages(path, fields=FIELDS) as fields:
        pairs = list(zip(whole, fields, strict=True))
    assert {type(b[2]) for _, b in pairs if b[0] != '/ground_truth'} == {tuple}
    for (topic, t, msg), (topic_b, t_b, values) in pairs:
        assert (topic, t) == (topic_b, t_b)
        if topic.startswith('/sonar'):
            assert values == (stamp_to_ns(msg.header.stamp), msg.range, msg.field_of_view,
                              msg.min_range, msg.max_range)
        elif topic == '/odom':
            p = msg.pose.pose
            q = p.orientation
            assert values == (stamp_to_ns(msg.header.stamp), p.position.x, p.position.y,
                              q.x, q.y, q.z, q.w)
        else:
            assert values.__msgtype__ == msg.__msgtype__


@given(frame=frame_ids, width=st.integers(0, 9), height=st.integers(0, 7),
       stamp=st.integers(0, 2**31 * 10**9 - 1), load=st.integers(0, 2**31 * 10**9 - 1),
       origin=st.tuples(numbers, numbers), resolution=st.floats(0.0625, 10.0, width=32))
@settings(max_examples=100, deadline=None)
def test_grid_message_round_trip(frame, width, height, stamp, load, origin, resolution):
    data = np.arange(width * height, dtype=np.int64) % 102 - 1
    msg = occupancy_grid_msg(stamp, frame, origin[0], origin[1], resolution, width, height, data,
                             map_load_ns=load)
    back = TYPESTORE.deserialize_cdr(TYPESTORE.serialize_cdr(msg, OCCUPANCY_GRID),
                                     OCCUPANCY_GRID)
    assert (stamp_to_ns(back.header.stamp), stamp_to_ns(back.info.map_load_time)) == (stamp,
                                                                                      load)
    assert (back.header.frame_id, back.info.width, back.info.height) == (frame, width, height)
    assert (back.info.origin.position.x, back.info.origin.position.y) == origin
    assert np.array_equal(back.data, data.astype(np.int8))
    with pytest.raises(ValueError, match='values, expected'):
        occupancy_grid_msg(stamp, frame, 0.0, 0.0, 0.05, width + 1, height + 1, data)


def test_a_bag_changed_after_bag_info_is_read_afresh(tmp_path):
    path = tmp_path / 'bag'
    messages = _messages()
    _write(path, messages)
    assert bag_info(path)['message_count'] == len(messages)
    with read_messages(path) as read:                 # the reader bag_info opened
        assert len(list(read)) == len(messages)
    bag_info(path)
    shutil.rmtree(path)
    _write(path, messages[:7])
    with read_messages(path) as read:
        assert len(list(read)) == 7
    bag_info(path)
    mcap = next(path.glob('*.mcap'))
    mcap.write_bytes(mcap.read_bytes()[:len(mcap.read_bytes()) // 2])
    with pytest.raises(BagError, match='truncated or corrupt'):
        with read_messages(path) as read:
            list(read)


@pytest.mark.parametrize('order', ['sorted', 'shuffled', 'reversed'])
def test_messages_come_in_log_time_order(tmp_path, order):
    # Grids of 200 kB: several chunks; out of order within and across chunks too.
    rng = np.random.default_rng(4)
    messages = []
    for k in range(40):
        t = T0 + k * 10_000_000
        messages.append(('/odom', t, odometry_msg(t, 0.1 * k, 0.0, 0.0, 0.0, 0.0)))
        if k % 3 == 0:
            messages.append(('/ground_truth', t + 1, occupancy_grid_msg(
                t, 'odom', 0.0, 0.0, 0.05, 500, 400, rng.integers(-1, 101, 200_000))))
        messages.append(('/sonar_0', t, range_msg(t, 'sonar_0', 1.0 + k, 0.5, 0.1, 5.0)))
    if order == 'sorted':
        messages.sort(key=lambda m: m[1])
    elif order == 'shuffled':
        messages = [messages[i] for i in rng.permutation(len(messages))]
    elif order == 'reversed':
        messages = messages[::-1]
    _write(tmp_path / 'bag', messages)
    with read_messages(tmp_path / 'bag', fields=FIELDS) as read:
        assert [t for _, t, _ in read] == sorted(t for _, t, _ in messages)
