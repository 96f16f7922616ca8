"""Entry point of the ``cnc-friction`` console script."""
from __future__ import annotations

import argparse
import sys

from .common import CliError, eprint, PROG, short_metavars

DESCRIPTION = """\
Open-CNC emulation with learned friction compensation (Feng et al. 2015).

People read micrometres, mm/min, mm/s and ms; JSON output keeps the core's key names
(lengths in um where the key ends in _um, SI elsewhere)."""

EPILOG = """\
examples:
  cnc-friction demo --quick                 a first look: two feeds, S2, the report
  cnc-friction demo --machine core          the same experiments without ROS
  cnc-friction calibrate --out out          the full calibration (4 feeds x 4 modes)
  cnc-friction run circle --radius-mm 25 --feed-mm-min 2000 --mode dob
  cnc-friction run s-curve --name S3 --axis y --json
  cnc-friction up                           the node graph in one process
  cnc-friction learn --wait                 learn on a running graph, with progress
  cnc-friction watch                        live indicators from /diagnostics
  cnc-friction param set worktable_plant drift.step_coulomb_scale 1.4
  cnc-friction call slave_controller/reset_fault
  cnc-friction view                         live in Foxglove on ws://127.0.0.1:8765
  cnc-friction drift --machine core         the drift study: monitoring and relearning
  cnc-friction study --vary plant.x.friction.coulomb_N=x0.5:x2 --samples 20
                                            a fleet: 20 machines learned and judged
  cnc-friction trace x.csv --set plant.x.friction.coulomb_N=30   a trace of one axis
  cnc-friction fit a.csv b.csv --out out/fit   fit the axis (b.csv held out)
  cnc-friction fit a.csv --learn               and learn the compensation on the twin
  cnc-friction learn --machine core --machine-file out/fit/machine.yaml
                                            learn on the core runner, no ROS
"""


def build_parser() -> argparse.ArgumentParser:
    from . import (calibrate, demo as demo_cmd, drift_cmd, export_cmd, fit_cmd, graph_cmds,
                   learn_cmd, param_cmd, run, study_cmd, view)

    parser = argparse.ArgumentParser(prog=PROG, description=DESCRIPTION, epilog=EPILOG,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    from .. import __version__
    parser.add_argument('--version', action='version', version=f'%(prog)s {__version__}')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', required=True)

    demo = sub.add_parser('demo', help="the paper's experiments through the node graph, "
                                       'with the report',
                          description='The calibration table (Table 3 against the '
                                      'uncompensated plant), then on the embedded node graph: '
                                      'evaluate J, learn, enable compensation, circles R = 25 mm '
                                      'at four feeds and S1-S4 for every method, the '
                                      'time-varying case; writes report.json, report.md and '
                                      'figures to --out.')
    demo_cmd.add_arguments(demo)
    demo.set_defaults(func=demo_cmd.cmd_demo)

    cal = sub.add_parser('calibrate', help='the calibration experiment: table + calibration.json',
                         description='Circles R = 25 mm at F = 500..3000 mm/min without '
                                     'compensation, friction-free, with a hand-set pulse and '
                                     'with the disturbance observer, against Table 3 of the '
                                     'paper. Prints a table, writes <out>/calibration.json.')
    calibrate.add_arguments(cal, demo=False)
    cal.set_defaults(func=calibrate.cmd_calibrate)

    run.add_arguments(sub)
    sub.choices['run'].set_defaults(func=run.cmd_run)

    graph_cmds.add_arguments(sub)
    for name, fn in (('up', graph_cmds.cmd_up), ('mode', graph_cmds.cmd_mode),
                     ('watch', graph_cmds.cmd_watch), ('state', graph_cmds.cmd_state)):
        sub.choices[name].set_defaults(func=fn)

    learn_cmd.add_arguments(sub)
    sub.choices['learn'].set_defaults(func=learn_cmd.cmd_learn)
    drift_cmd.add_arguments(sub)
    study_cmd.add_arguments(sub)
    sub.choices['study'].set_defaults(func=study_cmd.cmd_study)
    export_cmd.add_arguments(sub)
    nested = param_cmd.add_arguments(sub) + view.add_arguments(sub)
    fit_cmd.add_arguments(sub)
    fit_cmd.add_fit_arguments(sub)
    sub.choices['trace'].set_defaults(func=fit_cmd.cmd_trace)
    sub.choices['fit'].set_defaults(func=fit_cmd.cmd_fit)

    # Each (sub)parser remembers itself so a late usage error can print its usage line.
    for p in (list(sub.choices.values()) + list(_motion_parsers(sub.choices['run']))
              + nested):
        p.set_defaults(_parser=p)
        short_metavars(p)

    bench = sub.add_parser('benchmark', help='speed figures (same as scripts/benchmark)',
                           add_help=False)
    bench.add_argument('rest', nargs=argparse.REMAINDER)
    bench.set_defaults(func=None)
    return parser


def _motion_parsers(run_parser):
    for action in run_parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            yield from action.choices.values()


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ['benchmark']:
        # The benchmark has its own parser (it is also run as python -m ...benchmark).
        from .benchmark import main as bench_main
        return bench_main(argv[1:])
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:   # --help, --version, or a usage error (code 2)
        return int(exc.code or 0) if not isinstance(exc.code, str) else 2
    try:
        return int(args.func(args) or 0)
    except CliError as exc:
        failing = getattr(args, '_parser', parser)
        if exc.code == 2:
            # Same form as argparse's own usage errors: usage line, then the reason.
            failing.print_usage(sys.stderr)
        eprint(f'{failing.prog}: error: {exc}')
        return exc.code
    except KeyboardInterrupt:
        eprint(f'{PROG}: interrupted')
        return 130
    except BrokenPipeError:
        # e.g. `cnc-friction run ... | head`: not an error of ours.
        return 0


if __name__ == '__main__':
    sys.exit(main())
