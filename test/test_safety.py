"""
Fail-safe servo and program refusals.

Fault rules with known answers, the controlled stop (category 1), the latch and its reset,
bit-identical fault-free runs, validation.
"""
import copy
import math

from cnc_friction.core.compensation import PulseFunctions
from cnc_friction.core.params import check_value, specs
from cnc_friction.core.plant import Worktable, WorktableParams
from cnc_friction.core.resampling import from_points
from cnc_friction.core.runner import MachineConfig
from cnc_friction.core.safety import (ControlledStop, CURRENT_SATURATION, EMERGENCY_STOP,
                                      FaultMonitor, FEEDBACK_NOT_FINITE, FOLLOWING_ERROR,
                                      SafetyParams, STALE_FEEDBACK)
from cnc_friction.core.servo import ServoController
from cnc_friction.core.trajectory import (circle, mm_min_to_m_s, MotionProgram, s_curve,
                                          sinusoid)
from cnc_friction.core.validation import MotionLimits, validate_points, validate_program
from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

TS = 1e-3
CFG = MachineConfig()


def _servo(program, safety=None, mode='none', functions=None, observer=(0.0, 0.0)):
    comp = copy.deepcopy(CFG.compensation)
    comp.mode = mode
    servo = ServoController(CFG.controller, comp, functions, observer, safety=safety)
    servo.load(program, reset=True)
    return servo


def _machine(program, safety=None, **kw):
    plant = Worktable(copy.deepcopy(CFG.plant))
    plant.reset(program.start_position_m)
    return plant, _servo(program, safety, **kw)


def _hold_program(n=400, x=0.0, y=0.0):
    """At rest at (x, y) for n samples."""
    pos = np.tile([x, y], (n, 1))
    return MotionProgram('hold', TS, np.arange(n) * TS, pos, np.zeros((n, 2)), np.zeros((n, 2)))


def _step_program(n=1000, at=100, step_m=5e-3):
    """Return a 5 mm position step on x at sample ``at``: far beyond what the loop can follow."""
    pos = np.zeros((n, 2))
    pos[at:, 0] = step_m
    return MotionProgram('step', TS, np.arange(n) * TS, pos, np.zeros((n, 2)), np.zeros((n, 2)))


def _perfect(servo, k):
    """Feedback equal to the command of sample k (no following error)."""
    p, v = servo.program.position_m[k], servo.program.velocity_m_s[k]
    return p[0], v[0], p[1], v[1]


# ---------------------------------------------------------------------------- parameters

def test_parameters_carry_descriptions_ranges_and_defaults():
    for cls in (SafetyParams, MotionLimits):
        for s in specs(cls):
            assert s.description and s.lo is not None and s.hi is not None, s.name
            assert check_value(s, s.default) is None, s.name
    p = SafetyParams()
    assert (p.following_error_limit_m, p.current_saturation_limit_s, p.feedback_stale_periods,
            p.stop_deceleration_m_s2, p.stop_hold_s) == (1e-3, 0.05, 5, 2.0, 0.05)
    lim = MotionLimits()
    plant = WorktableParams()
    assert (lim.x.stroke_min_m, lim.x.stroke_max_m) == (plant.x.stroke_min_m, plant.x.stroke_max_m)
    assert ((lim.max_velocity_m_s, lim.max_acceleration_m_s2, lim.start_tolerance_m)
            == (0.5, 5.0, 1e-5))
    plant.y.stroke_max_m = 0.05
    lim = MotionLimits.from_worktable(plant, max_velocity_m_s=0.2)
    assert lim.y.stroke_max_m == 0.05 and lim.max_velocity_m_s == 0.2


# ---------------------------------------------------------------------------- fault rules

def test_following_error_fault_at_the_exact_sample_the_limit_is_crossed():
    mon = FaultMonitor(SafetyParams(), TS)
    # Exactly at the limit is allowed; the next float above is not.
    assert mon.check_feedback(0, (1e-3, 0.0), (0.0, 0.0), (0.0, 0.0)) is None
    fault = mon.check_feedback(1, (0.0, 0.0), (0.0, np.nextafter(1e-3, 1.0)), (0.0, 0.0))
    assert fault.axis == 'y'

    prog = _hold_program()
    servo = _servo(prog, SafetyParams())
    for k in range(200):
        px, vx, py, vy = _perfect(servo, k)
        err = (k + 0.5) * 1e-5          # 0.995 mm at k = 99, 1.005 mm at k = 100
        servo.step(px - err, vx, py, vy)
        if k < 100:
            assert servo.fault is None
        else:
            f = servo.fault
            assert (f.code, f.sample_index, f.axis) == (FOLLOWING_ERROR, 100, 'x')
    # Latched: the first cause stays, the servo stopped the program.
    assert servo.aborted and servo.fault.sample_index == 100


def test_current_saturation_timing():
    mon = FaultMonitor(SafetyParams(), TS)       # 0.05 s = 50 samples tolerated
    lim = (15.0, 15.0)
    for k in range(50):                           # 50 saturated, one not, 50 more: no fault
        assert mon.check_current(k, (15.0, 0.0), lim) is None
    assert mon.check_current(50, (14.9, 0.0), lim) is None
    for k in range(51, 101):
        assert mon.check_current(k, (0.0, -15.0), lim) is None
    f = mon.check_current(101, (-15.0, -15.0), lim)
    # y saturated from sample 51: its 51st saturated sample (51 ms > 50 ms) is sample 101.
    assert (f.code, f.sample_index, f.axis) == (CURRENT_SATURATION, 101, 'y')

    # In the servo: a velocity feedback 1 m/s below the command saturates x from sample 20.
    servo = _servo(_hold_program(), SafetyParams())
    for k in range(100):
        px, vx, py, vy = _perfect(servo, k)
        ix, _ = servo.step(px, vx - (1.0 if k >= 20 else 0.0), py, vy)
        if 20 <= k <= 70:
            assert ix == 15.0
        if k < 70:
            assert servo.fault is None, k
        if k == 70:
            assert (servo.fault.code, servo.fault.sample_index) == (CURRENT_SATURATION, 70)
            assert ix == 15.0      # computed before detection and within the limit: sent
    assert servo.aborted


@pytest.mark.parametrize('bad, axis', [((math.nan, 0.0, 0.0, 0.0), 'x'),
                                       ((0.0, 0.0, 0.0, math.inf), 'y'),
                                       ((0.0, -math.inf, math.nan, 0.0), 'x')])
def test_non_finite_feedback_is_a_category_0_fault(bad, axis):
    servo = _servo(_hold_program(), SafetyParams())
    for k in range(30):
        servo.step(*_perfect(servo, k))
    out = servo.step(*bad)
    f = servo.fault
    assert (f.code, f.sample_index, f.axis, f.stop_category) == (FEEDBACK_NOT_FINITE, 30, axis, 0)
    # No current from a bad sample: off at once, and the host sees the sample.
    assert out == (0.0, 0.0) and not servo.amplifiers_enabled and servo.finished
    rec = servo.record()
    assert len(rec) == 31
    assert rec.get('x', 'current_command_A')[30] == 0.0 == rec.get('y', 'current_command_A')[30]
    assert not np.isfinite([rec.get('x', 'position_feedback_m')[30],
                            rec.get('x', 'velocity_feedback_m_s')[30],
                            rec.get('y', 'position_feedback_m')[30],
                            rec.get('y', 'velocity_feedback_m_s')[30]]).all()
    # Further samples: zero currents, nothing more logged.
    assert servo.step(0.0, 0.0, 0.0, 0.0) == (0.0, 0.0) and len(servo.record()) == 31


def test_stale_feedback_rule_and_amplifiers_off_without_a_sample():
    mon = FaultMonitor(SafetyParams(), TS)
    assert mon.report_stale_feedback(5) is None       # 5 periods old: still tolerated
    assert mon.report_stale_feedback(6).code == STALE_FEEDBACK
    servo = _servo(_hold_program(), SafetyParams())
    for k in range(10):
        servo.step(*_perfect(servo, k))
    assert servo.report_stale_feedback(0) is None and servo.amplifiers_enabled
    f = servo.report_stale_feedback(6)
    assert (f.code, f.sample_index, f.stop_category) == (STALE_FEEDBACK, 10, 0)
    # The node may send zero currents at once, without waiting for a sample.
    assert not servo.amplifiers_enabled and servo.finished and servo.aborted
    assert servo.reset_fault() is not None             # still stale
    servo.report_stale_feedback(0)
    assert servo.reset_fault() is None and servo.fault is None


# ---------------------------------------------------------------------------- the stop

def test_controlled_stop_known_answers():
    p = SafetyParams(stop_deceleration_m_s2=2.0, stop_hold_s=0.01)
    stop = ControlledStop((0.01, -0.02), (0.03, -0.04), p, TS, offset=1)
    # y is the fastest: 0.04 m/s at 2 m/s^2, T = 20 ms; x brakes at 1.5 m/s^2 along the
    # line of motion, so both stand still together.
    assert stop.stop_time_s == pytest.approx(0.02)
    assert stop.stop_position_m == pytest.approx((0.01 + 0.03 * 0.01, -0.02 - 0.04 * 0.01))
    assert stop.standstill_index == 19 and len(stop) == 29     # then 10 samples of hold
    pos, vel, acc, on = stop.as_arrays()
    t = (np.arange(19) + 1) * TS
    assert np.allclose(vel[:19, 1], -0.04 + 2.0 * t, rtol=0, atol=1e-15)
    assert np.allclose(pos[:19, 0], 0.01 + 0.03 * t - 0.75 * t ** 2, rtol=0, atol=1e-15)
    assert np.allclose(np.diff(vel[:20, 1]), 2.0 * TS, rtol=1e-9) and np.all(acc[:19, 1] == 2.0)
    assert np.all(acc[:19, 0] == -1.5)
    assert np.all(vel[19:] == 0.0) and np.all(pos[19:] == stop.stop_position_m)
    assert on[:29].all() and not on[29]
    # Already at rest, no hold: off at the first sample.
    assert len(ControlledStop((0.0, 0.0), (0.0, 0.0), SafetyParams(stop_hold_s=0.0), TS)) == 0


def test_emergency_stop_next_step_ramp_at_the_set_deceleration_then_power_off():
    d = 0.5
    prog = s_curve('x', acceleration_m_s2=0.5, velocity_m_s=0.1, distance_m=0.05)
    plant, servo = _machine(prog, SafetyParams(stop_deceleration_m_s2=d))
    k_stop = 350                                          # cruising at 0.1 m/s
    for k in range(len(prog)):
        if k == k_stop:
            servo.emergency_stop('operator')
        plant.step(*servo.step(*plant.measure()))
        if servo.finished:
            break
    f = servo.fault
    assert (f.code, f.sample_index, f.stop_category) == (EMERGENCY_STOP, k_stop, 1)
    rec = servo.record()
    v = rec.get('x', 'velocity_command_m_s')
    v0 = v[k_stop - 1]
    assert v0 == pytest.approx(0.1)
    n_ramp = 199                                          # T = 0.2 s: samples with v > 0
    ramp = v[k_stop - 1:k_stop + n_ramp + 1]
    assert np.allclose(np.diff(ramp), -d * TS, rtol=0, atol=1e-12)   # slope = deceleration
    assert v[k_stop + n_ramp] == 0.0 and np.all(v[k_stop + n_ramp:] == 0.0)
    assert np.all(rec.get('x', 'acceleration_command_m_s2')[k_stop:k_stop + n_ramp] == -d)
    p_stop = rec.get('x', 'position_command_m')[k_stop - 1] + v0 ** 2 / (2 * d)
    assert rec.get('x', 'position_command_m')[-1] == pytest.approx(p_stop, abs=1e-12)
    # Hold 50 samples with amplifiers on, then one logged sample with zero currents.
    off = k_stop + n_ramp + 50
    assert len(rec) == off + 1 and servo.finished and not servo.amplifiers_enabled
    cur = rec.get('x', 'current_command_A')
    assert cur[off] == 0.0 and rec.get('y', 'current_command_A')[off] == 0.0
    assert np.all(cur[off - 50:off] != 0.0)
    # Under control: the table follows the stop closely; y never moves; no pulses.
    err = rec.tracking_error_m('x')[k_stop:off]
    assert np.max(np.abs(err)) < 20e-6
    assert np.all(rec.get('y', 'velocity_command_m_s')[k_stop:] == 0.0)
    assert np.all(rec.get('x', 'velocity_pulse_m_s')[k_stop:] == 0.0)
    for _ in range(300):
        plant.step(*servo.step(*plant.measure()))
    assert abs(plant.axes[0].vt) < 1e-9 and abs(plant.axes[0].xt - p_stop) < 10e-6


def test_two_axis_stop_stays_on_the_line_of_motion():
    prog = circle(0.005, mm_min_to_m_s(3000))
    d = 1.0
    plant, servo = _machine(prog, SafetyParams(stop_deceleration_m_s2=d), mode='dob',
                            observer=(300.0, 300.0))
    k_stop = 400
    for k in range(len(prog)):
        if k == k_stop:
            servo.emergency_stop('test')
        plant.step(*servo.step(*plant.measure()))
        if servo.finished:
            break
    rec = servo.record()
    vx, vy = rec.get('x', 'velocity_command_m_s'), rec.get('y', 'velocity_command_m_s')
    v0 = np.array([vx[k_stop - 1], vy[k_stop - 1]])
    stop = servo.controlled_stop
    n = stop.standstill_index
    assert n == math.ceil(np.max(np.abs(v0)) / d / TS - 1) and n > 5
    dv = np.diff(np.column_stack((vx, vy))[k_stop - 1:k_stop + n], axis=0)
    # The fastest axis at d, the other in proportion: both reach standstill together.
    fast = int(np.argmax(np.abs(v0)))
    assert np.allclose(np.abs(dv[:, fast]), d * TS, rtol=1e-9)
    assert np.allclose(dv[:, 1 - fast], dv[:, fast] * v0[1 - fast] / v0[fast], rtol=1e-9)
    assert np.all(vx[k_stop + n:] == 0.0) and np.all(vy[k_stop + n:] == 0.0)
    assert servo.finished and not servo.amplifiers_enabled


def test_following_error_on_a_5_mm_step_trips_and_the_plant_comes_to_rest():
    prog = _step_program()
    # The validator would refuse this program; run it anyway to test the servo's rules.
    assert any('position steps' in r for r in validate_program(prog, MotionLimits()))
    plant, servo = _machine(prog, SafetyParams())
    for k in range(len(prog)):
        plant.step(*servo.step(*plant.measure()))
        if servo.finished:
            break
    f = servo.fault
    assert (f.code, f.sample_index, f.axis) == (FOLLOWING_ERROR, 100, 'x')
    assert servo.aborted and servo.finished and not servo.amplifiers_enabled
    rec = servo.record()
    cur = rec.get('x', 'current_command_A')
    assert cur[-1] == 0.0 and np.max(np.abs(cur)) < 1.0    # braked from where it was: gently
    # The stop starts where the table is, not at the 5 mm command.
    assert np.all(np.abs(rec.get('x', 'position_command_m')[100:]) < 1e-5)
    for _ in range(1000):
        plant.step(*servo.step(*plant.measure()))
    ax = plant.axes[0]
    # The table at rest near where it was, the motor inside the backlash.
    # The current written in the sample before the trip still reaches the amplifier one
    # period later (the drive's command delay): about 1.5 um of travel, not more; the
    # motor then rests within the backlash (plus the screw's spring under the friction).
    assert abs(ax.vt) < 1e-9 and abs(ax.xt) < 2e-6
    assert abs(ax.xm - ax.xt) < 0.5 * ax.p.backlash_m + 1e-8


def test_a_failing_stop_escalates_to_power_off():
    servo = _servo(_hold_program(), SafetyParams())
    for k in range(20):
        servo.step(*_perfect(servo, k))
    servo.emergency_stop('test')
    for k in range(20, 25):
        servo.step(*_perfect(servo, k))
    assert servo.stopping
    assert servo.step(math.nan, 0.0, 0.0, 0.0) == (0.0, 0.0)
    assert not servo.amplifiers_enabled and servo.finished
    assert servo.fault.code == EMERGENCY_STOP                       # first-out stays
    assert [h.code for h in servo.monitor.history] == [EMERGENCY_STOP, FEEDBACK_NOT_FINITE]


# ---------------------------------------------------------------------------- latch, reset

def test_latched_until_reset_and_reset_refused_while_the_cause_persists():
    prog = _hold_program()
    servo = _servo(prog, SafetyParams())
    for k in range(10):
        servo.step(*_perfect(servo, k))
    servo.emergency_stop('button')
    assert servo.reset_fault() is not None          # not yet executed: still to stop
    servo.step(*_perfect(servo, 10))
    assert servo.stopping and 'still running' in servo.reset_fault()
    for _ in range(60):
        servo.step(0.0, 0.0, 0.0, 0.0)
    assert servo.finished and servo.fault.code == EMERGENCY_STOP     # latched
    with pytest.raises(ValueError, match='reset it'):
        servo.load(prog)
    assert servo.reset_fault() is None and servo.fault is None
    servo.load(prog)
    assert servo.amplifiers_enabled and not servo.aborted and not servo.finished

    # Non-finite feedback: refused while it stays, accepted once it is finite again.
    servo.step(math.nan, 0.0, 0.0, 0.0)
    for _ in range(5):
        assert servo.step(math.nan, 0.0, 0.0, 0.0) == (0.0, 0.0)
        assert 'not finite' in servo.reset_fault()
        assert servo.fault.code == FEEDBACK_NOT_FINITE
    servo.step(0.0, 0.0, 0.0, 0.0)
    assert servo.reset_fault() is None and servo.fault is None


def test_emergency_stop_works_with_the_safety_layer_off():
    servo = _servo(_hold_program(), safety=None)
    assert servo.fault is None and servo.monitor is None
    servo.step(*_perfect(servo, 0))
    servo.emergency_stop('button')
    for _ in range(100):
        servo.step(0.0, 0.0, 0.0, 0.0)
    assert servo.finished and not servo.amplifiers_enabled
    assert servo.fault.code == EMERGENCY_STOP


# ---------------------------------------------------------------------------- no fault

@pytest.mark.parametrize('mode', ['none', 'dob', 'pulse'])
def test_fault_free_run_is_bit_identical_with_and_without_safety(mode):
    prog = circle(0.005, mm_min_to_m_s(1000))
    fns = PulseFunctions.constant(0.002, 0.01) if mode == 'pulse' else None
    obs = (300.0, 300.0) if mode == 'dob' else (0.0, 0.0)
    recs = []
    for safety in (None, SafetyParams()):
        plant, servo = _machine(prog, safety, mode=mode, functions=fns, observer=obs)
        for _ in range(len(prog)):
            plant.step(*servo.step(*plant.measure()))
        assert servo.finished and servo.fault is None and not servo.aborted
        recs.append(servo.record())
    a, b = recs
    assert a.columns.keys() == b.columns.keys()
    for name in a.columns:
        assert np.array_equal(a.columns[name], b.columns[name]), name
    assert a.reversals == b.reversals and len(a.reversals) > 0


# ---------------------------------------------------------------------------- programs

LIMITS = MotionLimits()


def _with(program, **arrays):
    """Return a copy of ``program`` with arrays swapped after construction: a corrupted program."""
    bad = copy.copy(program)
    for name, value in arrays.items():
        object.__setattr__(bad, name, value)
    return bad


def test_valid_programs_are_accepted():
    for prog in (circle(0.025, mm_min_to_m_s(3000)), sinusoid(0.02),
                 s_curve('y', acceleration_m_s2=0.03, velocity_m_s=0.03, distance_m=0.08)):
        assert validate_program(prog, LIMITS, prog.start_position_m, sample_period_s=TS) == []


def test_each_bad_program_is_refused_with_a_reason():
    good = circle(0.025, mm_min_to_m_s(1000))
    n = len(good)

    def refused(prog, text, **kw):
        reasons = validate_program(prog, LIMITS, **kw)
        assert any(text in r for r in reasons), reasons

    pos = good.position_m.copy()
    pos[7, 1] = math.nan
    refused(_with(good, position_m=pos), 'position_m at sample 7, axis y')
    t = good.time_s.copy()
    t[5] = t[4]
    refused(_with(good, time_s=t), 'strictly increasing')
    t = good.time_s.copy()
    t[5] += 0.3e-3
    refused(_with(good, time_s=t), 'not uniform')
    refused(_with(good, velocity_m_s=good.velocity_m_s[:-1]), 'shape')
    refused(None, 'not a motion program')
    refused(circle(0.025, 0.01, center_m=(0.14, 0.0)), 'x leaves the stroke')
    refused(circle(0.025, 0.01, center_m=(0.0, -0.14)), 'y leaves the stroke')
    vel = good.velocity_m_s.copy()
    vel[100, 0] = 0.6
    refused(MotionProgram('v', TS, good.time_s, good.position_m, vel, good.acceleration_m_s2),
            'x velocity command 0.6 m/s at sample 100')
    acc = good.acceleration_m_s2.copy()
    acc[100, 1] = -6.0
    refused(MotionProgram('a', TS, good.time_s, good.position_m, good.velocity_m_s, acc),
            'y acceleration command')
    refused(_step_program(), 'x position steps by 0.005 m between samples 99 and 100')
    pos = good.position_m.copy()
    pos[200:, 0] += 1e-5        # a 10 um jump: 10 mm/s is slow enough, 10 m/s^2 is not
    refused(MotionProgram('jerk', TS, good.time_s, pos, good.velocity_m_s, good.acceleration_m_s2),
            'second difference')
    moving = from_points([0.0, 0.001, 0.002], [[0, 0], [1e-4, 0], [2e-4, 0]],
                         [[0.1, 0], [0.1, 0], [0.1, 0]])
    refused(moving, 'x does not start at rest')
    refused(moving, 'x does not end at rest')
    refused(good, 'the program starts at x', start_position_m=good.start_position_m + [2e-5, 0])
    assert validate_program(good, LIMITS, good.start_position_m + [0.9e-5, -0.9e-5]) == []
    refused(good, 'tolerance 1e-06', start_position_m=good.start_position_m + [2e-6, 0],
            start_tolerance_m=1e-6)
    refused(good, 'machine position of y', start_position_m=(0.0, math.nan))
    refused(good, 'servo period', sample_period_s=0.5e-3)
    assert validate_program(good, MotionLimits(max_duration_s=1.0))[0].startswith('program lasts')
    assert n > 0


programs = st.one_of(
    st.builds(lambda r, f, cx, cy, ccw: circle(r, mm_min_to_m_s(f), center_m=(cx, cy), ccw=ccw),
              st.floats(0.002, 0.05), st.floats(100.0, 3000.0), st.floats(-0.09, 0.09),
              st.floats(-0.09, 0.09), st.booleans()),
    st.builds(lambda a, th, x, d: sinusoid(a, half_period_s=th, start_m=(x, -x), direction=d),
              st.floats(0.001, 0.5), st.floats(0.05, 0.5), st.floats(-0.1, 0.1),
              st.sampled_from([1, -1])),
)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(prog=programs)
def test_random_valid_programs_inside_the_limits_are_accepted(prog):
    assert validate_program(prog, LIMITS, prog.start_position_m, sample_period_s=TS) == []


@settings(max_examples=80, deadline=None, derandomize=True)
@given(prog=programs, which=st.sampled_from(['time_s', 'position_m', 'velocity_m_s',
                                             'acceleration_m_s2']),
       where=st.floats(0.0, 1.0), axis=st.integers(0, 1),
       value=st.sampled_from([math.nan, math.inf, -math.inf]))
def test_non_finite_anywhere_is_refused(prog, which, where, axis, value):
    arr = np.array(getattr(prog, which), dtype=float)
    i = int(where * (len(prog) - 1))
    if arr.ndim == 1:
        arr[i] = value
    else:
        arr[i, axis] = value
    reasons = validate_program(_with(prog, **{which: arr}), LIMITS)
    assert len(reasons) == 1 and 'non-finite' in reasons[0], reasons
    assert f'{which} at sample {i}' in reasons[0]


@settings(max_examples=60, deadline=None, derandomize=True)
@given(prog=programs, axis=st.integers(0, 1), upper=st.booleans(),
       excess=st.floats(1e-7, 1.0))
def test_positions_beyond_the_stroke_are_refused(prog, axis, upper, excess):
    name = 'xy'[axis]
    stroke = LIMITS.axis(name)
    pos = prog.position_m.copy()
    col = pos[:, axis]
    shift = (stroke.stroke_max_m + excess - col.max()) if upper else (
        stroke.stroke_min_m - excess - col.min())
    pos[:, axis] = col + shift
    shifted = MotionProgram(prog.name, TS, prog.time_s, pos, prog.velocity_m_s,
                            prog.acceleration_m_s2)
    reasons = validate_program(shifted, LIMITS)
    assert any(r.startswith(f'{name} leaves the stroke') for r in reasons), reasons


# ---------------------------------------------------------------------------- points

def _points(n=5, dt=0.01):
    t = [i * dt for i in range(n)]
    pos = [[1e-4 * i, -1e-4 * i] for i in range(n)]
    return t, pos


def test_valid_points_are_accepted_in_either_joint_order():
    t, pos = _points()
    vel = [[0.0, 0.0]] * len(t)
    assert validate_points(['x', 'y'], t, pos) == []
    assert validate_points(('y', 'x'), t, pos, vel, vel) == []
    assert validate_points(['x', 'y'], t, pos, [[]] * len(t), []) == []   # ROS: empty = none


def test_each_bad_point_list_is_refused_with_a_reason():
    t, pos = _points()
    n = len(t)

    def refused(text, names=('x', 'y'), times=t, positions=pos, vel=None, acc=None, **kw):
        reasons = validate_points(names, times, positions, vel, acc, **kw)
        assert any(text in r for r in reasons), reasons

    refused('no joint names', names=[])
    refused('duplicate joint names: x', names=['x', 'x'])
    refused('unknown joint names: z', names=['x', 'z'])
    refused('missing joints: y', names=['x'], positions=[[p[0]] for p in pos])
    refused('joint names must be strings', names=[1, 2])
    refused('no points', times=[], positions=[])
    refused('at least 2 points', times=[0.0], positions=[[0.0, 0.0]])
    refused('positions: 4 points for 5 times', positions=pos[:4])
    refused('point 2 has 1', positions=pos[:2] + [[0.0]] + pos[3:])
    refused('first at point 3', positions=pos[:3] + [[0.0, math.nan]] + pos[4:])
    refused('velocities: 1 non-finite', vel=[[0.0, 0.0]] * 4 + [[math.inf, 0.0]])
    refused('every point or none', vel=[[0.0, 0.0]] * 4 + [[]])
    refused('accelerations given without velocities', acc=[[0.0, 0.0]] * n)
    refused('times: non-finite value at point 2', times=[0.0, 0.01, math.nan, 0.03, 0.04])
    refused('increase strictly: point 3', times=[0.0, 0.01, 0.02, 0.02, 0.04])
    refused('increase strictly: point 2', times=[0.0, 0.02, 0.01, 0.03, 0.04])
    refused('first point must be at time 0', times=[0.01 + x for x in t])
    refused('longer than 1.0 s', times=[x * 100 for x in t], max_duration_s=1.0)
    refused('times: not numbers', times=['a'] * n)
    refused('positions: not numbers', positions=[['a', 'b']] * n)
    refused('positions: missing', positions=None)


junk = st.one_of(st.none(), st.integers(-3, 3), st.text(max_size=3),
                 st.lists(st.one_of(st.floats(), st.text(max_size=2), st.none()), max_size=4))


@settings(max_examples=200, deadline=None, derandomize=True)
@given(names=st.one_of(junk, st.lists(st.sampled_from(['x', 'y', 'z']), max_size=3)),
       times=st.one_of(junk, st.lists(st.floats(allow_nan=True), max_size=4)),
       positions=st.one_of(junk, st.lists(st.lists(st.floats(allow_nan=True), max_size=3),
                                          max_size=4)),
       vel=junk)
def test_points_check_never_raises_and_agrees_with_interpolation(names, times, positions, vel):
    reasons = validate_points(names, times, positions, vel, None)
    assert isinstance(reasons, list) and all(isinstance(r, str) for r in reasons)
    if not reasons:
        # Whatever it accepts, from_points interpolates (the node relies on it).
        v = None if not vel or all(len(r) == 0 for r in vel) else vel
        from_points(times, positions, v, None, sample_period_s=TS)


@settings(max_examples=100, deadline=None, derandomize=True)
@given(n=st.integers(2, 6), which=st.sampled_from(['times', 'positions', 'velocities']),
       i=st.integers(0, 5), j=st.integers(0, 1),
       value=st.sampled_from([math.nan, math.inf, -math.inf]))
def test_non_finite_points_anywhere_are_refused(n, which, i, j, value):
    t, pos = _points(n)
    vel = [[0.0, 0.0] for _ in range(n)]
    i = i % n
    if which == 'times':
        t[i] = value
    elif which == 'positions':
        pos[i][j] = value
    else:
        vel[i][j] = value
    reasons = validate_points(['x', 'y'], t, pos, vel)
    assert any('non-finite' in r for r in reasons), reasons


def test_stale_feedback_during_a_controlled_stop_powers_off_at_once():
    servo = _servo(_hold_program(), SafetyParams())
    for k in range(10):
        servo.step(*_perfect(servo, k))
    servo.emergency_stop('button')
    servo.step(*_perfect(servo, 10))
    assert servo.stopping
    servo.report_stale_feedback(6)
    assert not servo.amplifiers_enabled and servo.finished
    assert servo.fault.code == EMERGENCY_STOP
    assert servo.step(*_perfect(servo, 11)) == (0.0, 0.0)       # the off sample, logged
    assert len(servo.record()) == 12
