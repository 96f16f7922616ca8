"""
What the tests share: ROS domains of their own, the Hypothesis profiles and their count.

ROS domains: each test, or module-wide graph, gets a domain of its own. Under pytest-xdist
each worker takes a disjoint band of domains (PYTEST_XDIST_WORKER), so two workers' graphs
never see each other; within its band a worker starts at an offset from its process id, so
two test runs at once rarely meet on one, and every test's unique namespace keeps them apart
if they do.

Hypothesis: profile ``ci`` (the default: derandomised, so every run tries the same cases)
and ``long`` (``--hypothesis-profile long``: 20 times the examples, a new draw each run).
Tests ask for their example counts through ``generated_cases.examples(n)``, which scales
with the profile. The number of examples run is summed over the workers and printed at the
end of the run.
"""
import itertools
import os

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

from cnc_friction.nodes import ros_context  # noqa: E402
from generated_cases import register_profiles  # noqa: E402
import pytest  # noqa: E402

register_profiles()

# Domains 20..219 (Fast DDS takes 0..232), split into one band per xdist worker.
FIRST_DOMAIN, DOMAINS = 20, 200


def _domain_band() -> range:
    worker = os.environ.get('PYTEST_XDIST_WORKER', 'gw0')
    workers = max(1, int(os.environ.get('PYTEST_XDIST_WORKER_COUNT', '1')))
    index = (int(worker[2:]) if worker[2:].isdigit() else 0) % workers
    size = DOMAINS // workers
    return range(FIRST_DOMAIN + index * size, FIRST_DOMAIN + (index + 1) * size)


_band = _domain_band()
_domains = itertools.count(os.getpid() % len(_band))


def next_domain_id() -> int:
    """Return a ROS domain not yet used in this worker (its band, cycled)."""
    return _band[next(_domains) % len(_band)]


@pytest.fixture
def domain_id() -> int:
    """Return the test's ROS domain (its context's, and its processes')."""
    return next_domain_id()


@pytest.fixture(scope='session')
def new_domain_id():
    """Return the function that hands out domains, for fixtures wider than one test."""
    return next_domain_id


@pytest.fixture
def context(domain_id):
    """Yield a fresh rclpy Context on the test's domain, shut down after the test."""
    with ros_context(domain_id) as ctx:
        yield ctx


# -- workers ------------------------------------------------------------------------------------
# Fixtures that are cheap to build twice: no reason to keep their tests on one worker.
_CHEAP_SHARED_FIXTURES = {'new_domain_id'}
# The modules whose tests took longest (scripts/test --durations=30, two workers), slowest
# first: they start first, so that no long test is left to run alone at the end. Only the
# order changes; each module's tests stay together and in their order.
SLOW_MODULES_FIRST = ('test_demo', 'test_noise_seeds', 'test_learning_processes',
                      'test_graph_learning', 'test_flake8', 'test_bad_input', 'test_pep257',
                      'test_learning_plant', 'test_report', 'test_feedforward',
                      'test_packaging', 'test_reliability', 'test_cli', 'test_param_call',
                      'test_calibration')


def _module_rank(item) -> int:
    name = item.module.__name__ if getattr(item, 'module', None) else ''
    return SLOW_MODULES_FIRST.index(name) if name in SLOW_MODULES_FIRST else len(
        SLOW_MODULES_FIRST)


def pytest_configure(config):
    config.addinivalue_line(
        'markers', 'wall_clock: judged in wall time (real-time clock, kills); scripts/test runs '
        'these alone after the others, so that no other worker loads the machine beside them')


@pytest.hookimpl(tryfirst=True)    # before xdist reads the groups
def pytest_collection_modifyitems(config, items):
    """
    Put the slow modules first; keep the tests that share a module-wide fixture together.

    Under ``--dist loadgroup`` (scripts/test) tests are spread one by one, except the tests
    of a module that share a module- or session-wide fixture of ours: they go to one
    worker as a group, so their graph or learned functions are built once, not once per
    worker. A module whose shared fixture is cheap beside its tests says
    ``SPREAD_OVER_WORKERS = True`` and is spread all the same.
    """
    items.sort(key=_module_rank)      # stable: the order within a module stays
    for item in items:
        info = getattr(item, '_fixtureinfo', None)
        if (info is None or item.get_closest_marker('xdist_group')
                or getattr(item.module, 'SPREAD_OVER_WORKERS', False)):
            continue
        shared = any(d.scope in ('module', 'session') and d.baseid  # ours, not pytest's
                     and name not in _CHEAP_SHARED_FIXTURES
                     for name, defs in info.name2fixturedefs.items() for d in defs)
        if shared:
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))


# -- the count of generated cases --------------------------------------------------------------
EXAMPLES_KEY = 'hypothesis_examples'
_examples_run = {'tests': 0, 'examples': 0}


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_call(item):
    """Count the examples a Hypothesis test runs (its inner test's calls)."""
    handle = getattr(getattr(item, 'obj', None), 'hypothesis', None)
    if handle is None:
        yield
        return
    inner, calls = handle.inner_test, [0]

    def counted(*args, **kwargs):
        calls[0] += 1
        return inner(*args, **kwargs)

    handle.inner_test = counted
    try:
        yield
    finally:
        handle.inner_test = inner
        # user_properties travel with the report from an xdist worker to the controller.
        item.user_properties.append((EXAMPLES_KEY, calls[0]))


def pytest_runtest_logreport(report):
    """Sum the examples of each Hypothesis test (in the controller under xdist)."""
    if report.when != 'call':
        return
    for key, value in report.user_properties:
        if key == EXAMPLES_KEY:
            _examples_run['tests'] += 1
            _examples_run['examples'] += int(value)


def pytest_terminal_summary(terminalreporter):
    """Print how many generated cases the run tried, and under which profile."""
    if not _examples_run['tests'] or os.environ.get('PYTEST_XDIST_WORKER'):
        return
    from hypothesis import settings
    terminalreporter.write_sep(
        '-', f"hypothesis: {_examples_run['examples']} generated cases in "
             f"{_examples_run['tests']} property tests (profile "
             f'{settings.get_current_profile_name()!r})')
