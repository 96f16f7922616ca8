"""
Known answers for the drive idealisations modelled in core/plant.py.

The slave's computation delay, the amplifier's current-loop lag, DAC and encoder
quantisation.
"""
import math

from cnc_friction.core.plant import AxisPlantParams, Worktable, WorktableParams
import pytest


def _free_table(**axis) -> Worktable:
    p = WorktableParams(friction_free=True)
    for k, v in axis.items():
        setattr(p.x, k, v)
    return Worktable(p)


@pytest.mark.parametrize('delay', [0, 1, 2])
def test_impulse_shows_exactly_the_stated_delay(delay):
    wt = _free_table(command_delay_periods=delay, current_loop_bandwidth_hz=0.0, dac_bits=0)
    ax = wt.axes[0]
    seen = []
    for k in range(5):
        ax.step(1.0 if k == 0 else 0.0)
        seen.append(ax.current_A)
    assert seen == [1.0 if k == delay else 0.0 for k in range(5)]


def test_current_loop_step_matches_first_order_lag():
    # I(s)/I_cmd(s) = 1 / (1 + s / wc): the step response 1 - exp(-wc t), sampled at k Ts.
    bw = 1000.0
    wt = _free_table(command_delay_periods=0, current_loop_bandwidth_hz=bw, dac_bits=0)
    ax, ts = wt.axes[0], wt.params.sample_period_s
    for k in range(1, 6):
        ax.step(2.0)
        assert ax.current_A == pytest.approx(2.0 * (1.0 - math.exp(-2 * math.pi * bw * k * ts)),
                                             rel=1e-12)


def test_current_command_quantised_by_the_dac():
    p = AxisPlantParams()
    q = 2.0 * p.peak_current_A / 2 ** p.dac_bits
    wt = _free_table(command_delay_periods=0, current_loop_bandwidth_hz=0.0)
    ax = wt.axes[0]
    ax.step(0.3 * q)
    assert ax.current_A == 0.0
    ax.step(7.6 * q)
    assert ax.current_A == pytest.approx(8 * q, rel=1e-12)


def test_encoder_counts_quantised_as_stated():
    p = WorktableParams()
    assert p.x.encoder_counts_per_rev == 10000
    step = p.x.screw_lead_m / p.x.encoder_counts_per_rev   # 1 um of table travel per count
    wt = Worktable(p)
    ax = wt.axes[0]
    for xm in (0.0, 0.4e-6, 0.999e-6, 1.0e-6, 2.5e-6, -0.2e-6):
        ax.xm = xm
        assert ax._encoder_position() == pytest.approx(math.floor(xm / step + 1e-12) * step)
    # One count per period reads as lead / (counts Ts) = 1 mm/s.
    ax.enc_prev, ax.enc_now = 0.0, step
    assert ax.encoder_velocity_m_s() == pytest.approx(1.0e-3)
