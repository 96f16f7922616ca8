"""
Stage 2 of the fit: output-error refinement of the emulator's own axis against a trace.

The fitted axis is the emulator's plant (core/plant.py: two masses, LuGre, backlash) under
the controller that recorded the trace (by default the project's slave), simulated in closed
loop under the recorded position command. The parameters minimise, by
``scipy.optimize.least_squares``, the low-passed differences of the commanded force and of
the position error between simulation and trace (each scaled by the trace's RMS), so the
refinement sees the friction through the same servo loop as the measurement did.

Parameters are refined in log scale (relative changes, positive values). Which of them the
trace determines is decided from the sensitivity: a parameter whose effect on the residual
is small against the most sensitive one (a pivoted QR of the Jacobian), or whose standard
deviation after the fit exceeds half its value, stays at its default with a note.
docs/method-fit.md gives the cost and the rules.
"""
from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass, field
import math

import numpy as np
from scipy import linalg, optimize

from . import identification as idim
from . import params as core_params
from .controller import AxisController
from .plant import AxisPlantParams, TWO_PI, Worktable
from .record import AXES

# The refined parameters, as names under plant.<axis>.; 'friction.static_excess_N' is
# Fs - Fc (kept >= 0 by the log scale), written back as friction.static_N. Mass, Coulomb
# and viscous friction come from stage 1 (FROM_STAGE1) and are held: IDIM determines them
# well, and the refinement's finite differences through a quantised loop do not.
REFINED = ('friction.static_excess_N', 'friction.stribeck_velocity_m_s',
           'friction.sigma0_N_m', 'friction.sigma1_Ns_m', 'backlash_m', 'axial_stiffness_N_m')
FROM_STAGE1 = ('table_mass_kg', 'friction.coulomb_N', 'friction.sigma2_Ns_m')
# Floors of the log scale for parameters whose range starts at zero.
FLOORS = {'friction.coulomb_N': 1.0e-2, 'friction.static_excess_N': 1.0e-2,
          'friction.sigma1_Ns_m': 1.0,
          'friction.sigma2_Ns_m': 1.0e-1, 'backlash_m': 1.0e-8}
# Decided from the Jacobian: a column whose pivoted-QR diagonal is below this fraction of the
# largest does not change the residual in a direction of its own.
SENSITIVITY_RATIO = 1.0e-3
# A parameter whose STEP changes the residual, in a direction of its own, by less than this
# many times the simulation noise (the residual's change when the Coulomb level changes by
# NOISE_STEP, relative) is not seen.
SIGNAL_TO_NOISE = 1.0
NOISE_STEP = 1.0e-3
# After the fit: a relative standard deviation above this is not determined by the trace.
MAX_RELATIVE_STD = 0.5
STEP = 0.2           # forward-difference step of the Jacobian, in log scale (20 %)
DECIMATION = 4       # residual samples: every 4th of the low-passed signals
# Simulations averaged per residual, the trace shifted by fractions of an encoder count.
DITHER = 4


@dataclass
class TraceData:
    """What a simulation against one trace needs, in plain arrays (cheap to pickle)."""

    sample_period_s: float
    position_command_m: np.ndarray
    velocity_command_m_s: np.ndarray
    acceleration_command_m_s2: np.ndarray
    position_m: np.ndarray
    force_N: np.ndarray
    cutoff_hz: float = idim.CUTOFF_HZ

    @classmethod
    def of(cls, trace, cutoff_hz: float = idim.CUTOFF_HZ) -> 'TraceData':
        return cls(trace.sample_period_s, trace.position_command_m,
                   trace.commanded_velocity_m_s(), trace.commanded_acceleration_m_s2(),
                   trace.position_m, trace.force_N, cutoff_hz)

    def targets(self) -> tuple[np.ndarray, np.ndarray]:
        """Return the low-passed force and position error, decimated: what is matched."""
        ts, fc = self.sample_period_s, self.cutoff_hz
        f = idim._lowpass(self.force_N, fc, ts)[::DECIMATION]
        e = idim._lowpass(self.position_command_m - self.position_m, fc, ts)[::DECIMATION]
        return f, e


def simulate(config, axis: str, data: TraceData) -> tuple[np.ndarray, np.ndarray]:
    """
    Return (force_N, position_m) of ``axis`` of ``config`` in closed loop under the trace.

    The axis alone, uncompensated, started at rest at the trace's first position command:
    the same arithmetic as the core runner's (ServoLoop) for that axis, sample for sample.
    """
    j = AXES.index(axis)
    start = [0.0, 0.0]
    start[j] = float(data.position_command_m[0])
    plant = Worktable(copy.deepcopy(config.plant))
    plant.reset(tuple(start))
    ax = plant.axes[j]
    ctl = AxisController(config.controller.axis(axis), data.sample_period_s, 0.0)
    pc = data.position_command_m.tolist()
    vc = data.velocity_command_m_s.tolist()
    ac = data.acceleration_command_m_s2.tolist()
    n = len(pc)
    current = [0.0] * n
    position = [0.0] * n
    meas, enc, step, cstep = ax.grating_position_m, ax.encoder_velocity_m_s, ax.step, ctl.step
    for k in range(n):
        p = meas()
        i = cstep(pc[k], vc[k], ac[k], p, enc())
        step(i)
        current[k] = i
        position[k] = p
    return ax.kf * np.asarray(current), np.asarray(position)


def residual(config, axis: str, data: TraceData, dither: int = DITHER) -> np.ndarray:
    """
    Return the scaled output errors of force and position error, low-passed and decimated.

    The simulated signals are the mean of ``dither`` runs with the trace shifted by
    fractions of an encoder count: with quantised sensors one run is chaotic at the count
    level (a 0.1 % change of a friction parameter moves the residual about as much as a
    10 % one), the mean over the quantiser's phase is smooth enough for finite differences.
    """
    ts, fc = data.sample_period_s, data.cutoff_hz
    p = config.plant.axis(axis)
    count_m = p.screw_lead_m / p.encoder_counts_per_rev
    f_sim = 0.0
    e_sim = 0.0
    for k in range(dither):
        shifted = dataclasses.replace(
            data, position_command_m=data.position_command_m + (k + 0.5) / dither * count_m)
        force, position = simulate(config, axis, shifted)
        f_sim = f_sim + force / dither
        e_sim = e_sim + (shifted.position_command_m - position) / dither
    f_meas, e_meas = data.targets()
    f_sim = idim._lowpass(f_sim, fc, ts)[::DECIMATION]
    e_sim = idim._lowpass(e_sim, fc, ts)[::DECIMATION]
    n = math.sqrt(len(f_meas))
    f_rms = float(np.sqrt(np.mean(f_meas ** 2))) or 1.0
    e_rms = float(np.sqrt(np.mean(e_meas ** 2))) or 1.0
    return np.concatenate([(f_sim - f_meas) / (f_rms * n), (e_sim - e_meas) / (e_rms * n)])


def physical_values(axis_params) -> dict:
    """Return the refined parameters' values of an AxisPlantParams (the excess as Fs - Fc)."""
    f = axis_params.friction
    out = {}
    for name in FROM_STAGE1 + REFINED:
        if name == 'friction.static_excess_N':
            out[name] = f.static_N - f.coulomb_N
        else:
            obj, attr = (f, name.split('.')[1]) if name.startswith('friction.') else (
                axis_params, name)
            out[name] = float(getattr(obj, attr))
    return out


def with_values(config, axis: str, values: dict):
    """Return ``config`` with the refined parameters of ``axis`` set (range-checked)."""
    updates = {}
    for name, v in values.items():
        if name == 'friction.static_excess_N':
            continue
        updates[f'plant.{axis}.{name}'] = float(v)
    if 'friction.static_excess_N' in values:
        fc = values.get('friction.coulomb_N', config.plant.axis(axis).friction.coulomb_N)
        updates[f'plant.{axis}.friction.static_N'] = float(fc + values[
            'friction.static_excess_N'])
    return core_params.replace(config, updates)


def _bounds(names) -> tuple[np.ndarray, np.ndarray]:
    """Return the log-scale bounds: the parameters' own ranges, zero raised to a floor."""
    table = {s.name: s for s in core_params.specs(AxisPlantParams)}
    lo, hi = [], []
    for name in names:
        spec = table['friction.static_N' if name == 'friction.static_excess_N' else name]
        lo.append(math.log(max(spec.lo or 0.0, FLOORS.get(name, 0.0))))
        hi.append(math.log(spec.hi))
    return np.array(lo), np.array(hi)


def start_values(config, axis: str, stage1: idim.IdimResult) -> tuple[dict, list]:
    """
    Return the refinement's start: the base machine's values, mass and friction from stage 1.

    IDIM's levels are the whole axis's; the motor side (bearings, seals) stays at the base
    machine's values, since one force trace cannot tell the two apart, and the rest is the
    table's (notes say so).
    """
    p = config.plant.axis(axis)
    values = physical_values(p)
    notes = [f'stage 1 with the drive delay {stage1.delay_s * 1e3:.3g} ms of the force']
    m_fc = p.motor_coulomb_torque_Nm * TWO_PI / p.screw_lead_m
    m_b = p.motor_viscous_Nms_rad * (TWO_PI / p.screw_lead_m) ** 2
    for name, total, motor in (('table_mass_kg', stage1.mass_kg, p.motor_mass_kg),
                               ('friction.coulomb_N', stage1.coulomb_N, m_fc),
                               ('friction.sigma2_Ns_m', stage1.viscous_Ns_m, m_b)):
        table_side = total - motor
        if table_side > FLOORS.get(name, 0.0) and math.isfinite(table_side):
            values[name] = table_side
        else:
            notes.append(f'{name}: IDIM gives {total:.4g} for the axis, not more than the '
                         f"motor side's {motor:.4g}; started from the base value")
    notes.append('motor-side friction (motor_coulomb_torque_Nm, motor_viscous_Nms_rad) and '
                 'the rotor inertia stay at the base machine: one force trace does not '
                 'separate them from the table side')
    return values, notes


@dataclass
class Refinement:
    """The refined parameters, what was determined, and the cost before and after."""

    values: dict                      # name -> value, every REFINED parameter
    start: dict
    determined: list                  # names the trace determines
    not_determined: dict              # name -> reason
    std: dict                         # name -> one standard deviation (determined ones)
    sensitivity: dict                 # name -> ||dr/dlog p|| at the start
    cost_start: float
    cost: float
    evaluations: int
    notes: list = field(default_factory=list)
    noise: float = 0.0                # the residual's change under a NOISE_STEP


def correlation_length(r: np.ndarray, floor: float = 0.05) -> float:
    """Return 1 + 2 sum of the residual's autocorrelation up to where it falls below ``floor``."""
    r = np.asarray(r, dtype=float) - float(np.mean(r))
    var = float(r @ r)
    if var == 0.0:
        return 1.0
    total = 1.0
    for lag in range(1, min(len(r) // 4, 2000)):
        rho = float(r[:-lag] @ r[lag:]) / var
        if rho < floor:
            break
        total += 2.0 * rho
    return total


def serial_map(func, jobs: list) -> list:
    """Return [func(job) for job in jobs]: the map when no worker processes are given."""
    return [func(j) for j in jobs]


def _residual_job(job):
    # Module-level so a worker process can unpickle it.
    config, axis, values, data = job
    try:
        return residual(with_values(config, axis, values), axis, data)
    except (ValueError, OverflowError, FloatingPointError):
        return None   # out of range or diverged: the caller makes it a large residual


def refine(config, axis: str, traces, stage1: idim.IdimResult, map_fn=serial_map,
           max_iterations: int = 15, progress=None) -> Refinement:
    """
    Refine the plant parameters of ``axis`` against ``traces`` by closed-loop simulation.

    ``map_fn(func, jobs)``: how a batch of simulations runs (worker processes through it);
    ``progress(evaluations, cost)`` after each batch.
    """
    data = [TraceData.of(t, stage1.cutoff_hz) for t in traces]
    start, notes = start_values(config, axis, stage1)
    names = list(REFINED)
    x_start = np.array([math.log(start[n]) if start[n] > 0 else math.log(FLOORS[n])
                        for n in names])
    lo, hi = _bounds(names)
    x_start = np.clip(x_start, lo + 1e-9, hi - 1e-9)
    cache: dict = {}
    count = [0]

    held = {n: start[n] for n in FROM_STAGE1}

    def values_of(x, active, free):
        v = {**held, **dict(zip(names, np.exp(x_start)))}
        v.update({names[i]: math.exp(xi) for i, xi in zip(active, free)})
        return v

    def batch(points):
        """Residuals at ``points`` (lists of values), all traces, one map call."""
        jobs = [(config, axis, v, d) for v in points for d in data]
        out = map_fn(_residual_job, jobs)
        count[0] += len(jobs)
        res = []
        for i in range(len(points)):
            parts = out[i * len(data):(i + 1) * len(data)]
            res.append(None if any(p is None for p in parts) else np.concatenate(parts))
        return res

    # Sensitivity at the start: every parameter stepped once, and the simulation's own noise
    # (the count-level chaos: the Coulomb level changed by NOISE_STEP, a change of the
    # physics not worth speaking of that still flips counts), in one batch.
    probe = values_of(x_start, [], [])
    probe['friction.coulomb_N'] *= 1.0 + NOISE_STEP
    r0, r_noise, *cols = batch([values_of(x_start, [], []), probe] + [
        values_of(x_start, [i], [x_start[i] + STEP]) for i in range(len(names))])
    if r0 is None:
        raise ValueError('the base machine does not simulate against this trace')
    noise = float(np.linalg.norm(r_noise - r0)) if r_noise is not None else 0.0
    jac = np.column_stack([(c - r0) / STEP if c is not None else np.zeros_like(r0)
                           for c in cols])
    sensitivity = {n: float(np.linalg.norm(jac[:, i]) * STEP) for i, n in enumerate(names)}
    _, rr, piv = linalg.qr(jac, mode='economic', pivoting=True)
    diag = np.abs(np.diag(rr)) * STEP
    not_determined = {}
    active = []
    for k, i in enumerate(piv):
        if diag[k] < SIGNAL_TO_NOISE * noise:
            not_determined[names[i]] = (
                f'a {STEP:.0%} change moves the residual by {diag[k]:.2g} in a direction of '
                f'its own, not above {SIGNAL_TO_NOISE:g} x the simulation noise {noise:.2g}')
        elif diag[k] < SENSITIVITY_RATIO * diag[0]:
            not_determined[names[i]] = (
                f'the trace does not excite it apart from the others (pivoted QR of the '
                f'sensitivity: {diag[k] / diag[0]:.1e} of the largest)')
        else:
            active.append(int(i))
    active.sort()
    cost_start = float(r0 @ r0)
    if progress:
        progress(count[0], cost_start)

    def fun(free):
        key = free.tobytes()
        if key not in cache:
            (r,) = batch([values_of(x_start, active, free)])
            cache[key] = r if r is not None else np.full_like(r0, 10.0)
        return cache[key]

    def jac_fn(free):
        base = fun(free)
        points = []
        for j in range(len(free)):
            step = free.copy()
            # Forward unless that leaves the bounds, then backward.
            h = STEP if free[j] + STEP <= hi[active[j]] else -STEP
            step[j] += h
            points.append((step, h))
        rs = batch([values_of(x_start, active, p) for p, _ in points])
        if progress:
            progress(count[0], float(base @ base))
        return np.column_stack([((r if r is not None else base) - base) / h
                                for r, (_, h) in zip(rs, points)])

    free0 = x_start[active]
    if active:
        sol = optimize.least_squares(fun, free0, jac=jac_fn, bounds=(lo[active], hi[active]),
                                     method='trf', x_scale=1.0, max_nfev=max_iterations,
                                     ftol=1e-3, xtol=1e-3, gtol=1e-6)
        free, r, j_final = sol.x, fun(sol.x), sol.jac
    else:
        # The trace determines none of them (e.g. it is of the base machine itself): nothing
        # to refine, and least_squares takes no empty problem.
        free, r, j_final = free0, r0, np.zeros((r0.size, 0))
    dof = max(1, r.size - len(active))
    # Residual samples are correlated (low-passed, and a reversal's error lasts): the
    # variance is scaled by the residual's correlation length, counted in samples.
    s2 = float(r @ r) / dof * correlation_length(r)
    try:
        cov = s2 * np.linalg.inv(j_final.T @ j_final)
    except np.linalg.LinAlgError:
        cov = np.full((len(active), len(active)), np.inf)
    values = values_of(x_start, active, free)
    for name, v in values.items():
        # exp(log(p)) is p only to rounding: an unmoved parameter keeps its start exactly.
        if math.isclose(v, start[name], rel_tol=1e-12):
            values[name] = start[name]
    std = {}
    determined = []
    for k, i in enumerate(active):
        rel = math.sqrt(max(0.0, cov[k, k]))   # std of log p: the relative std
        name = names[i]
        if not math.isfinite(rel) or rel > MAX_RELATIVE_STD:
            not_determined[name] = (f'relative standard deviation {rel:.2g} after the fit '
                                    f'(> {MAX_RELATIVE_STD:g})')
        else:
            determined.append(name)
            std[name] = rel * values[name]
    base = physical_values(config.plant.axis(axis))
    for name in not_determined:
        values[name] = base[name]
        notes.append(f'{name} not determined by the trace ({not_determined[name]}); kept at '
                     f'{base[name]:.4g}')
    return Refinement(values, start, determined, not_determined, std, sensitivity,
                      cost_start, float(r @ r), count[0], notes, noise)
