"""
The controls' comparison alone, on the core runner: experiments/controls_run.py from the shell.

    python -m cnc_friction.cli.controls_run --out controls.json
    python -m cnc_friction.cli.controls_run --from-report out/report.json --out c.json
"""
from __future__ import annotations

import argparse
import sys
import time

from .common import dumps, machine_config
from ..experiments.controls import CONTROLS
from ..experiments.controls_run import run, summary_lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--from-report', metavar='FILE',
                    help="a demo's report.json: its learned functions and cells")
    ap.add_argument('--out', metavar='FILE', help='write the JSON here')
    ap.add_argument('--control', action='append', choices=CONTROLS,
                    help='carry only this control (repeatable; default all)')
    ap.add_argument('--set', action='append', metavar='NAME=VALUE',
                    help='a machine parameter, as the demo takes it (e.g. plant.seed=2)')
    args = ap.parse_args(argv)
    config = machine_config(args.set)
    t0 = time.perf_counter()
    doc = run(args.from_report, lambda text: print(
        f'[{time.perf_counter() - t0:6.0f} s] {text}', file=sys.stderr, flush=True),
        args.control, config)
    if args.out:
        with open(args.out, 'w') as f:
            f.write(dumps(doc) + '\n')
    print('\n'.join(summary_lines(doc['controls'])))
    print(f"wall time {doc['settings']['wall_time_s']:.0f} s")
    return 0


if __name__ == '__main__':
    sys.exit(main())
