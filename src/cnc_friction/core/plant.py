"""
The simulated amplifier and worktable: per axis a motor and ball screw driving a table.

Each axis is two masses referred to the table in linear coordinates: the motor side
(rotor + screw inertia J seen through the lead, m_m = J (2 pi / lead)^2) and the table,
joined by the axial stiffness of screw and nut with a backlash dead zone. LuGre friction
acts on the table (guideways), a Dahl-like LuGre term (Fs = Fc) on the motor side
(bearings, seals). The table carries a grating scale (position feedback, full closed
loop), the motor an encoder (velocity feedback). The Y axis carries X, so its moving
mass is larger.

The drive between the slave's current command and the motor force (docs/method.md, "The
drive"): the command is written to a DAC (quantised over +-peak current), reaches the
amplifier ``command_delay_periods`` servo periods later (the slave computes from the feedback
of sample k and its output applies from k+1), and the amplifier's current loop follows it as
a first-order lag of ``current_loop_bandwidth_hz``. The motor encoder is counted at the
resolution the slave's motion card sees.

Integration: semi-implicit Euler over ``substeps`` per servo period with the current
command held; the current lag and the bristle states use exact exponential updates, so
only the linear springs set the substep size.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from .friction import FrictionDriftParams, LuGreParams
from .params import nested, param

TWO_PI = 2.0 * math.pi


def _x_friction() -> LuGreParams:
    return LuGreParams()


def _y_friction() -> LuGreParams:
    # Y carries X: heavier, so a larger normal load on its guideways.
    return LuGreParams(coulomb_N=25.0, static_N=32.5, sigma1_Ns_m=3.4e4, sigma2_Ns_m=150.0)


@dataclass
class AxisPlantParams:
    """One axis of the worktable; defaults follow a precision ball-screw table."""

    table_mass_kg: float = param(30.0, 'moving mass on the table side', 1.0, 1000.0)
    rotor_inertia_kg_m2: float = param(1.5e-4, 'rotor plus screw inertia', 1.0e-6, 1.0e-1)
    screw_lead_m: float = param(0.010, 'ball-screw lead (travel per revolution)',
                                1.0e-3, 0.05)
    torque_constant_Nm_A: float = param(0.5, 'motor torque constant', 0.01, 10.0)
    peak_current_A: float = param(20.0, 'amplifier peak current (hard limit)', 0.01, 500.0)
    axial_stiffness_N_m: float = param(1.0e8, 'axial stiffness of screw, nut and bearings',
                                       1.0e6, 1.0e10)
    axial_damping_Ns_m: float = param(1.0e4, 'axial damping of the screw mode (about 10 % of '
                                      'critical)', 0.0, 1.0e6)
    backlash_m: float = param(1.0e-6, 'total backlash between nut and table', 0.0, 1.0e-4)
    friction: LuGreParams = field(default_factory=_x_friction)
    motor_coulomb_torque_Nm: float = param(0.015, 'motor-side Coulomb torque (bearings, seals)',
                                           0.0, 10.0)
    motor_viscous_Nms_rad: float = param(1.0e-4, 'motor-side viscous torque coefficient',
                                         0.0, 1.0)
    motor_presliding_m: float = param(1.0e-6, 'presliding range of the motor-side friction, '
                                      'in table travel', 1.0e-8, 1.0e-4)
    scale_resolution_m: float = param(1.0e-7, 'grating scale resolution', 1.0e-9, 1.0e-5)
    scale_noise_m: float = param(2.0e-8, 'grating scale noise (standard deviation)',
                                 0.0, 1.0e-5)
    encoder_counts_per_rev: int = param(10000, 'motor encoder counts per revolution as the '
                                        'slave reads them (2500-line A/B output, x4)',
                                        1 << 10, 1 << 26)
    command_delay_periods: int = param(1, 'servo periods from the feedback sample to the '
                                       'current reaching the amplifier (slave computation)',
                                       0, 4)
    current_loop_bandwidth_hz: float = param(1000.0, 'amplifier current loop bandwidth, '
                                             'first-order lag (0 = ideal)', 0.0, 1.0e5)
    dac_bits: int = param(16, 'current command DAC resolution over +-peak current '
                          '(0 = unquantised)', 0, 32)
    stroke_min_m: float = param(-0.15, 'negative end of the stroke', -10.0, 0.0)
    stroke_max_m: float = param(0.15, 'positive end of the stroke', 0.0, 10.0)

    # Derived quantities, in table-side linear units.
    @property
    def force_constant_N_A(self) -> float:
        return self.torque_constant_Nm_A * TWO_PI / self.screw_lead_m

    @property
    def motor_mass_kg(self) -> float:
        return self.rotor_inertia_kg_m2 * (TWO_PI / self.screw_lead_m) ** 2

    @property
    def total_mass_kg(self) -> float:
        return self.motor_mass_kg + self.table_mass_kg

    @property
    def axial_resonance_hz(self) -> float:
        mm, mt = self.motor_mass_kg, self.table_mass_kg
        return math.sqrt(self.axial_stiffness_N_m * (1.0 / mm + 1.0 / mt)) / TWO_PI


def _x_axis() -> AxisPlantParams:
    return AxisPlantParams()


def _y_axis() -> AxisPlantParams:
    return AxisPlantParams(table_mass_kg=60.0, friction=_y_friction(),
                           motor_coulomb_torque_Nm=0.02)


@dataclass
class WorktableParams:
    """The X-Y worktable: two axes, the servo period's substeps, the friction drift."""

    sample_period_s: float = param(1.0e-3, 'servo period Ts', 1.0e-4, 1.0e-2, read_only=True)
    substeps: int = param(4, 'integration substeps per servo period', 1, 100)
    seed: int = param(1, 'seed of the measurement noise', 0, 2**31 - 1)
    friction_free: bool = param(False, 'remove all friction (the floor no compensation '
                                'can beat)')
    x: AxisPlantParams = field(default_factory=_x_axis)
    y: AxisPlantParams = field(default_factory=_y_axis)
    drift: FrictionDriftParams = nested(FrictionDriftParams)

    def axis(self, name: str) -> AxisPlantParams:
        return self.x if name == 'x' else self.y


_NOISE_BLOCK = 4096


class AxisPlant:
    """State and integration of one axis; all positions in metres at the table."""

    def __init__(self, p: AxisPlantParams, sample_period_s: float, substeps: int,
                 friction_free: bool, rng: np.random.Generator):
        self.ts = sample_period_s
        self.n = substeps
        self.h = sample_period_s / substeps
        self.friction_free = friction_free
        self.rng = rng
        self.set_params(p)
        self.coulomb_scale = 1.0
        self.viscous_scale = 1.0
        self.reset(0.0)

    def set_params(self, p: AxisPlantParams) -> None:
        """Take new parameters (friction, sensors) while running; the state is kept."""
        self.p = p
        self.kf = p.force_constant_N_A
        self.imax = p.peak_current_A
        self.inv_mm = 1.0 / p.motor_mass_kg
        self.inv_mt = 1.0 / p.table_mass_kg
        self.k = p.axial_stiffness_N_m
        self.c = p.axial_damping_Ns_m
        self.hb = 0.5 * p.backlash_m
        self.enc_step_m = p.screw_lead_m / p.encoder_counts_per_rev
        self.motor_fc_N = p.motor_coulomb_torque_Nm * TWO_PI / p.screw_lead_m
        self.motor_b_Ns_m = p.motor_viscous_Nms_rad * (TWO_PI / p.screw_lead_m) ** 2
        self.motor_sigma0 = (self.motor_fc_N / p.motor_presliding_m
                             if self.motor_fc_N > 0 else 0.0)
        self.dac_step_A = (2.0 * p.peak_current_A / (1 << p.dac_bits) if p.dac_bits > 0
                           else 0.0)
        wc = TWO_PI * p.current_loop_bandwidth_hz
        # Exact first-order step over one substep: i += (1 - e^{-wc h}) (i_cmd - i).
        self.lag_beta = 1.0 - math.exp(-wc * self.h) if wc > 0.0 else 1.0
        delay = p.command_delay_periods
        if getattr(self, '_delay_line', None) is None or len(self._delay_line) != delay:
            self._delay_line = [0.0] * delay

    def reset(self, position_m: float) -> None:
        """Put the axis at rest at ``position_m`` with relaxed bristles and screw."""
        self.xm = self.xt = float(position_m)
        self.vm = self.vt = 0.0
        self.zt = self.zm = 0.0
        self.travel_m = 0.0
        self._noise_list: list = []
        self._noise_i = 0
        self.enc_prev = self._encoder_position()
        self.enc_now = self.enc_prev
        self._delay_line = [0.0] * self.p.command_delay_periods
        self.current_A = 0.0   # the current the amplifier drives now

    def _encoder_position(self) -> float:
        return math.floor(self.xm / self.enc_step_m) * self.enc_step_m

    def step(self, current_A: float) -> None:
        """Advance one servo period; ``current_A`` is the slave's command of this period."""
        if current_A != current_A:
            i = 0.0   # NaN: the amplifier gives no current (+-inf saturates below)
        else:
            i = current_A if -self.imax <= current_A <= self.imax else math.copysign(
                self.imax, current_A)
        q = self.dac_step_A
        if q > 0.0:
            i = round(i / q) * q
        line = self._delay_line
        if line:
            # The command written now reaches the amplifier after the delay line.
            line.append(i)
            i = line.pop(0)
        beta, kf, ia = self.lag_beta, self.kf, self.current_A
        h, k, c, hb = self.h, self.k, self.c, self.hb
        inv_mm, inv_mt = self.inv_mm, self.inv_mt
        xm, vm, xt, vt, zt, zm = self.xm, self.vm, self.xt, self.vt, self.zt, self.zm
        ff = self.friction_free
        if not ff:
            f = self.p.friction
            fc = f.coulomb_N * self.coulomb_scale
            dfs = (f.static_N - f.coulomb_N) * self.coulomb_scale
            inv_vs = 1.0 / f.stribeck_velocity_m_s
            delta = f.stribeck_exponent
            s0, s1 = f.sigma0_N_m, f.sigma1_Ns_m
            s2 = f.sigma2_Ns_m * self.viscous_scale
            negative = f.negative_direction_scale
            m_fc, m_s0, m_b = self.motor_fc_N, self.motor_sigma0, self.motor_b_Ns_m
            inv_h = 1.0 / h
        travel = 0.0
        for _ in range(self.n):
            ia += beta * (i - ia)
            fm = kf * ia
            if ff:
                ft = 0.0
                ffm = 0.0
            else:
                # Table-side LuGre, exact bristle update with vt held over the substep.
                r = vt * inv_vs
                s = math.exp(-r * r) if delta == 2.0 else math.exp(-abs(r) ** delta)
                g = fc + dfs * s
                if vt < 0.0 and negative != 1.0:   # per-direction friction (exact at 1)
                    g *= negative
                av = vt if vt >= 0.0 else -vt
                z0 = zt
                if g > 0.0:
                    ah = s0 * av * h / g
                    if ah < 1e-12:
                        zt = z0 + vt * h
                    else:
                        zss = g / s0 if vt > 0.0 else -g / s0
                        zt = zss + (z0 - zss) * math.exp(-ah)
                    ft = s0 * zt + s1 * s * (zt - z0) * inv_h + s2 * vt
                else:
                    zt = 0.0
                    ft = s2 * vt
                # Motor side: Dahl-like bristle (no Stribeck drop), same exact update.
                if m_fc > 0.0:
                    avm = vm if vm >= 0.0 else -vm
                    ah = m_s0 * avm * h / m_fc
                    if ah < 1e-12:
                        zm = zm + vm * h
                    else:
                        zss = m_fc / m_s0 if vm > 0.0 else -m_fc / m_s0
                        zm = zss + (zm - zss) * math.exp(-ah)
                    ffm = m_s0 * zm + m_b * vm
                else:
                    ffm = m_b * vm
            d = xm - xt
            if d > hb:
                fs = k * (d - hb) + c * (vm - vt)
            elif d < -hb:
                fs = k * (d + hb) + c * (vm - vt)
            else:
                fs = 0.0
            vm += h * (fm - fs - ffm) * inv_mm
            vt += h * (fs - ft) * inv_mt
            xm += h * vm
            xt += h * vt
            travel += vt * h if vt >= 0.0 else -vt * h
        self.xm, self.vm, self.xt, self.vt, self.zt, self.zm = xm, vm, xt, vt, zt, zm
        self.current_A = ia
        self.travel_m += travel
        self.enc_prev = self.enc_now
        self.enc_now = self._encoder_position()

    def grating_position_m(self) -> float:
        """Grating scale reading: table position plus noise, quantised to the resolution."""
        sigma = self.p.scale_noise_m
        noise = 0.0
        if sigma > 0.0:
            if self._noise_i >= len(self._noise_list):
                # Drawn in blocks: one numpy call per 4096 samples, not per sample.
                self._noise_list = self.rng.normal(0.0, sigma, _NOISE_BLOCK).tolist()
                self._noise_i = 0
            noise = self._noise_list[self._noise_i]
            self._noise_i += 1
        res = self.p.scale_resolution_m
        return round((self.xt + noise) / res) * res

    def encoder_velocity_m_s(self) -> float:
        """Backward difference of the quantised motor angle, as table-side velocity."""
        return (self.enc_now - self.enc_prev) / self.ts


class Worktable:
    """The X-Y worktable: steps both axes and owns simulated time and friction drift."""

    AXES = ('x', 'y')

    def __init__(self, params: WorktableParams | None = None):
        self.params = params or WorktableParams()
        p = self.params
        self.axes = [AxisPlant(p.axis(a), p.sample_period_s, p.substeps, p.friction_free,
                               np.random.default_rng(0)) for a in self.AXES]
        self.time_s = 0.0
        self.step_count = 0
        self.reset((0.0, 0.0))

    def reset(self, positions_m=(0.0, 0.0), reseed: bool = True) -> None:
        """
        Put the axes at rest at ``positions_m``.

        With ``reseed`` the noise restarts from the seed, so a reset machine repeats itself
        sample for sample.
        """
        if reseed:
            # Independent, reproducible noise streams per axis.
            seeds = np.random.default_rng(self.params.seed).integers(0, 2**31 - 1, size=2)
            for ax, s in zip(self.axes, seeds):
                ax.rng = np.random.default_rng(int(s))
        for ax, x in zip(self.axes, positions_m):
            ax.reset(float(x))
        self._apply_drift()

    def set_params(self, params: WorktableParams) -> None:
        """
        Apply new parameters while running (friction, sensors, drift, friction_free).

        The mechanical state, time and travelled distance are kept.
        """
        self.params = params
        for ax, name in zip(self.axes, self.AXES):
            ax.set_params(params.axis(name))
            ax.friction_free = params.friction_free
        self._apply_drift()

    def set_drift(self, drift: FrictionDriftParams) -> None:
        self.params.drift = drift
        self._apply_drift()

    def _apply_drift(self) -> None:
        d = self.params.drift
        for ax in self.axes:
            ax.coulomb_scale = d.coulomb_multiplier(self.time_s, ax.travel_m)
            ax.viscous_scale = d.viscous_multiplier(self.time_s)

    @property
    def drifting(self) -> bool:
        d = self.params.drift
        return (d.warmup_coulomb_reduction != 0.0 or d.warmup_viscous_reduction != 0.0
                or d.wear_per_m != 0.0)

    def measure(self) -> tuple[float, float, float, float]:
        """(x position, x velocity, y position, y velocity) as the sensors report them."""
        ax, ay = self.axes
        return (ax.grating_position_m(), ax.encoder_velocity_m_s(),
                ay.grating_position_m(), ay.encoder_velocity_m_s())

    def step(self, current_x_A: float, current_y_A: float) -> None:
        self.axes[0].step(current_x_A)
        self.axes[1].step(current_y_A)
        self.step_count += 1
        self.time_s = self.step_count * self.params.sample_period_s
        if self.drifting:
            self._apply_drift()
