from glob import glob
from importlib.metadata import PackageNotFoundError, version
import importlib.util
import json
import os
import subprocess
import sys

from setuptools import Extension, find_packages, setup
from setuptools.command.build_ext import build_ext
from setuptools.errors import CompileError

package_name = 'dyngrid_ros'
HERE = os.path.dirname(os.path.abspath(__file__))


def _cpu():
    """Give ``dyngrid_ros/core/cpu.py`` (the instruction sets), loaded by its path."""
    spec = importlib.util.spec_from_file_location(
        'dyngrid_ros_cpu', os.path.join(HERE, package_name, 'core', 'cpu.py'))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class BuildKernels(build_ext):
    """
    Compile the kernels ahead of time (``dyngrid_ros.core.aot``, numba.pycc).

    In a process of its own, the package's kernels as numba compiles them,
    once per instruction set of the architecture (``dyngrid_ros/core/cpu.py``).
    A compile that fails fails the build, with its error on stderr, where
    ``pip install --quiet`` and ``colcon build`` show it. ``DYNGRID_KERNELS=jit``
    in the build's environment builds the package without them (one line on
    stderr): it then runs its kernels with numba's JIT.
    """

    def build_extensions(self):
        paths = {}
        for ext in self.extensions:
            path = os.path.abspath(self.get_ext_fullpath(ext.name))
            os.makedirs(os.path.dirname(path), exist_ok=True)
            if os.path.exists(path):
                os.remove(path)         # a failed build must not leave an older one
            paths[ext.suffix] = path
        if os.environ.get('DYNGRID_KERNELS') == 'jit':
            print('dyngrid_ros: kernels not compiled ahead of time (DYNGRID_KERNELS=jit): '
                  'the package runs them with numba JIT', file=sys.stderr)
            self.extensions = []
            return
        env = dict(os.environ, DYNGRID_KERNELS='jit',
                   PYTHONPATH=os.pathsep.join([HERE, os.environ.get('PYTHONPATH', '')]))
        print(f'dyngrid_ros: compiling the kernels for {len(paths)} instruction sets '
              '(a minute or two)', flush=True)
        result = subprocess.run([sys.executable, '-m', 'dyngrid_ros.core.aot', json.dumps(paths)],
                                cwd=HERE, env=env, capture_output=True, text=True)
        missing = [path for path in paths.values() if not os.path.exists(path)]
        if result.returncode != 0 or missing:
            lines = (result.stderr or result.stdout).strip().splitlines() or ['no output']
            errors = [line for line in lines
                      if line.split(':')[0].endswith(('Error', 'Exception'))] + [
                line.split(': error: ', 1)[1] for line in lines
                if line.startswith('dyngrid_ros: error: ')]
            sys.stderr.write('\n'.join(lines[-20:]) + '\n')
            raise CompileError(
                f'dyngrid_ros: the kernels did not compile ahead of time '
                f'({(errors or lines)[-1]}); a C compiler and numba with numba.pycc are '
                'needed (package.xml, pyproject.toml), or build with DYNGRID_KERNELS=jit to '
                'run them with numba JIT')


def _chosen_targets(cpu):
    """
    Give the instruction sets to compile: the architecture's, or those an environment names.

    ``DYNGRID_KERNEL_TARGETS=x86_64_v3,baseline`` (names of ``dyngrid_ros/core/cpu.py``;
    ``baseline`` is the architecture's own) builds only those: a build for one known
    robot, or a quicker one. A process takes the best of them its processor runs.
    """
    targets = {target.suffix or 'baseline': target for target in cpu.targets()}
    wanted = os.environ.get('DYNGRID_KERNEL_TARGETS', '').strip()
    if not wanted:
        return list(targets.values())
    names = [name.strip() for name in wanted.split(',') if name.strip()]
    unknown = [name for name in names if name not in targets]
    if unknown or not names:
        sys.exit(f'dyngrid_ros: error: DYNGRID_KERNEL_TARGETS={wanted!r} is not allowed: '
                 f'expected some of {", ".join(targets)} (comma-separated) on this '
                 'architecture')
    return [target for name, target in targets.items() if name in names]


def kernel_extensions():
    """Give the extensions of the compiled kernels: one per instruction set of the architecture."""
    try:
        numpy_major = version('numpy').split('.')[0]
    except PackageNotFoundError:
        print('dyngrid_ros: kernels not compiled ahead of time (no numpy to build against); '
              'the package runs them with numba JIT', file=sys.stderr)
        return []
    cpu = _cpu()
    extensions = []
    for target in _chosen_targets(cpu):
        extension = Extension(f'{package_name}.core.{cpu.module_name(numpy_major, target.suffix)}',
                              sources=[])
        extension.suffix = target.suffix
        extensions.append(extension)
    return extensions


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.xml')),
    ],
    # What package.xml declares (its exec_depend keys), from Ubuntu 24.04's versions on.
    install_requires=['setuptools', 'numpy>=1.26', 'pyyaml>=6.0.1', 'numba>=0.58'],
    extras_require={
        # The node's tests need pytest and hypothesis; the tools' tests the rest.
        'test': ['pytest', 'hypothesis', 'rosbags>=0.11', 'matplotlib', 'mcap',
                 'mcap-ros2-support', 'tqdm', 'optuna>=4'],
        # optuna: dyngrid calibrate's search (the node does not import it).
        'tools': ['rosbags>=0.11', 'matplotlib', 'tqdm', 'optuna>=4'],
    },
    # The kernels compiled ahead of time (dyngrid_ros/core/kernels.py), one per instruction set.
    ext_modules=kernel_extensions(),
    cmdclass={'build_ext': BuildKernels},
    zip_safe=False,
    maintainer='dyngrid_ros developers',
    maintainer_email='dyngrid-ros@example.com',
    description='Dynamic local occupancy grids from a sonar ring: seven update rules and '
                "nav2's model as a baseline, a ROS 2 mapper node and the tools to compare "
                'them.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'mapper = dyngrid_ros.nodes.mapper:main',
            'avoider = dyngrid_ros.nodes.avoider:main',
            # The same nodes managed (lifecycle), for nav2's lifecycle manager.
            'mapper_managed = dyngrid_ros.nodes.mapper:main_managed',
            'avoider_managed = dyngrid_ros.nodes.avoider:main_managed',
            'dyngrid = dyngrid_ros.tools.cli:main',
        ],
    },
)
