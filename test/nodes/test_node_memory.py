"""
The node's memory is bounded by its grid, not by its input.

A real ``mapper`` node over DDS is flooded for :data:`FLOOD_S` seconds with
valid readings whose ``field_of_view`` varies (0.2-0.8 rad, as a ring of mixed
transducers or a driver with float noise gives them) mixed with random
malformed ones (NaN, infinite or negative ranges and fields of view, swapped or
huge limits, stamps far off), as fast as this process can send them. Its
resident memory must stay at most 150 MB all along, and it must keep
publishing and count what it dropped.

The node runs the kernels compiled ahead of time (``DYNGRID_KERNELS=aot``:
the test fails if the package was built without them), so numba is never
imported: neither numba's modules nor its LLVM (``libllvmlite.so``, about 90
MB resident from the moment numba is imported) are mapped into the process.
Its resident memory (``VmRSS``: its heap and arrays, and the pages of the
shared libraries it maps) must stay at most 150 MB all along, and must not
grow over the flood by more than :data:`MAX_GROWTH_MB`. ``RssAnon`` (what
it allocates) and ``RssFile`` (the libraries' pages) are printed.
"""

from __future__ import annotations

from contextlib import closing
import math
from pathlib import Path
import time

from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.qos import qos_profile_sensor_data
from ros_graph import Listener, mapper_node, wait_node_up
from sensor_msgs.msg import Range

pytestmark = [pytest.mark.ros, pytest.mark.slow]

#: Seconds of flooding (the issue saw the old node pass 360 MB within 10 s).
FLOOD_S = 15.0
#: The issue's limit on the node's resident memory (MB).
MAX_RSS_MB = 150.0
#: How much more (MB) the node may hold after the flood than before it.
MAX_GROWTH_MB = 20.0


def resident_mb(pid: int) -> dict[str, float]:
    """Give ``VmRSS``, ``RssAnon`` and ``RssFile`` of process ``pid`` in MB."""
    values = {}
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        key, _, value = line.partition(':')
        if key in ('VmRSS', 'RssAnon', 'RssFile'):
            values[key] = int(value.split()[0]) / 1024.0
    return values


def _peak(peak: dict[str, float], now: dict[str, float]) -> dict[str, float]:
    return {k: max(v, now[k]) for k, v in peak.items()}


def reading(rng: np.random.Generator, now_ns: int) -> tuple[Range, bool]:
    """
    Give a random reading, valid (2 in 3) or malformed, and whether it is valid.

    A malformed one is one the mapper must drop (NaN, below min_range, a field
    of view or limits it refuses, a stamp 1,000 s off); +-inf ranges are valid.
    """
    msg = Range()
    msg.radiation_type = Range.ULTRASOUND
    msg.field_of_view = float(rng.uniform(0.2, 0.8))
    msg.min_range, msg.max_range = 0.1, 5.0
    msg.range = float(rng.choice([rng.uniform(0.1, 5.5), -math.inf, math.inf, 1e30],
                                 p=[0.94, 0.02, 0.02, 0.02]))  # over 5 m: no echo
    stamp = now_ns
    valid = rng.random() < 2 / 3
    if not valid:
        what = int(rng.integers(4))
        if what == 0:
            msg.range = float(rng.choice([math.nan, -1.0, rng.uniform(-1e6, 0.05)]))
        elif what == 1:
            msg.field_of_view = float(rng.choice([0.0, -0.5, math.nan, math.inf, 7.0,
                                                  rng.uniform(-10.0, 0.0)]))
        elif what == 2:
            msg.min_range, msg.max_range = (float(v) for v in rng.choice(
                [(math.nan, 5.0), (5.0, 0.1), (0.1, math.inf), (-3.0, 1e30),
                 (rng.uniform(1.0, 100.0), rng.uniform(0.0, 1.0))]))
            msg.range = float(rng.uniform(0.0, 1e4))
        else:
            stamp = int(rng.choice([0, now_ns - 10**12, now_ns + 10**12]))
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 10**9)
    return msg, valid


def numba_mapped(pid: int) -> list[str]:
    """Give the files of numba and llvmlite that process ``pid`` maps (none: never imported)."""
    paths = {line.split()[-1] for line in Path(f'/proc/{pid}/maps').read_text().splitlines()
             if len(line.split()) >= 6}
    return sorted(p for p in paths if '/numba/' in p or 'llvmlite' in p)


@pytest.mark.stock
def test_a_flood_of_readings_leaves_the_node_within_150_mb(ros_env, tmp_path):
    log = tmp_path / 'node.log'
    env = dict(ros_env, DYNGRID_KERNELS='aot')
    with closing(Listener()) as listener, mapper_node(env, log) as node:
        wait_node_up(listener, node, log)
        assert numba_mapped(node.pid) == []
        sonars = [listener.node.create_publisher(Range, f'sonar_{i}',
                                                 qos_profile_sensor_data)
                  for i in range(16)]
        odom = listener.node.create_publisher(Odometry, 'odom', qos_profile_sensor_data)
        assert listener.spin_until(
            lambda: all(p.get_subscription_count() for p in sonars + [odom]), 15.0)
        rng = np.random.default_rng(12)
        start_mb = peak_mb = resident_mb(node.pid)
        start = time.monotonic()
        next_odom = next_rss = start
        grids_before = len(listener.grids)
        valid_sent = bad_sent = 0
        while (now := time.monotonic()) < start + FLOOD_S:
            if now >= next_odom:            # a robot driving a circle, 20 Hz
                t = now - start
                msg = Odometry()
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(time.time_ns(),
                                                                        10**9)
                msg.header.frame_id, msg.child_frame_id = 'odom', 'base_link'
                msg.pose.pose.position.x = 2.0 * math.sin(0.2 * t)
                msg.pose.pose.position.y = 2.0 * (1.0 - math.cos(0.2 * t))
                msg.pose.pose.orientation.z = math.sin(0.1 * t)
                msg.pose.pose.orientation.w = math.cos(0.1 * t)
                odom.publish(msg)
                next_odom = now + 0.05
            if now >= next_rss:
                peak_mb = _peak(peak_mb, resident_mb(node.pid))
                next_rss = now + 0.25
            for i in range(32):
                msg, valid = reading(rng, time.time_ns())
                sonars[i % 16].publish(msg)
                valid_sent += valid
                bad_sent += not valid
            listener.executor.spin_once(timeout_sec=0.0)
        grids_during = len(listener.grids) - grids_before
        peak_mb = _peak(peak_mb, resident_mb(node.pid))
        status = listener.mapper_status()
        listener.wait_grids(2)              # still publishing after the flood
        assert node.poll() is None, 'the node stopped'
        assert numba_mapped(node.pid) == []
    text = log.read_text()
    assert 'Traceback' not in text
    assert 'compiled ahead of time' in text
    memory = ', '.join(f'{k} {start_mb[k]:.0f} / {peak_mb[k]:.0f}' for k in start_mb)
    print(f'node memory (MB) at the start / at most: {memory}; {valid_sent} valid and '
          f'{bad_sent} malformed readings sent in {FLOOD_S:g} s')
    assert peak_mb['VmRSS'] <= MAX_RSS_MB, f'resident memory reached {peak_mb} MB'
    growth = peak_mb['VmRSS'] - start_mb['VmRSS']
    assert growth <= MAX_GROWTH_MB, f'resident memory grew by {growth:.0f} MB'
    # It kept publishing and mapping through the flood (how fast is the live
    # benchmark's figure), and counted what it dropped by its reason.
    assert grids_during >= 1, 'no grid during the flood'
    applied = int(status['readings applied'])
    dropped = {k: int(v) for k, v in status.items() if k.startswith('dropped.')}
    assert 0 < applied <= valid_sent, status
    # Valid readings may be dropped too (too_new while odometry lags on a loaded
    # machine); these reasons only malformed ones have.
    malformed = sum(dropped.get(f'dropped.{r}', 0) for r in ('nan', 'bad_fov', 'bad_limits'))
    assert 0 < malformed <= bad_sent, status
    for reason in ('nan', 'bad_fov', 'bad_limits'):
        assert dropped.get(f'dropped.{reason}', 0) > 0, status


def test_a_node_on_numba_jit_runs_and_maps_numba(ros_env, tmp_path):
    # The fallback, and what the check above sees when numba is imported.
    import dyngrid_ros.core.rules  # noqa: F401 (numba's kernels compiled into its cache first,
    import dyngrid_ros.core.sonar  # noqa: F401  so that the node only loads them)

    log = tmp_path / 'node.log'
    env = dict(ros_env, DYNGRID_KERNELS='jit')
    with closing(Listener()) as listener, mapper_node(env, log) as node:
        wait_node_up(listener, node, log)
        mapped = numba_mapped(node.pid)
    assert any('libllvmlite' in path for path in mapped), mapped
    assert 'rule kernels numba JIT' in log.read_text()
