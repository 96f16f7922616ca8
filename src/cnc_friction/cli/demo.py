"""
``demo``: the job a user of this project comes for.

1. The calibration table (core runner, seconds): the uncompensated plant against Table 3.
2. The embedded node graph (one process, lock step) comes up; the Figure 6 flow runs from
   the start on it (evaluate J, learn, enable compensation), then the paper's experiments
   (circles R = 25 mm at four feeds, S1-S4, for none / dob / pulse / position_pulse /
   friction-free) and the time-varying case (friction step, detection, relearning); in the
   full demo, beside it in a child process on a machine of its own, the drift study
   (``cnc-friction drift``).
3. The report: report.json, report.md and the figures in --out; the table on the terminal.
"""
from __future__ import annotations

import json
import os
import time

from .calibrate import cmd_calibrate, open_executor
from .common import eprint, fmt, machine_config, table
from .progress import StageProgress


def add_arguments(p) -> None:
    from .calibrate import add_arguments as add_calibration
    add_calibration(p, demo=True)
    p.add_argument('--machine', choices=('graph', 'core'), default='graph',
                   help='where the experiments run: the embedded one-process node graph '
                        '(default) or the core runner alone (same numbers, faster)')
    p.add_argument('--learner', choices=('efficient', 'paper'), default='efficient',
                   help='learner for the experiments (default efficient)')
    p.add_argument('--compare-paper-learner', action='store_true',
                   help="also run the paper's learner and report both (slow: ~1700 trials)")
    p.add_argument('--bag', action='store_true',
                   help='record every run as a rosbag2 in <out>/bag (rosbags package)')
    p.add_argument('--skip-calibration', action='store_true',
                   help='go straight to the experiments')


class DriftStudyProcess:
    """
    ``cnc-friction drift`` as a child process beside the demo: its own machine, its own domain.

    Its progress goes to <out>/drift/progress.log; ``result()`` waits for it and returns its
    drift_study.json (or the reason it has none, which the report then says).
    """

    def __init__(self, args):
        import subprocess
        import sys
        self.out = os.path.join(args.out, 'drift')
        os.makedirs(self.out, exist_ok=True)
        env = dict(os.environ)
        domain = int(env.get('ROS_DOMAIN_ID', '0') or 0)
        # Another ROS domain: the two graphs must never see each other's topics.
        env['ROS_DOMAIN_ID'] = str(domain + 1 if domain < 101 else domain - 1)
        command = [sys.executable, '-m', 'cnc_friction.cli.main', 'drift',
                   '--machine', args.machine, '--out', self.out, '--quiet']
        if getattr(args, 'machine_file', None):
            command += ['--machine-file', os.path.abspath(args.machine_file)]
        for item in args.set:
            command += ['--set', item]
        self.log_path = os.path.join(self.out, 'progress.log')
        self._log = open(self.log_path, 'w', encoding='utf-8')
        self.proc = subprocess.Popen(command, env=env, stdout=self._log,
                                     stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        self.t0 = time.monotonic()

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(30)
        self._log.close()

    def result(self, quiet: bool) -> dict:
        if self.proc.poll() is None and not quiet:
            eprint(f'waiting for the drift study (progress: {self.log_path})')
        rc = self.proc.wait()
        self._log.close()
        path = os.path.join(self.out, 'drift_study.json')
        if rc != 0 or not os.path.exists(path):
            eprint(f'drift study failed (exit {rc}); see {self.log_path}')
            return {'failed': f'exit {rc}, see {self.log_path}'}
        with open(path, encoding='utf-8') as fh:
            study = json.load(fh)
        study['ran_in_parallel'] = ('in a child process with a machine of its own (another '
                                    'ROS domain), beside the paper experiments')
        return study


class ProgressBar:
    """One line per stage when stderr is not a terminal, a live bar when it is (tqdm)."""

    def __init__(self, quiet: bool):
        self._progress = StageProgress(quiet)

    def __call__(self, done, total, text, elapsed_s):
        # Off a terminal the learner's every trial would be a line: its stages are enough.
        if not self._progress.tty and text.startswith('learning:'):
            return
        self._progress.update(done, total, text, elapsed_s=elapsed_s)

    def close(self):
        self._progress.close()


REDUCTION_HEADERS = ['red. %', 'ff red. %']


def summary_tables(results) -> str:
    """Return the terminal's tables of a PaperResults (experiments/paper_results.py)."""
    keys = (('contour_error_peak_um', 'peak contour'), ('tracking_error_abs_peak_um', 'abs peak'),
            ('tracking_error_rms_um', 'RMS'), ('tracking_error_abs_mean_um', 'abs mean'))
    entries = (results.circle or []) + (results.s_curve or [])
    from ..core.modes import report_row, REPORT_ROWS

    # The mode table's summary columns; a mode the run left out (--quick) has no column.
    modes = [m.name for m in REPORT_ROWS if m.summary_label is not None and entries
             and all(m.name in e.modes for e in entries)]
    headers = [report_row(m).summary_label for m in modes] + REDUCTION_HEADERS
    out = []
    for axis in ('x', 'y'):
        rows = []
        for c in results.circle or []:
            m = c.modes
            for k, label in keys:
                none = m['none'][f'{axis}_{k}']
                row = [f'{c.feed_mm_min:g}', label]
                for mode in modes:
                    row.append(fmt(m[mode][f'{axis}_{k}']))
                for mode in ('pulse', 'feedforward'):
                    p = m[mode][f'{axis}_{k}']
                    row.append(fmt(100.0 * (1.0 - p / none), 0) if none else '-')
                rows.append(row)
        out.append(f'Circles R = 25 mm, reversals of {axis.upper()} (um); '
                   'red. = pulse vs none, ff red. = feed-forward vs none (%)')
        out.append(table(['F mm/min', 'indicator'] + headers, rows))
        out.append('')
    rows = []
    for s in results.s_curve or []:
        m, a = s.modes, s.axis
        for k, label in keys[1:]:
            none = m['none'][f'{a}_{k}']
            rows.append([s.name, label]
                        + [fmt(m[mode][f'{a}_{k}']) for mode in modes]
                        + [fmt(100.0 * (1.0 - m[mode][f'{a}_{k}'] / none), 0)
                           if none else '-' for mode in ('pulse', 'feedforward')])
    if rows:
        out.append('S-curves on X (um)')
        out.append(table(['motion', 'indicator'] + headers, rows))
        out.append('')
    from ..report.report import comparisons
    comp = comparisons(results)
    if comp['paper']['cells']:
        p, h = comp['paper'], comp['honest']
        out.append(f"The paper's comparison (pulse vs dob_paper, Tables 3/4 reproduced): pulse "
                   f"better in {p['pulse_wins']} of {p['cells']} cells")
        out.append(f'The honest comparison (pulse vs the well-designed dob): pulse better in '
                   f"{h['pulse_wins']} of {h['cells']} cells")
        for r in h['losses']:
            out.append(f"  dob wins {r['text']} {r['indicator']}: dob {fmt(r['dob_um'])} um, "
                       f"pulse {fmt(r['pulse_um'])} um ({r['reason']})")
        out.append('')
    learn = results.learning or {}
    if learn:
        out.append(f"Learning ({learn.get('learner')}): {learn.get('trials')} trials, "
                   f"{fmt(learn.get('machine_time_s'), 1)} s machine time, "
                   f"{fmt(learn.get('wall_time_s'), 1)} s wall time")
        for name, st in learn.get('comparison', {}).items():
            out.append(f"  {name} learner: {st['trials']} trials, "
                       f"{fmt(st['machine_time_s'], 1)} s machine, "
                       f"{fmt(st['wall_time_s'], 1)} s wall")
    out.append('')
    from ..experiments.paper_results import BEYOND_MODE, PULSE_OPTION_MODES
    for b in (results.beyond.get(m) for m in (BEYOND_MODE, *PULSE_OPTION_MODES)):
        if not b:
            continue
        out.append(f"Beyond the paper, {b['mode']} (learned: "
                   f"{learn.get(b['mode'], {}).get('trials')} trials, "
                   f"{fmt(learn.get(b['mode'], {}).get('machine_time_s'), 1)} s machine time): "
                   f"peaks within 1 um of the friction-free floor in {b['within_floor_count']} "
                   f"of {b['cell_count']} cells, all indicators reduced >= 85 % in "
                   f"{b['reduced_85_count']}, better than "
                   + ', '.join(f'{r} in {c}' for r, c in b['better_than_count'].items()))
        worst = max(b['cells'], key=lambda r: r['peak_above_floor_um'])
        out.append(f"  largest peak above the floor: {fmt(worst['peak_above_floor_um'])} um "
                   f"({worst['cell']} {worst['axis']})")
        rl = b.get('relearning')
        if rl:
            out.append(f"  after the friction step: relearned in {rl['relearn_trials']} trials "
                       f"({fmt(100.0 * (rl['fraction'] or 0.0), 0)} %), peaks "
                       f"{fmt(rl['peak_above_floor_um'])} um above the floor")
        seeds = results.noise_seeds
        if seeds and b['mode'] == seeds['mode']:
            out.append('  other noise seeds (learned and judged on each): within the floor '
                       + ', '.join(f"{r['own']['within_floor_count']} (seed {r['seed']}, "
                                   f"largest {fmt(r['own']['worst_peak_above_floor_um'])} um)"
                                   for r in seeds['rows']))
    carried = results.controls
    if carried:
        for c, sm in carried.get('summary', {}).items():
            st, w = carried['learning'][c], sm['worst_reduction']
            rival = 'feedforward' if 'feedforward' in w else 'pulse'
            out.append(f"Carried to {c}: learned in {st['trials']} trials, "
                       f"{fmt(st['machine_time_s'], 1)} s machine time; learned at least as "
                       f"good as fitted in {sm['learned_at_least_as_good_cells']} of "
                       f"{sm['cells']} cells; smallest reduction fitted "
                       f"{fmt(100 * w['fitted'], 0)} %, learned {fmt(100 * w['learned'], 0)} %, "
                       f'{rival} {fmt(100 * w[rival], 0)} %')
    tv = results.time_varying
    if tv:
        out.append(f"Time-varying friction x{tv.step['step_coulomb_scale']:g}: J_x "
                   f"{fmt(tv.before['J_x_um'])} -> {fmt(tv.after_step['J_x_um'])} um "
                   'with the '
                   f'old functions, learning necessary after {tv.detected_after_reversals} '
                   f'reversals, relearned in {tv.relearn_trials} trials '
                   f'({fmt(100.0 * tv.relearn_trials / max(1, tv.first_trials), 0)} % of '
                   f"{tv.first_trials}) -> J_x {fmt(tv.after_relearning['J_x_um'])} um")
    study = results.drift_study
    if study and study.get('drifts'):
        from .drift_cmd import verdict_lines
        out += verdict_lines(study)
    return '\n'.join(out)


def cmd_demo(args) -> int:
    t0 = time.monotonic()
    # Checked first: a bad --set is refused before any work, calibration skipped or not.
    config = machine_config(args.set, machine_file=args.machine_file)
    # So is an unreachable --scheduler; the executor carries the many-run stages.
    with open_executor(args) as executor:
        return _demo(args, config, executor, t0)


def _demo(args, config, executor, t0) -> int:
    from ..experiments.paper import run_paper_experiments
    from ..report.report import write_report

    if not args.skip_calibration:
        cmd_calibrate(args, demo=True, executor=executor)
        print()
    bar = ProgressBar(args.quiet)
    if not args.quiet:
        where = ('embedded node graph (one process, lock step)' if args.machine == 'graph'
                 else 'core runner')
        eprint(f'experiments on the {where}')
    # The drift study learns and runs on a machine of its own (a graph in another ROS
    # domain), on the second core while this one runs the paper's experiments.
    drift_study = None if args.quick else DriftStudyProcess(args)
    if args.machine == 'graph':
        from ..client.machine import GraphMachine
        machine = GraphMachine(functions_dir=os.path.join(args.out, 'learned'), config=config)
    else:
        from ..client.machine import CoreMachine
        machine = CoreMachine(config)
    try:
        results, records = run_paper_experiments(
            machine, quick=args.quick, learner=args.learner, progress_sink=bar,
            compare_paper_learner=args.compare_paper_learner)
    except BaseException:
        if drift_study is not None:
            drift_study.stop()
        raise
    finally:
        bar.close()
        machine.close()
    if not args.quick:
        from ..experiments.calibration import dob_bandwidth_sweep
        if not args.quiet:
            eprint('observer bandwidth sweep (core runner, four feeds)')
        results.dob_bandwidth_sweep = dob_bandwidth_sweep(config, executor=executor)
        from ..experiments.noise_seeds import noise_seed_study, SEEDS
        if not args.quiet:
            eprint(f"noise seeds {', '.join(map(str, SEEDS))} (core runner): the best mode "
                   'learned and judged again')
        results.noise_seeds = noise_seed_study(
            config, results, executor=executor,
            progress=None if args.quiet else lambda t: eprint('  ' + t))
    if drift_study is not None:
        results.drift_study = drift_study.result(args.quiet)
    results.settings['wall_time_s'] = time.monotonic() - t0
    write_report(args.out, results, records,
                 progress=None if args.quiet else lambda t: eprint(t))
    if args.bag:
        from ..report.bag import write_bag
        write_bag(os.path.join(args.out, 'bag'), records,
                  progress=None if args.quiet else lambda t: eprint(t))
    print(summary_tables(results))
    print(f"\nreport: {os.path.join(args.out, 'report.md')}  ({time.monotonic() - t0:.0f} s)")
    return 0
