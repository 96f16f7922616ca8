"""
The fit validated without a real machine: emulated machines the fit does not know.

Each machine (friction x0.5 to x2 with and without a Stribeck drop, masses x0.5 to x2,
backlash 0 to 5 um, encoders from 10,000 counts to 2^20, other noise seeds) is traced by the
emulator under the project's slave, once to fit and once at other feeds to hold out. The fit
starts from the default machine with the true machine's encoder (what a user knows of their
drive). Reported per machine: recovered against true parameters, the held-out force error of
the twin against the linear IDIM-LS model's, and the uncompensated peak contour error of a
circle at a feed no trace contained, twin against true machine. The compensation parts of
issue 19's item 5 (learned on the twin, used on the true machine) are not here.
"""
from __future__ import annotations

from . import fit
from .calibration import _clean, circle_program, RADIUS_M
from .executor import LocalExecutor
from ..core import indicators as ind
from ..core import params, runner

FIT_FEEDS_MM_MIN = (500.0, 1000.0, 2000.0, 3000.0)
HELD_FEEDS_MM_MIN = (700.0, 1500.0, 2500.0)
UNSEEN_FEED_MM_MIN = 1250.0
KEYS = ('table_mass_kg', 'friction.coulomb_N', 'friction.static_N', 'friction.sigma2_Ns_m',
        'friction.stribeck_velocity_m_s', 'backlash_m')


def _scaled_friction(scale: float, stribeck: bool) -> dict:
    fc = 16.5 * scale
    return {'plant.x.friction.coulomb_N': fc,
            'plant.x.friction.static_N': fc * (21.5 / 16.5 if stribeck else 1.0),
            'plant.x.friction.sigma2_Ns_m': 100.0 * scale}


def machines() -> list:
    """Return the 20 (name, --set updates) machines of the validation."""
    out = []
    for s in (0.5, 0.8, 1.25, 1.6, 2.0):
        for stribeck in (True, False):
            out.append((f"friction x{s:g}{'' if stribeck else ' no Stribeck'}",
                        _scaled_friction(s, stribeck)))
    for m in (0.5, 0.7, 1.4, 2.0):
        out.append((f'mass x{m:g}', {'plant.x.table_mass_kg': 30.0 * m}))
    for b in (0.0, 2.5e-6, 5.0e-6):
        out.append((f'backlash {b * 1e6:g} um', {'plant.x.backlash_m': b}))
    for counts in (40000, 1 << 20):
        out.append((f'encoder {counts}', {'plant.x.encoder_counts_per_rev': counts}))
    out.append(('seed 5, friction x1.3', {**_scaled_friction(1.3, True), 'plant.seed': 5}))
    return out


def _peak(config) -> float:
    program = circle_program(UNSEEN_FEED_MM_MIN, RADIUS_M)
    record = runner.run_motion(program, config, 'none')
    tm = ind.reconstructed_monitoring_times_s(record)
    return ind.motion_indicators(record, tm, contour='circle', center_m=(0.0, 0.0),
                                 radius_m=RADIUS_M)['x_contour_error_peak_um']


def validate_machine(job) -> dict:
    """Trace, fit and judge one machine; ``job`` = (name, updates, trace settings)."""
    name, updates, settings = job
    true = params.replace(runner.MachineConfig(), updates)
    amplitude, periods, iterations = settings
    traces = [fit.as_trace(fit.emulator_trace(true, fit.trace_program(
        feeds, amplitude, periods)), label) for feeds, label in
        ((FIT_FEEDS_MM_MIN, 'fit'), (HELD_FEEDS_MM_MIN, 'held out'))]
    base = params.replace(runner.MachineConfig(), {
        'plant.x.encoder_counts_per_rev': true.plant.x.encoder_counts_per_rev})
    out = fit.fit_axis(traces[:1], base, 'x', processes=1, max_iterations=iterations)
    twin = out['config']
    held = fit.closed_loop_errors(twin, 'x', traces[1], out['stage1'])
    flat_true, flat_twin = params.flatten(true.plant.x), params.flatten(twin.plant.x)
    peak_true, peak_twin = _peak(true), _peak(twin)
    return {'machine': name, 'changes': updates,
            'true': {k: flat_true[k] for k in KEYS}, 'fitted': {k: flat_twin[k] for k in KEYS},
            'not_determined': sorted(out['stage2'].not_determined),
            'held_out_force_error': held['force_relative_error'],
            'held_out_idim_force_error': held['idim_force_relative_error'],
            'twin_below_idim': held['force_relative_error'] < held['idim_force_relative_error'],
            'unseen_feed_peak_true_um': peak_true, 'unseen_feed_peak_twin_um': peak_twin,
            'peak_within_10_pct': abs(peak_twin / peak_true - 1.0) <= 0.10}


def run_validation(selection=None, amplitude_m: float = fit.TRACE_AMPLITUDE_M,
                   periods: int = 1, max_iterations: int = 15, processes: int = 2,
                   progress=None) -> dict:
    """Run the validation on ``selection`` (indices into machines(); None: all 20)."""
    chosen = machines() if selection is None else [machines()[i] for i in selection]
    jobs = [(n, u, (amplitude_m, periods, max_iterations)) for n, u in chosen]
    with LocalExecutor(processes) as executor:
        rows = executor.map(validate_machine, jobs,
                            (lambda i, j, r: progress(i, r)) if progress else None)
    return _clean({'unseen_feed_mm_min': UNSEEN_FEED_MM_MIN, 'fit_feeds_mm_min':
                   FIT_FEEDS_MM_MIN, 'held_out_feeds_mm_min': HELD_FEEDS_MM_MIN,
                   'machines': rows,
                   'summary': {'twin_below_idim': sum(r['twin_below_idim'] for r in rows),
                               'peak_within_10_pct': sum(r['peak_within_10_pct'] for r in rows),
                               'machines': len(rows)}})
