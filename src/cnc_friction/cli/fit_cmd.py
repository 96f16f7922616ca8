"""``trace`` and ``fit``: a measured-style trace from the emulator, and the fit of an axis."""
from __future__ import annotations

from .common import CliError, dumps, eprint, machine_config, MM, usage_error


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
    t.add_argument('--json', action='store_true', help='print a JSON summary')
    return [t]


def cmd_trace(args) -> int:
    from ..core import trace as trace_mod
    from ..experiments import fit

    config = machine_config(args.set, args.seed)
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
