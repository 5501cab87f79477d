"""
Short synthetic scene bags, simulated once per test session and shared.

Used by ``test_replay.py``, ``test_metrics.py``, ``test_process.py`` and
``test_play.py``: import :func:`scene_bag` and call it with the
``tmp_path_factory`` fixture. Durations are short so that the suite stays
fast: ``static`` 20 s, ``corridor`` 60 s (the person crosses and the door
opens within it), ``arrive_leave`` 40 s (the box that stood since the start
leaves at 20 s, another arrives at 26.7 s).
"""

from __future__ import annotations

from pathlib import Path

from dyngrid_ros.tools.cli import main

DURATIONS = {'static': 20.0, 'corridor': 60.0, 'arrive_leave': 40.0}
SEED = 1

_CACHE: dict[tuple[str, float], Path] = {}


def scene_bag(factory, scene: str, duration: float | None = None) -> Path:
    """
    Simulate ``scene`` (once per session) with ``dyngrid simulate``; return the bag.

    :param duration: Seconds of it, :data:`DURATIONS`' by default (a test that needs
        less of a scene, the corridor's first seconds of driving, asks for less).
    """
    duration = DURATIONS[scene] if duration is None else float(duration)
    key = (scene, duration)
    if key not in _CACHE:
        out = factory.mktemp(f'scene_{scene}_{duration:g}s') / scene
        status = main(['simulate', '--scene', scene, '--duration', f'{duration:g}',
                       '--seed', str(SEED), '--out', str(out)])
        assert status == 0, f'dyngrid simulate --scene {scene} failed with {status}'
        _CACHE[key] = out
    return _CACHE[key]
