"""
The Hypothesis profiles of the suite, and example counts that scale with them.

``ci`` is the default (test/conftest.py loads it): derandomised, so a run draws the same
cases every time and a verdict never depends on the draw. ``long`` (``scripts/test
--hypothesis-profile long``) runs LONG_FACTOR times the examples of each test and draws
new ones each run (a failure prints the blob that reproduces it).
"""
from hypothesis import HealthCheck, settings

CI_EXAMPLES = 100           # Hypothesis' own default, the base that examples() scales
LONG_FACTOR = 20


def register_profiles() -> None:
    """Register ``ci`` and ``long`` and load ``ci`` (``--hypothesis-profile`` loads later)."""
    common = {'deadline': None, 'database': None,
              'suppress_health_check': [HealthCheck.too_slow]}
    settings.register_profile('ci', max_examples=CI_EXAMPLES, derandomize=True, **common)
    settings.register_profile('long', max_examples=CI_EXAMPLES * LONG_FACTOR,
                              derandomize=False, print_blob=True, **common)
    settings.load_profile('ci')


def examples(n: int) -> int:
    """Return ``n`` examples under ``ci``, scaled by the loaded profile (``long``: 20 n)."""
    return max(1, n * settings.default.max_examples // CI_EXAMPLES)
