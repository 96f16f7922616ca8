"""ament_python build of cnc_friction (colcon build, pip install -e .)."""
from glob import glob
from pathlib import Path
import re

from setuptools import find_packages, setup

PACKAGE = 'cnc_friction'
HERE = Path(__file__).resolve().parent


def read_version():
    # Parse rather than import: importing the package would pull in numpy/rclpy at build time.
    text = (HERE / 'src' / PACKAGE / '__init__.py').read_text(encoding='utf-8')
    match = re.search(r'^__version__\s*=\s*[\'"]([^\'"]+)[\'"]', text, re.MULTILINE)
    if match is None:
        raise RuntimeError(f'no __version__ in src/{PACKAGE}/__init__.py')
    return match.group(1)


def config_files():
    # Globbed from HERE (a cwd-relative glob would silently match nothing when run from
    # elsewhere), returned relative because data_files sources must be relative paths.
    return sorted(str(Path(p).relative_to(HERE)) for p in glob(str(HERE / 'config' / '*.yaml')))


setup(
    name=PACKAGE,
    version=read_version(),
    package_dir={'': 'src'},
    packages=find_packages(where='src'),
    data_files=[
        # ament index marker: what `ros2 run` / ament_index_python look up to find the package.
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', config_files()),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='cnc_friction developers',
    maintainer_email='cnc_friction@example.com',
    description='Open-CNC emulation with learned friction compensation (ROS 2 Jazzy).',
    license='Apache-2.0',
    python_requires='>=3.10',
    entry_points={
        'console_scripts': [
            'worktable_plant = cnc_friction.nodes.worktable_plant:main',
            'slave_controller = cnc_friction.nodes.slave_controller:main',
            'learning_supervisor = cnc_friction.nodes.learning_supervisor:main',
            'performance_monitor = cnc_friction.nodes.performance_monitor:main',
            'cnc-friction = cnc_friction.cli.main:main',
        ],
    },
)
