"""
Four commercial controls' reversal compensation laws, emulated (issue 20).

Each law is a pure function of the control's own parameters (named, ranged and in the units
of the control, docs/method-controls.md, which gives the source of every fact and marks what
is reconstructed or UNVERIFIED) and of the reversal: its reverse acceleration, the new
direction of motion and the time since it. SINUMERIK, HEIDENHAIN and Fagor add a pulse to
the velocity command; ISG adds a current from a velocity table. This is the one place the
laws are written; the compensator (core/compensation.py) plans them over a loaded program.

Time: a reversal detected at sample k has t = Ts at sample k, as the paper's pulse
(core/compensation.py); HEIDENHAIN's pulse may start before the reversal (t <= 0), which
the program's look-ahead makes possible.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .params import param, specs

MM_MIN = 1.0 / 60000.0   # 1 mm/min in m/s
MM = 1.0e-3              # 1 mm in m
# The decaying pulses (SINUMERIK, Fagor's exponential) end after this many time constants
# (exp(-5) = 0.7 % left; reconstructed, docs/method-controls.md).
DECAY_END_TIME_CONSTANTS = 5.0
ISG_MAX_POINTS = 20


@dataclass
class SinumerikParams:
    """SINUMERIK 840D sl friction compensation, adaptation characteristic (MD32500-32570)."""

    FRICT_COMP_ADAPT_ENABLE: bool = param(
        True, 'MD32510: the amplitude follows the adaptation characteristic over the '
        'reverse acceleration (false: dn_max at every acceleration)')
    FRICT_COMP_CONST_MAX_mm_min: float = param(
        60.0, 'MD32520 dn_max: injection amplitude on the speed setpoint, the '
        "characteristic's maximum (mm/min UNVERIFIED)", 0.0, 6000.0)
    FRICT_COMP_CONST_MIN_mm_min: float = param(
        30.0, 'MD32530 dn_min: the amplitude at a >= a3 (mm/min UNVERIFIED)', 0.0, 6000.0)
    FRICT_COMP_TIME_s: float = param(
        0.015, 'MD32540: time constant of the injected pulse, one for every acceleration '
        '(s UNVERIFIED; the decay form is reconstructed, docs/method-controls.md)',
        0.0005, 1.0)
    FRICT_COMP_ACCEL1_m_s2: float = param(
        0.005, 'MD32550 a1: below it the amplitude rises linearly from 0 to dn_max '
        '(m/s^2 UNVERIFIED)', 1.0e-6, 100.0)
    FRICT_COMP_ACCEL2_m_s2: float = param(
        0.02, 'MD32560 a2: the end of the constant dn_max (m/s^2 UNVERIFIED)', 1.0e-6, 100.0)
    FRICT_COMP_ACCEL3_m_s2: float = param(
        0.08, 'MD32570 a3: from here on dn_min, straight from dn_max between a2 and a3 '
        '(m/s^2 UNVERIFIED)', 1.0e-6, 100.0)


@dataclass
class HeidenhainParams:
    """HEIDENHAIN parabola-shaped reversal pulse (MP_comp*; MANUALplus 620 section 6.16)."""

    compStrength_mm: float = param(
        0.04, 'MP_compStrength: area under the compensation curve at compRefAcc, the extra '
        'distance the axis travels (mm)', 0.0, 1.0)
    compWidth_s: float = param(
        0.04, 'MP_compWidth: width of the compensation parabola (s UNVERIFIED)', 0.001, 1.0)
    compTimeOffset_mm_min: float = param(
        0.0, 'MP_compTimeOffset: the axis velocity at which the maximum is reached: 0 at the '
        'reversal, > 0 later, < 0 earlier (mm/min)', -1000.0, 1000.0)
    compRefAcc_m_s2: float = param(
        0.0, 'MP_compRefAcc: the acceleration at which compStrength holds; 0 = no correction '
        '(m/s^2 UNVERIFIED)', 0.0, 100.0)
    compFFAdjust_mm: float = param(
        0.0, 'MP_compFFAdjust: correction of compStrength for other accelerations, linear in '
        'the acceleration (reconstructed), > 0 more area at low a (mm)', -1.0, 1.0)


@dataclass
class FagorParams:
    """Fagor 8055/8060/8065 backlash peak (BAKANOUT, BAKTIME, ACTBAKAN)."""

    BAKANOUT_mm_min: float = param(
        60.0, 'BAKANOUT: amplitude of the extra velocity command pulse (the control takes DAC '
        'counts or rpm: mm/min here, UNVERIFIED conversion)', 0.0, 6000.0)
    BAKTIME_ms: float = param(40.0, 'BAKTIME: duration of the pulse (ms)', 0.0, 100.0)
    ACTBAKAN_exponential: bool = param(
        True, 'ACTBAKAN bit 0: exponential pulse (true) or rectangular (false); which bit '
        'value means which is UNVERIFIED')


@dataclass
class IsgParams:
    """ISG / TwinCAT CNC friction current table (P-COMP-00041..62)."""

    table_velocities_mm_min: list = param(
        [0.0, 1000.0], 'P-COMP-00041..62: velocities of the friction current table, '
        'increasing, up to 20 (mm/min; the numbering of each entry is UNVERIFIED)')
    table_currents_A: list = param(
        [0.085, 0.1], 'P-COMP-00041..62: additive current at each table velocity '
        '(A UNVERIFIED; empty = no current)')
    P_COMP_00043_build_up_travel_0_1um: int = param(
        20, 'P-COMP-00043: travel over which the current builds up after a reversal '
        '(0.1 um units)', 0, 100000)
    P_COMP_00044_lookahead_cycles: int = param(
        2, 'P-COMP-00044: cycles before a reversal over which the current decays', 0, 4)
    P_COMP_00058_delay_cycles: int = param(
        0, 'P-COMP-00058: cycles after a reversal before the build-up starts', 0, 100)


CONTROL_PARAMS = {'sinumerik': SinumerikParams, 'heidenhain': HeidenhainParams,
                  'fagor': FagorParams, 'isg': IsgParams}
# The controls whose reversal compensation is axis machine data, one set per axis: SINUMERIK's
# MD32490-32580 (MD3xxxx: axis-specific machine data) and Fagor's axis parameters BAKANOUT,
# BAKTIME, ACTBAKAN. HEIDENHAIN's MP_comp* and ISG's P-COMP-* are kept as one set here: that
# they are per axis is not in the sources read (docs/method-controls.md).
PER_AXIS_CONTROLS = ('sinumerik', 'fagor')
AXES = ('x', 'y')
VELOCITY_LAWS = ('sinumerik', 'heidenhain', 'fagor')   # the others add a current


def refusal(control: str, p) -> str | None:
    """Return why the parameters ``p`` of ``control`` are refused, or None (ranges included)."""
    from .params import check_value
    for s in specs(CONTROL_PARAMS[control]):
        reason = check_value(s, getattr(p, s.name))
        if reason:
            return f'{control}.{reason}'
    if control == 'sinumerik':
        a1, a2, a3 = (p.FRICT_COMP_ACCEL1_m_s2, p.FRICT_COMP_ACCEL2_m_s2,
                      p.FRICT_COMP_ACCEL3_m_s2)
        if not a1 < a2 < a3:
            return (f'sinumerik: the characteristic needs a1 < a2 < a3 (MD32550 < MD32560 < '
                    f'MD32570), got {a1}, {a2}, {a3} m/s^2')
    if control == 'isg':
        v, i = list(p.table_velocities_mm_min), list(p.table_currents_A)
        if len(v) != len(i):
            return (f'isg: the table needs as many currents as velocities, got {len(i)} and '
                    f'{len(v)}')
        if len(v) > ISG_MAX_POINTS:
            return f'isg: the table holds at most {ISG_MAX_POINTS} points, got {len(v)}'
        if any(x < 0.0 for x in v) or any(b <= a for a, b in zip(v, v[1:])):
            return f'isg: the table velocities must be >= 0 and increasing, got {v}'
    return None


def check(control: str, p) -> None:
    """Raise ValueError with the reason when ``p`` is refused."""
    reason = refusal(control, p)
    if reason:
        raise ValueError(reason)


# -- SINUMERIK ---------------------------------------------------------------------------
def sinumerik_amplitude_mm_min(p: SinumerikParams, a_m_s2: float) -> float:
    """Return dn(a), the adaptation characteristic (function manual K3 4.6, [V])."""
    dn_max, dn_min = p.FRICT_COMP_CONST_MAX_mm_min, p.FRICT_COMP_CONST_MIN_mm_min
    if not p.FRICT_COMP_ADAPT_ENABLE:
        return dn_max
    a = abs(a_m_s2)
    a1, a2, a3 = p.FRICT_COMP_ACCEL1_m_s2, p.FRICT_COMP_ACCEL2_m_s2, p.FRICT_COMP_ACCEL3_m_s2
    if a < a1:
        return dn_max * a / a1
    if a <= a2:
        return dn_max
    if a < a3:
        return dn_max + (dn_min - dn_max) * (a - a2) / (a3 - a2)
    return dn_min


def sinumerik_pulse_m_s(p: SinumerikParams, a_m_s2: float, direction: int, t_s):
    """Return the velocity pulse: dn(a) at the reversal, decaying with MD32540 (reconstructed)."""
    t = np.asarray(t_s, dtype=float)
    tau = p.FRICT_COMP_TIME_s
    amp = direction * sinumerik_amplitude_mm_min(p, a_m_s2) * MM_MIN
    on = (t > 0.0) & (t <= DECAY_END_TIME_CONSTANTS * tau)
    return _out(np.where(on, amp * np.exp(-np.clip(t, 0.0, None) / tau), 0.0))


def _out(v):
    """Return a float for a scalar time, the array otherwise."""
    return float(v) if np.ndim(v) == 0 else v


# -- HEIDENHAIN --------------------------------------------------------------------------
def heidenhain_strength_mm(p: HeidenhainParams, a_m_s2: float) -> float:
    """Return the pulse's area at ``a``: compStrength + compFFAdjust (1 - a / compRefAcc)."""
    s = p.compStrength_mm
    if p.compRefAcc_m_s2 > 0.0:
        s += p.compFFAdjust_mm * (1.0 - abs(a_m_s2) / p.compRefAcc_m_s2)
    return max(s, 0.0)


def heidenhain_centre_s(p: HeidenhainParams, a_m_s2: float) -> float:
    """Return when the maximum is reached: when the axis, accelerating at a, has the offset."""
    a = abs(a_m_s2)
    if a <= 0.0:
        return 0.0
    return p.compTimeOffset_mm_min * MM_MIN / a


def heidenhain_pulse_m_s(p: HeidenhainParams, a_m_s2: float, direction: int, t_s):
    """Return the parabola of width W and area S(a), its maximum at the offset's time."""
    w = p.compWidth_s
    x = 2.0 * (np.asarray(t_s, dtype=float) - heidenhain_centre_s(p, a_m_s2)) / w
    height = 1.5 * heidenhain_strength_mm(p, a_m_s2) * MM / w   # area = 2/3 height width
    return _out(np.where(np.abs(x) < 1.0, direction * height * (1.0 - x * x), 0.0))


# -- Fagor -------------------------------------------------------------------------------
def fagor_pulse_m_s(p: FagorParams, direction: int, t_s):
    """Return BAKANOUT for BAKTIME (rectangle), or BAKANOUT exp(-t / BAKTIME) (exponential)."""
    t = np.asarray(t_s, dtype=float)
    tau = p.BAKTIME_ms * 1.0e-3
    amp = direction * p.BAKANOUT_mm_min * MM_MIN
    if tau <= 0.0:
        return _out(np.zeros_like(t))
    if p.ACTBAKAN_exponential:
        on = (t > 0.0) & (t <= DECAY_END_TIME_CONSTANTS * tau)
        return _out(np.where(on, amp * np.exp(-np.clip(t, 0.0, None) / tau), 0.0))
    return _out(np.where((t > 0.0) & (t <= tau), amp, 0.0))


# -- the velocity pulses: one entry point ------------------------------------------------
def pulse_m_s(control: str, p, a_m_s2: float, direction: int, t_s):
    """Return the velocity pulse of a SINUMERIK, HEIDENHAIN or Fagor law (t: scalar or array)."""
    if control == 'sinumerik':
        return sinumerik_pulse_m_s(p, a_m_s2, direction, t_s)
    if control == 'heidenhain':
        return heidenhain_pulse_m_s(p, a_m_s2, direction, t_s)
    if control == 'fagor':
        return fagor_pulse_m_s(p, direction, t_s)
    raise ValueError(f'{control!r} adds no velocity pulse; the pulse laws are '
                     + ', '.join(VELOCITY_LAWS))


def pulse_window_s(control: str, p, a_m_s2: float) -> tuple[float, float]:
    """Return (first, last) time since the reversal at which the pulse can be non-zero."""
    if control == 'sinumerik':
        return 0.0, DECAY_END_TIME_CONSTANTS * p.FRICT_COMP_TIME_s
    if control == 'heidenhain':
        c = heidenhain_centre_s(p, a_m_s2)
        return c - 0.5 * p.compWidth_s, c + 0.5 * p.compWidth_s
    tau = p.BAKTIME_ms * 1.0e-3
    return 0.0, tau * (DECAY_END_TIME_CONSTANTS if p.ACTBAKAN_exponential else 1.0)


# -- ISG ---------------------------------------------------------------------------------
def isg_table_current_A(p: IsgParams, velocity_m_s: float) -> float:
    """Return the table's current at |v| (linear between points, held beyond the ends)."""
    vs = [v * MM_MIN for v in p.table_velocities_mm_min]
    cs = list(p.table_currents_A)
    if not vs:
        return 0.0
    v = abs(velocity_m_s)
    if v <= vs[0]:
        return float(cs[0])
    for (v0, c0), (v1, c1) in zip(zip(vs, cs), zip(vs[1:], cs[1:])):
        if v <= v1:
            return float(c0 + (c1 - c0) * (v - v0) / (v1 - v0))
    return float(cs[-1])


def isg_current_A(p: IsgParams, velocity_m_s: float, direction: int, travel_m: float,
                  cycles_since: int, cycles_to_next: int | None) -> float:
    """
    Return the ISG friction current (reconstructed, docs/method-controls.md).

    The table's current at the commanded velocity in the direction of motion, built up
    linearly over P-COMP-00043 of travel once P-COMP-00058 cycles after the reversal have
    passed (``cycles_since`` counts from the reversal sample, 0 there), and decayed linearly
    to zero over the P-COMP-00044 cycles before the next reversal (``cycles_to_next``: cycles
    until it, None when none is ahead).
    """
    if direction == 0 or cycles_since < p.P_COMP_00058_delay_cycles:
        return 0.0
    build = p.P_COMP_00043_build_up_travel_0_1um * 1.0e-7
    f = min(abs(travel_m) / build, 1.0) if build > 0.0 else 1.0
    n = p.P_COMP_00044_lookahead_cycles
    if cycles_to_next is not None and cycles_to_next <= n:
        f *= cycles_to_next / (n + 1.0)
    return direction * f * isg_table_current_A(p, velocity_m_s)


# -- the parameter lists as the controls name them (cnc-friction export) ------------------
# field -> (number, the control's name, unit, unit verified): docs/method-controls.md.
EXPORT = {
    'sinumerik': {
        'FRICT_COMP_ADAPT_ENABLE': ('MD32510', 'FRICT_COMP_ADAPT_ENABLE', '-', True),
        'FRICT_COMP_CONST_MAX_mm_min': ('MD32520', 'FRICT_COMP_CONST_MAX', 'mm/min', False),
        'FRICT_COMP_CONST_MIN_mm_min': ('MD32530', 'FRICT_COMP_CONST_MIN', 'mm/min', False),
        'FRICT_COMP_TIME_s': ('MD32540', 'FRICT_COMP_TIME', 's', False),
        'FRICT_COMP_ACCEL1_m_s2': ('MD32550', 'FRICT_COMP_ACCEL1', 'm/s^2', False),
        'FRICT_COMP_ACCEL2_m_s2': ('MD32560', 'FRICT_COMP_ACCEL2', 'm/s^2', False),
        'FRICT_COMP_ACCEL3_m_s2': ('MD32570', 'FRICT_COMP_ACCEL3', 'm/s^2', False),
    },
    'heidenhain': {
        'compStrength_mm': ('', 'MP_compStrength', 'mm', True),
        'compWidth_s': ('', 'MP_compWidth', 's', False),
        'compTimeOffset_mm_min': ('', 'MP_compTimeOffset', 'mm/min', True),
        'compRefAcc_m_s2': ('', 'MP_compRefAcc', 'm/s^2', False),
        'compFFAdjust_mm': ('', 'MP_compFFAdjust', 'mm', True),
    },
    'fagor': {
        'BAKANOUT_mm_min': ('', 'BAKANOUT', 'mm/min (the control: DAC counts or rpm)', False),
        'BAKTIME_ms': ('', 'BAKTIME', 'ms', True),
        'ACTBAKAN_exponential': ('', 'ACTBAKAN bit 0 (exponential)', '-', False),
    },
    'isg': {
        'table_velocities_mm_min': ('P-COMP-00041..62', 'friction table velocities', 'mm/min',
                                    False),
        'table_currents_A': ('P-COMP-00041..62', 'friction table currents', 'A', False),
        'P_COMP_00043_build_up_travel_0_1um': ('P-COMP-00043', 'build-up travel', '0.1 um',
                                               True),
        'P_COMP_00044_lookahead_cycles': ('P-COMP-00044', 'look-ahead cycles', 'cycles', True),
        'P_COMP_00058_delay_cycles': ('P-COMP-00058', 'delay after the reversal', 'cycles',
                                      True),
    },
}
# What the user must check against the control's own manual, besides each unverified unit.
EXPORT_NOTES = {
    'sinumerik': 'MD32490 FRICT_COMP_MODE = 1 and MD32500 FRICT_COMP_ENABLE = 1 select this '
                 'law; the decay form of the pulse is reconstructed (docs/method-controls.md). '
                 'The machine data are per axis: enter each axis its own list.',
    'heidenhain': 'parameter names of the MANUALplus 620; TNC 640/620 UNVERIFIED. The '
                  'relation of compFFAdjust to the acceleration is reconstructed.',
    'fagor': 'BAKANOUT is emulated as a velocity in mm/min: convert to the DAC counts or rpm '
             'your axis takes (screw pitch, gear ratio). The parameters are per axis: enter '
             'each axis its own list.',
    'isg': 'the P-COMP number of each table entry is UNVERIFIED; the table is from the '
           'learned feed-forward at the velocities of circles of the test radius.',
}


def axis_sets(control: str, p) -> dict:
    """
    Return {axis: parameters}: a per-axis control's {'x': .., 'y': ..} as given, else one set.

    The one set of a control kept for both axes is under the key 'both'.
    """
    if isinstance(p, dict):
        if control not in PER_AXIS_CONTROLS or set(p) != set(AXES):
            raise ValueError(f'{control}: per-axis values need the axes {AXES} and a control '
                             f'whose machine data are per axis ({", ".join(PER_AXIS_CONTROLS)})')
        return {a: p[a] for a in AXES}
    return {'both': p}


def emulator_section(control: str, axis: str) -> str:
    """Return where the slave keeps ``control``'s set for ``axis`` (compensation.<section>)."""
    return f'{control}_y' if axis == 'y' else control


def export_rows(control: str, p) -> list[dict]:
    """
    Return the control's parameter list: axis, number, name, value, unit, whether verified.

    ``p``: one set (axis 'both'), or {'x': .., 'y': ..} for a control with per-axis data.
    """
    rows = []
    for axis, q in axis_sets(control, p).items():
        check(control, q)
        section = emulator_section(control, axis)
        rows += [{'axis': axis, 'number': number, 'name': name, 'value': getattr(q, field),
                  'unit': unit, 'unit_verified': verified,
                  'emulator_parameter': f'compensation.{section}.{field}'}
                 for field, (number, name, unit, verified) in EXPORT[control].items()]
    return rows
