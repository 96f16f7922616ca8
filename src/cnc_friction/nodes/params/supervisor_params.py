"""
The learning supervisor's parameters, and the test motion they describe.

``test.*``: the motion ``~/run_test`` and ``~/evaluate`` run; ``set_compensation.mode``:
what ``~/set_compensation`` pushes into the slave's ``compensation.mode``; timeouts;
``learning.*`` (core ``LearningSettings`` and the supervisor's switches), ``monitoring.*``
(core ``MonitoringSettings``) and ``functions_file``: learning, online monitoring, kept
functions.
"""
from __future__ import annotations

from .ros_params import NodeParameters
from .. import SLAVE
from ...core import modes
from ...core import trajectory as core_trajectory
from ...core.learning import LearningSettings, MonitoringSettings
from ...core.record import AXES

# The learning settings' parameters: learning.<LearningSettings field>.
LEARNING_PREFIX = 'learning.'

TEST_MOTIONS = ('circle', 's_curve', 'sinusoid')
MONITORING_PREFIX = 'monitoring.'
# Named after the service it feeds, not after the slave's compensation.mode, which it is not.
SET_COMPENSATION_MODE = 'set_compensation.mode'


def declare_supervisor_parameters(p: NodeParameters) -> None:
    """Declare the supervisor's parameters and their checks on ``p`` (before its start())."""
    p.add('test.motion', 'circle', 'the motion ~/run_test and ~/evaluate run',
          choices=TEST_MOTIONS)
    p.add('test.radius_m', 0.025, 'circle radius R (m)', 1.0e-4, 0.14)
    p.add('test.feed_mm_min', 1000.0, 'circle feed F (mm/min)', 1.0, 20000.0)
    p.add('test.ccw', True, 'circle counter-clockwise')
    p.add('test.s_curve', 'S1', "the paper's S-shaped motion", choices=tuple(
        sorted(core_trajectory.PAPER_S_CURVES)))
    p.add('test.axis', 'x', 'axis of the S-curve and of the sinusoid', choices=AXES)
    p.add('test.reverse_acceleration_m_s2', 0.0111, 'sinusoid: reverse acceleration '
          'at its reversal (m/s^2)', 1.0e-4, 10.0)
    p.add(SET_COMPENSATION_MODE, 'none', 'the mode ~/set_compensation pushes to the '
          "slave's compensation.mode", choices=modes.names())
    p.add('service_timeout_s', 5.0, 'wait for an answer of another node (s)', 0.1, 600.0)
    p.add('result_timeout_s', 30.0, "wait for the monitor's indicators (or the record) "
          'after the slave finished (s)', 0.1, 600.0)
    p.add('slave_timeout_s', 5.0, f'a motion of which {SLAVE} says nothing for this long '
          'ends ABORTED (it reports at least every 0.5 s while executing) (s)', 1.0, 600.0)
    p.add('trial_fault_reset', True, 'a learning trial that ends in a following_error or '
          f'current_saturation fault: reset it ({SLAVE}/reset_fault) and go on, the trial '
          'invalid (retried once, then skipped); false: such a fault stops the learning '
          'as every other fault does (the checkpoint keeps what was done)')
    p.add_dataclass('learning', LearningSettings(), prefix=LEARNING_PREFIX)
    p.add('learning.mode', 'pulse', 'the compensation mode the learning tunes: '
          + ', '.join(modes.learned_modes()), choices=modes.learned_modes())
    p.add('learning.warm_start', True, '~/start_learning relearns from the functions in '
          'use when there are any (efficient learner)')
    p.add('learning.resume', True, '~/start_learning resumes from the checkpoint of an '
          'interrupted learning with the same settings')
    p.add('learning.auto_start', False, 'start learning by itself when ~/evaluate finds '
          'J > J_r')
    p.add('learning.auto_relearn', False, 'relearn (warm-started) by itself when online '
          'monitoring finds learning necessary')
    # Online monitoring beside the paper's J_r (core MonitoringSettings, docs/method-learning.md).
    p.add_dataclass('monitoring', MonitoringSettings(), prefix=MONITORING_PREFIX)
    p.add('learning.enable_on_start', False, 'switch compensation on with the kept '
          'functions at start-up (otherwise they are only loaded into the slave)')
    p.add('functions_file', '', 'learned functions file; empty = $CNC_FRICTION_HOME '
          '(default ~/.cnc_friction)/<namespace or default>/learned_<mode>.json')

    def check_settings(proposed) -> str | None:
        reasons = proposed.group('learning').validate()
        if reasons:
            return 'inconsistent learning settings: ' + '; '.join(reasons)
        reasons = proposed.group('monitoring').validate()
        return 'inconsistent monitoring settings: ' + '; '.join(reasons) if reasons else None

    p.add_check(check_settings)


def test_motion_program(p: NodeParameters) -> core_trajectory.MotionProgram:
    """Return the MotionProgram the test.* parameters describe (ValueError when impossible)."""
    motion = p['test.motion']
    if motion == 'circle':
        return core_trajectory.circle(p['test.radius_m'],
                                      core_trajectory.mm_min_to_m_s(p['test.feed_mm_min']),
                                      ccw=p['test.ccw'])
    if motion == 's_curve':
        return core_trajectory.paper_s_curve(p['test.s_curve'], axis=p['test.axis'])
    return core_trajectory.sinusoid(p['test.reverse_acceleration_m_s2'],
                                    axes=(p['test.axis'],))
