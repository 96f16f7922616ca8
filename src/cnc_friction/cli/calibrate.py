"""``demo`` and ``calibrate``: the calibration experiment as a terminal table plus JSON."""
from __future__ import annotations

import os
import time

from .common import (add_machine_file_argument, CliError, dumps, eprint, fmt, machine_config, MM,
                     MS, table, usage_error, write_json)
from ..core.modes import report_row
from ..experiments.paper_tables import QUICK_FEEDS_MM_MIN


def add_arguments(p, demo: bool) -> None:
    # The demo's experiments run the paper's fixed set; these shape its calibration table.
    only = '; demo: the calibration table only' if demo else ''
    p.add_argument('--out', default='out', metavar='DIR',
                   help='directory for calibration.json (default: ./out)')
    p.add_argument('--quick', action='store_true',
                   help=f"two feeds only ({', '.join(f'{f:g}' for f in QUICK_FEEDS_MM_MIN)}"
                        ' mm/min), for a first look in a few seconds')
    p.add_argument('--feeds-mm-min', type=float, nargs='+', metavar='F',
                   help="feeds to run (default: the paper's 500 1000 2000 3000)" + only)
    p.add_argument('--radius-mm', type=float, default=25.0,
                   help="circle radius (default 25 mm, Table 3's; other radii are not "
                        'compared with the paper)' + only)
    p.add_argument('--monitoring-time-ms', type=float, default=None,
                   help='a fixed monitoring time Tm after each reversal (default: the '
                        'reconstructed Tm, t3 - t0 of the uncompensated circle at each feed)'
                        + only)
    p.add_argument('--pulse-amplitude-mm-s', type=float, default=None,
                   help='hand-set reference pulse amplitude (default 1.0 mm/s)' + only)
    p.add_argument('--pulse-duration-ms', type=float, default=None,
                   help='hand-set reference pulse duration (default 40 ms)' + only)
    add_executor_arguments(p)
    p.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                   help='override a machine parameter, e.g. plant.x.friction.coulomb_N=40'
                        + ('; the demo runs every stage on that machine (the node graph gets '
                           'it as node parameters)' if demo else ''))
    add_machine_file_argument(p)
    p.add_argument('--json', action='store_true',
                   help='print the result JSON to stdout instead of the table')
    p.add_argument('--quiet', '-q', action='store_true', help='no progress lines on stderr')
    if not demo:
        p.add_argument('--strict', action='store_true',
                       help='exit 1 when the calibration criterion fails')
        p.add_argument('--scan-pulse', action='store_true',
                       help='instead: the small scan of hand pulses at F = 1000 mm/min '
                            'behind the default reference pulse')


def add_executor_arguments(p) -> None:
    """Add --processes and --scheduler: where a command's many independent runs go."""
    p.add_argument('--processes', type=int, default=2,
                   help='local worker processes (default 2; results do not depend on it)')
    p.add_argument('--scheduler', metavar='tcp://HOST:PORT', default=None,
                   help='run the many runs on the workers of this Dask scheduler instead '
                        '(default: $DASK_SCHEDULER_ADDRESS if set; the same results bit for '
                        'bit, see docs/usage.md)')


def open_executor(args):
    """Return the executor of --processes / --scheduler, refusing a bad one before any work."""
    from ..experiments.executor import ExecutorError, make_executor

    if args.processes < 1:
        raise usage_error('--processes must be >= 1')
    try:
        return make_executor(args.processes, args.scheduler)
    except ValueError as exc:
        raise usage_error(f'--scheduler: {exc}') from None
    except ExecutorError as exc:
        raise CliError(str(exc), 1) from None


def _settings(args):
    from ..experiments import calibration as cal

    tm = args.monitoring_time_ms
    if args.radius_mm <= 0 or (tm is not None and tm <= 0):
        raise usage_error('--radius-mm and --monitoring-time-ms must be > 0')
    feeds = args.feeds_mm_min or (QUICK_FEEDS_MM_MIN if args.quick else cal.FEEDS_MM_MIN)
    if any(not f > 0 for f in feeds):
        raise usage_error('--feeds-mm-min: feeds must be > 0')
    amp = (cal.HAND_PULSE[0] if args.pulse_amplitude_mm_s is None
           else args.pulse_amplitude_mm_s * MM)
    dur = cal.HAND_PULSE[1] if args.pulse_duration_ms is None else args.pulse_duration_ms * MS
    if amp < 0 or dur < 0:
        raise usage_error('--pulse-amplitude-mm-s and --pulse-duration-ms must be >= 0')
    return feeds, args.radius_mm * MM, (amp, dur), None if tm is None else tm * MS


def _progress_printer(quiet: bool):
    if quiet:
        return None
    t0 = time.monotonic()

    def show(p):
        eprint(f"[{p['index']:2d}/{p['total']}] F = {p['feed_mm_min']:6g} mm/min  "
               f"{p['mode']:<13s} X peak contour error {p['x_contour_error_peak_um']:7.2f} um"
               f'  ({time.monotonic() - t0:5.1f} s)')
    return show


def format_calibration(result: dict) -> str:
    """Return the terminal table of a run_calibration result."""
    s = result['settings']
    modes = s['modes']
    headers = ['F mm/min', 'a mm/s^2', 'Tm ms', 'paper WTFC', 'none', 'ratio', '+/-35%']
    # The hand-set pulse is the calibration's own run; the others are rows of the mode table.
    headers += ['hand pulse' if m == 'hand_pulse' else report_row(m).summary_label
                for m in modes if m != 'none']
    rows = []
    for r in result['feeds']:
        none = r['runs']['none']['x_contour_error_peak_um']
        ratio = (r['ratio_to_paper_wtfc'] or {}).get('contour_error_peak_um')
        mark = {True: 'ok', False: 'OUT', None: '-'}[r['within_band']]
        row = [fmt(r['feed_mm_min'], 0), fmt(r['reverse_acceleration_mm_s2']),
               fmt(r['runs']['none']['x_monitoring_time_s'] / MS, 0),
               fmt(r['paper_wtfc_peak_contour_error_um']), fmt(none), fmt(ratio), mark]
        row += [fmt(r['runs'][m]['x_contour_error_peak_um']) for m in modes if m != 'none']
        rows.append(row)
    tm = ('reconstructed per feed' if s['monitoring_time_s'] is None
          else f"{s['monitoring_time_s'] / MS:g} ms")
    lines = [
        f"Calibration: circles R = {s['radius_m'] / MM:g} mm, peak contour error at the X "
        f'reversals in um (Tm {tm})',
        '',
        table(headers, rows, 'r' * len(headers)),
        '',
    ]
    hp = s['hand_pulse']
    if 'hand_pulse' in modes:
        lines.append(f"hand pulse: {hp['amplitude_m_s'] / MM:g} mm/s for "
                     f"{hp['duration_s'] / MS:g} ms (rise {hp['rise_time_s'] / MS:g} ms), "
                     'hand-set reference, not learned')
    obs = s.get('observer')
    if obs:
        lines.append(f"DOB bandwidth g ({obs['source']}):")
        for a in ('x', 'y'):
            why = f", bounded by {obs[a]['bounded_by']}" if obs[a].get('bounded_by') else ''
            lines.append(f"    {a.upper()} {obs[a]['g_rad_s']:.0f} rad/s "
                         f"({obs[a]['g_hz']:.1f} Hz{why})")
        lines.append(f"DOB paper bandwidth g: {obs['dob_paper_g_rad_s']:g} rad/s on both axes "
                     "(calibrated to Table 3's WDOB X peaks)")
    if 'friction_free' in modes:
        lines.append('friction-free: same runs with all friction removed, the floor no '
                     'compensation can beat')
    lines.append('paper WTFC: Table 3, no compensation (column order inferred, see JSON)')
    summ = result['summary']
    if summ['all_within_band'] is None:
        verdict = 'not compared (no Table 3 case among the runs)'
    else:
        verdict = 'PASS' if summ['passed'] else 'FAIL'
        verdict += (f" - within band at every feed: {fmt(summ['all_within_band'])}, rising "
                    f"with feed: {fmt(summ['rising_with_feed'])}")
    lines.append(f"criterion: {summ['criterion']}")
    lines.append(f'result: {verdict}')
    if 'dob_paper_x_peaks_within_band' in summ:
        lines.append(f"dob_paper X peak contour errors within +/-35 % of Table 3's WDOB: "
                     f"{summ['dob_paper_x_peaks_within_band']} feeds")
    return '\n'.join(lines)


def format_scan(scan: dict) -> str:
    rows = [[fmt(g['amplitude_m_s'] / MM), fmt(g['duration_s'] / MS, 0),
             fmt(g['x_contour_error_peak_um']), fmt(g['y_contour_error_peak_um']),
             fmt(g['J_x_um']), fmt(g['J_y_um'])] for g in scan['grid']]
    b = scan['best']
    return '\n'.join([
        f"Hand pulse scan: circle R = {scan['radius_m'] / MM:g} mm at F = "
        f"{scan['feed_mm_min']:g} mm/min, peak contour error and J in um",
        '',
        table(['A mm/s', 'Td ms', 'X peak', 'Y peak', 'J_x', 'J_y'], rows, 'rrrrrr'),
        '',
        f"best (smallest larger-axis peak): {b['amplitude_m_s'] / MM:g} mm/s for "
        f"{b['duration_s'] / MS:g} ms",
    ])


def cmd_calibrate(args, demo: bool = False, executor=None) -> int:
    """Run the calibration (or the hand-pulse scan) on ``executor`` or the one args ask for."""
    feeds, radius_m, hand_pulse, tm_s = _settings(args)
    config = machine_config(args.set, machine_file=args.machine_file)
    if executor is not None:
        return _calibrate(args, executor, feeds, radius_m, hand_pulse, tm_s, config)
    with open_executor(args) as own:
        return _calibrate(args, own, feeds, radius_m, hand_pulse, tm_s, config)


def _calibrate(args, executor, feeds, radius_m, hand_pulse, tm_s, config) -> int:
    from ..experiments import calibration as cal

    progress = _progress_printer(args.quiet)
    if not args.quiet:
        eprint(f'runs on {executor.description}')
    t0 = time.monotonic()
    try:
        if getattr(args, 'scan_pulse', False):
            scan = cal.scan_hand_pulse(config, radius_m=radius_m, monitoring_time_s=tm_s,
                                       executor=executor,
                                       progress=None if args.quiet else lambda p: eprint(
                                           f"[{p['index']:2d}/{p['total']}] A = "
                                           f"{p['pulse'][0] / MM:g} mm/s, Td = "
                                           f"{p['pulse'][1] / MS:g} ms"))
            path = write_json(os.path.join(args.out, 'hand_pulse_scan.json'), scan)
            print(dumps(scan) if args.json else format_scan(scan))
            if not args.json:
                print(f'written: {path}')
            return 0
        result = cal.run_calibration(config, feeds, radius_m, hand_pulse, tm_s, progress,
                                     executor=executor)
    except ValueError as exc:
        # Bad combinations the parser cannot see (e.g. a circle too short for its ramps).
        raise usage_error(str(exc)) from None
    path = write_json(os.path.join(args.out, 'calibration.json'), result)
    if args.json:
        print(dumps(result))
    else:
        print(format_calibration(result))
        print(f'written: {path}  ({time.monotonic() - t0:.1f} s)')
    if getattr(args, 'strict', False) and not result['summary']['passed']:
        raise CliError('calibration criterion not met', 1)
    return 0


def cmd_demo(args) -> int:
    return cmd_calibrate(args, demo=True)
