"""
The slave controller's parameters, and the servo and the motion limits they describe.

Declared from the core dataclasses (``ros_params.NodeParameters``): the controller (axis
gains under ``gains.``, ros2_control style), the compensation, the nominal plant model
(read-only: the controller knows the nominal model only, fixed at start-up), the motion
limits, the safety layer, and the pulse functions.
"""
from __future__ import annotations

from .ros_params import declare_pulse_parameters, NodeParameters
from .. import CLOCK_MODES
from ...core.compensation import compensation_refusal, CompensationParams, PulseFunctions
from ...core.controller import ControllerParams
from ...core.observer_tuning import observer_bandwidth_rad_s
from ...core.plant import WorktableParams
from ...core.runner import MachineConfig
from ...core.safety import SafetyParams
from ...core.servo import ServoController
from ...core.validation import MotionLimits

NOMINAL_PREFIX = 'nominal.'
# Groups whose change needs a new ServoController (the rest is set per program).
SERVO_GROUPS = ('gains.', 'observer.', 'safety.', 'sample_period_s')


def controller_parameter_name(core_name: str) -> str:
    """
    Map a ControllerParams field to its ROS name.

    Axis gains go under ``gains.`` (ros2_control style).
    """
    return 'gains.' + core_name if core_name.startswith(('x.', 'y.')) else core_name


def nominal_field(core_name: str) -> bool:
    """Select the WorktableParams fields the slave keeps as its nominal plant model: the axes."""
    return core_name.startswith(('x.', 'y.'))


def limits_field(core_name: str) -> bool:
    """Select the MotionLimits fields exposed; the stroke comes from the nominal plant model."""
    return not core_name.startswith(('x.', 'y.'))


def declare_slave_parameters(p: NodeParameters) -> None:
    """Declare the slave's parameters on ``p`` (before its start())."""
    p.add_dataclass('controller', ControllerParams(), rename=controller_parameter_name)
    p.add_dataclass('compensation', CompensationParams(), prefix='compensation.')
    # The controls' laws across their parameters: a1 < a2 < a3, ISG's table (core/controls.py).
    p.add_check(lambda q: compensation_refusal(q.group('compensation')))
    # The observer tuning rule and the stroke check need the plant's nominal data; the
    # controller knows the nominal model only, fixed at start-up.
    p.add_dataclass('nominal', WorktableParams(), prefix=NOMINAL_PREFIX,
                    include=nominal_field, read_only=True, note='nominal plant model')
    p.add_dataclass('limits', MotionLimits(), prefix='limits.', include=limits_field)
    p.add_dataclass('safety', SafetyParams(), prefix='safety.')
    p.add('block_size', 100, 'servo samples per ~/servo_samples message', 1, 100000)
    p.add('clock_mode', 'lock_step', "the plant's clock: real_time adds the stale "
          'feedback check (in lock step the plant waits, feedback is never stale)',
          choices=CLOCK_MODES, read_only=True)
    p.add('lock_step_feedback_timeout_s', 5.0, 'lock_step: a motion that gets no new '
          'feedback for this long (wall time; the plant answers in microseconds) ends '
          'with a stale_feedback fault: the plant is gone', 0.1, 600.0)
    declare_pulse_parameters(p)


def new_servo(p: NodeParameters, functions: PulseFunctions) -> ServoController:
    """Return a ServoController of the parameters in ``p`` with the pulse ``functions``."""
    controller = p['controller']
    # Computed for every mode, as the core runner does; used in mode dob only.
    dob = observer_bandwidth_rad_s(MachineConfig(plant=p['nominal'], controller=controller))
    return ServoController(controller, p['compensation'], functions, dob, safety=p['safety'])


def motion_limits(p: NodeParameters) -> MotionLimits:
    """Return the limits programs are checked against: the nominal stroke, the set limits."""
    return MotionLimits.from_worktable(p['nominal'], **{
        k: getattr(p['limits'], k) for k in
        ('max_velocity_m_s', 'max_acceleration_m_s2', 'start_tolerance_m', 'max_duration_s')})
