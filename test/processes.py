"""Child processes of the end-to-end tests: console scripts, stopping, a bag played live."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Any, Sequence

BIN = Path(sys.executable).parent


def command(name: str) -> list[str]:
    """Run the console script ``name`` of this environment (or a ``python -c`` stand-in)."""
    script = BIN / name
    if script.exists():
        return [str(script)]
    module, function = {
        'mapper': ('dyngrid_ros.nodes.mapper', 'main'),
        'avoider': ('dyngrid_ros.nodes.avoider', 'main'),
        'mapper_managed': ('dyngrid_ros.nodes.mapper', 'main_managed'),
        'avoider_managed': ('dyngrid_ros.nodes.avoider', 'main_managed'),
        'dyngrid': ('dyngrid_ros.tools.cli', 'main')}[name]
    return [sys.executable, '-c',
            f'import sys; from {module} import {function}; sys.exit({function}())']


def stop(proc: subprocess.Popen) -> None:
    """Stop a child and its process group: SIGINT, then SIGKILL."""
    if proc.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=5)


def play_into_node(bag: str | Path, env: dict[str, str], log: Path, *,
                   node_args: Sequence[str] = (), play_args: Sequence[str] = (),
                   depth: int = 200) -> tuple[list[Any], str]:
    """
    Run the mapper node on sim time, ``dyngrid play --clock`` a bag into it, record its maps.

    :param node_args: ``--ros-args`` of the node after ``use_sim_time:=true``.
    :param play_args: Options of ``dyngrid play`` after ``--clock``.
    :param depth: Queue depth of the recording subscription.
    :returns: The ``local_map`` messages received after the node came up (not the
        transient-local one of its start), and what the player printed.
    """
    from nav_msgs.msg import OccupancyGrid
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from ros_graph import RosGraph

    grids: list[OccupancyGrid] = []
    graph = RosGraph('test_play_listener')
    with open(log, 'w') as out:
        node_proc = subprocess.Popen(
            command('mapper') + ['--ros-args', '-p', 'use_sim_time:=true', *node_args],
            env=env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    player = None
    try:
        node, executor = graph.node, graph.executor
        qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node.create_subscription(OccupancyGrid, '/local_map', grids.append, qos)
        deadline = time.monotonic() + 30
        while node.count_publishers('/local_map') == 0:
            assert node_proc.poll() is None, log.read_text()
            assert time.monotonic() < deadline, 'the node did not come up: ' + log.read_text()
            executor.spin_once(timeout_sec=0.1)
        before = len(grids)  # at most the transient-local grid of the start
        player = subprocess.Popen(
            command('dyngrid') + ['play', str(bag), '--clock', *play_args],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            start_new_session=True)
        while player.poll() is None:
            executor.spin_once(timeout_sec=0.05)
        end = time.monotonic() + 1.5
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        printed = player.stdout.read()
        assert player.returncode == 0, printed
    finally:
        if player is not None:
            stop(player)
        stop(node_proc)
        graph.close()
    return grids[before:], printed
