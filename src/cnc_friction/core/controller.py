"""
The slave computer's per-axis servo controller (the paper's Figure 2).

Cascade: P position loop on the grating scale, PI velocity loop on the motor encoder,
the current loop inside the amplifier (core/plant.py models its lag and delay); velocity and
acceleration feedforward; current limit with anti-windup; optional disturbance observer subtracting
its estimate from the current command. The compensation pulse enters as an addition
to the velocity command (trapezoidal pulse) or to the position command (rectangular
pulse, the earlier method).

All signals are table-side and SI: m, m/s, m/s^2, A.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math

from .observer import DisturbanceObserver
from .params import param
from .plant import AxisPlantParams, WorktableParams

# Gains follow from the nominal model and the drive by this rule (docs/method.md, "Servo
# gains"): the velocity loop crosses over where its phase margin is VELOCITY_PHASE_MARGIN_DEG
# with the delays and the current lag in the loop, the PI corner at 1/PI_CORNER_RATIO of
# that crossover, the position loop gain at 1/POSITION_RATIO of it.
VELOCITY_PHASE_MARGIN_DEG = 45.0
PI_CORNER_RATIO = 4.0
POSITION_RATIO = 4.0
DEFAULT_SAMPLE_PERIOD_S = 1.0e-3


def loop_delay_s(axis: AxisPlantParams, sample_period_s: float = DEFAULT_SAMPLE_PERIOD_S) -> float:
    """
    Return the dead time of the velocity loop.

    It is the command delay, half a period of zero-order hold and half a period for the
    backward-difference velocity.
    """
    return (axis.command_delay_periods + 1.0) * sample_period_s


def velocity_crossover_rad_s(axis: AxisPlantParams,
                             sample_period_s: float = DEFAULT_SAMPLE_PERIOD_S,
                             phase_margin_deg: float = VELOCITY_PHASE_MARGIN_DEG) -> float:
    """
    Return the crossover wc where the rigid-axis velocity loop has the stated phase margin.

    The loop: integrator, PI with its corner at wc / PI_CORNER_RATIO, dead time, current lag.
    """
    tau = loop_delay_s(axis, sample_period_s)
    wcl = 2.0 * math.pi * axis.current_loop_bandwidth_hz
    budget = math.radians(90.0 - phase_margin_deg) - math.atan(1.0 / PI_CORNER_RATIO)

    def excess(w):   # phase lag of delay and current loop beyond the budget
        return w * tau + (math.atan(w / wcl) if wcl > 0.0 else 0.0) - budget

    lo, hi = 0.0, budget / tau
    for _ in range(100):   # bisection: the lag grows monotonically with w
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if excess(mid) < 0.0 else (lo, mid)
    return 0.5 * (lo + hi)


def velocity_gains_for(axis: AxisPlantParams,
                       sample_period_s: float = DEFAULT_SAMPLE_PERIOD_S) -> tuple[float, float]:
    """(P in A/(m/s), I in A/m): unit loop gain at the crossover of the phase-margin rule."""
    wc = velocity_crossover_rad_s(axis, sample_period_s)
    wcl = 2.0 * math.pi * axis.current_loop_bandwidth_hz
    lag = math.hypot(1.0, wc / wcl) if wcl > 0.0 else 1.0
    p = (axis.total_mass_kg * wc * lag
         / (axis.force_constant_N_A * math.hypot(1.0, 1.0 / PI_CORNER_RATIO)))
    return p, p * wc / PI_CORNER_RATIO


def position_gain_for(axis: AxisPlantParams,
                      sample_period_s: float = DEFAULT_SAMPLE_PERIOD_S) -> float:
    """Kp in 1/s: the position loop crosses over at 1/POSITION_RATIO of the velocity loop."""
    return velocity_crossover_rad_s(axis, sample_period_s) / POSITION_RATIO


@dataclass
class PositionGains:
    p: float = param(60.0, 'position loop gain Kp (1/s)', 1.0, 500.0)


@dataclass
class VelocityGains:
    p: float = param(0.0, 'velocity loop proportional gain (A per m/s)', 0.0, 1.0e5)
    i: float = param(0.0, 'velocity loop integral gain (A per m)', 0.0, 1.0e7)
    i_clamp_max: float = param(10.0, 'integral term limit (A)', 0.0, 500.0)
    antiwindup_strategy: str = param('back_calculation', 'anti-windup at the current limit',
                                     choices=('back_calculation', 'conditional_integration'))
    tracking_time_constant_s: float = param(0.01, 'back-calculation tracking time constant',
                                            1.0e-4, 10.0)


@dataclass
class AxisGains:
    position: PositionGains = field(default_factory=PositionGains)
    velocity: VelocityGains = field(default_factory=VelocityGains)
    ff_velocity_scale: float = param(1.0, 'velocity feedforward scale', 0.0, 2.0)
    ff_acceleration_scale: float = param(1.0, 'acceleration feedforward scale', 0.0, 2.0)
    ff_velocity_half_sample_delay: bool = param(
        True, "delay the velocity feedforward by Ts/2 to match the encoder's backward "
        'difference (without it an acceleration a leaves a lag a Ts / (2 Kp))')
    current_limit_A: float = param(15.0, 'current command limit (A)', 0.01, 500.0)
    nominal_mass_kg: float = param(0.0, 'nominal moving mass, motor side included (kg)',
                                   0.0, 1.0e4)
    force_constant_N_A: float = param(0.0, 'nominal force constant at the table (N/A)',
                                      0.0, 1.0e5)


@dataclass
class ObserverParams:
    bandwidth_rad_s: float = param(0.0, 'disturbance observer Q-filter bandwidth g of mode '
                                   'dob; 0 = chosen by the stated tuning rule', 0.0, 5000.0)
    paper_bandwidth_rad_s: float = param(
        14.0, "bandwidth g of mode dob_paper, the paper's observer: calibrated so that its X "
        "peak contour errors lie within +-35 % of Table 3's WDOB (docs/method.md)",
        0.1, 5000.0)


def _axis_gains(axis: AxisPlantParams) -> AxisGains:
    vp, vi = velocity_gains_for(axis)
    return AxisGains(position=PositionGains(p=position_gain_for(axis)),
                     velocity=VelocityGains(p=vp, i=vi),
                     nominal_mass_kg=axis.total_mass_kg,
                     force_constant_N_A=axis.force_constant_N_A)


_PLANT_DEFAULTS = WorktableParams()


@dataclass
class ControllerParams:
    """Both axes' gains; defaults derived from the default worktable's nominal model."""

    sample_period_s: float = param(1.0e-3, 'servo period Ts', 1.0e-4, 1.0e-2, read_only=True)
    x: AxisGains = field(default_factory=lambda: _axis_gains(_PLANT_DEFAULTS.x))
    y: AxisGains = field(default_factory=lambda: _axis_gains(_PLANT_DEFAULTS.y))
    observer: ObserverParams = field(default_factory=ObserverParams)

    def axis(self, name: str) -> AxisGains:
        return self.x if name == 'x' else self.y


class AxisController:
    """One axis of the cascade controller; ``step`` runs once per servo period."""

    def __init__(self, gains: AxisGains, sample_period_s: float,
                 observer_bandwidth_rad_s: float = 0.0):
        self.g = gains
        self.ts = sample_period_s
        self.kp = gains.position.p
        self.kv = gains.velocity.p
        self.ki_ts = gains.velocity.i * sample_period_s
        self.i_clamp = gains.velocity.i_clamp_max
        self.back_calc = gains.velocity.antiwindup_strategy == 'back_calculation'
        # Back-calculation: the integral term relaxes towards the limit with time constant Tt.
        self.kb_ts = sample_period_s / gains.velocity.tracking_time_constant_s
        self.kvff = gains.ff_velocity_scale
        # v(t - Ts/2) ~ v - a Ts/2: the instant the backward-difference velocity describes.
        self.kvff_half = (0.5 * sample_period_s * gains.ff_velocity_scale
                          if gains.ff_velocity_half_sample_delay else 0.0)
        self.kaff = gains.ff_acceleration_scale * gains.nominal_mass_kg / gains.force_constant_N_A
        self.imax = gains.current_limit_A
        self.dob = (DisturbanceObserver(observer_bandwidth_rad_s, gains.nominal_mass_kg,
                                        gains.force_constant_N_A, sample_period_s)
                    if observer_bandwidth_rad_s > 0.0 else None)
        self.reset()

    def reset(self) -> None:
        self.integral_A = 0.0
        self.current_A = 0.0
        self.disturbance_A = 0.0
        self._feedforward_A = 0.0
        if self.dob is not None:
            self.dob.reset()

    def step(self, position_command_m: float, velocity_command_m_s: float,
             acceleration_command_m_s2: float, position_feedback_m: float,
             velocity_feedback_m_s: float, velocity_pulse_m_s: float = 0.0,
             position_pulse_m: float = 0.0, current_feedforward_A: float = 0.0) -> float:
        """Return the current command for this servo period."""
        e_p = position_command_m + position_pulse_m - position_feedback_m
        v_ref = (self.kp * e_p + self.kvff * velocity_command_m_s
                 - self.kvff_half * acceleration_command_m_s2 + velocity_pulse_m_s)
        e_v = v_ref - velocity_feedback_m_s
        u = (self.kv * e_v + self.integral_A + self.kaff * acceleration_command_m_s2
             + current_feedforward_A)
        if self.dob is not None:
            # The feed-forward is a known part of the current: the observer estimates what is
            # left of the disturbance, it does not compensate the friction a second time.
            self.disturbance_A = self.dob.update(self.current_A - self._feedforward_A,
                                                 velocity_feedback_m_s)
            u += self.disturbance_A  # cancels m_n dv/dt = K_F (i - d)
        self._feedforward_A = current_feedforward_A
        imax = self.imax
        sat = u if -imax <= u <= imax else math.copysign(imax, u)
        if self.back_calc:
            integ = self.integral_A + self.ki_ts * e_v + self.kb_ts * (sat - u)
        elif sat == u or (u > 0.0) != (e_v > 0.0):
            integ = self.integral_A + self.ki_ts * e_v
        else:
            integ = self.integral_A
        c = self.i_clamp
        self.integral_A = integ if -c <= integ <= c else math.copysign(c, integ)
        self.current_A = sat
        return sat
