"""ament_pep257 with ROS's configuration over the package and its tests (as ros2/demos)."""
import os

from ament_pep257.main import main
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    rc = main(argv=[os.path.join(ROOT, p) for p in ('setup.py', 'src', 'test')])
    assert rc == 0, 'Found code style errors / warnings'
