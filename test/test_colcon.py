"""
The package builds with colcon and runs as ``ros2 run dyngrid_ros mapper`` would run it.

``ros2 run`` finds ``<prefix>/lib/<package>/<executable>`` through the ament
index; this test builds the package in a temporary workspace, sources its
``install/setup.sh``, resolves the prefix the same way and starts that
executable with the installed ``config/pioneer16.yaml``.
"""

from __future__ import annotations

import os
from pathlib import Path
import shutil
import subprocess
import sys

from processes import stop
import pytest
from ros_graph import Listener, wait_node_up

pytestmark = [pytest.mark.slow, pytest.mark.ros]

REPO = Path(__file__).resolve().parent.parent
COLCON = Path(sys.executable).parent / 'colcon'
#: What a source checkout holds besides the package itself.
_NOT_PACKAGE = shutil.ignore_patterns(
    '.git', '.venv', '.venv-stock', 'venv', 'build', 'install', 'log', 'out', '.pytest_cache',
    '.hypothesis', '__pycache__', '*.egg-info', '*.pyc', 'test', '*.so')


def _sourced_env(workspace: Path, env: dict[str, str]) -> dict[str, str]:
    """Return the environment after ``source install/setup.sh``, as a user's shell has it."""
    result = subprocess.run(
        ['bash', '-c', 'source install/setup.sh && env -0'], cwd=workspace, env=env,
        capture_output=True, timeout=60, check=True)
    pairs = (item.split('=', 1) for item in result.stdout.decode().split('\0') if '=' in item)
    return dict(pairs)


@pytest.fixture(scope='module')
def workspace(tmp_path_factory: pytest.TempPathFactory) -> Path:
    if not COLCON.exists():
        pytest.skip(f'no colcon at {COLCON}')
    ws = tmp_path_factory.mktemp('colcon_ws')
    shutil.copytree(REPO, ws / 'src' / 'dyngrid_ros', ignore=_NOT_PACKAGE)
    env = dict(os.environ)
    env.pop('AMENT_PREFIX_PATH', None)
    # The baseline only: every instruction set is built by make setup (and checked there).
    env['DYNGRID_KERNEL_TARGETS'] = 'baseline'
    result = subprocess.run(
        [str(COLCON), 'build', '--base-paths', 'src', '--event-handlers', 'console_direct-'],
        cwd=ws, env=env, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stdout + result.stderr
    return ws


def test_colcon_identifies_an_ament_python_package(workspace):
    log = (workspace / 'log' / 'latest_build' / 'logger_all.log').read_text()
    assert "with type 'ros.ament_python' and name 'dyngrid_ros'" in log


def test_installed_mapper_runs_through_the_ament_index(workspace, ros_env, tmp_path):
    env = _sourced_env(workspace, ros_env)
    install = workspace / 'install' / 'dyngrid_ros'
    resolve = subprocess.run(
        [sys.executable, '-c',
         'import dyngrid_ros\n'
         'from ament_index_python.packages import get_package_prefix\n'
         'print(get_package_prefix("dyngrid_ros"))\n'
         'print(dyngrid_ros.__file__)'],
        env=env, cwd=tmp_path, capture_output=True, text=True, timeout=60, check=True)
    prefix, module = resolve.stdout.split()
    assert Path(prefix) == install
    assert Path(module).is_relative_to(install), 'the sourced env does not use the install'
    executable = Path(prefix) / 'lib' / 'dyngrid_ros' / 'mapper'
    assert os.access(executable, os.X_OK)
    # The managed forms, for a lifecycle manager (ros2 run dyngrid_ros mapper_managed).
    for managed in ('mapper_managed', 'avoider_managed'):
        assert os.access(executable.parent / managed, os.X_OK), managed
    params = Path(prefix) / 'share' / 'dyngrid_ros' / 'config' / 'pioneer16.yaml'
    assert params.is_file()
    assert (params.parent / 'sonar_default.yaml').is_file()
    launch = Path(prefix) / 'share' / 'dyngrid_ros' / 'launch'
    assert {p.name for p in launch.glob('*.launch.xml')} == {
        p.name for p in (REPO / 'launch').glob('*.launch.xml')}

    log = tmp_path / 'mapper.log'
    listener = Listener()
    with open(log, 'w') as out:
        proc = subprocess.Popen(
            [str(executable), '--ros-args', '--params-file', str(params), '-p', 'rule:=majority'],
            env=env, cwd=tmp_path, stdout=out, stderr=subprocess.STDOUT,
            start_new_session=True)
    try:
        grid = wait_node_up(listener, proc, log)
        assert grid.cells.shape == (200, 200)
        assert (grid.cells == -1).all()
        assert proc.poll() is None
    finally:
        stop(proc)
        listener.close()
    # The build compiled the kernels ahead of time for the baseline it was asked for, and
    # the installed node runs them.
    built = [p.name for p in Path(module).parent.glob('core/_kernels_np*.so')]
    assert len(built) == 1 and '_x86_64_' not in built[0], built
    assert 'rule majority' in log.read_text()
    assert 'rule kernels compiled ahead of time' in log.read_text()


def test_a_build_refuses_an_unknown_instruction_set_by_name():
    env = dict(os.environ, DYNGRID_KERNEL_TARGETS='x86_64_v3,avx9')
    result = subprocess.run([sys.executable, 'setup.py', '--name'], cwd=REPO, env=env,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode != 0
    assert "DYNGRID_KERNEL_TARGETS='x86_64_v3,avx9' is not allowed: expected some of " in (
        result.stderr)
    assert 'baseline' in result.stderr
