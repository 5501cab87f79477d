"""
``dyngrid bench --live``: the ``mapper`` node under load, over DDS on this machine.

The benchmark starts the node as a child process (``python -m
dyngrid_ros.nodes.mapper``) on a DDS domain of its own, and plays to it what a Pioneer
3-DX driving in a circle would send, at ``--speed`` times its rate (default 10:
all 16 sonars, two transducers every 4 ms, 500 readings per second in all, with
odometry at 50 Hz). It measures:

- readings dropped by the node (from the node's ``/diagnostics``, by reason)
  and readings lost on the way (published but never counted by the node);
- latency from a reading's publication to the first published ``local_map``
  that includes it, p50 / p99 / max. Every reading gets a unique stamp; the
  node stamps each grid with the newest reading it applied
  (``header.stamp``), so a reading is taken as included in the first grid
  whose stamp is at least its own. Readings arrive in stamp order on each
  topic, but the two readings of a pair (published microseconds apart on two
  topics) may be applied in either order; the node counts those applied after
  a newer one (``readings_applied_after_a_newer_one``), and only if a grid
  went out between the two is that reading's latency understated;
- the node's CPU use (share of one core, from ``/proc/<pid>/stat``) and
  resident memory (``VmRSS`` at the end and its peak ``VmHWM``, from
  ``/proc/<pid>/status``);
- the node's own timings from ``/diagnostics``: update time per reading and
  publish time.

Targets: no reading dropped, latency p99 at most one publish period
plus 10 ms, resident memory at most 150 MB.
"""

from __future__ import annotations

import argparse
from collections import Counter
import json
import math
import os
from pathlib import Path
import random
import signal
import subprocess
import sys
import threading
import time
from typing import Any, NamedTuple, Sequence

from dyngrid_ros.core.params import ParamError
from dyngrid_ros.core.rules import rule_class
from dyngrid_ros.nodes.domain import domain_id
import numpy as np

__all__ = ['build_parser', 'main', 'measure', 'run', 'TARGET_RSS_MB']

#: Resident memory the node may use (MB).
TARGET_RSS_MB = 150.0
#: Latency p99 may exceed one publish period by this much (s).
LATENCY_SLACK = 0.010
#: A Pioneer fires two transducers (one per array of 8) every 40 ms.
PIONEER_PERIOD = 0.040
ODOM_RATE = 50.0
MIN_RANGE, MAX_RANGE, FOV = 0.1, 5.0, math.radians(30.0)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='dyngrid bench --live',
        description='Load the mapper node over DDS and report drops, latency, CPU and memory.',
        epilog=__doc__.split('\n\n', 1)[1] if __doc__ else None,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--duration', type=float, default=60.0, metavar='S',
                        help='seconds of load after the warm-up (default 60)')
    parser.add_argument('--warmup', type=float, default=2.0, metavar='S',
                        help='seconds of load before measuring (default 2)')
    parser.add_argument('--speed', type=float, default=10.0,
                        help="times a Pioneer's sonar rate (default 10: 500 readings/s)")
    parser.add_argument('--rule', default='differential', help='rule of the node')
    parser.add_argument('--publish-rate', type=float, default=10.0, metavar='HZ',
                        help='publish_rate of the node (default 10)')
    parser.add_argument('--domain-id', default=None, metavar='ID',
                        help='ROS_DOMAIN_ID to run on (default: a random one in 150-229)')
    parser.add_argument('--seed', type=int, default=1, help='seed of the ranges')
    parser.add_argument('-p', '--param', action='append', default=[], metavar='NAME:=VALUE',
                        help='another node parameter (repeatable)')
    parser.add_argument('--json', action='store_true', help='print the figures as JSON')
    return parser


def run(args: argparse.Namespace) -> int:
    """
    Run from ``dyngrid bench --live ARGS...``: ``args.live`` holds ``ARGS``.

    ``--json`` given to ``dyngrid bench`` itself counts as well.
    """
    options = build_parser().parse_args(list(getattr(args, 'live', None) or []))
    if getattr(args, 'json', False):
        options.json = True
    return _run(options)


def main(argv: Sequence[str] | None = None) -> int:
    return _run(build_parser().parse_args(argv))


def _run(options: argparse.Namespace) -> int:
    for name in ('duration', 'speed', 'publish_rate'):
        value = getattr(options, name)
        if not (math.isfinite(value) and value > 0):
            print(f'dyngrid bench --live: error: --{name.replace("_", "-")}={value} is not '
                  'allowed: expected a positive number', file=sys.stderr)
            return 2
    try:
        rule_class(options.rule)
        if options.domain_id is not None:
            options.domain_id = domain_id(options.domain_id, '--domain-id')
    except ParamError as error:
        print(f'dyngrid bench --live: error: {error}', file=sys.stderr)
        return 2
    if options.warmup < 0:
        print(f'dyngrid bench --live: error: --warmup={options.warmup} is not allowed: '
              'expected >= 0', file=sys.stderr)
        return 2
    try:
        figures = measure(options)
    except BenchError as error:
        print(f'dyngrid bench --live: error: {error}', file=sys.stderr)
        return 1
    if options.json:
        print(json.dumps(figures, indent=2))
    else:
        _print(figures)
    return 0


class BenchError(RuntimeError):
    """The benchmark could not run (the node did not start, ...)."""


# -- /proc -----------------------------------------------------------------------

def _cpu_seconds(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def _memory_mb(pid: int) -> tuple[float, float]:
    rss = peak = math.nan
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            rss = int(line.split()[1]) / 1024.0
        elif line.startswith('VmHWM:'):
            peak = int(line.split()[1]) / 1024.0
    return rss, peak


# -- the run ----------------------------------------------------------------------

def measure(options: argparse.Namespace) -> dict[str, Any]:
    """Start the node, load it, and return the figures."""
    domain = options.domain_id
    if domain is None:
        domain = random.SystemRandom().randint(150, 229)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONUNBUFFERED='1')
    env.pop('ROS_LOCALHOST_ONLY', None)
    os.environ.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')

    cmd = [sys.executable, '-m', 'dyngrid_ros.nodes.mapper', '--ros-args',
           '-p', f'rule:={options.rule}', '-p', f'publish_rate:={float(options.publish_rate)}']
    for p in options.param:
        cmd += ['-p', p]
    node = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)
    output: list[str] = []
    reader = threading.Thread(target=lambda: output.extend(node.stdout), daemon=True)
    reader.start()
    try:
        return _load(options, node, output)
    finally:
        if node.poll() is None:
            os.killpg(node.pid, signal.SIGINT)
            try:
                node.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(node.pid, signal.SIGKILL)
                node.wait(timeout=10)


class _Load(NamedTuple):
    """What :func:`_load` measured while it loaded the node."""

    stamps: np.ndarray          # each reading's stamp (ns)
    sent: np.ndarray            # when it was published (perf_counter ns)
    warm_index: int             # the first reading after the warm-up
    cpu: float                  # the node's CPU seconds after the warm-up
    wall: float                 # seconds after the warm-up
    rss: float                  # the node's VmRSS at the end (MB)
    peak: float                 # and its VmHWM (MB)


class _Client:
    """The benchmark's side of the graph: the sonar and odometry it sends, what it hears."""

    def __init__(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from dyngrid_ros.nodes.mapper import MAP_QOS
        from nav_msgs.msg import OccupancyGrid, Odometry
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import qos_profile_sensor_data
        from sensor_msgs.msg import Range

        self._rclpy = rclpy
        self.context = rclpy.Context()
        # Not sys.argv: rcl would take the node's -p NAME:=VALUE for remappings of this one.
        rclpy.init(args=[], context=self.context)
        self.node = rclpy.create_node('dyngrid_live_bench', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.grids: list[tuple[int, int]] = []          # (header stamp ns, received ns)
        self.statuses: list[tuple[float, dict[str, str]]] = []
        self.node.create_subscription(OccupancyGrid, 'local_map', self._on_grid, MAP_QOS)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)
        self.sonars = [self.node.create_publisher(Range, f'sonar_{i}', qos_profile_sensor_data)
                       for i in range(16)]
        self.odom_pub = self.node.create_publisher(Odometry, 'odom', qos_profile_sensor_data)
        self.odom = Odometry()
        self.odom.header.frame_id = 'odom'
        self.odom.child_frame_id = 'base_link'
        self.reading = Range()
        self.reading.radiation_type = Range.ULTRASOUND
        self.reading.field_of_view, self.reading.min_range, self.reading.max_range = (
            FOV, MIN_RANGE, MAX_RANGE)
        self._last_stamp = 0
        self._stop = threading.Event()
        self._spinner = threading.Thread(target=self._spin, daemon=True)
        self._spinner.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def _on_grid(self, msg: Any) -> None:
        self.grids.append((msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
                           time.perf_counter_ns()))

    def _on_diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            if status.name.endswith('dyngrid_mapper: mapper'):
                self.statuses.append((time.monotonic(),
                                      {kv.key: kv.value for kv in status.values}))

    def wait_for(self, node: subprocess.Popen, output: list[str]) -> None:
        """Wait for the node: its first grid, and every publisher matched."""
        end = time.monotonic() + 30.0
        while not self.grids or any(p.get_subscription_count() == 0
                                    for p in self.sonars + [self.odom_pub]):
            if node.poll() is not None:
                raise BenchError('the node exited: ' + ''.join(output).strip()[-500:])
            if time.monotonic() > end:
                raise BenchError('the node did not come up within 30 s')
            time.sleep(0.05)

    def send_odometry(self, t: float) -> None:
        """Publish the pose at ``t`` s on a circle of radius 1.5 m at 0.3 m/s, stamped now."""
        w = 0.2
        header = self.odom.header
        header.stamp.sec, header.stamp.nanosec = divmod(time.time_ns(), 1_000_000_000)
        p = self.odom.pose.pose
        p.position.x = 1.5 * math.sin(w * t)
        p.position.y = 1.5 * (1.0 - math.cos(w * t))
        yaw = w * t
        p.orientation.z, p.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        self.odom_pub.publish(self.odom)

    def send_reading(self, sensor: int, range_: float) -> int:
        """Publish a reading of ``sensor`` with a stamp of its own (ns), and give the stamp."""
        stamp = max(time.time_ns(), self._last_stamp + 1)
        self._last_stamp = stamp
        reading = self.reading
        reading.header.stamp.sec, reading.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        reading.header.frame_id = f'sonar_{sensor}'
        reading.range = range_
        self.sonars[sensor].publish(reading)
        return stamp

    def odometry_for(self, seconds: float, t0: float) -> None:
        """Send only odometry for ``seconds``, on the time line that started at ``t0``."""
        start = time.monotonic()
        while time.monotonic() - start < seconds:
            self.send_odometry(time.perf_counter() - t0)
            time.sleep(1.0 / ODOM_RATE)

    def close(self) -> None:
        self._stop.set()
        self._spinner.join(timeout=5)
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)


def _load(options: argparse.Namespace, node: subprocess.Popen,
          output: list[str]) -> dict[str, Any]:
    client = _Client()
    try:
        client.wait_for(node, output)
        # Odometry alone first, so that the first readings have a pose.
        client.odometry_for(0.5, time.perf_counter())
        t0 = time.perf_counter()
        load = _readings(options, client, node, output, t0)
        # Let the last grid and a diagnostics period after the load come in.
        client.odometry_for(2.5, t0)
    finally:
        client.close()
    if not client.statuses:
        raise BenchError('no /diagnostics from the node')
    return _figures(options, load, client.grids, client.statuses)


def _readings(options: argparse.Namespace, client: _Client, node: subprocess.Popen,
              output: list[str], t0: float) -> _Load:
    """
    Send two readings every slot, and odometry at its rate, for the warm-up and the duration.

    From ``t0`` (``time.perf_counter``), where the robot's circle starts.
    """
    ranges = _ranges(options.seed)
    slot = PIONEER_PERIOD / options.speed      # two readings per slot
    n_slots = int(round((options.warmup + options.duration) / slot))
    stamps = np.zeros(2 * n_slots, np.int64)
    sent = np.zeros(2 * n_slots, np.int64)
    start_cpu = None
    start_wall = 0.0
    warm_index = 0
    next_odom = 0.0
    k = 0
    for i in range(n_slots):
        due = t0 + i * slot
        while True:
            now = time.perf_counter()
            if now - t0 >= next_odom:
                client.send_odometry(now - t0)
                next_odom += 1.0 / ODOM_RATE
            if now >= due:
                break
            time.sleep(min(due - now, 0.001))
        if start_cpu is None and now - t0 >= options.warmup:
            start_cpu, start_wall, warm_index = _cpu_seconds(node.pid), now, k
        if node.poll() is not None:
            raise BenchError('the node exited under load: ' + ''.join(output).strip()[-500:])
        for sensor in (i % 8, i % 8 + 8):
            stamps[k] = client.send_reading(sensor, ranges[k % len(ranges)])
            sent[k] = time.perf_counter_ns()
            k += 1
    end_wall = time.perf_counter()
    end_cpu = _cpu_seconds(node.pid)
    rss, peak = _memory_mb(node.pid)
    if start_cpu is None:
        start_cpu, start_wall = end_cpu, end_wall
    return _Load(stamps[:k], sent[:k], warm_index, end_cpu - start_cpu, end_wall - start_wall,
                 rss, peak)


def _ranges(seed: int) -> list[float]:
    """Draw an indoor mix of ranges: walls at 0.3-5 m, more of them near, 15 % without echo."""
    rng = np.random.default_rng(seed)
    r = 0.3 + rng.triangular(0.0, 0.0, 4.69, 4096)
    r[rng.random(4096) < 0.15] = MAX_RANGE
    return [float(v) for v in r]


def _latency_ms(stamps: np.ndarray, sent: np.ndarray, grids: list[tuple[int, int]]
                ) -> np.ndarray:
    """
    Give each reading's latency: to the first grid whose stamp is at least its own.

    -1 for a reading that no grid included.
    """
    order = np.argsort(stamps, kind='stable')
    first_recv = np.full(len(stamps), -1, np.int64)
    best = -1
    # Grids in arrival order; a reading is included from the first grid with
    # stamp >= its own, so walk the readings with a pointer.
    sorted_stamps = stamps[order]
    pointer = 0
    for stamp, received in grids:
        if stamp <= best:
            continue
        best = stamp
        upto = int(np.searchsorted(sorted_stamps, stamp, side='right'))
        if upto > pointer:
            first_recv[order[pointer:upto]] = received
            pointer = upto
    return np.where(first_recv >= 0, (first_recv - sent) * 1e-6, -1.0)


def _figures(options: argparse.Namespace, load: _Load, grids: list[tuple[int, int]],
             statuses: list[tuple[float, dict[str, str]]]) -> dict[str, Any]:
    stamps, wall = load.stamps, load.wall
    latency_all = _latency_ms(stamps, load.sent, grids)
    measured = np.arange(len(stamps)) >= load.warm_index
    latency_ms = latency_all[measured & (latency_all >= 0)]

    final = statuses[-1][1]
    dropped = {k.removeprefix('dropped.'): int(v) for k, v in final.items()
               if k.startswith('dropped.')}
    applied = int(final.get('readings applied', 0))
    counted = applied + sum(dropped.values())
    during = [s for t, s in statuses[:-1]]

    def column(key: str) -> list[float]:
        out = []
        for s in during:
            try:
                out.append(float(s[key]))
            except (KeyError, ValueError):
                pass
        return out

    update_mean = column('update time per reading mean (ms)')
    update_max = column('update time per reading max (ms)')
    publish_mean = column('publish time mean (ms)')
    publish_max = column('publish time max (ms)')
    period_ms = 1000.0 / options.publish_rate
    p50, p99, worst = (np.percentile(latency_ms, [50, 99, 100]) if len(latency_ms)
                       else (math.nan,) * 3)
    figures: dict[str, Any] = {
        'rule': options.rule,
        'duration_s': round(wall, 3),
        'readings_per_s_target': round(2 * options.speed / PIONEER_PERIOD, 1),
        'readings_published': int(len(stamps)),
        'readings_per_s_sent': round(float((measured.sum()) / wall), 1) if wall > 0 else None,
        'readings_counted_by_node': counted,
        'readings_applied': applied,
        'readings_dropped_by_node': sum(dropped.values()),
        'dropped_by_reason': dict(Counter(dropped)),
        'readings_lost_in_transport': int(len(stamps) - counted),
        'readings_never_in_a_grid': int((measured & (latency_all < 0)).sum()),
        'readings_applied_after_a_newer_one': int(
            final.get('readings applied after a newer one', 0)),
        'grids_received': len(grids),
        'publish_period_ms': round(period_ms, 3),
        'latency_ms_p50': _round(p50),
        'latency_ms_p99': _round(p99),
        'latency_ms_max': _round(worst),
        'latency_ms_target_p99': round(period_ms + 1000.0 * LATENCY_SLACK, 3),
        'node_cpu_percent': _round(100.0 * load.cpu / wall if wall > 0 else math.nan),
        'node_rss_mb': _round(load.rss),
        'node_rss_peak_mb': _round(load.peak),
        'node_update_ms_mean': _round(float(np.mean(update_mean)) if update_mean else math.nan),
        'node_update_ms_max': _round(max(update_max) if update_max else math.nan),
        'node_publish_ms_mean': _round(float(np.mean(publish_mean))
                                       if publish_mean else math.nan),
        'node_publish_ms_max': _round(max(publish_max) if publish_max else math.nan),
    }
    figures['targets'] = {
        'no_drop': figures['readings_dropped_by_node'] == 0
        and figures['readings_lost_in_transport'] == 0,
        'latency_p99': bool(p99 <= figures['latency_ms_target_p99']),
        'rss': bool(load.peak <= TARGET_RSS_MB),
    }
    return figures


def _round(value: float) -> float | None:
    return None if not math.isfinite(value) else round(float(value), 3)


def _print(f: dict[str, Any]) -> None:
    def ok(flag: bool) -> str:
        return 'met' if flag else 'MISSED'

    t = f['targets']
    reasons = ', '.join(f'{k} {n}' for k, n in sorted(f['dropped_by_reason'].items())) or 'none'
    lines = [
        f"live mapper benchmark: rule {f['rule']}, {f['duration_s']:.1f} s measured at "
        f"{f['readings_per_s_sent']} readings/s (target {f['readings_per_s_target']})",
        f"  readings published       {f['readings_published']}",
        f"  counted by the node      {f['readings_counted_by_node']} "
        f"(applied {f['readings_applied']})",
        f"  dropped by the node      {f['readings_dropped_by_node']} ({reasons})",
        f"  lost in transport        {f['readings_lost_in_transport']}",
        f"  never in a grid          {f['readings_never_in_a_grid']}",
        f"  applied out of order     {f['readings_applied_after_a_newer_one']} "
        '(their latency is read from a grid stamped with a newer reading)',
        f"  grids received           {f['grids_received']} "
        f"(period {f['publish_period_ms']:g} ms)",
        f"  latency p50 / p99 / max  {f['latency_ms_p50']} / {f['latency_ms_p99']} / "
        f"{f['latency_ms_max']} ms (target p99 <= {f['latency_ms_target_p99']:g} ms: "
        f"{ok(t['latency_p99'])})",
        f"  node CPU                 {f['node_cpu_percent']} % of one core",
        f"  node memory              {f['node_rss_mb']} MB resident, peak "
        f"{f['node_rss_peak_mb']} MB (target <= {TARGET_RSS_MB:g} MB: {ok(t['rss'])})",
        f"  node update per reading  {f['node_update_ms_mean']} ms mean, "
        f"{f['node_update_ms_max']} ms max",
        f"  node publish             {f['node_publish_ms_mean']} ms mean, "
        f"{f['node_publish_ms_max']} ms max",
        f"  no drop                  {ok(t['no_drop'])}",
    ]
    print('\n'.join(lines))


if __name__ == '__main__':
    sys.exit(main())
