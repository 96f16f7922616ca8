"""What the graph tests share: an rclpy Context of a test's own, on a ROS domain of its own."""
import itertools
import os

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

import pytest  # noqa: E402
import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402

# Domains 20..219, a new one per test, spread by the pytest process id: two test runs at
# once rarely meet on one, and every test's unique namespace keeps them apart if they do.
_domains = itertools.count(os.getpid() % 200)


@pytest.fixture
def domain_id() -> int:
    """Return the test's ROS domain (its context's, and its processes')."""
    return 20 + next(_domains) % 200


@pytest.fixture
def context(domain_id):
    """Yield a fresh rclpy Context on the test's domain, shut down after the test."""
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    yield ctx
    rclpy.try_shutdown(context=ctx)
