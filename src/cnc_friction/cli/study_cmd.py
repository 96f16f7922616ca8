"""``study``: the fleet robustness study (experiments/study.py) on the executor."""
from __future__ import annotations

import os
import time

from .calibrate import add_executor_arguments, open_executor
from .common import eprint, learning_settings, machine_config, usage_error


def add_arguments(sub) -> None:
    from ..experiments import study as st

    p = sub.add_parser('study', help='a fleet robustness study: many machines, each '
                                     'calibrated, learned and judged',
                       description='N machines drawn (seeded) from ranges of machine '
                                   'parameters, or given as files; each is calibrated, learned '
                                   'in the chosen modes on the core runner and judged on the '
                                   "paper's cells. Each machine's result is kept in "
                                   '<out>/machines as it arrives, and a restarted study skips '
                                   'what is done. Writes study.md, study_results.json and '
                                   'figures.')
    p.add_argument('--vary', action='append', default=[], metavar='NAME=LOW:HIGH',
                   help='a parameter range, absolute (plant.seed=1:1000) or times the base '
                        'value (plant.x.friction.coulomb_N=x0.5:x2); repeatable')
    p.add_argument('--samples', type=int, default=20, help='machines to draw (default 20)')
    p.add_argument('--seed', type=int, default=1, help='seed of the draw (default 1)')
    p.add_argument('--machines', nargs='+', default=[], metavar='FILE',
                   help='instead of --vary: files of parameter changes (JSON {name: value}), '
                        'one machine each')
    p.add_argument('--modes', nargs='+', default=list(st.MODES), metavar='MODE',
                   help=f"modes to learn and judge (default: {' '.join(st.MODES)})")
    p.add_argument('--feeds-mm-min', type=float, nargs='+', default=list(st.FEEDS_MM_MIN),
                   metavar='F', help="the judged circles' feeds (default 500 1000 2000 3000)")
    p.add_argument('--curves', nargs='*', default=list(st.CURVES), metavar='S',
                   help='the judged S-curves on X (default S1 S2 S3 S4)')
    p.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                   help='a change to every machine (the base the ranges apply to)')
    p.add_argument('--learning', action='append', default=[], metavar='NAME=VALUE',
                   help='a learning setting, e.g. --learning coarse_iterations=8')
    p.add_argument('--out', default='out-study', metavar='DIR',
                   help='directory of the study (default ./out-study); the same command '
                        'again resumes it')
    add_executor_arguments(p)
    p.add_argument('--quiet', '-q', action='store_true', help='no progress lines on stderr')


def _study(args) -> dict:
    """Return the study's plan from the arguments; every refusal before any work."""
    from ..core import params
    from ..core import modes
    from ..core.trajectory import PAPER_S_CURVES
    from ..experiments import study as st

    base = machine_config(args.set)
    base_changes = params.differences(base, machine_config())
    if args.samples < 1:
        raise usage_error('--samples must be >= 1')
    learned = modes.learned_modes()
    bad = [m for m in args.modes if m not in learned]
    if bad or not args.modes:
        raise usage_error(f"--modes: {' '.join(bad) or 'none given'}; learned modes are "
                          f"{', '.join(learned)}")
    if not args.feeds_mm_min or any(not f > 0 for f in args.feeds_mm_min):
        raise usage_error('--feeds-mm-min: one or more feeds > 0')
    unknown = [c for c in args.curves if c not in PAPER_S_CURVES]
    if unknown:
        raise usage_error(f"--curves: unknown {', '.join(unknown)}; the paper's are "
                          f"{', '.join(PAPER_S_CURVES)}")
    settings = learning_settings(args.learning)
    try:
        if args.machines:
            if args.vary:
                raise ValueError('give --vary or --machines, not both')
            machines, varies, seed = st.machine_files(args.machines, base), [], None
        else:
            varies = [st.parse_vary(v, base) for v in args.vary]
            machines, seed = st.draw_machines(base, varies, args.samples, args.seed), args.seed
        study = st.plan(machines, base_changes, settings, args.modes, args.feeds_mm_min,
                        args.curves, varies, seed)
        st.check_out(args.out, study)
    except ValueError as exc:
        raise usage_error(str(exc)) from None
    return study


def cmd_study(args) -> int:
    from ..experiments import study as st

    study = _study(args)
    t0 = time.monotonic()
    with open_executor(args) as executor:
        if not args.quiet:
            eprint(f"study of {len(study['machines'])} machines on {executor.description}")
        collected = st.run_study(args.out, study, executor,
                                 progress=None if args.quiet else eprint)
    summ = st.write_report(args.out, collected)
    for f in summ['failed']:
        eprint(f"failed: {f['name']}: {f['reason']}")
    print(f"study: {summ['judged_count']} of {summ['machine_count']} machines judged; "
          f"report {os.path.join(args.out, 'study.md')}  ({time.monotonic() - t0:.0f} s)")
    return 1 if summ['failed'] else 0
