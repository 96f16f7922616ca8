"""
The fit validated without a real machine: emulated machines the fit does not know.

Each machine (friction x0.5 to x2 with and without a Stribeck drop, masses x0.5 to x2,
backlash 0 to 5 um, encoders from 10,000 counts to 2^20, other noise seeds) is traced by the
emulator under the project's slave, once to fit and once at other feeds to hold out. The fit
starts from the default machine with the true machine's encoder (what a user knows of their
drive). Reported per machine: recovered against true parameters, the held-out force error of
the twin against the linear IDIM-LS model's, and the uncompensated peak contour error of a
circle at a feed no trace contained, twin against true machine.

``run_learning_comparison`` adds issue 19's compensation check: for each machine the pulse is
learned on its fitted twin and on the true machine itself (core runner, same settings), both
functions are applied on the TRUE machine, and the peaks at feeds neither the traces nor the
learning ran (circles R = 25 mm) are compared. Run it as a module (``python -m
cnc_friction.experiments.fit_validation --learn --machines N``).
"""
from __future__ import annotations

import dataclasses

from . import fit, fit_twin
from .calibration import _clean, circle_program, RADIUS_M
from .executor import LocalExecutor
from ..client.machine import machine_changes
from ..core import indicators as ind
from ..core import params, runner
from ..core.learning import LearningSettings

FIT_FEEDS_MM_MIN = (500.0, 1000.0, 2000.0, 3000.0)
HELD_FEEDS_MM_MIN = (700.0, 1500.0, 2500.0)
UNSEEN_FEED_MM_MIN = 1250.0
# The learned pulses are judged at circles no trace contained and the learning never ran
# (it learns on sinusoids at its reverse accelerations).
COMPARE_FEEDS_MM_MIN = (1250.0, 2250.0)
COMPARE_MODE = 'pulse'
WITHIN_UM = 0.5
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


def _fitted(name, updates, settings):
    """Trace the true machine, fit its twin: (true config, fit_axis output, traces)."""
    true = params.replace(runner.MachineConfig(), updates)
    amplitude, periods, iterations = settings
    traces = [fit.as_trace(fit.emulator_trace(true, fit.trace_program(
        feeds, amplitude, periods)), label) for feeds, label in
        ((FIT_FEEDS_MM_MIN, 'fit'), (HELD_FEEDS_MM_MIN, 'held out'))]
    base = params.replace(runner.MachineConfig(), {
        'plant.x.encoder_counts_per_rev': true.plant.x.encoder_counts_per_rev})
    out = fit.fit_axis(traces[:1], base, 'x', processes=1, max_iterations=iterations)
    return true, out, traces


def validate_machine(job) -> dict:
    """Trace, fit and judge one machine; ``job`` = (name, updates, trace settings)."""
    name, updates, settings = job
    true, out, traces = _fitted(name, updates, settings)
    return _judged(name, updates, true, out, traces)


def _judged(name, updates, true, out, traces) -> dict:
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


# ------------------------------------------------------------------------------ learning

def _learning_job(job) -> dict:
    """
    One learning of the comparison: on the fitted twin ('twin') or on the true machine.

    The twin job also fits and judges the fit (validate_machine's row); both hand back the
    learned functions as plain data.
    """
    kind, name, updates, settings, learning = job
    learning = LearningSettings(**learning)
    if kind == 'twin':
        true, out, traces = _fitted(name, updates, settings)
        row = _judged(name, updates, true, out, traces)
        machine = out['config']
    else:
        row, machine = None, params.replace(runner.MachineConfig(), updates)
    learned, stats = fit_twin.learn_on(machine, COMPARE_MODE, learning)
    return {'kind': kind, 'row': row, 'twin_changes': machine_changes(machine)
            if kind == 'twin' else None, 'functions': learned.to_dict(),
            'trials': stats['trials'], 'machine_time_s': stats['machine_time_s'],
            'wall_time_s': stats['wall_time_s']}


def run_learning_comparison(selection=None, amplitude_m: float = fit.TRACE_AMPLITUDE_M,
                            periods: int = 1, max_iterations: int = 15,
                            learning: LearningSettings | None = None,
                            feeds_mm_min=COMPARE_FEEDS_MM_MIN, processes: int = 2,
                            progress=None, given=None) -> dict:
    """
    Learn the pulse on each machine's twin and on the machine; judge both on the machine.

    ``selection``: indices into machines() (None: all 20); ``given``: (name, --set updates)
    machines instead. Per machine the fit's row
    (validate_machine's) and, at each of ``feeds_mm_min``, the true machine's peak x contour
    error (circle R = 25 mm, 0.2 s after each reversal) without compensation, with the
    pulse learned on the twin and with the pulse learned on the true machine, and their
    difference; a machine counts when every difference is within 0.5 um.
    """
    learning = learning or LearningSettings()
    chosen = list(given) if given is not None else (
        machines() if selection is None else [machines()[i] for i in selection])
    settings = (amplitude_m, periods, max_iterations)
    plain = dataclasses.asdict(learning)
    # The twin jobs (fit and learning) are the long ones: first, so they start first.
    jobs = [(k, n, u, settings, plain) for k in ('twin', 'true') for n, u in chosen]
    with LocalExecutor(processes) as executor:
        done = executor.map(_learning_job, jobs,
                            (lambda i, j, r: progress(f'{j[0]} {j[1]}', i, len(jobs)))
                            if progress else None)
        twin, own = done[:len(chosen)], done[len(chosen):]
        # Every run on the TRUE machine: none, the twin's pulse, the machine's own pulse.
        peaks = executor.map(fit_twin.peak_job, [
            (updates, float(f), m, fns, 'x', RADIUS_M)
            for (_, updates), t, o in zip(chosen, twin, own) for f in feeds_mm_min
            for m, fns in (('none', None), (COMPARE_MODE, t['functions']),
                           (COMPARE_MODE, o['functions']))])
    rows = []
    per = 3 * len(feeds_mm_min)
    for k, ((name, updates), t, o) in enumerate(zip(chosen, twin, own)):
        p = peaks[k * per:(k + 1) * per]
        at = [{'feed_mm_min': float(f), 'peak_none_um': p[3 * i],
               'peak_twin_pulse_um': p[3 * i + 1], 'peak_true_pulse_um': p[3 * i + 2],
               'difference_um': p[3 * i + 1] - p[3 * i + 2]}
              for i, f in enumerate(feeds_mm_min)]
        worst = max(abs(a['difference_um']) for a in at)
        rows.append({**t['row'], 'twin_changes': t['twin_changes'],
                     'learning': {'twin': {x: t[x] for x in ('trials', 'machine_time_s',
                                                             'wall_time_s')},
                                  'true': {x: o[x] for x in ('trials', 'machine_time_s',
                                                             'wall_time_s')}},
                     'pulse_on_true_machine': at, 'max_abs_difference_um': worst,
                     'within_0_5_um': worst <= WITHIN_UM})
    return _clean({'mode': COMPARE_MODE, 'feeds_mm_min': list(feeds_mm_min),
                   'radius_m': RADIUS_M, 'learning': plain,
                   'fit_settings': {'amplitude_m': amplitude_m, 'periods': periods,
                                    'max_iterations': max_iterations},
                   'machines': rows,
                   'summary': {'machines': len(rows),
                               'within_0_5_um': sum(r['within_0_5_um'] for r in rows),
                               # One-sided: the twin's pulse no more than 0.5 um worse.
                               'twin_not_worse_by_0_5_um': sum(
                                   max(a['difference_um'] for a in r['pulse_on_true_machine'])
                                   <= WITHIN_UM for r in rows),
                               'twin_below_idim': sum(r['twin_below_idim'] for r in rows),
                               'peak_within_10_pct': sum(r['peak_within_10_pct']
                                                         for r in rows)}})


def comparison_markdown(result: dict) -> str:
    """Return the comparison's table (docs/method-fit.md): one row per machine."""
    feeds = result['feeds_mm_min']
    head = ' | '.join(f'{f:g} mm/min none / twin-learned / true-learned um' for f in feeds)
    lines = [f'| machine | {head} | max difference um | within 0.5 um |',
             '| --- | ' + ' | '.join('---:' for _ in feeds) + ' | ---: | --- |']
    for r in result['machines']:
        cells = ' | '.join(f"{a['peak_none_um']:.2f} / {a['peak_twin_pulse_um']:.2f} / "
                           f"{a['peak_true_pulse_um']:.2f}" for a in r['pulse_on_true_machine'])
        lines.append(f"| {r['machine']} | {cells} | {r['max_abs_difference_um']:.2f} | "
                     f"{'yes' if r['within_0_5_um'] else 'no'} |")
    s = result['summary']
    lines.append('')
    lines.append(f"Within 0.5 um in {s['within_0_5_um']} of {s['machines']} machines; the "
                 f"twin's pulse no more than 0.5 um worse in {s['twin_not_worse_by_0_5_um']}.")
    return '\n'.join(lines)


def main(argv=None) -> int:
    """Run the validation (with --learn the learning comparison) and write JSON + table."""
    import argparse
    import os
    import sys
    import time

    from ..core import strict_json

    ap = argparse.ArgumentParser(prog='python -m cnc_friction.experiments.fit_validation',
                                 description=__doc__.split('\n\n')[0])
    ap.add_argument('--learn', action='store_true',
                    help='also learn the pulse on each twin and each true machine and judge '
                         'both on the true machine')
    ap.add_argument('--machines', type=int, default=20,
                    help='the first N of the 20 machines (default 20)')
    ap.add_argument('--processes', type=int, default=2, help='worker processes (default 2)')
    ap.add_argument('--max-iterations', type=int, default=8,
                    help='refinement evaluations per fit (default 8, as in the docs table)')
    ap.add_argument('--amplitude-mm', type=float, default=2.0,
                    help='trace stroke amplitude (default 2 mm)')
    ap.add_argument('--out', default='out/fit_validation.json', metavar='FILE',
                    help='the JSON result (the table beside it as .md)')
    args = ap.parse_args(argv)
    if not 1 <= args.machines <= len(machines()) or args.processes < 1 \
            or args.max_iterations < 1 or not args.amplitude_mm > 0:
        ap.error(f'--machines 1..{len(machines())}, --processes and --max-iterations >= 1, '
                 '--amplitude-mm > 0')
    t0 = time.monotonic()

    def say(text, i, n):
        print(f'[{time.monotonic() - t0:7.1f} s] {i + 1}/{n} {text}', file=sys.stderr,
              flush=True)

    selection = list(range(args.machines))
    if args.learn:
        result = run_learning_comparison(selection, args.amplitude_mm * 1e-3, 1,
                                         args.max_iterations, processes=args.processes,
                                         progress=say)
    else:
        result = run_validation(selection, args.amplitude_mm * 1e-3, 1, args.max_iterations,
                                args.processes,
                                lambda i, r: say(r['machine'], i, len(selection)))
    result['wall_time_s'] = time.monotonic() - t0
    result['load_average_1min'] = os.getloadavg()[0]
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, 'w', encoding='utf-8') as fh:
        fh.write(strict_json.dumps(result, indent=2) + '\n')
    if args.learn:
        table = comparison_markdown(result)
        with open(os.path.splitext(args.out)[0] + '.md', 'w', encoding='utf-8') as fh:
            fh.write(table + '\n')
        print(table)
    print(f"wall time {result['wall_time_s']:.0f} s; {args.out}", file=sys.stderr)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
