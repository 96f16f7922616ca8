"""``cnc-friction drift``: the drift study (online monitoring and relearning under drift)."""
from __future__ import annotations

import os
import time

from .common import (add_machine_file_argument, dumps, eprint, fmt, machine_config, table,
                     usage_error, write_json)
from .progress import StageProgress

DRIFT_MODES = ('pulse', 'feedforward')


def add_arguments(sub) -> None:
    p = sub.add_parser(
        'drift', help='the drift study: friction drifts detected by online monitoring, '
                      'relearned, against fresh learnings',
        description='Learns each mode on the machine, then for every drift (friction steps '
                    'x0.5..x2, a warm-up ramp, one axis only, one direction only) runs the '
                    'monitored circle (R = 25 mm, 1000 mm/min) until online monitoring says '
                    'learning is necessary, relearns, and learns afresh on the drifted machine '
                    'for comparison; then counts false alarms over compensated reversals '
                    'without drift (other feeds, radii and noise seeds). Writes '
                    '<out>/drift_study.json.')
    p.add_argument('--machine', choices=('graph', 'core'), default='graph',
                   help='the embedded one-process node graph (default) or the core runner')
    p.add_argument('--modes', nargs='+', choices=DRIFT_MODES, default=list(DRIFT_MODES),
                   help='learned modes to study (default: pulse feedforward)')
    p.add_argument('--false-alarm-reversals', type=int, default=1000, metavar='N',
                   help='compensated reversals without drift per mode (default 1000)')
    p.add_argument('--no-fresh', action='store_true',
                   help='skip the fresh learning on each drifted machine (faster; no recovery '
                        'verdict)')
    p.add_argument('--tradeoff', action='store_true',
                   help='instead: the relearning trade-off (trials against recovery) of each '
                        'relearning variant after friction steps x0.5..x2, against fresh '
                        'learnings, on the core runner (about 40 learnings per mode); writes '
                        '<out>/drift_tradeoff.json')
    p.add_argument('--spread', action='store_true',
                   help='instead: how reproducible a fresh learning and a circle peak are '
                        '(fresh learnings with 3 noise seeds, each judged over 5 other noise '
                        "seeds on the paper's circles), on the core runner; writes "
                        '<out>/drift_spread.json')
    p.add_argument('--friction-scale', type=float, default=0.7, metavar='K',
                   help='with --spread: the Coulomb and Stribeck levels times K (default 0.7)')
    p.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                   help='override a machine parameter, e.g. plant.x.friction.coulomb_N=40')
    add_machine_file_argument(p)
    p.add_argument('--out', default='out', metavar='DIR',
                   help='directory for drift_study.json (default: ./out)')
    p.add_argument('--json', action='store_true', help='print the result JSON to stdout')
    p.add_argument('--quiet', '-q', action='store_true', help='no progress lines on stderr')
    p.set_defaults(func=cmd_drift)


def run_study(config, machine_name: str, modes, false_alarm_reversals: int, fresh: bool,
              functions_dir: str, progress_sink=None) -> dict:
    """
    Learn ``modes`` on a machine of ``config``, then the drift study on it.

    ``progress_sink(done, total, text, elapsed_s)`` as experiments/paper.py's Progress calls it.
    """
    from ..core.learning import LearningSettings
    from ..experiments.drift import run_drift_study
    if machine_name == 'graph':
        from ..client.machine import GraphMachine
        machine = GraphMachine(functions_dir=functions_dir, config=config)
    else:
        from ..client.machine import CoreMachine
        machine = CoreMachine(config)
    settings = LearningSettings()
    t0 = time.monotonic()
    try:
        learned, stats = {}, {}
        for mode in modes:
            if progress_sink:
                progress_sink(0, 1, f'learning {mode} on the nominal machine',
                              time.monotonic() - t0)
            learned[mode], stats[mode] = machine.learn(settings, mode=mode)
        out = run_drift_study(machine, settings, learned, machine.config,
                              false_alarm_reversals=false_alarm_reversals, fresh=fresh,
                              progress_sink=progress_sink)
    finally:
        machine.close()
    out['machine'] = machine_name
    out['learning'] = {m: {k: v for k, v in s.items() if k != 'notes'}
                       for m, s in stats.items()}
    out['wall_time_s'] = time.monotonic() - t0
    return out


def summary(study: dict) -> str:
    """Return the study as people read it: a row per mode and drift, then the false alarms."""
    rows = []
    for r in study['drifts']:
        d = r['detected_after_reversals']
        peaks = [f"{fmt(r[k][f'{a}_tracking_error_abs_peak_um'])}"
                 for k in ('before', 'after_drift', 'after_relearning', 'fresh') if k in r
                 for a in 'xy']
        fresh = 'fresh' in r
        rows.append([r['mode'], r['drift'],
                     '-' if d is None else f"{d['x']} / {d['y']}",
                     fmt(r['detected_in_time']) if r['detected_in_time'] is not None else 'n/a',
                     ' / '.join(peaks[0:2]), ' / '.join(peaks[2:4]), ' / '.join(peaks[4:6]),
                     ' / '.join(peaks[6:8]) if fresh else '-',
                     f"{r['relearning_trials']}"
                     + (f" ({fmt(100 * r['relearning_trial_fraction'], 0)} %)" if fresh else ''),
                     fmt(r['relearning_machine_time_s'], 1),
                     fmt(r['recovered']) if fresh else '-'])
    out = [table(['mode', 'drift', 'detected after (x / y reversals)', 'in time',
                  'peaks before (x / y um)', 'after drift', 'relearned', 'fresh',
                  'relearning trials', 'machine s', 'recovered'], rows)]
    for f in study['false_alarms']:
        out.append(f"false alarms, {f['mode']}: {f['false_alarms']} of {f['reversals']} "
                   f"compensated reversals without drift ({f['circles']} circles, 7 cells)")
    return '\n'.join(out)


def verdict_lines(study: dict) -> list:
    """Return the study's verdicts in a few lines (the demo's summary)."""
    judged = [r for r in study['drifts'] if r.get('detected_in_time') is not None]
    recovered = [r for r in study['drifts'] if 'recovered' in r]
    out = [f"Drift study: {sum(bool(r['detected_in_time']) for r in judged)} of {len(judged)} "
           'drifts of 15 % or more detected within '
           f"{study['goals']['detection_limit_reversals']} reversals of the axis"]
    if recovered:
        out.append('  relearned within 10 % or 0.3 um of a fresh learning: '
                   f"{sum(r['recovered'] for r in recovered)} of {len(recovered)}, "
                   'within 30 % of its trials: '
                   f"{sum(r['within_trial_budget'] for r in recovered)} of {len(recovered)}")
    out += [f"  false alarms, {f['mode']}: {f['false_alarms']} of {f['reversals']} reversals"
            for f in study['false_alarms']]
    return out


def tradeoff_table(result: dict) -> str:
    """Return one mode's trade-off as people read it: a row per relearning variant."""
    rows = [[v['variant'], f"{fmt(100 * v['mean_trial_fraction'], 0)} % "
             f"(max {fmt(100 * v['max_trial_fraction'], 0)} %)",
             f"{v['recovered_count']} of {len(v['cases'])}", fmt(v['mean_peak_ratio']),
             fmt(v['worst_excess_um'])] for v in result['variants']]
    return (f"relearning trade-off, {result['mode']} (friction x"
            + ', x'.join(f'{s:g}' for s in result['scales']) + ')\n'
            + table(['variant', 'trials (of a fresh learning)', 'recovered', 'peaks / fresh',
                     'worst excess (um)'], rows))


def _per_mode(args, file_name: str, study, render) -> int:
    """
    Run ``study(mode, say)`` for each of ``args.modes`` on the core runner, write and print it.

    The trade-off and the spread share this: one JSON of every mode, one rendering per mode.
    """
    progress = StageProgress(args.quiet)
    t0 = time.monotonic()
    out = {'machine': 'core', 'modes': {}}
    try:
        for mode in args.modes:
            out['modes'][mode] = study(mode, lambda text: progress.update(
                0, 0, text, elapsed_s=time.monotonic() - t0))
    finally:
        progress.close()
    out['wall_time_s'] = time.monotonic() - t0
    path = write_json(os.path.join(args.out, file_name), out)
    if args.json:
        print(dumps(out))
    else:
        for result in out['modes'].values():
            print(render(result))
        eprint(f"{path} ({out['wall_time_s']:.0f} s)")
    return 0


def cmd_tradeoff(args, config) -> int:
    from ..client.machine import CoreMachine
    from ..core.learning import LearningSettings
    from ..core.learning.settings import relearning_for_mode
    from ..experiments.drift import relearning_tradeoff

    def study(mode, say):
        settings = LearningSettings()
        learned, _ = CoreMachine(config).learn(settings, mode=mode)
        result = relearning_tradeoff(lambda: CoreMachine(config), settings, learned, mode,
                                     say=say)
        result['default'] = {
            k: getattr(relearning_for_mode(settings, mode), k)
            for k in ('relearning', 'relearning_anchors', 'relearning_duration_first')}
        return result
    return _per_mode(args, 'drift_tradeoff.json', study, lambda result: (
        f"{tradeoff_table(result)}\ndefault for {result['mode']}: {result['default']}\n"))


def cmd_spread(args, config) -> int:
    import copy
    from ..client.machine import CoreMachine
    from ..core.learning import LearningSettings
    from ..experiments.learning_spread import learning_spread, markdown
    if not (0.05 <= args.friction_scale <= 20.0):
        raise usage_error('--friction-scale must be within 0.05..20')

    def make_machine(seed):
        c = copy.deepcopy(config)
        c.plant.seed = int(seed)
        return CoreMachine(c)
    return _per_mode(
        args, 'drift_spread.json',
        lambda mode, say: learning_spread(make_machine, LearningSettings(), mode,
                                          args.friction_scale, say=say),
        lambda result: (f"{result['mode']}, friction x{result['friction_scale']:g}: peaks mean "
                        f"+- sd over noise seeds {result['judging_seeds']}\n"
                        + '\n'.join(markdown(result)) + '\n'))


def cmd_drift(args) -> int:
    if args.false_alarm_reversals < 0:
        raise usage_error('--false-alarm-reversals must be >= 0')
    config = machine_config(args.set, machine_file=args.machine_file)
    if args.tradeoff:
        return cmd_tradeoff(args, config)
    if args.spread:
        return cmd_spread(args, config)
    progress = StageProgress(args.quiet)
    try:
        study = run_study(config, args.machine, tuple(args.modes), args.false_alarm_reversals,
                          not args.no_fresh, os.path.join(args.out, 'learned_drift'),
                          lambda done, total, text, elapsed_s: progress.update(
                              done, total, text, elapsed_s=elapsed_s))
    finally:
        progress.close()
    path = write_json(os.path.join(args.out, 'drift_study.json'), study)
    if args.json:
        print(dumps(study))
    else:
        print(summary(study))
        print('\n'.join(verdict_lines(study)))
        eprint(f'{path} ({study["wall_time_s"]:.0f} s)')
    return 0
