"""docs/reliability.md from the results of scripts/reliability: faults, refusals, the soak."""
from __future__ import annotations

import math

from ..report.report_tables import markdown_table


def _yes(value) -> str:
    return '—' if value is None else ('yes' if value else '**NO**')


def _table(header: list[str], rows: list[list]) -> list[str]:
    return markdown_table(header, rows) + ['']


def render(results: dict) -> str:
    lines = ['# Reliability: faults injected, bad input refused, soak', '',
             f"Written by `{results['command']}` on {results['date']} "
             f"({results['machine']}; commit {results['revision']}; {results['wall_s']:.0f} s "
             'of wall time). The tests check the same things precisely: '
             '`test/test_reliability.py`, `test/test_bad_input.py`, '
             '`test/test_two_computers.py`, `test/test_graph_learning.py`, '
             '`test/test_learning_processes.py`. Rules: `docs/safety.md`.', '']
    faults = results.get('faults')
    if faults is not None:
        survived = sum(r['survived'] for r in faults)
        lines += ['## Faults injected', '',
                  f'{survived} of {len(faults)} survived: the expected safe reaction, the fault '
                  "latched where it should be, and afterwards a motion with the core runner's "
                  'numbers. Lock step unless marked real time; one-process graph.', '']
        lines += _table(['fault', 'injected', 'expected', 'observed', 'survived'],
                        [[r['fault'], r['injected'], r['expected'],
                          r['observed'] + (f" ({r['note']})" if r.get('note') else ''),
                          _yes(r['survived'])] for r in faults])
    refusals = results.get('refusals')
    if refusals is not None:
        total = sum(1 for v in refusals.values() for r in v if r['refused'] is not None)
        refused = sum(1 for v in refusals.values() for r in v if r['refused'])
        lines += ['## Bad input refused', '',
                  f"{refused} of {total} inputs refused with a reason. \"Unchanged\": the plant's "
                  'state and sample '
                  'counter (programs), every parameter of the node as get_parameters reports '
                  'it (parameters), or what the row names.', '']
        for key, title in (('services', 'Services in the wrong state'),
                           ('programs', 'Motion programs (fixed examples; the property test '
                                        'draws 30 more)'),
                           ('parameters', 'Parameters (set atomically)')):
            lines += [f'### {title}', '']
            lines += _table(['where', 'input', 'refused', 'reason', 'unchanged'],
                            [[r['where'], r['input'], _yes(r['refused']), r['reason'][:220],
                              _yes(r['unchanged'])] for r in refusals[key]])
    soak = results.get('soak')
    if soak is not None:
        hours = soak['simulated_s'] / 3600.0
        rate = soak['simulated_s'] / max(soak['wall_s'], 1e-9)
        ts, te = soak['timing_start'], soak['timing_end']
        lines += ['## Soak', '',
                  f"**{'PASS' if soak['passed'] else 'FAIL'}.** {soak['simulated_s']:.0f} s "
                  f'({hours:.3f} h) of simulated machine time, requested '
                  f"{soak['hours_requested']:g} h, in {soak['wall_s']:.0f} s of wall time "
                  f"({rate:.1f}x real time): {soak['motions']} motions in {soak['cycles']} "
                  f"cycles of {soak['cycle_s']:.1f} s, lock step, one process (graph and "
                  'client), with the mode switched from motion to motion.', '',
                  f'Memory bound: RSS growth from the end of the first cycle to the end '
                  f"< {soak['memory_bound_mb']:g} MB: growth {soak['rss_growth_mb']:+.1f} MB "
                  f"({soak['rss_growth_mb'] / max(soak.get('rss_warm_mb', 1.0), 1e-9) * 100:+.1f} "
                  f"%) - {'pass' if soak['memory_ok'] else 'FAIL'}. Latency bound: the last "
                  f"cycle's mean wall time per servo step <= {soak['latency_bound_ratio']:g} x "
                  f"the first cycle's: {soak['latency_ratio']:.2f} x - "
                  f"{'pass' if soak['latency_ok'] else 'FAIL'}. Records bit for bit the "
                  f"core runner's (first and last cycle, {len(soak['identical'])} motions): "
                  f"{'pass' if soak['identical_ok'] else 'FAIL'}. Errors: "
                  f"{len(soak['errors'])}. Graph alive at the end: {soak['graph_alive']}.", '']
        lines += _table(['quantity', 'start', 'end'], [
            ['RSS (MB): at start / after the first cycle', f"{soak['rss_start_mb']:.1f} / "
             f"{soak.get('rss_warm_mb', math.nan):.1f}", f"{soak['rss_end_mb']:.1f}"],
            ['Python objects (gc)', f"{soak['objects_warm']}" if 'objects_warm' in soak
             else '', f"{soak['objects_end']}"],
            ["wall time per servo step, mean (us), slave's samples_per_s",
             f"{ts['slave_mean_us']:.1f}", f"{te['slave_mean_us']:.1f}"],
            ['wall time per servo step, mean (us), plant step to step',
             f"{ts['mean_us']:.1f}", f"{te['mean_us']:.1f}"],
            ['wall time per servo step, p99 (us)', f"{ts['p99_us']:.1f}", f"{te['p99_us']:.1f}"],
            ['wall time per servo step, max (us)', f"{ts['max_us']:.0f}", f"{te['max_us']:.0f}"],
            ['servo steps timed (first / last cycle)', f"{ts['steps']}", f"{te['steps']}"]])
        series = soak['rss_mb']
        if series:
            pick = sorted({0, len(series) - 1} | {round(i * (len(series) - 1) / 6)
                                                  for i in range(7)})
            lines += ['RSS along the soak:', '']
            lines += _table(['simulated (min)', 'wall (s)', 'RSS (MB)'],
                            [[f'{series[i][0] / 60:.1f}', f'{series[i][1]:.0f}',
                              f'{series[i][2]:.1f}'] for i in pick])
        lines += ['Motions run, by kind (one cycle has one of each, with its mode): ' +
                  '; '.join(f"{label} ({mode}) x{soak['by_kind'].get(label, 0)}"
                            for label, mode in soak['modes']) + '.', '']
        if soak['errors']:
            lines += ['Errors:', ''] + [f'- {e}' for e in soak['errors'][:20]] + ['']
        bad = [f'{label} (cycle {c}): {why}' for c, label, same, why in soak['identical']
               if not same]
        if bad:
            lines += ["Records that differ from the core's:", ''] + [f'- {b}' for b in bad] + ['']
    return '\n'.join(lines).rstrip() + '\n'
