"""``run circle|s-curve|sinusoid``: one motion, its eight indicators and J."""
from __future__ import annotations

import math

from .common import (add_machine_file_argument, CliError, dumps, eprint, fmt, machine_config, MM,
                     MS, table, UM, usage_error)
from ..core import modes

SCHEMA = 'cnc_friction.run/1'
ROWS = (('contour_error_peak_um', 'peak contour error'),
        ('tracking_error_abs_peak_um', 'abs peak tracking error'),
        ('tracking_error_rms_um', 'RMS tracking error'),
        ('tracking_error_abs_mean_um', 'abs mean tracking error'))
# The option of each function a mode takes (core/modes.py Function names), and its unit.
FUNCTION_OPTIONS = {'amplitude_m_s': ('pulse_amplitude_mm_s', MM),
                    'amplitude_m': ('pulse_amplitude_um', UM),
                    'duration_s': ('pulse_duration_ms', MS),
                    'swing_A': ('feedforward_A', 1.0),
                    'build_up_m': ('build_up_um', UM)}


def _flag(function_name: str) -> str:
    return '--' + FUNCTION_OPTIONS[function_name][0].replace('_', '-')


def _either(names) -> str:
    names = list(names)
    return names[0] if len(names) == 1 else ', '.join(names[:-1]) + ' or ' + names[-1]


def _function_help(what: str, function_name: str, default: str = '') -> str:
    """Help of a function's option: the modes that take it and its hand-set value."""
    takers = modes.taking(function_name)
    text = f"hand-set {what} (mode{'s' * (len(takers) > 1)} {', '.join(takers)}"
    return text + (f'; default {default}' if default else '') + ')'


def add_arguments(sub) -> None:
    """Add ``run`` with its three motions to the subparsers ``sub``."""
    run = sub.add_parser('run', help='run one motion and print its indicators',
                         description='Run one motion program and print the eight friction '
                                     'compensation indicators and J per axis (um).')
    motions = run.add_subparsers(dest='motion', metavar='MOTION', required=True)

    c = motions.add_parser('circle', help="circular interpolation (the paper's circle test)")
    c.add_argument('--radius-mm', type=float, default=25.0, help='radius (default 25 mm)')
    c.add_argument('--feed-mm-min', type=float, default=1000.0,
                   help='feed F (default 1000 mm/min); reverse acceleration F^2/R')
    c.add_argument('--cw', action='store_true', help='clockwise (default counter-clockwise)')
    c.add_argument('--revolutions', type=float, default=1.0, help='default 1')
    c.add_argument('--start-angle-deg', type=float, default=-45.0, help='default -45 deg')
    c.add_argument('--tangential-acceleration-mm-s2', type=float, default=500.0,
                   help='peak acceleration of the speed ramps (default 500 mm/s^2)')

    s = motions.add_parser('s-curve', help='one-axis trapezoidal-velocity back-and-forth '
                                           "motion (the paper's S1..S4)")
    s.add_argument('--name', choices=('S1', 'S2', 'S3', 'S4'), default=None,
                   help="the paper's S-curve (default S1 unless the three values below "
                        'are given)')
    s.add_argument('--axis', choices=('x', 'y'), default='x', help='moving axis (default x)')
    s.add_argument('--acceleration-mm-s2', type=float, help='custom: acceleration a')
    s.add_argument('--velocity-mm-s', type=float, help='custom: velocity v')
    s.add_argument('--distance-mm', type=float, help='custom: distance d (sign: direction)')
    s.add_argument('--cycles', type=int, default=1, help='back-and-forth moves (default 1)')
    s.add_argument('--dwell-ms', type=float, default=0.0,
                   help='rest at each turnaround (default 0: reverse at a)')

    n = motions.add_parser('sinusoid', help='the learning motion: one sinusoidal period, '
                                            'one reversal')
    n.add_argument('--reverse-acceleration-mm-s2', type=float, default=11.11,
                   help='reverse acceleration at the reversal (default 11.11 mm/s^2)')
    n.add_argument('--axis', choices=('x', 'y', 'xy'), default='x',
                   help='moving axis or both (default x)')
    n.add_argument('--half-period-ms', type=float, default=600.0,
                   help='time from start to the reversal (default 600 ms)')
    n.add_argument('--direction', type=int, choices=(1, -1), default=1,
                   help='+1: first towards positive positions (default)')

    for p in (c, s, n):
        g = p.add_argument_group('machine and compensation')
        g.add_argument('--mode', choices=modes.names(), default='none',
                       help='friction compensation in use (default none)')
        g.add_argument('--friction-free', action='store_true',
                       help='remove all friction from the plant (embedded only)')
        on_graph = " embedded, the graph's learned functions on a graph"
        g.add_argument('--pulse-amplitude-mm-s', type=float, help=_function_help(
            'velocity pulse amplitude', 'amplitude_m_s',
            f"{modes.function('amplitude_m_s').hand_set / MM:g} mm/s{on_graph}"))
        g.add_argument('--pulse-amplitude-um', type=float,
                       help=_function_help('position pulse amplitude', 'amplitude_m'))
        g.add_argument('--pulse-duration-ms', type=float, help=_function_help(
            'pulse duration', 'duration_s', f"{modes.function('duration_s').hand_set / MS:g} ms"))
        g.add_argument('--feedforward-A', type=float, help=_function_help(
            'friction current swing', 'swing_A',
            f"{modes.function('swing_A').hand_set:g} A{on_graph}"))
        g.add_argument('--build-up-um', type=float, help=_function_help(
            'feed-forward build-up distance', 'build_up_m',
            f"{modes.function('build_up_m').hand_set / UM:g} um"))
        g.add_argument('--monitoring-time-ms', type=float,
                       help='monitoring time Tm after each reversal (default: reconstructed, '
                            't3 - t0 of the same motion run uncompensated, per axis)')
        g.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                       help='override a machine parameter (embedded), e.g. '
                            'plant.x.friction.coulomb_N=40')
        g.add_argument('--seed', type=int, help='measurement noise seed (embedded)')
        add_machine_file_argument(g)
        where = g.add_mutually_exclusive_group()
        where.add_argument('--embedded', dest='where', action='store_const', const='embedded',
                           help='run on the core runner in this process')
        where.add_argument('--graph', dest='where', action='store_const', const='graph',
                           help='run on a running node graph (cnc-friction up)')
        g.add_argument('--graph-timeout-s', type=float, default=10.0,
                       help='how long a found graph may take to be ready (default 10 s); '
                            'without --graph a graph is looked for only briefly')
        g.add_argument('--namespace', default='', help='namespace of the graph to use')
        o = p.add_argument_group('output')
        o.add_argument('--json', action='store_true', help='print JSON instead of the table')
        o.add_argument('--per-reversal', action='store_true',
                       help="also list every reversal's indicators in the table")
        o.add_argument('--save-record', metavar='FILE.npz',
                       help='save the servo record (all columns, SI) as .npz')
        p.set_defaults(where=None)


def _need_positive(**values) -> None:
    for name, v in values.items():
        if v is not None and not (math.isfinite(v) and v > 0):
            raise usage_error(f"--{name.replace('_', '-')} must be > 0, got {v:g}")


def build_program(args):
    """(MotionProgram, indicator options) for the parsed ``run`` arguments."""
    from ..core import trajectory

    try:
        if args.motion == 'circle':
            _need_positive(radius_mm=args.radius_mm, feed_mm_min=args.feed_mm_min,
                           revolutions=args.revolutions,
                           tangential_acceleration_mm_s2=args.tangential_acceleration_mm_s2)
            radius_m = args.radius_mm * MM
            prog = trajectory.circle(
                radius_m, trajectory.mm_min_to_m_s(args.feed_mm_min), ccw=not args.cw,
                start_angle_rad=math.radians(args.start_angle_deg),
                revolutions=args.revolutions,
                tangential_acceleration_m_s2=args.tangential_acceleration_mm_s2 * MM)
            return prog, {'contour': 'circle', 'center_m': (0.0, 0.0), 'radius_m': radius_m}
        if args.motion == 's-curve':
            custom = (args.acceleration_mm_s2, args.velocity_mm_s, args.distance_mm)
            if any(v is not None for v in custom):
                if args.name or any(v is None for v in custom):
                    raise usage_error('a custom s-curve needs all of --acceleration-mm-s2, '
                                      '--velocity-mm-s, --distance-mm and no --name')
                _need_positive(acceleration_mm_s2=custom[0], velocity_mm_s=custom[1])
                prog = trajectory.s_curve(args.axis, acceleration_m_s2=custom[0] * MM,
                                          velocity_m_s=custom[1] * MM,
                                          distance_m=custom[2] * MM, cycles=args.cycles,
                                          dwell_s=args.dwell_ms * MS)
            else:
                prog = trajectory.paper_s_curve(args.name or 'S1', args.axis,
                                                cycles=args.cycles, dwell_s=args.dwell_ms * MS)
            return prog, {'contour': None}
        _need_positive(reverse_acceleration_mm_s2=args.reverse_acceleration_mm_s2,
                       half_period_ms=args.half_period_ms)
        axes = ('x', 'y') if args.axis == 'xy' else (args.axis,)
        prog = trajectory.sinusoid(args.reverse_acceleration_mm_s2 * MM,
                                   half_period_s=args.half_period_ms * MS, axes=axes,
                                   direction=args.direction)
        # Both axes together move along a diagonal line: measure the contour against it.
        return prog, {'contour': 'path' if len(axes) == 2 else None}
    except ValueError as exc:
        raise usage_error(str(exc)) from None


def pulse_functions(args, on_graph: bool):
    """
    Return (PulseFunctions or None, description dict or None) from the function options.

    The options given must be functions the mode takes (core/modes.py); what is not given is
    the mode's hand-set value, or on a graph with none given the graph's functions.
    """
    from ..core.compensation import PulseFunctions

    m = modes.mode(args.mode)
    given = {}
    for name, (dest, unit) in FUNCTION_OPTIONS.items():
        value = getattr(args, dest)
        if value is None:
            continue
        if name not in m.learned_names:
            raise usage_error(f'{_flag(name)} is for --mode {_either(modes.taking(name))}, '
                              f'not --mode {m.name}')
        given[name] = value * unit
    if not m.learned:
        return None, None
    if not given and on_graph:
        what = 'feed-forward' if m.feedforward else 'pulse'
        return None, {'source': f"graph's current {what} functions"}
    values = []
    for f in m.functions:
        value = given.get(f.name, f.hand_set)
        if value is None:
            raise usage_error(f'--mode {m.name} needs {_flag(f.name)}')
        if not (math.isfinite(value) and value >= 0):
            raise usage_error(f'{_flag(f.name)}: the {f.meaning} must be >= 0')
        values.append(value)
    return (PulseFunctions.constant(*values),
            {'source': 'hand-set (constant)', **{f.name: v for f, v in zip(m.functions, values)}})


def compute_indicators(record, monitoring_time_s: float, opts: dict) -> dict:
    from ..core.indicators import motion_indicators

    return motion_indicators(record, monitoring_time_s, **opts)


def reconstructed_tm_s(program, args, record) -> dict:
    """
    Return {axis: Tm}: the reconstructed monitoring time (docs/method-indicators.md).

    Tm is t3 - t0 of the motion run uncompensated, as the report judges every method. An
    uncompensated run is its own reference; otherwise the core runner runs the motion
    uncompensated on the embedded machine (with --set/--seed; for a graph run its defaults,
    which the graph equals bit for bit when its parameters are the defaults).
    """
    from ..core import runner
    from ..core.indicators import reconstructed_monitoring_times_s

    if modes.mode(args.mode).compensates or args.friction_free:
        config = machine_config(args.set, args.seed, args.machine_file)
        record = runner.run_motion(program, config, 'none')
    return reconstructed_monitoring_times_s(record)


def run_embedded(program, args, functions):
    from ..core import runner

    config = machine_config(args.set, args.seed, args.machine_file)
    return runner.run_motion(program, config, args.mode, functions,
                             friction_free=args.friction_free)


def format_result(result: dict, per_reversal: bool = False) -> str:
    ind = result['indicators']
    prog = result['program']
    head = f"{prog['name']}: {prog['samples']} samples, {prog['duration_s']:.3f} s"
    ra = prog['metadata'].get('reverse_acceleration_m_s2')
    if ra:
        head += f', reverse acceleration {ra / MM:.2f} mm/s^2'
    head += f"; mode {result['mode']}"
    if result.get('friction_free'):
        head += ' (friction-free)'
    head += f"; {result['source']}"
    rows = [[label, fmt(ind.get(f'x_{k}'), 3), fmt(ind.get(f'y_{k}'), 3)] for k, label in ROWS]
    rows.append(['J (evaluation function)', fmt(ind.get('J_x_um'), 3), fmt(ind.get('J_y_um'), 3)])
    rows.append(['reversals', fmt(ind.get('x_reversal_count')), fmt(ind.get('y_reversal_count'))])
    tm = result['monitoring_time_s']
    tm_text = (f'{tm / MS:g} ms' if not isinstance(tm, dict) else
               'reconstructed ' + ', '.join(f'{a.upper()} {fmt(v / MS, 0)} ms'
                                            for a, v in sorted(tm.items())))
    lines = [head, f'indicators over Tm = {tm_text} after each reversal, um', '',
             table(['indicator', 'X', 'Y'], rows)]
    if result.get('pulse'):
        p = result['pulse']
        desc = p['source']
        if 'amplitude_m_s' in p:
            desc += f": {p['amplitude_m_s'] / MM:g} mm/s for {p['duration_s'] / MS:g} ms"
        elif 'amplitude_m' in p:
            desc += f": {p['amplitude_m'] / UM:g} um for {p['duration_s'] / MS:g} ms"
        elif 'swing_A' in p:
            desc += f": {p['swing_A']:g} A swing, built up over {p['build_up_m'] / UM:g} um"
        lines += ['', f"{'feed-forward' if 'swing_A' in p else 'pulse'}: {desc}"]
    if per_reversal:
        rows = []
        for axis in ('x', 'y'):
            for r in ind.get(f'{axis}_per_reversal') or []:
                rows.append([axis.upper(), fmt(r['time_s'], 3), f"{r['direction']:+d}",
                             fmt(r['reverse_acceleration_m_s2'] / MM),
                             fmt(r['contour_error_peak_um'], 3),
                             fmt(r['tracking_error_abs_peak_um'], 3),
                             fmt(r['tracking_error_rms_um'], 3),
                             fmt(r['tracking_error_abs_mean_um'], 3)])
        if rows:
            lines += ['', table(['axis', 't s', 'dir', 'a mm/s^2', 'contour pk', 'abs pk',
                                 'RMS', 'abs mean'], rows, 'lrrrrrrr')]
    return '\n'.join(lines)


def cmd_run(args) -> int:
    from . import graph_link

    if args.monitoring_time_ms is not None:
        _need_positive(monitoring_time_ms=args.monitoring_time_ms)
    program, opts = build_program(args)
    # Every argument check before a graph is looked for, so a typo fails at once.
    pulse_functions(args, on_graph=modes.mode(args.mode).learned)
    if args.set or args.seed is not None or args.machine_file:
        machine_config(args.set, args.seed, args.machine_file)
    where = args.where
    client = None
    if where in (None, 'graph'):
        if where is None and (args.friction_free or args.set or args.seed is not None
                              or args.machine_file):
            where = 'embedded'   # options only the embedded machine has
        else:
            client = graph_link.find_graph(args.graph_timeout_s, required=where == 'graph',
                                           namespace=args.namespace)
            where = 'graph' if client is not None else 'embedded'
    if where == 'graph' and (args.friction_free or args.set or args.seed is not None
                             or args.machine_file):
        graph_link.close(client)
        raise usage_error('--friction-free, --set, --seed and --machine-file apply to '
                          '--embedded runs only; '
                          "set parameters on the graph's nodes instead")
    graph_indicators = None
    try:
        functions, pulse = pulse_functions(args, on_graph=where == 'graph')
        if where == 'graph':
            record, graph_indicators = graph_link.run_motion(client, program, args.mode,
                                                             functions)
        else:
            record = run_embedded(program, args, functions)
    finally:
        graph_link.close(client)
    tm_s = (args.monitoring_time_ms * MS if args.monitoring_time_ms is not None
            else reconstructed_tm_s(program, args, record))
    # The same function of the record in both places, so graph and embedded compare 1:1.
    indicators = compute_indicators(record, tm_s, opts)
    result = {
        'schema': SCHEMA,
        'source': where,
        'program': {'name': program.name, 'kind': args.motion, 'samples': len(program),
                    'duration_s': program.duration_s,
                    'sample_period_s': program.sample_period_s,
                    'metadata': program.metadata},
        'mode': args.mode,
        'friction_free': bool(args.friction_free),
        'pulse': pulse,
        'monitoring_time_s': tm_s,
        'contour': opts['contour'],
        'indicators': indicators,
    }
    if graph_indicators is not None:
        # What the graph's performance monitor published for the same motion.
        result['graph_monitor_indicators'] = graph_indicators
    if args.save_record:
        _save_record(args.save_record, record)
    print(dumps(result) if args.json else format_result(result, args.per_reversal))
    if args.save_record and not args.json:
        eprint(f'record written: {args.save_record}')
    return 0


def _save_record(path: str, record) -> None:
    import numpy as np

    arrays = {'time_s': record.time_s, 'sample_period_s': np.array(record.sample_period_s)}
    arrays.update({name.replace('.', '__'): col for name, col in record.columns.items()})
    arrays['reversals'] = np.array([(r.index, 'xy'.index(r.axis), r.direction,
                                     r.reverse_acceleration_m_s2) for r in record.reversals],
                                   dtype=float).reshape(-1, 4)
    try:
        np.savez_compressed(path, **arrays)
    except OSError as exc:
        raise CliError(f'cannot write {path}: {exc.strerror or exc}') from None
