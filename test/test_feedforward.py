"""
The friction current feed-forward (modes feedforward, feedforward_dob): known answers.

The profile's closed form, its plan over a program with look-ahead, the controller adding it
to the current, the observer not compensating it a second time, the learner's unit mapping.
"""
import math

from cnc_friction.core.compensation import (AxisCompensator, CompensationParams,
                                            feedforward_segment, PulseFunctions)
from cnc_friction.core.controller import AxisController, ControllerParams
from cnc_friction.core.learning.trials import trial_functions
from cnc_friction.core.learning.types import PulseSetting, Trial
from cnc_friction.core.modes import (FEEDFORWARD_BUILD_UP_SCALE_M_S,
                                     FEEDFORWARD_CURRENT_SCALE_A_S_M)
from cnc_friction.core.runner import MachineConfig, run_motion
from cnc_friction.core.trajectory import circle, mm_min_to_m_s
import numpy as np
import pytest

TS = 1.0e-3
A, D = 0.2, 2.0e-6


def test_segment_closed_form():
    s = np.array([0.0, D, 2 * D, 50 * D])
    i = feedforward_segment(s, -0.1, A, D)
    assert i[0] == pytest.approx(-0.1, abs=1e-15)
    assert i[1] == pytest.approx(0.1 + (-0.1 - 0.1) / math.e, rel=1e-12)
    assert i[2] == pytest.approx(0.1 - 0.2 * math.exp(-2.0), rel=1e-12)
    assert i[3] == pytest.approx(0.1, rel=1e-12)
    # No build-up distance: a step to half the swing.
    assert np.all(feedforward_segment(s, -0.1, A, 0.0) == 0.1)


def _compensator(lookahead_periods: float) -> AxisCompensator:
    params = CompensationParams(mode='feedforward', lookahead_periods=lookahead_periods)
    c = AxisCompensator('x', params, TS, PulseFunctions.constant(A, D, axes=('x',)))
    return c


def _program():
    """At rest 3 samples, then +1 um per sample for 20 samples, then -1 um per sample."""
    steps = [0.0] * 3 + [1e-6] * 20 + [-1e-6] * 30
    return np.cumsum(steps), np.zeros(len(steps))


def test_plan_of_a_program_without_look_ahead():
    p, acc = _program()
    c = _compensator(0.0)
    c.reset(p[0])
    c.prepare(p, acc)
    ff = np.array(c.feedforward_A)
    # At rest, nothing; the first motion (sample 3) builds from 0 towards +A/2 over the travel.
    assert np.all(ff[:3] == 0.0)
    travel = np.abs(p[3:23] - p[2])
    assert ff[3:23] == pytest.approx(0.5 * A * (1.0 - np.exp(-travel / D)), rel=1e-12)
    # The reversal is seen at sample 23 (dP changes sign); its apex is sample 22. From the
    # value there, towards -A/2 over the travel from the apex.
    start = ff[22]
    back = np.abs(p[22:] - p[22])
    assert ff[22:] == pytest.approx(-0.5 * A + (start + 0.5 * A) * np.exp(-back / D), rel=1e-12)
    assert c.feedforward_end_A == pytest.approx(ff[-1], rel=1e-15)


def test_look_ahead_issues_the_plan_early():
    p, acc = _program()
    plain, early = _compensator(0.0), _compensator(2.0)
    for c in (plain, early):
        c.reset(p[0])
        c.prepare(p, acc)
    a, b = np.array(plain.feedforward_A), np.array(early.feedforward_A)
    assert b[:-2] == pytest.approx(a[2:], rel=1e-12)
    assert np.all(b[-2:] == a[-1])   # the end is held
    half = _compensator(0.5)
    half.reset(p[0])
    half.prepare(p, acc)
    assert np.array(half.feedforward_A)[:-1] == pytest.approx(0.5 * (a[:-1] + a[1:]), rel=1e-12)


def test_controller_adds_the_feed_forward_to_the_current():
    gains = ControllerParams().x
    plain, fed = AxisController(gains, TS), AxisController(gains, TS)
    rng = np.random.default_rng(3)
    for _ in range(50):
        args = rng.normal(0.0, 1e-5, 5)
        ff = float(rng.normal(0.0, 0.1))
        assert fed.step(*args, current_feedforward_A=ff) == pytest.approx(
            plain.step(*args) + ff, abs=1e-12)


def test_observer_does_not_compensate_the_feed_forward_again():
    # Command and feedback agree, no motion: the PI gives nothing, the observer sees no
    # disturbance, so the current is the feed-forward alone. An observer fed the whole current
    # would take the feed-forward for a disturbance and add it again every sample.
    c = AxisController(ControllerParams().x, TS, observer_bandwidth_rad_s=40.0)
    for _ in range(200):
        assert c.step(0.0, 0.0, 0.0, 0.0, 0.0, current_feedforward_A=0.1) == pytest.approx(
            0.1, abs=1e-15)
    assert c.disturbance_A == pytest.approx(0.0, abs=1e-15)


def test_feed_forward_modes_run_and_beat_no_compensation():
    program = circle(0.005, mm_min_to_m_s(1000.0))
    fns = PulseFunctions.constant(0.17, 2.0e-6)
    none = run_motion(program, MachineConfig(), 'none')
    for mode in ('feedforward', 'feedforward_dob'):
        fed = run_motion(program, MachineConfig(), mode, fns)
        for axis in ('x', 'y'):
            assert np.max(np.abs(fed.tracking_error_m(axis))) < 0.5 * np.max(
                np.abs(none.tracking_error_m(axis)))
    # The feed-forward in mode feedforward is the current difference at the first sample
    # (same state, same feedback): what the plan gives for sample 0.
    zero = PulseFunctions.constant(0.0, 2.0e-6)
    same = run_motion(program, MachineConfig(), 'feedforward', zero)
    assert np.array_equal(same.columns['x.current_command_A'], none.columns['x.current_command_A'])


def test_learner_units_map_onto_current_and_build_up_distance():
    trial = Trial(reverse_acceleration_m_s2=0.01,
                  pulses={'x': PulseSetting(0.002, 0.02, 0.002), 'y': None},
                  monitoring_time_s=0.1, stage='coarse_learning_stage')
    f = trial_functions(trial, 'feedforward')
    assert float(f.amplitude[('x', 0)](0.01)) == pytest.approx(
        0.002 * FEEDFORWARD_CURRENT_SCALE_A_S_M, rel=1e-12)
    assert float(f.duration[('x', 0)](0.01)) == pytest.approx(
        0.02 * FEEDFORWARD_BUILD_UP_SCALE_M_S, rel=1e-12)
    assert ('y', 0) not in f.amplitude


def test_model_friction_at_constant_speed_is_the_steady_state_friction():
    from cnc_friction.core.friction import model_friction_along_N, stribeck_force_N
    from cnc_friction.core.plant import WorktableParams
    axis = WorktableParams().x
    v = 0.01
    force = model_friction_along_N([v] * 400, axis, TS)
    motor_fc = axis.motor_coulomb_torque_Nm * 2 * math.pi / axis.screw_lead_m
    motor_b = axis.motor_viscous_Nms_rad * (2 * math.pi / axis.screw_lead_m) ** 2
    expected = stribeck_force_N(v, axis.friction) + motor_fc + motor_b * v
    assert force[-1] == pytest.approx(expected, rel=1e-9)
    # From relaxed bristles it builds up: less at the first sample than at steady state.
    assert 0.0 < force[0] < expected


def test_an_issued_table_is_what_the_current_gets():
    from cnc_friction.core.runner import ServoLoop
    program = circle(0.005, mm_min_to_m_s(1000.0))
    table = np.zeros((len(program), 2))
    table[0] = (0.03, -0.02)
    config = MachineConfig()
    config.compensation.lookahead_periods = 0.0
    fed = ServoLoop(config).run(program, 'feedforward', None, reset_plant=True,
                                feedforward_A=table)
    plain = ServoLoop(config).run(program, 'none', None, reset_plant=True)
    for i, axis in enumerate(('x', 'y')):
        column = f'{axis}.current_command_A'
        assert fed.columns[column][0] - plain.columns[column][0] == pytest.approx(
            table[0, i], abs=1e-12)
        # The record carries the feed-forward as a column of its own: the table, issued as
        # given (no look-ahead here); nothing in a mode without it.
        assert np.array_equal(fed.columns[f'{axis}.current_feedforward_A'], table[:, i])
        assert not np.any(plain.columns[f'{axis}.current_feedforward_A'])


def test_relearning_over_three_anchors_skips_the_fourth():
    from cnc_friction.core.learning import LearningSettings
    from cnc_friction.core.learning.relearning import searched_anchors
    from cnc_friction.core.learning.session import learn_offline
    from cnc_friction.core.runner import ServoLoop
    anchors = (0.002, 0.01, 0.04, 0.12)
    # The ends, and the inner anchor nearest their geometric middle (0.0155 m/s^2).
    assert searched_anchors(anchors, 3) == (0.002, 0.01, 0.12)
    assert searched_anchors(anchors, 2) == (0.002, 0.12)
    assert searched_anchors(anchors, 4) == anchors
    settings = LearningSettings(relearning='rescale', relearning_anchors=3)
    learned, _ = learn_offline(settings, ServoLoop(MachineConfig()), None, None, 'feedforward')
    loop = ServoLoop(MachineConfig())
    relearned, learner = learn_offline(settings, loop, learned, None, 'feedforward')
    asked = {trial.reverse_acceleration_m_s2 for trial, _ in learner.history}
    assert asked == {0.002, 0.01, 0.12}
    for ch, old in learned.channels.items():
        new = relearned.channels[ch]
        # Nothing changed in the machine: a_2's duration moves as its searched neighbours did.
        ratio = np.interp(math.log(0.04), np.log([0.01, 0.12]),
                          [float(new.duration_function(a)) / float(old.duration_function(a))
                           for a in (0.01, 0.12)])
        assert float(new.duration_function(0.04)) == pytest.approx(
            float(old.duration_function(0.04)) * ratio, rel=1e-9)
