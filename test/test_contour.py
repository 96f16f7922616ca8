"""The contour rule (core.contour): one choice for the core runner and the monitor node."""
from cnc_friction.core import trajectory
from cnc_friction.core.contour import contour_label, contour_of
from cnc_friction.nodes.protocol import programs


def test_each_motion_gets_its_contour():
    circle = trajectory.circle(0.005, trajectory.mm_min_to_m_s(1000.0), center_m=(0.01, 0.0))
    assert contour_of(circle.metadata) == ('circle', (0.01, 0.0), 0.005)
    assert contour_of(trajectory.paper_s_curve('S1', axis='x').metadata) == (None, None, None)
    assert contour_of(trajectory.sinusoid(0.05, axes=('x',)).metadata) == ('path', None, None)
    # A radius alone makes a circle, centred at the origin when no centre is given.
    assert contour_of({'radius_m': 0.02}) == ('circle', (0.0, 0.0), 0.02)
    # A descriptor's explicit choice wins; "circle" without a radius cannot be one.
    assert contour_of(dict(circle.metadata, contour='path')) == ('path', None, None)
    assert contour_of(dict(circle.metadata, contour='axis')) == (None, None, None)
    assert contour_of({'contour': 'circle'}) == ('path', None, None)
    assert [contour_label(c) for c in ('circle', 'path', None)] == ['circle', 'path', 'axis']


def test_the_descriptor_that_travels_gives_the_programs_contour():
    circle = trajectory.circle(0.005, trajectory.mm_min_to_m_s(1000.0))
    assert contour_of(programs.program_info(circle, 'm1')) == contour_of(circle.metadata)
