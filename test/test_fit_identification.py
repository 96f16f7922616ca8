"""The fit's stage 1, IDIM-LS: known answers on synthetic traces, the emulator's own axis."""
from cnc_friction.core import identification as idim
from cnc_friction.core.trace import Trace
import numpy as np
import pytest

TRUE = {'mass_kg': 35.0, 'viscous_Ns_m': 150.0, 'coulomb_N': 25.0, 'offset_N': 2.0}


def _rigid_trace(noise_N=0.0, seed=0):
    """Position of two sines (reversals at varying acceleration), force of the rigid model."""
    ts = 1e-3
    t = np.arange(20000) * ts
    w1, w2 = 2 * np.pi * 0.5, 2 * np.pi * 1.3
    x = 5e-3 * np.sin(w1 * t) + 1e-3 * np.sin(w2 * t)
    v = 5e-3 * w1 * np.cos(w1 * t) + 1e-3 * w2 * np.cos(w2 * t)
    a = -5e-3 * w1 ** 2 * np.sin(w1 * t) - 1e-3 * w2 ** 2 * np.sin(w2 * t)
    f = (TRUE['mass_kg'] * a + TRUE['viscous_Ns_m'] * v + TRUE['coulomb_N'] * np.sign(v)
         + TRUE['offset_N'])
    f = f + np.random.default_rng(seed).normal(0.0, noise_N, f.shape) if noise_N else f
    return Trace('synthetic', t, x, x, f, ts, 0.0, 'force_N')


def test_idim_recovers_the_rigid_model_from_a_noiseless_trace():
    r = idim.idim_ls([_rigid_trace()])
    for name, value in TRUE.items():
        assert getattr(r, name) == pytest.approx(value, rel=2e-3, abs=2e-3), name
    assert r.coulomb_positive_N == pytest.approx(27.0, rel=2e-3)
    assert r.coulomb_negative_N == pytest.approx(23.0, rel=2e-3)
    assert r.relative_force_error < 1e-3
    assert 1.0 <= r.condition_number < 10.0
    assert r.decimation == 4   # 1 kHz to 250 Hz: five samples per 50 Hz cutoff period


def test_idim_standard_deviations_cover_the_noise():
    # With white force noise the estimate scatters by about its stated standard deviation.
    rs = [idim.idim_ls([_rigid_trace(noise_N=5.0, seed=s)]) for s in range(8)]
    for name, value in TRUE.items():
        errors = np.array([getattr(r, name) - value for r in rs])
        std = np.mean([r.std[name] for r in rs])
        assert np.sqrt(np.mean(errors ** 2)) < 3.0 * std, name
        assert std > 0.0


def test_idim_model_force_and_relative_error():
    tr = _rigid_trace()
    r = idim.idim_ls([tr])
    v, _, _ = idim.filtered_motion(tr)
    model = idim.idim_force_N(r, tr)
    fast = np.abs(v) > idim.MIN_SPEED_FRACTION * np.max(np.abs(v))
    fast[:200] = fast[-200:] = False   # the filter's end transients
    # Away from the reversals and the ends the model force is the rigid force.
    reversal = np.abs(np.diff(np.sign(tr.force_N - TRUE['offset_N']), prepend=1)) > 0
    near = np.convolve(reversal, np.ones(161), 'same') > 0
    assert idim.relative_error(model[fast & ~near], tr.force_N[fast & ~near]) < 2e-3
    # The low-passed comparison is linear: an estimate 10 % high is 10 % off.
    assert idim.filtered_relative_error(1.1 * tr.force_N, tr.force_N, 1e-3) == pytest.approx(0.1)
