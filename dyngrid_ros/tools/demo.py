"""
``dyngrid demo``: the main job (``make demo``), live and offline on one scene.

1. Simulate the ``corridor`` scene (cached in ``DIR``: regenerated only when
   missing or unreadable).
2. Start the mapper node with ``rule:=majority`` and ``use_sim_time:=true``,
   feed it with ``dyngrid play --clock`` and record its ``/local_map`` into
   ``DIR/demo_live`` (a bag), exactly as on a robot.
3. Draw the last live map beside the ground truth: ``DIR/demo_map.png``, and
   say how well it agrees with the offline replay of the same bag.
4. Compare every rule and the nav2 baseline offline on the scene (scene
   metrics and the echo test): the table on stdout, ``DIR/compare.json`` and
   ``DIR/compare.png``; then once more with the paper's cone
   (:meth:`~dyngrid_ros.core.sonar.SonarParams.paper`: a one-cell arc, +-1 in the
   whole cone, no echo clearing to the maximum range), what the defaults
   were before the echo test: ``DIR/compare_paper.json`` and
   ``DIR/demo_map_paper.png``.
5. The single-cell dynamics of the paper's figures, ``DIR/dynamics``.
6. The closed loop (``dyngrid drive``): the default rule's map driving the
   avoider through the ``door`` scene as a GIF (``DIR/drive_door.gif``: the
   map, the ground truth and the robot), then every rule and the
   ground-truth reference on every scene, ``--drive-seeds`` seeds each (the
   tables on stdout, ``DIR/drive.json``); ``--drive-duration`` cuts every run
   short.

Every child process runs on a private ``ROS_DOMAIN_ID`` (unless one is set)
and on localhost only.
"""

from __future__ import annotations

import argparse
from dataclasses import asdict
import os
from pathlib import Path
import random
import signal
import subprocess
import sys
import time
from typing import Any

from dyngrid_ros.core.rules import CELL_RULES
from dyngrid_ros.data_io.bagio import bag_info, BagError, BagWriter, OCCUPANCY_GRID, TYPESTORE
from dyngrid_ros.nodes.domain import check_domain_id
from dyngrid_ros.tools import argtypes

__all__ = ['register', 'run']

RULE = 'majority'
#: The simulator's physics the cached scene was made with (2: the corridor
#: calibrated to a real Pioneer log): a bag of older physics is not reused.
SCENE_PHYSICS = 2
#: The closed-loop run drawn as a GIF: the door that opens after the robot arrived.
DRIVE_GIF_SCENE = 'door'
DRIVE_GIF = 'drive_door.gif'


def _count_words(n: int) -> str:
    words = ('no', 'one', 'two', 'three', 'four', 'five', 'six', 'seven', 'eight', 'nine', 'ten')
    return words[n] if n < len(words) else str(n)


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        'demo', help='the main job: the live node on a simulated corridor, then all rules',
        description=' '.join(__doc__.split('\n\n')[0].split()),
        epilog='Steps: simulate the corridor scene (cached), run the node live with '
               'rule:=majority fed by dyngrid play --clock, record /local_map, render the '
               'final map beside the ground truth, compare the '
               f'{_count_words(len(CELL_RULES))} rules ({", ".join(CELL_RULES)}) and the nav2 '
               'baseline offline, then the closed loop: every rule driving the avoider '
               'through every drive scene.')
    parser.add_argument('--out', default='out', metavar='DIR',
                        help='directory for everything (default out)')
    parser.add_argument('--duration', type=argtypes.positive_up_to(86_400.0, 'seconds'),
                        default=120.0, metavar='S',
                        help='seconds of the simulated scene (default 120: the person '
                             'crosses, the door opens and closes)')
    parser.add_argument('--seed', type=argtypes.seed, default=1,
                        help='simulation seed (default 1)')
    parser.add_argument('--rate', type=argtypes.positive_up_to(100.0), default=3.0, metavar='X',
                        help='speed of the live replay (default 3: three times real time)')
    from dyngrid_ros.tools.drive import seed_count
    parser.add_argument('--drive-seeds', type=seed_count, default=3, metavar='N',
                        help='closed-loop runs per rule and scene (default 3)')
    parser.add_argument('--drive-duration', type=argtypes.positive_up_to(3600.0, 'seconds'),
                        default=None, metavar='S',
                        help='seconds before a closed-loop run gives up (default: the '
                             "scene's; a few for a quick check that every step runs)")
    parser.set_defaults(func=run)


def _say(text: str) -> None:
    print(text, flush=True)


def _child_env() -> dict[str, str]:
    env = dict(os.environ)
    if 'ROS_DOMAIN_ID' not in env:
        env['ROS_DOMAIN_ID'] = str(random.SystemRandom().randint(1, 101))
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.pop('ROS_LOCALHOST_ONLY', None)
    env['PYTHONUNBUFFERED'] = '1'
    return env


def _script(name: str) -> list[str]:
    """Find the console script ``name`` of this environment (or a ``python -c`` stand-in)."""
    beside = Path(sys.executable).with_name(name)
    if beside.exists():
        return [str(beside)]
    module = {'mapper': 'dyngrid_ros.nodes.mapper', 'dyngrid': 'dyngrid_ros.tools.cli'}[name]
    return [sys.executable, '-c', f'import sys; from {module} import main; sys.exit(main())']


def _scene(out: Path, duration: float, seed: int, env: dict[str, str]) -> Path:
    bag = out / f'corridor_{duration:g}s_seed{seed}_physics{SCENE_PHYSICS}'
    if bag.exists():
        try:
            bag_info(bag)
            _say(f'[1/6] scene: {bag} (cached)')
            return bag
        except BagError:
            import shutil
            shutil.rmtree(bag, ignore_errors=True)
    _say(f'[1/6] scene: simulating corridor, {duration:g} s -> {bag}')
    subprocess.run(_script('dyngrid') + ['simulate', '--scene', 'corridor', '--duration',
                                         f'{duration:g}', '--seed', str(seed), '--out',
                                         str(bag)], check=True, env=env)
    return bag


def _stop(process: subprocess.Popen, name: str) -> None:
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=5)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def _live(bag: Path, out: Path, rate: float, env: dict[str, str]) -> tuple[Any, int]:
    """Run node + player, record /local_map; return the last grid (deserialised) and count."""
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from nav_msgs.msg import OccupancyGrid

    record = out / 'demo_live'
    os.environ['ROS_DOMAIN_ID'] = env['ROS_DOMAIN_ID']
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = env['ROS_AUTOMATIC_DISCOVERY_RANGE']
    node_log = open(out / 'demo_node.log', 'w')
    mapper = subprocess.Popen(
        _script('mapper') + ['--ros-args', '-p', f'rule:={RULE}', '-p', 'use_sim_time:=true'],
        env=env, stdout=node_log, stderr=subprocess.STDOUT)
    player = None
    context = rclpy.Context()
    rclpy.init(context=context)
    received: list[tuple[int, bytes]] = []
    try:
        from rclpy.executors import SingleThreadedExecutor
        node = rclpy.create_node('dyngrid_demo_recorder', context=context)
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node.create_subscription(OccupancyGrid, '/local_map',
                                 lambda data: received.append((time.time_ns(), data)), qos,
                                 raw=True)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + 30
        while node.count_publishers('/local_map') == 0:
            if mapper.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f'the mapper node did not start (see {node_log.name})')
            executor.spin_once(timeout_sec=0.1)
        _say(f'[2/6] live: node {RULE} up (domain {env["ROS_DOMAIN_ID"]}); playing {bag} '
             f'at {rate:g}x with /clock')
        player = subprocess.Popen(
            _script('dyngrid') + ['play', str(bag), '--clock', '--rate', f'{rate:g}',
                                  '--wait', '10'], env=env)
        while player.poll() is None:
            executor.spin_once(timeout_sec=0.05)
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        if player.returncode != 0:
            raise RuntimeError(f'dyngrid play failed with status {player.returncode}')
        if not received:
            raise RuntimeError(f'no /local_map received from the node (see {node_log.name})')
        with BagWriter(record, overwrite=True) as writer:
            writer.add_topic('/local_map', OCCUPANCY_GRID)
            for _, data in received:
                msg = TYPESTORE.deserialize_cdr(bytes(data), OCCUPANCY_GRID)
                stamp = msg.info.map_load_time
                writer.write_raw('/local_map', stamp.sec * 1_000_000_000 + stamp.nanosec,
                                 bytes(data))
        _say(f'      recorded {len(received)} live maps -> {record}')
        last = TYPESTORE.deserialize_cdr(bytes(received[-1][1]), OCCUPANCY_GRID)
        return last, len(received)
    finally:
        if player is not None:
            _stop(player, 'player')
        _stop(mapper, 'mapper')
        node_log.close()
        rclpy.try_shutdown(context=context)


def _closed_loop(out: Path, seeds: int, duration: float | None = None) -> None:
    """Drive every scene with every rule (dyngrid drive); a GIF of the door scene."""
    import json
    from dyngrid_ros.core.config import MapperConfig
    from dyngrid_ros.evaluation.closed_loop import run_drive, summarize
    from dyngrid_ros.evaluation.render import render_gif
    from dyngrid_ros.sim.drive_scenes import DRIVE_SCENES
    from dyngrid_ros.tools.drive import rule_names, table

    default = MapperConfig().rule
    frames: list[Any] = []
    run_drive(DRIVE_GIF_SCENE, default, 0, duration=duration, record=frames)
    gif = render_gif(out / DRIVE_GIF, frames, title=f'{DRIVE_GIF_SCENE}: {default} map')
    _say(f'[6/6] closed loop (dyngrid drive): {gif}, the {default} map driving the '
         f'avoider through the {DRIVE_GIF_SCENE} scene; every rule, {seeds} seed(s) per scene:')
    runs, summaries = [], {}
    for scene in DRIVE_SCENES:
        results = [run_drive(scene, rule, seed, duration=duration) for rule in rule_names()
                   for seed in range(seeds)]
        runs += [r.as_dict() for r in results]
        summaries[scene] = {rule: summarize([r for r in results if r.rule == rule])
                            for rule in rule_names()}
        print(f'scene {scene}: {DRIVE_SCENES[scene].description}')
        print(table(summaries[scene]), flush=True)
    path = out / 'drive.json'
    path.write_text(json.dumps({'runs': runs, 'summaries': summaries}, indent=2,
                               default=lambda v: None))
    _say(f'      {path}')


def _extent(origin_x: float, origin_y: float, resolution: float, width: int,
            height: int) -> tuple[float, float, float, float]:
    """Give a grid's (x0, x1, y0, y1) in metres, as the pictures take it."""
    return (origin_x, origin_x + width * resolution, origin_y, origin_y + height * resolution)


def _last_map(bag: Path, config: Any) -> tuple[Any, Any]:
    """Replay ``bag`` offline with ``config``: give its last map frame and ground-truth grid."""
    from dyngrid_ros.data_io.replay import MapFrame, replay, TopicPlan
    last_frame = truth = None
    for frame in replay(bag, config, plan=TopicPlan.from_config(config)):
        if isinstance(frame, MapFrame):
            last_frame = frame
        else:
            truth = frame.grid
    return last_frame, truth


def _map_picture(out: Path, bag: Path, live: Any, count: int) -> Any:
    """
    Step 3: draw the last live map beside the ground truth; say how it agrees offline.

    :returns: The ground truth as the pictures take it (data, extent), or None.
    """
    from dyngrid_ros.core.config import MapperConfig
    from dyngrid_ros.evaluation.render import Snapshot, render_png
    import numpy as np

    last_frame, truth = _last_map(bag, MapperConfig.from_parameters({'rule': RULE}))
    info = live.info
    live_data = np.asarray(live.data, dtype=np.int8).reshape(info.height, info.width)
    offline = np.asarray(last_frame.grid.data, dtype=np.int8).reshape(info.height, info.width)
    same = float(np.mean(live_data == offline)) if offline.shape == live_data.shape else 0.0
    truth_part = None
    if truth is not None:
        tdata = np.asarray(truth.data, dtype=np.int8).reshape(truth.height, truth.width)
        truth_part = (tdata, _extent(truth.origin_x, truth.origin_y, truth.resolution,
                                     truth.width, truth.height))
    extent = _extent(info.origin.position.x, info.origin.position.y, info.resolution,
                     info.width, info.height)
    picture = render_png(out / 'demo_map.png',
                         Snapshot(0.0, live_data, extent, last_frame.pose, truth_part),
                         title=f'live {RULE} map (node, use_sim_time)')
    _say(f'[3/6] map: {picture} (last of {count} live maps; {same:.1%} of its cells equal '
         f'to the offline replay)')
    return truth_part


def _comparison(out: Path, bag: Path, truth_part: Any) -> None:
    """Step 4: every rule offline on the scene, then with the paper's cone."""
    from dyngrid_ros.core.config import MapperConfig
    from dyngrid_ros.evaluation.render import Snapshot, render_png
    from dyngrid_ros.core.rules import RULES
    from dyngrid_ros.core.sonar import SonarParams
    from dyngrid_ros.tools.compare import compare, format_table, plot_comparison, \
        results_json, TABLE_KEY, write_json
    import numpy as np

    _say(f'[4/6] comparison of all rules on {bag} (offline, bag time):')
    results = compare(bag, list(RULES))
    print(format_table(results))
    print(TABLE_KEY, flush=True)
    json_path = write_json(out / 'compare.json', results_json(bag, results))
    plot_path = plot_comparison(out / 'compare.png', results, title=f'{bag.name}')
    _say(f'      {json_path}, {plot_path}')
    _say("      the same with the paper's cone (the defaults before the echo test):")
    paper = {f'sonar.{name}': value for name, value in asdict(SonarParams.paper()).items()}
    before = compare(bag, list(results), params=[f'{k}={v}' for k, v in paper.items()])
    print(format_table(before), flush=True)
    _say(f'      {write_json(out / "compare_paper.json", results_json(bag, before))}')
    final, _ = _last_map(bag, MapperConfig.from_parameters({'rule': RULE, **paper}))
    if final is not None:
        grid = final.grid
        data = np.asarray(grid.data, dtype=np.int8).reshape(grid.height, grid.width)
        second = render_png(
            out / 'demo_map_paper.png',
            Snapshot(0.0, data, _extent(grid.origin_x, grid.origin_y, grid.resolution,
                                        grid.width, grid.height), final.pose, truth_part),
            title=f"offline {RULE} map, the paper's cone")
        _say(f'      {second}')


def run(args: argparse.Namespace) -> int:
    from dyngrid_ros.tools.dynamics import paper_comparison

    check_domain_id()                  # before minutes of simulation, not after
    start = time.monotonic()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    env = _child_env()
    try:
        bag = _scene(out, args.duration, args.seed, env)
    except subprocess.CalledProcessError as error:
        print(f'dyngrid demo: error: simulation failed ({error})', file=sys.stderr)
        return 1

    try:
        live, count = _live(bag, out, args.rate, env)
    except (RuntimeError, BagError) as error:
        print(f'dyngrid demo: error: {error}', file=sys.stderr)
        return 1

    truth_part = _map_picture(out, bag, live, count)
    _comparison(out, bag, truth_part)
    dynamics_dir = out / 'dynamics'
    written = paper_comparison(dynamics_dir)
    _say(f'[5/6] single-cell dynamics of the paper: {dynamics_dir} ({len(written)} files)')
    _closed_loop(out, args.drive_seeds, args.drive_duration)
    _say(f'done in {time.monotonic() - start:.0f} s; everything is in {out}/: '
         f'demo_map.png, demo_live/, compare.json, compare.png, dynamics/, {bag.name}/, '
         f'{DRIVE_GIF}, drive.json')
    return 0
