"""``trace`` and ``fit``: a measured-style trace from the emulator, and the fit of an axis."""
from __future__ import annotations

from .common import (add_machine_file_argument, CliError, dumps, eprint, machine_config, MM,
                     usage_error)


def add_arguments(sub) -> list:
    t = sub.add_parser('trace', help='a measured-style trace CSV of one axis from the emulator',
                       description='Back-and-forth strokes of 1 - cos shape at several feeds '
                                   'on one axis of the emulated machine (any machine through '
                                   "--set), uncompensated, under the project's own slave; "
                                   'writes the columns of a measured trace (t_s, '
                                   'position_command_m, velocity_command_m_s, '
                                   'acceleration_command_m_s2, position_m, position_motor_m, '
                                   'force_N).')
    t.add_argument('out', metavar='OUT.csv', help='the trace file to write')
    t.add_argument('--axis', choices=('x', 'y'), default='x', help='the axis (default x)')
    t.add_argument('--feeds-mm-min', type=float, nargs='+', metavar='F',
                   help='feeds, one group of strokes each (default 500 1000 2000 3000)')
    t.add_argument('--amplitude-mm', type=float, default=5.0,
                   help='stroke amplitude A of q = A (1 - cos w t) (default 5 mm)')
    t.add_argument('--periods', type=int, default=2, help='strokes per feed (default 2)')
    t.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                   help='override a machine parameter, e.g. plant.x.friction.coulomb_N=40')
    t.add_argument('--seed', type=int, help='measurement noise seed (plant.seed)')
    add_machine_file_argument(t)
    t.add_argument('--json', action='store_true', help='print a JSON summary')
    return [t]


def cmd_trace(args) -> int:
    from ..core import trace as trace_mod
    from ..experiments import fit

    config = machine_config(args.set, args.seed, args.machine_file)
    try:
        program = fit.trace_program(
            args.feeds_mm_min or fit.TRACE_FEEDS_MM_MIN, args.amplitude_mm * MM, args.periods,
            args.axis, sample_period_s=config.controller.sample_period_s)
    except ValueError as exc:
        raise usage_error(str(exc)) from None
    columns = fit.emulator_trace(config, program, args.axis)
    try:
        path = trace_mod.write_trace(args.out, columns)
    except OSError as exc:
        raise CliError(f'cannot write {args.out}: {exc.strerror or exc}') from None
    summary = {'file': path, 'axis': args.axis, 'samples': len(program),
               'duration_s': program.duration_s,
               'feeds_mm_min': program.metadata['feeds_mm_min'],
               'amplitude_m': program.metadata['amplitude_m'],
               'columns': list(columns)}
    if args.json:
        print(dumps(summary))
    else:
        eprint(f"{path}: {summary['samples']} samples, {summary['duration_s']:.2f} s, axis "
               f"{args.axis}, feeds {' '.join(f'{f:g}' for f in summary['feeds_mm_min'])} "
               'mm/min')
    return 0


def add_fit_arguments(sub) -> list:
    f = sub.add_parser('fit', help='fit the emulated axis to measured traces: machine file '
                                   'and report',
                       description='Stage 1 IDIM-LS, stage 2 output-error refinement of the '
                                   "emulator's plant by closed-loop simulation, then the "
                                   'closed-loop check; the last of several traces is held '
                                   'out. Writes machine.yaml (for --machine-file), fit.json, '
                                   'fit_report.md and fit_report.png to --out.')
    f.add_argument('traces', nargs='+', metavar='TRACE.csv',
                   help='trace files (docs/usage.md: the columns); the last of several is '
                        'held out')
    f.add_argument('--out', default='out/fit', metavar='DIR',
                   help='directory for the outputs (default: ./out/fit)')
    f.add_argument('--axis', choices=('x', 'y'), default='x',
                   help='the axis the traces are of (default x)')
    f.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                   help='the base machine: what the fit does not change (drive, sensors, the '
                        'controller that recorded the trace as controller.<axis>.*)')
    add_machine_file_argument(f)
    f.add_argument('--processes', type=int, default=2,
                   help='worker processes for the simulations (default 2)')
    f.add_argument('--max-iterations', type=int, default=15,
                   help='refinement evaluations at most (default 15)')
    f.add_argument('--learn', action='store_true',
                   help='then learn the pulse and the feed-forward on the fitted twin (core '
                        'runner), write learned_pulse.json and learned_feedforward.json, and '
                        "report the predicted reversal peaks ('learned on the twin')")
    f.add_argument('--functions', nargs='+', metavar='FILE',
                   help='instead of --learn: learned-functions files (`cnc-friction learn '
                        '--machine core --machine-file OUT/machine.yaml`); refused unless '
                        'learned on the machine this fit gives')
    f.add_argument('--feeds-mm-min', type=float, nargs='+', metavar='F',
                   help='with --learn/--functions: the feeds of the predictions (default: '
                        "the feeds of the traces' strokes)")
    f.add_argument('--learning', action='append', default=[], metavar='NAME=VALUE',
                   help='with --learn: a learning setting, e.g. --learning coarse_iterations=8')
    f.add_argument('--json', action='store_true', help='print the result JSON to stdout')
    f.add_argument('--quiet', '-q', action='store_true', help='no progress on stderr')
    return [f]


def _twin_arguments(args):
    """
    Return (learning settings, {mode: KeptFunctions}) of --learn/--functions, all checked.

    Every refusal here comes before the fit, so a refused run writes nothing.
    """
    import math

    from .common import learning_settings
    from ..core import params
    from ..core.learning import LearningSettings
    from ..core.persistence import load_learned, PersistenceError
    from ..experiments import fit_twin

    if args.learn and args.functions:
        raise usage_error('give --learn or --functions, not both')
    if (args.feeds_mm_min or args.learning) and not (args.learn or args.functions):
        raise usage_error('--feeds-mm-min and --learning go with --learn or --functions')
    if args.learning and not args.learn:
        raise usage_error('--learning goes with --learn (a functions file has its settings)')
    if args.feeds_mm_min and any(not (math.isfinite(f) and f > 0) for f in args.feeds_mm_min):
        raise usage_error('--feeds-mm-min: feeds must be finite and > 0 mm/min')
    settings = learning_settings(args.learning)
    kept = {}
    for path in args.functions or ():
        try:
            k = load_learned(path)
        except FileNotFoundError:
            raise CliError(f'refused, nothing written: --functions {path}: no such file',
                           2) from None
        except PersistenceError as exc:
            raise CliError(f'refused, nothing written: --functions {exc}', 2) from None
        reason = fit_twin.check_axis(k, args.axis)
        if reason:
            raise CliError(f'refused, nothing written: --functions {reason}', 2)
        if k.mode in kept:
            raise CliError(f'refused, nothing written: --functions: two files of mode '
                           f'{k.mode} ({kept[k.mode].path}, {path})', 2)
        kept[k.mode] = k
    if kept:
        try:   # the range of the predictions' 'within the learned range'
            settings = params.replace(LearningSettings(), next(iter(kept.values())).settings)
        except ValueError:
            settings = LearningSettings()
    return settings, kept


def cmd_fit(args) -> int:
    import time

    from .progress import StageProgress
    from ..core.trace import TraceError
    from ..report import fit_report

    if args.processes < 1 or args.max_iterations < 1:
        raise usage_error('--processes and --max-iterations must be >= 1')
    config = machine_config(args.set, machine_file=args.machine_file)
    settings, kept = _twin_arguments(args)
    bar = StageProgress(quiet=args.quiet)
    t0 = time.monotonic()

    def progress(text, done, total):
        bar.update(done, total or max(done, 1), text, stage=text.split(',')[0])

    try:
        result = fit_report.run_fit(args.traces, config, args.axis, args.processes,
                                    args.max_iterations, progress)
    except TraceError as exc:
        raise CliError(f'refused, nothing written: {exc}', 2) from None
    except ValueError as exc:
        raise CliError(f'cannot fit, nothing written: {exc}', 2) from None
    finally:
        bar.close()
    if args.learn or kept:
        _learned_on_twin(args, result, config, settings, kept)
    try:
        paths = fit_report.write_outputs(result, config, args.out)
    except OSError as exc:
        raise CliError(f'cannot write to {args.out}: {exc.strerror or exc}') from None
    wall = time.monotonic() - t0
    public = {k: v for k, v in result.items() if k != 'config' and not k.startswith('_')}
    public['outputs'] = paths
    if args.json:
        print(dumps(public))
        return 0
    for row in public['parameters']:
        std = '' if row['std'] is None else f" +- {row['std']:.2g}"
        print(f"{row['name']:40s} {row['value']:12.5g}{std:12s} {row['source']}")
    for kind, r in [('fitted', r) for r in public['check']['fitted']] + (
            [('held out', public['check']['held_out'])] if public['check']['held_out'] else []):
        print(f"{kind:8s} {r['file']}: force error {100 * r['force_relative_error']:.1f} % "
              f"(IDIM-LS {100 * r['idim_force_relative_error']:.1f} %), position error "
              f"{100 * r['position_error_relative_error']:.1f} %")
    twin = public.get('learned_on_twin')
    if twin:
        modes = list(twin['functions'])
        print(f'learned on the twin: peak {args.axis} contour error (um), circles R = '
              f"{twin['radius_m'] * 1e3:g} mm: feed mm/min  none  " + '  '.join(modes))
        for r in twin['rows']:
            print(f"  {r['feed_mm_min']:8g}  {r['none_um']:6.2f}  "
                  + '  '.join(f"{r[f'{m}_um']:6.2f}" for m in modes))
        print('drive settings the twin assumed, to check against your drive: '
              + ', '.join(f"{d['name']}" for d in twin['drive_settings']
                          if not d['source'].startswith('agrees')) + ' (the report)')
    print(f"machine file {paths['machine_file']}, report {paths['report']} "
          f'({wall:.1f} s wall)')
    return 0


def _learned_on_twin(args, result, base, settings, kept) -> None:
    """Learn on the twin (or check the given files against it) and add the report section."""
    from ..experiments import fit_twin
    from ..report import fit_report

    twin = result['config']
    if kept:
        for k in kept.values():
            reason = fit_twin.check_functions(k, twin, args.axis)
            if reason:
                raise CliError(f'refused, nothing written: --functions {reason}', 2)
        learned = {m: (k.learned, None) for m, k in kept.items()}
        files = {m: k.path for m, k in kept.items()}
    else:
        if not args.quiet:
            eprint(f"learning {' and '.join(fit_twin.TWIN_MODES)} on the twin "
                   f'({args.processes} processes)')
        learned = fit_twin.learn_modes(twin, fit_twin.TWIN_MODES, settings, args.processes)
        files = {m: fit_report.learned_file(args.out, m) for m in learned}
    if not args.quiet:
        eprint('predicting the reversal peaks on the twin')
    fit_report.add_twin(result, base, learned, files, args.feeds_mm_min, settings,
                        args.processes)
