"""Known-answer tests for reversal detection and the reverse acceleration (core/reversal.py)."""
import math

from cnc_friction.core import trajectory as tr
from cnc_friction.core.record import Reversal
from cnc_friction.core.reversal import find_reversals, ReversalDetector
import numpy as np
import pytest

TS = 1e-3


def _run(det, positions):
    """Feed positions; return [(index, direction)] of the detections."""
    return [(k, s) for k, p in enumerate(positions) if (s := det.update(p))]


def _from_rest(a_m_s2, onset_s, t_s, p_rest=0.0, sign=1.0):
    """Motion resting at p_rest until onset_s, then constant acceleration sign * a."""
    tau = max(t_s - onset_s, 0.0)
    return p_rest + sign * 0.5 * a_m_s2 * tau * tau


def _decel_dwell_accel(a_m_s2, dwell_n, onset_frac=0.0, p_top=0.01):
    """
    Rise to p_top, decelerating at a onto a sample, dwell, then fall at a from rest.

    The new motion starts onset_frac * Ts after the last rest sample.
    """
    pos = []
    n_in = 50
    for k in range(n_in + 1):       # parabola ending at rest exactly at sample n_in
        tau = (n_in - k) * TS
        pos.append(p_top - 0.5 * a_m_s2 * tau * tau)
    pos += [p_top] * dwell_n
    onset_s = onset_frac * TS
    for j in range(1, 40):
        pos.append(_from_rest(a_m_s2, onset_s, j * TS, p_top, -1.0))
    return pos, n_in + dwell_n + 1   # index of the first sample of the new motion


# ----------------------------------------------------------------- basic behaviour

def test_no_reversal_on_monotone_motion():
    det = ReversalDetector(TS)
    positions = [1e-3 * math.tanh(k * 1e-2) + 1e-6 * k for k in range(2000)]
    assert _run(det, positions) == []
    det.reset()
    assert _run(det, [-p for p in positions]) == []


def test_first_motion_from_rest_is_not_a_reversal():
    det = ReversalDetector(TS)
    assert _run(det, [0.0] * 10 + [-1e-6 * k * k for k in range(1, 100)]) == []
    assert det.direction == 0 and det.index == -1


def test_simple_reversal_direction_index_and_second_difference():
    a = 0.02
    # Parabola with apex at sample 30: constant acceleration -a across the reversal.
    positions = [-0.5 * a * ((k - 30) * TS) ** 2 for k in range(60)]
    det = ReversalDetector(TS)
    assert _run(det, positions) == [(31, -1)]
    assert det.direction == -1 and det.index == 31
    assert det.after_dwell is False
    assert det.reverse_acceleration_m_s2 == pytest.approx(a, rel=1e-9)
    # Back up again: the new direction is +1.
    det.reset()
    assert _run(det, [-p for p in positions]) == [(31, 1)]


def test_dwell_then_same_direction_does_not_trigger():
    det = ReversalDetector(TS)
    positions = [1e-6 * k for k in range(20)] + [19e-6] * 30 + [19e-6 + 1e-6 * k
                                                                for k in range(1, 20)]
    assert _run(det, positions) == []


def test_deadband():
    # Jitter below the deadband neither moves nor reverses the axis.
    det = ReversalDetector(TS, deadband_m=1e-9)
    jitter = [0.005 + (4e-10 if k % 2 else -4e-10) for k in range(100)]
    assert _run(det, jitter) == []
    # The same jitter with a smaller deadband reverses at every sample after the first step.
    det = ReversalDetector(TS, deadband_m=1e-12)
    hits = _run(det, jitter)
    assert [k for k, _ in hits] == list(range(2, 100))
    # Motion steps below the deadband count as rest: a reversal is not seen.
    det = ReversalDetector(TS, deadband_m=1e-6)
    slow = [1e-7 * k for k in range(50)] + [49e-7 - 1e-7 * k for k in range(1, 50)]
    assert _run(det, slow) == []


def test_reset_with_position_and_without():
    det = ReversalDetector(TS)
    det.reset(0.0)
    # The first update already forms a difference against the reset position.
    assert det.update(1e-6) == 0
    assert det.update(2e-6) == 0
    assert det.update(1.5e-6) == -1 and det.index == 2
    det.reset()
    assert det.direction == 0 and det.index == -1 and det.reverse_acceleration_m_s2 == 0.0
    assert det.update(1.5e-6) == 0      # history forgotten: first sample only stored
    assert det.update(1e-6) == 0        # first motion, not a reversal


def test_smooth_reversal_with_apex_mid_sample():
    # Apex exactly halfway between samples 29 and 30: dP(30) = 0 falls in the deadband.
    a = 0.01
    positions = [-0.5 * a * ((k - 29.5) * TS) ** 2 for k in range(60)]
    assert positions[29] == positions[30]
    det = ReversalDetector(TS)
    assert _run(det, positions) == [(31, -1)]
    # One zero step is not a dwell: the plain second difference, which is exact here.
    assert det.after_dwell is False
    assert det.reverse_acceleration_m_s2 == pytest.approx(a, rel=1e-9)


# ----------------------------------------------------------------- dwell estimate

@pytest.mark.parametrize('a', (0.00278, 0.01, 0.1))
@pytest.mark.parametrize('dwell_n', (2, 5, 100))
def test_reversal_after_dwell_onset_on_sample(a, dwell_n):
    positions, k_new = _decel_dwell_accel(a, dwell_n)
    det = ReversalDetector(TS)
    hits = []
    for k, p in enumerate(positions):
        s = det.update(p)
        if s:
            hits.append((k, s))
            # The plain second difference reads exactly half the acceleration...
            naive = abs(positions[k] - 2 * positions[k - 1] + positions[k - 2]) / TS ** 2
            assert naive == pytest.approx(a / 2, rel=1e-6)
            # ... the detector's first-step estimate reads a (exact for onset on a sample).
            assert det.after_dwell is True and det.refined is False
            assert det.reverse_acceleration_m_s2 == pytest.approx(a, rel=1e-6)
        if hits and k == hits[0][0] + 1:
            assert det.refined is True
            assert det.reverse_acceleration_m_s2 == pytest.approx(a, rel=1e-6)
    assert hits == [(k_new, -1)]


@pytest.mark.parametrize('onset_frac', (0.1, 0.37, 0.5, 0.9))
def test_reversal_after_dwell_onset_between_samples(onset_frac):
    a = 0.02
    positions, k_new = _decel_dwell_accel(a, 10, onset_frac=onset_frac)
    det = ReversalDetector(TS)
    for k, p in enumerate(positions[:k_new + 1]):
        det.update(p)
    assert det.index == k_new and det.after_dwell
    # First-step estimate: a (1 - tau / Ts)^2, as documented.
    assert det.reverse_acceleration_m_s2 == pytest.approx(a * (1 - onset_frac) ** 2, rel=1e-6)
    # One sample later the two-step formula is exact for any onset.
    assert det.update(positions[k_new + 1]) == 0
    assert det.refined is True
    assert det.reverse_acceleration_m_s2 == pytest.approx(a, rel=1e-6)


def test_two_step_formula_by_hand():
    # P_r = 0, onset tau after t(k-1): P(k) = a (Ts - tau)^2 / 2, P(k+1) = a (2 Ts - tau)^2 / 2.
    a, tau = 0.05, 0.3 * TS
    p1 = 0.5 * a * (TS - tau) ** 2
    p2 = 0.5 * a * (2 * TS - tau) ** 2
    est = 2 * (math.sqrt(p2) - math.sqrt(p1)) ** 2 / TS ** 2
    assert est == pytest.approx(a, rel=1e-12)


def test_single_zero_step_is_not_a_dwell_by_default():
    a = 0.02
    positions, k_new = _decel_dwell_accel(a, 1)
    det = ReversalDetector(TS)
    assert _run(det, positions) == [(k_new, -1)]
    assert det.after_dwell is False
    # A one-sample pause is read with the plain second difference: half the acceleration.
    assert det.reverse_acceleration_m_s2 == pytest.approx(a / 2, rel=1e-6)
    det = ReversalDetector(TS, min_dwell_steps=1)
    assert _run(det, positions) == [(k_new, -1)]
    assert det.after_dwell is True
    assert det.reverse_acceleration_m_s2 == pytest.approx(a, rel=1e-6)


def test_refinement_skipped_when_motion_stops_again():
    positions, k_new = _decel_dwell_accel(0.02, 5)
    positions = positions[:k_new + 1] + [positions[k_new]] * 5
    det = ReversalDetector(TS)
    _run(det, positions)
    assert det.after_dwell and not det.refined
    assert det.reverse_acceleration_m_s2 == pytest.approx(0.02, rel=1e-6)


def test_constructor_refusals():
    for kwargs in ({'sample_period_s': 0.0}, {'sample_period_s': float('nan')},
                   {'sample_period_s': TS, 'deadband_m': -1.0},
                   {'sample_period_s': TS, 'min_dwell_steps': 0}):
        with pytest.raises(ValueError):
            ReversalDetector(**kwargs)


def test_update_returns_plain_int_and_accepts_numpy_scalars():
    det = ReversalDetector(TS)
    out = [det.update(np.float64(p)) for p in (0.0, 1e-6, 2e-6, 1e-6)]
    assert out == [0, 0, 0, -1] and all(type(o) is int for o in out)
    assert type(det.reverse_acceleration_m_s2) is float


# ----------------------------------------------------------------- on the paper's motions

@pytest.mark.parametrize('feed_mm_min', (500.0, 1000.0, 2000.0, 3000.0))
def test_circle_reverse_acceleration_equals_centripetal(feed_mm_min):
    feed = tr.mm_min_to_m_s(feed_mm_min)
    r_m = 0.025
    prog = tr.circle(r_m, feed)
    revs = find_reversals(prog)
    assert [r.axis for r in revs] == ['x', 'y', 'x', 'y']
    assert [r.direction for r in revs] == [-1, -1, 1, 1]
    omega = feed / r_m
    for r in revs:
        assert isinstance(r, Reversal)
        # R omega^2 = F^2 / R, to far better than the 2 % asked: below (omega Ts)^2.
        assert r.reverse_acceleration_m_s2 == pytest.approx(r_m * omega ** 2,
                                                            rel=max(1e-6, (omega * TS) ** 2))


def test_find_reversals_time_order_and_fields():
    prog = tr.circle(0.05, tr.mm_min_to_m_s(1000.0), revolutions=2.0)
    revs = find_reversals(prog)
    assert len(revs) == 8
    assert [r.index for r in revs] == sorted(r.index for r in revs)
    for r in revs:
        assert r.time_s == prog.time_s[r.index]
    # Same numbers as an online detector fed sample by sample.
    det = ReversalDetector(TS)
    online = [(k, det.reverse_acceleration_m_s2) for k, p in enumerate(prog.position_m[:, 1])
              if det.update(p)]
    assert online == [(r.index, r.reverse_acceleration_m_s2) for r in revs if r.axis == 'y']


def test_find_reversals_after_dwell_refined_option():
    # Dwell of 0.0503 s: the new motion starts 0.3 Ts after a sample.
    prog = tr.s_curve(acceleration_m_s2=0.01, velocity_m_s=0.01, distance_m=0.02,
                      dwell_s=0.0503)
    first = find_reversals(prog)
    refined = find_reversals(prog, refine_after_dwell=True)
    assert len(first) == len(refined) == 1
    assert first[0].index == refined[0].index
    tau_frac = 0.3
    assert first[0].reverse_acceleration_m_s2 == pytest.approx(0.01 * (1 - tau_frac) ** 2,
                                                               rel=1e-4)
    assert refined[0].reverse_acceleration_m_s2 == pytest.approx(0.01, rel=1e-6)


def test_sinusoid_single_reversal_at_half_period():
    for a in (0.002, 0.02, 0.1):
        prog = tr.sinusoid(a, axes=('x',))
        revs = find_reversals(prog)
        assert len(revs) == 1
        assert abs(prog.time_s[revs[0].index - 1] - prog.metadata['reversal_time_s']) <= TS / 2
        assert revs[0].reverse_acceleration_m_s2 == pytest.approx(a, rel=1e-2)
        assert revs[0].reverse_acceleration_m_s2 == pytest.approx(a, rel=1e-4)
