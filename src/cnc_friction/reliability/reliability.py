"""
Reliability of the node graph: faults injected, bad input refused, and a soak.

    python -m cnc_friction.reliability.reliability [--soak-hours H | --quick] [--out FILE]

(a) fault injections through the one-process graph (emergency stop mid-motion, a
    following-error fault from a friction jump on the running plant, a burst of service
    calls and parameter sets during a lock-step motion; in real time: the plant stops
    reporting, the slave stops commanding; faults during learning): experiments.faults,
    experiments.learning_faults;
(b) bad input: corrupted motion programs, refused parameters, services in the wrong state -
    each must be refused with a reason and change nothing: experiments.refusals;
(c) a soak: ``--soak-hours`` of simulated machine time of mixed motions (circles at several
    feeds, S-curves, learning-style reversal motions, mode switches) in lock step, with the
    process's memory (VmRSS) and the wall time per servo step at the start and the end:
    experiments.soak.

It writes docs/reliability.md (experiments.reliability_report: tables, the command and the
date). The tests (test/test_reliability.py, test/test_bad_input.py, ...) check the same
things precisely, with the harness these scenarios use too (cnc_friction.reliability.harness).
"""
from __future__ import annotations

import argparse
import datetime
import os
import platform
import sys
import time

from .faults import (fault_emergency_stop, fault_following_error, fault_input_cases,
                     fault_lock_step_plant_silent, fault_plant_reset, fault_real_time_late_slave,
                     fault_real_time_plant_silent, fault_real_time_slave_silent, fault_row,
                     fault_service_burst, guarded)
from .harness import TappedGraph
from .learning_faults import (learning_emergency_stop, learning_fault_in_a_trial,
                              learning_processes_killed)
from .refusals import run_refusals
from .reliability_report import render
from .soak import run_soak
from ..core.friction import LuGreParams


def repo_root() -> str:
    """Return the checkout this module runs from: the report's commit and default path only."""
    return os.path.abspath(os.path.join(os.path.dirname(__file__), '..', '..', '..'))


def run_faults() -> list[dict]:
    """Run every fault injection (experiments.faults, .learning_faults): the table's rows."""
    rows = []
    m = TappedGraph()
    try:
        rows.append(guarded('emergency stop', fault_emergency_stop, m))
        # The injections of test/test_reliability.py (INJECTIONS): 50 um, since at 25 um the
        # controlled stop braking against 300 N trips the limit again; the friction restored
        # to the plant's defaults (a stale value makes every later record differ from the
        # core's); 0.05 A, below the 16.5 N Coulomb friction.
        friction = LuGreParams()
        rows.append(guarded('friction jump', fault_following_error, m, 'friction jump',
                            {'safety.following_error_limit_m': 50e-6},
                            {'x.friction.coulomb_N': 300.0, 'x.friction.static_N': 300.0},
                            {'x.friction.coulomb_N': friction.coulomb_N,
                             'x.friction.static_N': friction.static_N}))
        rows.append(guarded('amplifier current drop', fault_following_error, m,
                            'amplifier current drop', {}, {'x.peak_current_A': 0.05},
                            {'x.peak_current_A': 20.0}))
        rows.append(guarded('plant reset during a motion', fault_plant_reset, m))
        rows.append(guarded('service burst', fault_service_burst, m))
        rt = TappedGraph('real_time', domain_id=190 + os.getpid() % 40)
        try:
            rows.append(guarded('plant stops reporting', fault_real_time_plant_silent, rt))
            rows.append(guarded('slave stops commanding', fault_real_time_slave_silent, rt))
            rows.append(guarded('late slave', fault_real_time_late_slave, rt))
            try:
                rows += fault_input_cases(m, rt)
            except Exception as exc:   # noqa: BLE001
                rows.append(fault_row('input cases', '', '', f'{type(exc).__name__}: {exc}',
                                      False))
        finally:
            rt.close()
        rows.append(guarded('plant stops answering', fault_lock_step_plant_silent, m))
    finally:
        m.close()
    rows.append(guarded('learning: fault in a trial', learning_fault_in_a_trial))
    rows.append(guarded('learning: emergency stop', learning_emergency_stop))
    rows.append(guarded('learning: processes killed', learning_processes_killed))
    return rows


def _git_revision() -> str:
    import subprocess
    try:
        sha = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], cwd=repo_root(),
                             capture_output=True, text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(['git', 'status', '--porcelain', '--untracked-files=no'],
                               cwd=repo_root(), capture_output=True, text=True,
                               timeout=10).stdout.strip()
        return sha + (' with uncommitted changes' if dirty else '') if sha else 'unknown'
    except (OSError, subprocess.SubprocessError):
        return 'unknown'


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog='scripts/reliability',
        description='Fault injection, bad-input refusals and a soak through the node graph; '
                    'writes docs/reliability.md.')
    parser.add_argument('--soak-hours', type=float, default=1.0,
                        help='simulated machine time of the soak (h, default 1.0)')
    parser.add_argument('--quick', action='store_true', help='a 0.05 h soak')
    parser.add_argument('--no-soak', action='store_true', help='faults and refusals only')
    parser.add_argument('--out', default=os.path.join(repo_root(), 'docs', 'reliability.md'),
                        help='the Markdown file to write (default docs/reliability.md)')
    args = parser.parse_args(argv)
    hours = 0.05 if args.quick else args.soak_hours
    if hours <= 0 and not args.no_soak:
        parser.error('--soak-hours must be > 0')
    shown = sys.argv[1:] if argv is None else list(argv)
    results = {'command': ' '.join(['scripts/reliability'] + shown),
               'date': datetime.datetime.now().astimezone().strftime('%Y-%m-%d %H:%M %Z'),
               'machine': f'{platform.system()} {platform.machine()}, {os.cpu_count()} CPUs, '
                          f'load average {os.getloadavg()[0]:.1f} at the start',
               'revision': _git_revision()}
    t0 = time.monotonic()

    def say(text):
        print(text, file=sys.stderr, flush=True)

    say('reliability: fault injection')
    results['faults'] = run_faults()
    say('reliability: bad input')
    results['refusals'] = run_refusals()
    if not args.no_soak:
        say(f'reliability: soak of {hours:g} h simulated')
        results['soak'] = run_soak(hours, say)
    results['wall_s'] = time.monotonic() - t0
    results['machine'] += f', {os.getloadavg()[0]:.1f} at the end'
    text = render(results)
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, 'w', encoding='utf-8') as f:
        f.write(text)
    refusals_ok = all(r['refused'] is not False and r['unchanged'] is not False
                      for v in results['refusals'].values() for r in v)
    soak_ok = results.get('soak', {}).get('passed', True)
    say(f'reliability: wrote {args.out}: faults survived '
        f"{sum(r['survived'] for r in results['faults'])}/{len(results['faults'])}, "
        f"refusals ok: {refusals_ok}, soak: {'pass' if soak_ok else 'FAIL'}")
    faults_ok = all(r['survived'] for r in results['faults'])
    return 0 if (soak_ok and refusals_ok and faults_ok) else 1


if __name__ == '__main__':
    sys.exit(main())
