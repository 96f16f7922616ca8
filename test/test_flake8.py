"""ament_flake8 with ROS's configuration over the package and its tests (as ros2/demos)."""
import os

from ament_flake8.main import main_with_errors
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    # Explicit paths: the default (the working directory) would take in .venv as well.
    rc, errors = main_with_errors(argv=[os.path.join(ROOT, p) for p in ('setup.py', 'src',
                                                                        'test')])
    assert rc == 0, \
        'Found %d code style errors / warnings:\n' % len(errors) + '\n'.join(errors)
