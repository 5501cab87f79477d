from glob import glob
from importlib.metadata import PackageNotFoundError, version
import os
import subprocess
import sys

from setuptools import Extension, find_packages, setup
from setuptools.command.build_ext import build_ext

package_name = 'dyngrid_ros'
HERE = os.path.dirname(os.path.abspath(__file__))


class BuildKernels(build_ext):
    """
    Compile the kernels ahead of time (``dyngrid_ros.core.kernels.build``, numba.pycc).

    In a process of its own, the package's kernels as numba compiles them.
    Without numba.pycc or a C compiler, one line says so and the package
    runs its kernels with numba's JIT.
    """

    def build_extension(self, ext):
        path = os.path.abspath(self.get_ext_fullpath(ext.name))
        os.makedirs(os.path.dirname(path), exist_ok=True)
        if os.path.exists(path):
            os.remove(path)             # a failed build must not leave an older one
        env = dict(os.environ, DYNGRID_KERNELS='jit',
                   PYTHONPATH=os.pathsep.join([HERE, os.environ.get('PYTHONPATH', '')]))
        code = 'import sys; from dyngrid_ros.core.kernels import build; build(sys.argv[1])'
        result = subprocess.run([sys.executable, '-c', code, path], cwd=HERE, env=env,
                                capture_output=True, text=True)
        if result.returncode != 0 or not os.path.exists(path):
            lines = (result.stderr or result.stdout).strip().splitlines() or ['no output']
            errors = [line for line in lines
                      if line.split(':')[0].endswith(('Error', 'Exception'))]
            print(f'dyngrid_ros: kernels not compiled ahead of time ({(errors or lines)[-1]}); '
                  'the package runs them with numba JIT', file=sys.stderr)


def kernel_extensions():
    """Give the extension of the compiled kernels, named for the numpy it is built against."""
    try:
        numpy_major = version('numpy').split('.')[0]
    except PackageNotFoundError:
        print('dyngrid_ros: kernels not compiled ahead of time (no numpy to build against); '
              'the package runs them with numba JIT', file=sys.stderr)
        return []
    return [Extension(f'{package_name}.core._kernels_np{numpy_major}', sources=[],
                      optional=True)]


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
                 'mcap-ros2-support', 'optuna>=4'],
        # optuna: dyngrid calibrate's search (the node does not import it).
        'tools': ['rosbags>=0.11', 'matplotlib', 'optuna>=4'],
    },
    # The kernels compiled ahead of time (dyngrid_ros/core/kernels.py), when numba.pycc can.
    ext_modules=kernel_extensions(),
    cmdclass={'build_ext': BuildKernels},
    zip_safe=False,
    maintainer='dyngrid_ros developers',
    maintainer_email='dyngrid-ros@example.com',
    description='Dynamic local occupancy grids from a sonar ring: six update rules, '
                'a ROS 2 mapper node and the tools to compare them.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'mapper = dyngrid_ros.nodes.mapper:main',
            'avoider = dyngrid_ros.nodes.avoider:main',
            'dyngrid = dyngrid_ros.tools.cli:main',
        ],
    },
)
