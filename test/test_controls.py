"""The four controls' laws (core/controls.py): hand-computed cases, refusals, the planning."""
import dataclasses
import math

from cnc_friction.core import controls, controls_fit, modes
from cnc_friction.core.compensation import (AxisCompensator, compensation_refusal,
                                            CompensationParams)
from cnc_friction.core.controls import (FagorParams, HeidenhainParams, IsgParams,
                                        SinumerikParams)
import numpy as np
import pytest

TS = 1.0e-3


def sinumerik(**kw):
    base = {'FRICT_COMP_CONST_MAX_mm_min': 60.0, 'FRICT_COMP_CONST_MIN_mm_min': 30.0,
            'FRICT_COMP_TIME_s': 0.01, 'FRICT_COMP_ACCEL1_m_s2': 0.01,
            'FRICT_COMP_ACCEL2_m_s2': 0.02, 'FRICT_COMP_ACCEL3_m_s2': 0.04}
    base.update(kw)
    return SinumerikParams(**base)


@pytest.mark.parametrize('a, dn', [(0.005, 30.0),    # a < a1: 60 * 0.005 / 0.01
                                   (0.015, 60.0),    # a1 <= a <= a2: dn_max
                                   (0.03, 45.0),     # halfway from 60 to 30
                                   (0.05, 30.0)])    # a >= a3: dn_min
def test_sinumerik_characteristic_in_each_segment(a, dn):
    assert controls.sinumerik_amplitude_mm_min(sinumerik(), a) == pytest.approx(dn, rel=1e-12)
    # at the break points themselves: continuous
    p = sinumerik()
    for x, v in ((0.01, 60.0), (0.02, 60.0), (0.04, 30.0)):
        assert controls.sinumerik_amplitude_mm_min(p, x) == pytest.approx(v)


def test_sinumerik_pulse_decays_with_its_one_time_constant():
    p = sinumerik()
    # 60 mm/min = 1 mm/s; one time constant later 1/e of it, in the new direction
    assert controls.sinumerik_pulse_m_s(p, 0.015, -1, 0.01) == pytest.approx(-1e-3 / math.e)
    assert controls.sinumerik_pulse_m_s(p, 0.015, 1, 0.05) == pytest.approx(1e-3 * math.exp(-5))
    assert controls.sinumerik_pulse_m_s(p, 0.015, 1, 0.0501) == 0.0
    assert controls.sinumerik_pulse_m_s(p, 0.015, 1, 0.0) == 0.0
    off = sinumerik(FRICT_COMP_ADAPT_ENABLE=False)
    assert controls.sinumerik_amplitude_mm_min(off, 0.05) == 60.0


def simpson(f, lo, hi, n=2000):
    x = np.linspace(lo, hi, n + 1)
    y = np.array([f(t) for t in x])
    return (hi - lo) / (3 * n) * (y[0] + y[-1] + 4 * y[1:-1:2].sum() + 2 * y[2:-1:2].sum())


def test_heidenhain_pulse_area_is_comp_strength():
    p = HeidenhainParams(compStrength_mm=0.04, compWidth_s=0.04)
    area = simpson(lambda t: controls.heidenhain_pulse_m_s(p, 0.05, 1, t), -0.02, 0.02)
    assert area == pytest.approx(0.04e-3, rel=1e-9)      # a parabola: Simpson is exact
    # maximum 1.5 S / W at the reversal with no offset
    assert controls.heidenhain_pulse_m_s(p, 0.05, 1, 0.0) == pytest.approx(1.5e-3)
    # offset 60 mm/min = 1 mm/s at a = 0.1 m/s^2: the maximum 10 ms after the reversal
    q = dataclasses.replace(p, compTimeOffset_mm_min=60.0)
    assert controls.heidenhain_centre_s(q, 0.1) == pytest.approx(0.01)
    assert controls.heidenhain_pulse_m_s(q, 0.1, -1, 0.01) == pytest.approx(-1.5e-3)
    assert controls.heidenhain_pulse_m_s(q, 0.1, 1, 0.01 + 0.021) == 0.0


def test_heidenhain_linear_correction():
    p = HeidenhainParams(compStrength_mm=0.04, compRefAcc_m_s2=0.05, compFFAdjust_mm=0.02)
    assert controls.heidenhain_strength_mm(p, 0.05) == pytest.approx(0.04)
    assert controls.heidenhain_strength_mm(p, 0.025) == pytest.approx(0.05)
    assert controls.heidenhain_strength_mm(p, 0.0) == pytest.approx(0.06)
    assert controls.heidenhain_strength_mm(p, 1.0) == 0.0     # never a negative area
    no_ref = dataclasses.replace(p, compRefAcc_m_s2=0.0)
    assert controls.heidenhain_strength_mm(no_ref, 0.01) == 0.04


def test_fagor_two_shapes():
    rect = FagorParams(BAKANOUT_mm_min=60.0, BAKTIME_ms=40.0, ACTBAKAN_exponential=False)
    assert controls.fagor_pulse_m_s(rect, 1, 0.001) == pytest.approx(1e-3)
    assert controls.fagor_pulse_m_s(rect, -1, 0.04) == pytest.approx(-1e-3)
    assert controls.fagor_pulse_m_s(rect, 1, 0.041) == 0.0
    exp = dataclasses.replace(rect, ACTBAKAN_exponential=True)
    assert controls.fagor_pulse_m_s(exp, 1, 0.04) == pytest.approx(1e-3 / math.e)
    assert controls.fagor_pulse_m_s(exp, 1, 0.2) == pytest.approx(1e-3 * math.exp(-5))
    assert controls.fagor_pulse_m_s(exp, 1, 0.201) == 0.0


def test_isg_table_build_up_look_ahead_and_delay():
    p = IsgParams(table_velocities_mm_min=[0.0, 600.0, 1200.0],
                  table_currents_A=[0.1, 0.2, 0.4], P_COMP_00043_build_up_travel_0_1um=20,
                  P_COMP_00044_lookahead_cycles=2, P_COMP_00058_delay_cycles=3)
    assert controls.isg_table_current_A(p, -0.015) == pytest.approx(0.3)   # 900 mm/min
    assert controls.isg_table_current_A(p, 1.0) == pytest.approx(0.4)      # held beyond
    # 1 um of the 2 um build-up: half; the new direction's sign
    assert controls.isg_current_A(p, 0.015, -1, 1e-6, 5, None) == pytest.approx(-0.15)
    assert controls.isg_current_A(p, 0.015, 1, 1.0, 5, 1) == pytest.approx(0.3 / 3)
    assert controls.isg_current_A(p, 0.015, 1, 1.0, 2, None) == 0.0        # still delayed
    assert controls.isg_table_current_A(dataclasses.replace(
        p, table_velocities_mm_min=[], table_currents_A=[]), 0.01) == 0.0


@pytest.mark.parametrize('control, field, value, words', [
    ('sinumerik', 'FRICT_COMP_TIME_s', 2.0, 'above the maximum 1.0'),
    ('sinumerik', 'FRICT_COMP_ACCEL2_m_s2', 0.01, 'a1 < a2 < a3'),     # a1 = a2
    ('sinumerik', 'FRICT_COMP_ACCEL3_m_s2', 0.015, 'a1 < a2 < a3'),    # a2 > a3
    ('fagor', 'BAKTIME_ms', 150.0, 'above the maximum 100.0'),
    ('heidenhain', 'compWidth_s', 0.0, 'below the minimum 0.001'),
    ('isg', 'table_currents_A', [0.1], 'as many currents as velocities'),
    ('isg', 'table_velocities_mm_min', [0.0, 0.0], 'increasing'),
])
def test_refusals_name_the_range(control, field, value, words):
    base = {'sinumerik': sinumerik(), 'heidenhain': HeidenhainParams(),
            'fagor': FagorParams(), 'isg': IsgParams()}[control]
    bad = dataclasses.replace(base, **{field: value})
    reason = controls.refusal(control, bad)
    assert reason is not None and words in reason
    assert controls.refusal(control, base) is None
    comp = dataclasses.replace(CompensationParams(mode=control), **{control: bad})
    assert words in compensation_refusal(comp)
    with pytest.raises(ValueError, match='a1 < a2' if 'a1' in words else '.'):
        AxisCompensator('x', comp, TS)


def reversal_program(a=0.03, n=200, k0=100):
    # x = -a/2 (t - t0)^2 about t0 between samples: a smooth reversal at a
    t = (np.arange(n) - k0 + 0.5) * TS
    return -0.5 * a * t * t


def test_the_planned_pulse_is_the_law_at_the_reversal():
    a = 0.03
    p = reversal_program(a)
    comp = CompensationParams(mode='sinumerik', sinumerik=sinumerik())
    c = AxisCompensator('x', comp, TS)
    c.reset(p[0])
    c.prepare(p, np.full(p.size, -a))
    out = [c.update(k, x)[0] for k, x in enumerate(p)]
    k = c.last_reversal[0]
    assert c.last_reversal[1] == -1 and c.last_reversal[2] == pytest.approx(a)
    assert out[k - 1] == 0.0
    for j in (0, 5, 20):
        want = controls.sinumerik_pulse_m_s(comp.sinumerik, a, -1, (j + 1) * TS)
        assert out[k + j] == pytest.approx(want, rel=1e-12)


def test_heidenhain_starts_before_its_reversal():
    a = 0.03
    p = reversal_program(a)
    # -18 mm/min = -0.3 mm/s: the maximum 10 ms before the reversal, the start 30 ms before
    comp = CompensationParams(mode='heidenhain', heidenhain=HeidenhainParams(
        compTimeOffset_mm_min=-18.0, compWidth_s=0.04))
    c = AxisCompensator('x', comp, TS)
    c.reset(p[0])
    c.prepare(p, np.full(p.size, -a))
    out = np.array([c.update(k, x)[0] for k, x in enumerate(p)])
    k = c.last_reversal[0]
    # t = (j - k + 1) Ts: the parabola spans -30 ms < t < 10 ms (its ends at zero)
    assert not out[:k - 31].any() and abs(out[k - 31]) < 1e-15 and out[k - 30] < 0.0
    assert np.argmin(out) == k - 1 - 10
    assert out.sum() * TS == pytest.approx(-0.04e-3, rel=2e-3)   # the area, sampled


def test_the_laws_are_rows_of_the_mode_table():
    assert modes.modes_of_kind(modes.CONTROL_LAW) == ('sinumerik', 'heidenhain', 'fagor', 'isg')
    for name in modes.modes_of_kind(modes.CONTROL_LAW):
        m = modes.mode(name)
        assert not m.learned and m.compensates
        specs = modes.parameter_specs(name)
        assert any(s.name.startswith(f'compensation.{name}.') for s in specs)
    assert modes.mode('isg').adds == modes.CURRENT_FEEDFORWARD
    assert modes.mode('sinumerik').adds == modes.VELOCITY_PULSE


# -- fitted to learned functions (core/controls_fit.py) ----------------------------------
def test_fit_characteristic_recovers_a_characteristic_through_its_points():
    cand = np.geomspace(0.001, 0.24, 18)
    p = sinumerik(FRICT_COMP_ACCEL1_m_s2=float(cand[3]), FRICT_COMP_ACCEL2_m_s2=float(cand[7]),
                  FRICT_COMP_ACCEL3_m_s2=float(cand[12]))
    a = np.geomspace(0.0015, 0.2, 30)
    dn = [controls.sinumerik_amplitude_mm_min(p, x) for x in a]
    a1, a2, a3, dmax, dmin = controls_fit.fit_characteristic(a, dn, 0.001, 0.24)
    q = dataclasses.replace(p, FRICT_COMP_ACCEL1_m_s2=a1, FRICT_COMP_ACCEL2_m_s2=a2,
                            FRICT_COMP_ACCEL3_m_s2=a3, FRICT_COMP_CONST_MAX_mm_min=dmax,
                            FRICT_COMP_CONST_MIN_mm_min=dmin)
    assert [controls.sinumerik_amplitude_mm_min(q, x) for x in a] == pytest.approx(dn, abs=1e-9)


def law_targets(control, p, grid):
    t = controls_fit._times(TS)
    return np.array([[controls.pulse_m_s(control, p, a, 1, t) for a in grid]])


def test_a_law_fitted_to_its_own_pulses_comes_back():
    grid = controls_fit.acceleration_grid(0.002, 0.12)
    fagor = FagorParams(BAKANOUT_mm_min=60.0, BAKTIME_ms=40.0, ACTBAKAN_exponential=False)
    got = controls_fit.fit_fagor(law_targets('fagor', fagor, grid), grid, TS)
    assert got.BAKTIME_ms == 40.0 and not got.ACTBAKAN_exponential
    assert got.BAKANOUT_mm_min == pytest.approx(60.0, rel=1e-9)
    tau = float(np.geomspace(0.001, 0.15, 60)[30])        # a time constant of the fit's grid
    s = sinumerik(FRICT_COMP_ADAPT_ENABLE=False, FRICT_COMP_TIME_s=tau)
    got, (a_pts, dn_pts) = controls_fit.fit_sinumerik(law_targets('sinumerik', s, grid), grid, TS)
    assert got.FRICT_COMP_TIME_s == pytest.approx(tau) and dn_pts == pytest.approx(60.0)
    w = float(np.geomspace(0.005, 0.3, 30)[18])
    h = HeidenhainParams(compStrength_mm=0.04, compWidth_s=w, compTimeOffset_mm_min=10.0,
                         compRefAcc_m_s2=0.01, compFFAdjust_mm=0.002)   # S > 0 on the grid
    got = controls_fit.fit_heidenhain(law_targets('heidenhain', h, grid), grid, TS, 0.01)
    assert (got.compWidth_s, got.compTimeOffset_mm_min) == pytest.approx((w, 10.0))
    assert (got.compStrength_mm, got.compFFAdjust_mm) == pytest.approx((0.04, 0.002), abs=1e-9)
    assert controls_fit.residual('heidenhain', got, law_targets('heidenhain', h, grid), grid,
                                 TS) < 1e-12


def test_isg_from_the_feed_forward():
    grid = controls_fit.acceleration_grid(0.002, 0.12)
    swing, build = (lambda a: 0.2), (lambda a: 2.0e-6)
    p = controls_fit.fit_isg([(swing, build)], grid, 0.025, points=4)
    # v = sqrt(a R): 0.002 m/s^2 on R = 25 mm is 7.07 mm/s = 424.26 mm/min
    assert p.table_velocities_mm_min[0] == pytest.approx(424.264, abs=1e-3)
    assert p.table_currents_A == pytest.approx([0.1] * 4)
    assert controls.refusal('isg', p) is None
    r1 = controls_fit.ramp_for_exponential(1.0e-6)
    assert controls_fit.ramp_for_exponential(3.0e-6) == pytest.approx(3 * r1, rel=1e-9)
    assert 1.0e-6 < r1 < 6.0e-6 and controls_fit.ramp_for_exponential(0.0) == 0.0


def test_the_bracket_search_driver_finds_a_known_minimum():
    from cnc_friction.experiments.controls import minimise
    x, v = minimise(lambda x: (x - 3.0) ** 2 + 1.0, 1.0, 0.5, 0.0, 10.0, 0.01)
    assert x == pytest.approx(3.0, abs=0.02) and v == pytest.approx(1.0, abs=1e-3)


# -- cnc-friction export -------------------------------------------------------------------
def test_export_names_numbers_units_and_flags_the_unverified(tmp_path):
    from cnc_friction.cli.common import CliError
    from cnc_friction.cli.export_cmd import export_document
    import json
    values = dataclasses.asdict(sinumerik())
    report = tmp_path / 'report.json'
    report.write_text(json.dumps({'controls': {
        'machine': 'core', 'learned': {'sinumerik': values}, 'fitted': {'sinumerik': values},
        'learning': {'sinumerik': {'trials': 3, 'machine_time_s': 1.5}}},
        'settings': {'machine_changes': {'plant.seed': 3}}}))
    doc = export_document('sinumerik', None, str(report))
    rows = {r['number']: r for r in doc['parameters']}
    assert doc['how'] == 'learned' and doc['machine'] == {'machine': 'core',
                                                          'changes': {'plant.seed': 3}}
    assert rows['MD32520']['name'] == 'FRICT_COMP_CONST_MAX' and rows['MD32520']['value'] == 60.0
    assert rows['MD32540']['unit'] == 's' and not rows['MD32540']['unit_verified']
    assert rows['MD32510']['unit_verified'] and set(rows) == {
        'MD32510', 'MD32520', 'MD32530', 'MD32540', 'MD32550', 'MD32560', 'MD32570'}
    assert 'FRICT_COMP_TIME' in doc['unverified'] and 'FRICT_COMP_ADAPT_ENABLE' not in doc[
        'unverified']
    with pytest.raises(CliError, match='heidenhain was not learned in that run'):
        export_document('heidenhain', None, str(report))
    with pytest.raises(CliError, match='feedforward was not learned'):
        export_document('isg', str(tmp_path / 'none.json'), None)
    # an exported value outside the control's range is refused, not written
    values['FRICT_COMP_ACCEL2_m_s2'] = 0.001
    report.write_text(json.dumps({'controls': {'machine': 'core',
                                               'learned': {'sinumerik': values}}}))
    with pytest.raises(CliError, match='values are refused: .*a1 < a2 < a3'):
        export_document('sinumerik', None, str(report))


def test_the_cells_verdicts_from_hand_made_figures():
    from cnc_friction.experiments.controls_carried import cell_rows, summary
    keys = ['contour_error_peak_um', 'tracking_error_abs_peak_um']

    def ind(c, t):
        return {'x_contour_error_peak_um': c, 'x_tracking_error_abs_peak_um': t}
    carried = {'learned': {'fagor': {}}, 'cells': [
        {'cell': 'F1000', 'axes': ['x'], 'keys': keys,
         'modes': {'none': ind(10.0, 8.0), 'pulse': ind(2.0, 2.0),
                   'fagor fitted': ind(4.0, 3.0), 'fagor learned': ind(3.0, 3.5)}},
        {'cell': 'S1', 'axes': ['x'], 'keys': keys,
         'modes': {'none': ind(10.0, 10.0), 'pulse': ind(5.0, 5.0),
                   'fagor fitted': ind(4.0, 4.0), 'fagor learned': ind(6.0, 5.0)}}]}
    rows = {(r['cell'], r['mode']): r for r in cell_rows(carried)}
    r = rows[('F1000', 'fagor learned')]
    # peak 3.5; reductions 70 % and 56.25 %; loss against pulse max(1.0, 1.5)
    assert r['peak_um'] == 3.5 and r['min_reduction'] == pytest.approx(0.5625)
    assert r['worst_peak_loss_um'] == pytest.approx(1.5)
    s = summary(carried)['fagor']
    assert s['cells'] == 2 and s['learned_at_least_as_good_cells'] == 1
    assert s['not_as_good'][0]['cell'] == 'S1'
    assert s['worst_reduction'] == pytest.approx({'fitted': 0.6, 'learned': 0.4, 'pulse': 0.5})


# -- per-axis machine data (SINUMERIK, Fagor), the learnings' parts ------------------------
def test_a_per_axis_control_gives_the_y_axis_its_own_set():
    from cnc_friction.core.compensation import control_fields, law_params_of
    x, y = sinumerik(), sinumerik(FRICT_COMP_TIME_s=0.02)
    comp = CompensationParams(mode='sinumerik', **control_fields('sinumerik', {'x': x, 'y': y}))
    assert comp.per_axis_machine_data_ENABLE
    assert law_params_of(comp, 'sinumerik', 'x') == x and law_params_of(comp, 'sinumerik',
                                                                        'y') == y
    # the planned pulse of Y is Y's law: at a = 0.03 halfway from 60 to 30 mm/min, 45 mm/min
    # = 0.75 mm/s, decaying with Y's 20 ms (X's 10 ms would leave 0.75 exp(-2))
    a, p = 0.03, reversal_program(0.03)
    c = AxisCompensator('y', comp, TS)
    c.reset(p[0])
    c.prepare(p, np.full(p.size, -a))
    out = [c.update(k, v)[0] for k, v in enumerate(p)]
    k = c.last_reversal[0]
    assert out[k + 19] == pytest.approx(-0.75e-3 * math.exp(-1.0), rel=1e-12)
    # off: both axes take compensation.sinumerik; one set sets both sections
    off = dataclasses.replace(comp, per_axis_machine_data_ENABLE=False)
    assert law_params_of(off, 'sinumerik', 'y') == x
    assert control_fields('sinumerik', x) == {'sinumerik': x, 'sinumerik_y': x}
    assert control_fields('heidenhain', HeidenhainParams()) == {'heidenhain': HeidenhainParams()}
    # Y's set refused by name; a per-axis set for a control kept as one set refused
    bad = dataclasses.replace(comp, sinumerik_y=sinumerik(FRICT_COMP_ACCEL2_m_s2=0.01))
    assert 'compensation.sinumerik_y' in compensation_refusal(bad)
    with pytest.raises(ValueError, match='per-axis values need'):
        control_fields('heidenhain', {'x': HeidenhainParams(), 'y': HeidenhainParams()})


def test_minimise_axes_finds_each_axis_minimum_in_the_same_trials():
    from cnc_friction.experiments.controls import minimise, minimise_axes
    calls = []

    def criterion(v):
        calls.append(dict(v))
        return {'x': (v['x'] - 3.0) ** 2 + 1.0, 'y': (v['y'] - 7.0) ** 2}
    got = minimise_axes(criterion, {'x': 1.0, 'y': 5.0}, {'x': 0.5, 'y': 0.5}, 0.0, 10.0,
                        {'x': 0.01, 'y': 0.01})
    assert got['x'][0] == pytest.approx(3.0, abs=0.02) and got['x'][1] == pytest.approx(
        1.0, abs=1e-3)
    assert got['y'][0] == pytest.approx(7.0, abs=0.02)
    alone = []
    for f, c in ((lambda x: (x - 3.0) ** 2 + 1.0, 1.0), (lambda x: (x - 7.0) ** 2, 5.0)):
        n = [0]

        def counted(x, f=f, n=n):
            n[0] += 1
            return f(x)
        minimise(counted, c, 0.5, 0.0, 10.0, 0.01)
        alone.append(n[0])
    assert len(calls) == max(alone)   # one trial judges both axes


def test_the_characteristic_through_the_points_has_no_spike_between_anchors():
    from cnc_friction.experiments.controls import characteristic_through
    a = np.array([0.002, 0.01, 0.04, 0.12])
    dn = [85.2, 105.7, 105.5, 106.6]   # a learning's points (mm/min)
    a1, a2, a3, dmax, dmin = characteristic_through(a, dn)
    q = sinumerik(FRICT_COMP_ACCEL1_m_s2=a1, FRICT_COMP_ACCEL2_m_s2=a2,
                  FRICT_COMP_ACCEL3_m_s2=a3, FRICT_COMP_CONST_MAX_mm_min=dmax,
                  FRICT_COMP_CONST_MIN_mm_min=dmin)
    between = np.geomspace(0.002, 0.12, 200)
    assert max(controls.sinumerik_amplitude_mm_min(q, x) for x in between) <= max(dn) + 1.0
    # flat points: the characteristic is flat over the anchors' range
    a1, a2, a3, dmax, dmin = characteristic_through(a, [50.0] * 4)
    q = sinumerik(FRICT_COMP_ACCEL1_m_s2=a1, FRICT_COMP_ACCEL2_m_s2=a2,
                  FRICT_COMP_ACCEL3_m_s2=a3, FRICT_COMP_CONST_MAX_mm_min=dmax,
                  FRICT_COMP_CONST_MIN_mm_min=dmin)
    assert [controls.sinumerik_amplitude_mm_min(q, x) for x in between] == pytest.approx(
        [50.0] * 200, abs=1e-6)


def test_the_trials_are_judged_from_where_the_law_starts():
    from types import SimpleNamespace
    from cnc_friction.experiments.controls import lead_s, window_J_m
    # W = 100 ms, offset 0: half the parabola, 50 ms, before the reversal
    assert lead_s('heidenhain', HeidenhainParams(compWidth_s=0.1), 0.01, TS) == pytest.approx(0.05)
    # offset 60 mm/min = 1 mm/s at 0.01 m/s^2: the maximum 100 ms after, the start 50 ms after
    assert lead_s('heidenhain', HeidenhainParams(compWidth_s=0.1, compTimeOffset_mm_min=60.0),
                  0.01, TS) == 0.0
    assert lead_s('isg', IsgParams(P_COMP_00044_lookahead_cycles=3), 0.01, TS) == 0.003
    assert lead_s('sinumerik', sinumerik(), 0.01, TS) == 0.0
    e = np.zeros(100)
    e[40:50] = 2.0      # 10 samples before the reversal at k = 50
    e[50:54] = 1.0      # 4 samples from it
    rec = SimpleNamespace(sample_period_s=TS, tracking_error_m=lambda axis: e,
                          reversals_of=lambda axis: [SimpleNamespace(time_s=0.05, index=50)])
    prog = SimpleNamespace(metadata={'reversal_times_s': [[0.05]]})
    # from the reversal over Tm = 10 ms, as the cells: sqrt(4 / 10)
    assert window_J_m(rec, prog, 'x', 0.01) == pytest.approx(math.sqrt(0.4))
    # from 10 ms before: sqrt((10 * 4 + 4) / 20)
    assert window_J_m(rec, prog, 'x', 0.01, 0.01) == pytest.approx(math.sqrt(44 / 20))


def test_fitted_per_axis_follows_each_axis_learned_pulse():
    from cnc_friction.core.compensation import PulseFunctions
    from cnc_friction.core.learning import LearningSettings
    from cnc_friction.experiments.controls import fitted
    f = PulseFunctions.constant(1.0e-3, 0.04, axes=('x',))
    g = PulseFunctions.constant(2.0e-3, 0.04, axes=('y',))
    f.amplitude.update(g.amplitude)
    f.duration.update(g.duration)
    got = fitted(LearningSettings(), f, None, 0.002, TS)
    # the laws are linear in their amplitudes: Y's twice X's, the times the same
    sx, sy = got['sinumerik']['x'], got['sinumerik']['y']
    assert sy.FRICT_COMP_TIME_s == sx.FRICT_COMP_TIME_s
    assert sy.FRICT_COMP_CONST_MAX_mm_min == pytest.approx(2 * sx.FRICT_COMP_CONST_MAX_mm_min)
    fx, fy = got['fagor']['x'], got['fagor']['y']
    assert fy.BAKTIME_ms == fx.BAKTIME_ms and fy.BAKANOUT_mm_min == pytest.approx(
        2 * fx.BAKANOUT_mm_min)
    assert isinstance(got['heidenhain'], HeidenhainParams)   # one set for both axes


class _QuadraticTrials:
    """Stands in for ControlTrials: J per axis from known best areas and time constants."""

    def __init__(self, best_tau, best_area):
        from cnc_friction.core.learning import LearningSettings
        self.settings = LearningSettings()
        self.best_tau, self.best_area, self.calls = best_tau, best_area, 0

    def J_axes(self, params, accelerations):
        self.calls += len(accelerations)
        out = {}
        for axis, p in params.items():
            area = p.FRICT_COMP_CONST_MAX_mm_min * p.FRICT_COMP_TIME_s
            out[axis] = sum(1.0 + (area / self.best_area[axis] - 1.0) ** 2
                            + (p.FRICT_COMP_TIME_s / self.best_tau[axis] - 1.0) ** 2
                            for _ in accelerations)
        return out


def test_sinumerik_learns_one_time_constant_per_axis_and_dn_under_it():
    from cnc_friction.experiments.controls import learn_sinumerik
    trials = _QuadraticTrials({'x': 0.03, 'y': 0.045}, {'x': 3.0, 'y': 3.0})   # dn tau
    start = sinumerik(FRICT_COMP_TIME_s=0.04, FRICT_COMP_ACCEL1_m_s2=0.002,
                      FRICT_COMP_ACCEL2_m_s2=0.01, FRICT_COMP_ACCEL3_m_s2=0.04)
    got, stats = learn_sinumerik(trials, {'x': start, 'y': start})
    assert got['x'].FRICT_COMP_TIME_s == pytest.approx(0.03, rel=0.05)
    assert got['y'].FRICT_COMP_TIME_s == pytest.approx(0.045, rel=0.05)
    for axis, tau in (('x', 0.03), ('y', 0.045)):
        for point in stats['anchor_points'][axis]:   # dn learned under the one constant
            assert point['dn_mm_min'] * got[axis].FRICT_COMP_TIME_s == pytest.approx(
                3.0, rel=0.05)
    assert trials.calls <= 120   # the trials' bound: at most 10 per search


def test_export_per_axis_lists(tmp_path):
    from cnc_friction.cli.export_cmd import export_document
    import json
    x, y = dataclasses.asdict(sinumerik()), dataclasses.asdict(sinumerik(FRICT_COMP_TIME_s=0.02))
    report = tmp_path / 'report.json'
    report.write_text(json.dumps({'controls': {'machine': 'core', 'learned': {
        'sinumerik': {'x': x, 'y': y}, 'heidenhain': dataclasses.asdict(HeidenhainParams())}}}))
    doc = export_document('sinumerik', None, str(report))
    rows = {(r['axis'], r['number']): r for r in doc['parameters']}
    assert len(doc['parameters']) == 14 and {a for a, _ in rows} == {'x', 'y'}
    assert rows[('x', 'MD32540')]['value'] == 0.01 and rows[('y', 'MD32540')]['value'] == 0.02
    assert rows[('y', 'MD32540')]['emulator_parameter'] == 'compensation.sinumerik_y.' \
        'FRICT_COMP_TIME_s'
    assert doc['unverified'].count('FRICT_COMP_TIME') == 1
    doc = export_document('heidenhain', None, str(report))
    assert {r['axis'] for r in doc['parameters']} == {'both'}


def test_the_report_and_the_summary_lines_show_per_axis_values():
    from cnc_friction.experiments.controls import params_from_values, values
    from cnc_friction.experiments.controls_run import summary_lines
    from cnc_friction.report.controls_report import _values_table
    x, y = sinumerik(), sinumerik(FRICT_COMP_TIME_s=0.02)
    both = values({'x': x, 'y': y})
    assert params_from_values('sinumerik', both) == {'x': x, 'y': y}
    assert params_from_values('fagor', values(FagorParams())) == FagorParams()
    fagor = dataclasses.asdict(FagorParams())
    rows = _values_table({'fitted': {'sinumerik': both, 'fagor': fagor},
                          'learned': {'sinumerik': both, 'fagor': fagor}})
    assert '| sinumerik | y | FRICT_COMP_TIME_s | 0.02 | 0.02 | s |' in rows
    assert '| fagor | both | BAKTIME_ms | 40 | 40 | ms |' in rows
    lines = summary_lines({'summary': {'fagor': {
        'learned_at_least_as_good_cells': 1, 'cells': 2,
        'not_as_good': [{'cell': 'S1', 'axis': 'x', 'learned_peak_um': 6.0,
                         'fitted_peak_um': 4.0}],
        'worst_reduction': {'fitted': 0.6, 'learned': 0.4, 'pulse': 0.5}}},
        'learning': {'fagor': {'trials': 7, 'machine_time_s': 5.25}}})
    assert lines == ['fagor: 7 trials, 5.2 s machine time; learned >= fitted in 1 of 2 cells; '
                     'smallest reduction fitted 60.0 %, learned 40.0 %, pulse 50.0 %',
                     '    learned < fitted: S1 x 6.00 um against 4.00 um']
