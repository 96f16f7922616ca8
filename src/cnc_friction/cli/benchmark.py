"""
Speed figures: ``python -m cnc_friction.cli.benchmark [--quick] [--out FILE]``.

(a) core servo period cost: wall time per servo period of plant + servo controller for both
    axes over a 10 s circle, with the recording of every sample (what the runner does) and
    without it, mean and p99 per step;
(b) middleware and graph figures: bare rclpy ping-pong (JointState publish -> callback ->
    publish back), graph lock-step rate in one process and across processes, real-time
    period jitter. The graph ones need cnc_friction.client.graph; without it they are
    reported as not available.

Speed goals are checked here, not in timed tests (timing tests flake on shared machines).
This module holds the CLI, the graph, learning and fit figures and the report; figure (a)
is measured in benchmark_core, the bare ping-pong in benchmark_ros.
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import time

# Figure (a) and the bare middleware figures live in modules of their own; the names used
# here are imported, so they stay importable from cli.benchmark.
from .benchmark_core import servo_period_cost
from .benchmark_ros import (_echo_server, _graph_executor_name, _ros_env,
                            ping_pong_same_process, ping_pong_two_processes)
from .common import CliError, dumps, eprint, short_metavars, write_json

SCHEMA = 'cnc_friction.benchmark/1'
SERVO_GOAL_US = 40.0


def _figure(value, unit: str, what: str, **extra) -> dict:
    out = {'value': value, 'unit': unit, 'what': what}
    out.update(extra)
    return out


def _unavailable(what: str, reason: str) -> dict:
    return {'value': None, 'unit': None, 'what': what, 'status': 'not available',
            'reason': reason}


# ------------------------------------------------------------------- (b) graph

def graph_figures(quick: bool, realtime_s: float, progress=None) -> dict:
    """Lock-step rates and real-time jitter through client/graph.py, when it exists."""
    from . import graph_link

    mod = graph_link.graph_module()
    what = {
        'graph_lockstep_one_process': 'servo samples per second through the graph in lock '
                                      'step, all nodes in one process (circle, mode none)',
        'graph_lockstep_processes': 'the same with one process per node',
        'graph_realtime': 'real-time mode: servo period jitter p99 and share of missed periods',
    }
    if mod is None:
        return {k: _unavailable(w, 'cnc_friction.client.graph not available yet')
                for k, w in what.items()}
    from .benchmark_graph import benchmark_graph
    return benchmark_graph(mod, what, quick=quick, realtime_s=realtime_s, progress=progress)


# --------------------------------------------------------------------------- learning

def learning_figures(learners, progress) -> dict:
    """
    Run both learners on the one-process graph in lock step.

    The figures: trials, simulated machine time, wall time, and the final indicators on the
    circles R = 25 mm (Tables 3 and 4).
    """
    from ..client.machine import GraphMachine
    from ..core.learning import LearningSettings
    from ..core.learning.trials import learned_pulse_functions
    from ..core.trajectory import circle, mm_min_to_m_s
    from ..experiments.paper_tables import FEEDS_MM_MIN, RADIUS_M

    out = {}
    machine = GraphMachine()
    try:
        base = {}
        for f in FEEDS_MM_MIN:
            _, ind = machine.run(circle(RADIUS_M, mm_min_to_m_s(f)), 'none')
            base[f] = ind
        for name in learners:
            progress(f'learning on the graph, learner {name}')
            learned, stats = machine.learn(LearningSettings(learner=name))
            fns = learned_pulse_functions(learned)
            cells = {}
            for f in FEEDS_MM_MIN:
                _, ind = machine.run(circle(RADIUS_M, mm_min_to_m_s(f)), 'pulse', fns)
                cells[f'{f:g}'] = {k: ind[k] for k in ind if k.endswith('_um')
                                   and not k.endswith('per_reversal')}
                cells[f'{f:g}']['min_reduction_pct'] = min(
                    100.0 * (1.0 - ind[k] / base[f][k]) for k in cells[f'{f:g}']
                    if k[0] in 'xy' and k[1] == '_' and base[f][k])
            out[f'learning_{name}'] = {
                'value': stats['trials'], 'unit': 'trials',
                'what': f'{name} learner, default settings, one-process graph in lock step',
                'trials': stats['trials'], 'machine_time_s': stats['machine_time_s'],
                'wall_time_s': stats['wall_time_s'], 'circles': cells,
                'detail_text': f" ({stats['machine_time_s']:.0f} s machine time, "
                               f"{stats['wall_time_s']:.0f} s wall time, smallest reduction "
                               f"over the circles' eight indicators "
                               f"{min(c['min_reduction_pct'] for c in cells.values()):.0f} %)"}
    finally:
        machine.close()
    if 'learning_efficient' in out and 'learning_paper' in out:
        e, p = out['learning_efficient'], out['learning_paper']
        out['learning_trial_ratio'] = {
            'value': e['trials'] / p['trials'], 'unit': 'efficient / paper trials',
            'what': 'goal <= 0.25 with indicators no worse'}
    return out


# ------------------------------------------------------------------------------- fit

FIT_GOAL_S = 60.0
FIT_AMPLITUDE_M = 5.7e-3   # three strokes per feed at 500..3000 mm/min: a 25 s trace


def fit_figure(processes: int = 2, progress=None) -> dict:
    """
    Time ``cnc-friction fit`` of a 25 s trace at 1 kHz, refinement included.

    The trace is the emulator's (a changed machine, so the fit has something to find),
    written to and read from a file as a user's would be; the figure is the wall time from
    reading it to the written outputs, in ``processes`` worker processes.
    """
    import tempfile

    from ..core import params
    from ..core.runner import MachineConfig
    from ..core.trace import write_trace
    from ..experiments import fit
    from ..report import fit_report

    true = params.replace(MachineConfig(), {
        'plant.x.friction.coulomb_N': 25.0, 'plant.x.friction.static_N': 33.0,
        'plant.x.friction.stribeck_velocity_m_s': 2.0e-3})
    program = fit.trace_program(fit.TRACE_FEEDS_MM_MIN, FIT_AMPLITUDE_M, 3)
    with tempfile.TemporaryDirectory(prefix='cnc_friction-fit-') as d:
        path = write_trace(os.path.join(d, 'trace.csv'), fit.emulator_trace(true, program))
        if progress:
            progress(f'fit of a {program.duration_s:.1f} s trace, {processes} processes')
        load_before = os.getloadavg()[0]
        cpu0 = _cpu_s()
        t0 = time.perf_counter()
        result = fit_report.run_fit([path], MachineConfig(), 'x', processes)
        fit_report.write_outputs(result, MachineConfig(), os.path.join(d, 'out'))
        wall = time.perf_counter() - t0
        cpu = _cpu_s() - cpu0
    c = result['config'].plant.x.friction
    return _figure(wall, 's', f'cnc-friction fit of a {program.duration_s:.1f} s trace at '
                   f'1 kHz, refinement included, {processes} worker processes',
                   goal=f'<= {FIT_GOAL_S:g} s', samples=len(program),
                   simulations=result['stage2']['evaluations'], cpu_s=cpu,
                   load_average_before=load_before, load_average_after=os.getloadavg()[0],
                   fitted_friction={'coulomb_N': c.coulomb_N, 'static_N': c.static_N,
                                    'sigma2_Ns_m': c.sigma2_Ns_m},
                   detail_text=f" ({result['stage2']['evaluations']} simulations, {cpu:.1f} s "
                               f'CPU in this process and its workers, load average '
                               f'{load_before:.1f} before)')


def _cpu_s() -> float:
    """User + system CPU time of this process and its finished children (the workers)."""
    import resource
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


# ----------------------------------------------------------------------------- output

def _print_servo(a: dict) -> None:
    prog = a['program']
    print(f'(a) core servo period cost: plant + controller, both axes, '
          f"{prog['samples']} periods of a circle R = {prog['radius_mm']:g} mm at "
          f"F = {prog['feed_mm_min']:g} mm/min (best of {a['repeats']} runs)")
    for mode, m in a['modes'].items():
        s = m['per_step']
        ok = 'ok' if m['with_recording_mean_us'] <= SERVO_GOAL_US else 'ABOVE GOAL'
        print(f"    mode {mode:<6s} with recording {m['with_recording_mean_us']:6.2f} us/period"
              f' (goal <= {SERVO_GOAL_US:g} us: {ok}), without '
              f"{m['without_recording_mean_us']:6.2f}"
              f" us/period, recording {m['recording_overhead_mean_us']:5.2f} us/period")
        print(f"                per step: mean {s['mean_us']:.2f} us, p50 {s['p50_us']:.2f} us, "
              f"p99 {s['p99_us']:.2f} us, max {s['max_us']:.1f} us (plant "
              f"{s['plant_mean_us']:.2f} us, controller {s['controller_mean_us']:.2f} us; "
              f"timer {s['timer_overhead_us_per_call'] * 1e3:.0f} ns/call included)")


def _print_report(res: dict) -> None:
    a = res['figures'].get('servo_period_cost')
    if a is not None:   # not with --executor
        _print_servo(a)
        print('(b) middleware and graph')
    for key, f in res['figures'].items():
        if key == 'servo_period_cost':
            continue
        if f.get('value') is None:
            print(f"    {key}: {f.get('status', 'failed')} ({f.get('reason', '')})")
        else:
            extra = f.get('detail_text', '')
            v = f['value']
            text = f'{v:,.0f}' if abs(v) >= 100 else f'{v:.3g}'
            print(f"    {key}: {text} {f['unit']}{extra}  - {f['what']}")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='benchmark',
        description='Speed figures of the core servo loop, the middleware and the graph; '
                    'each printed with its unit and written as JSON.')
    p.add_argument('--out', default=os.path.join('out', 'benchmark.json'), metavar='FILE',
                   help='JSON output (default out/benchmark.json)')
    p.add_argument('--quick', action='store_true',
                   help='shorter runs: 2 repeats, 2 s ping-pong, 5 s real-time')
    p.add_argument('--duration-s', type=float, default=10.0,
                   help='simulated length of the servo cost circle (default 10 s)')
    p.add_argument('--ping-pong-s', type=float, default=None,
                   help='length of each ping-pong measurement (default 5 s, --quick 2 s)')
    p.add_argument('--realtime-s', type=float, default=None,
                   help='length of the real-time jitter run (default 60 s, --quick 5 s)')
    p.add_argument('--core-only', action='store_true', help='only figure (a)')
    p.add_argument('--executor', action='store_true',
                   help="only the executor's figures: per-task overhead of Dask against the "
                        'local pool, a small study on one and on two Dask workers')
    p.add_argument('--study-machines', type=int, default=None, metavar='N',
                   help='machines of the --executor study (default 20, --quick 4)')
    p.add_argument('--fit', action='store_true',
                   help='only the fit figure: cnc-friction fit of a 25 s trace at 1 kHz, '
                        f'refinement included (goal <= {FIT_GOAL_S:g} s on 2 cores)')
    p.add_argument('--learning', choices=('none', 'efficient', 'both'), default='both',
                   help="learning figures on the graph: both learners (default; the paper's "
                        'takes several minutes), the efficient one, or none')
    p.add_argument('--domain-id', type=int, default=None,
                   help='ROS domain for the ROS figures (default: 1 + pid %% 100, away '
                        'from other graphs)')
    p.add_argument('--json', action='store_true', help='print the JSON instead of the report')
    p.add_argument('--echo-server', nargs=3, help=argparse.SUPPRESS)
    short_metavars(p)
    return p


def run(args) -> dict:
    if args.duration_s <= 0:
        raise CliError('--duration-s must be > 0', 2)
    pp_s = args.ping_pong_s or (2.0 if args.quick else 5.0)
    rt_s = args.realtime_s or (5.0 if args.quick else 60.0)
    log = (lambda s: None) if args.json else (lambda s: eprint(f'benchmark: {s}'))
    if args.executor:
        from .benchmark_executor import executor_figures
        return _result(args, None, executor_figures(args.quick, log, args.study_machines))
    if args.fit:
        return _result(args, None, {'fit_25s_trace': fit_figure(progress=log)})
    figures = {'servo_period_cost': servo_period_cost(
        args.duration_s, repeats=2 if args.quick else 5, progress=log)}
    figures['servo_period_cost'].update(
        {'value': figures['servo_period_cost']['modes']['none']['with_recording_mean_us'],
         'unit': 'us/period', 'goal': f'<= {SERVO_GOAL_US:g} us',
         'what': 'mean wall time per servo period, plant + controller, both axes, '
                 'with recording, mode none'})
    domain = None
    if not args.core_only:
        domain = _ros_env(args.domain_id)
        log(f'ROS figures in domain {domain}, '
            f"discovery {os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}")
        graph_exec = _graph_executor_name()
        for ex_name in ('single', 'events'):
            label = {'single': 'SingleThreadedExecutor', 'events': 'EventsExecutor'}[ex_name]
            tag = " (the graph's executor)" if ex_name == graph_exec else ''
            for where, fn in (('same_process', ping_pong_same_process),
                              ('two_processes', ping_pong_two_processes)):
                key = f'ping_pong_{ex_name}_{where}'
                what = (f'bare rclpy ping-pong, JointState, {label}{tag}, '
                        f"{where.replace('_', ' ')}")
                log(f'{what} ({pp_s:g} s)')
                try:
                    r = fn(ex_name, pp_s)
                    figures[key] = _figure(r['round_trips_per_s'], 'round trips/s', what,
                                           detail=r)
                except Exception as exc:   # a figure that cannot be measured is reported
                    figures[key] = {'value': None, 'unit': 'round trips/s', 'what': what,
                                    'status': 'failed', 'reason': f'{type(exc).__name__}: {exc}'}
        figures.update(graph_figures(args.quick, rt_s, progress=log))
        if args.learning != 'none':
            learners = ('efficient', 'paper') if args.learning == 'both' else ('efficient',)
            try:
                figures.update(learning_figures(learners, log))
            except Exception as exc:   # reported, not raised: the other figures stand
                figures['learning_efficient'] = {'value': None, 'unit': 'trials',
                                                 'what': 'learning on the graph',
                                                 'status': 'failed',
                                                 'reason': f'{type(exc).__name__}: {exc}'}
    return _result(args, domain, figures)


def _result(args, domain, figures) -> dict:
    return {'schema': SCHEMA, 'quick': bool(args.quick), 'ros_domain_id': domain,
            'machine': _machine(), 'figures': figures}


def _machine() -> dict:
    from .. import __version__
    return {'cpu_count': os.cpu_count(), 'python': platform.python_version(),
            'platform': platform.platform(), 'cnc_friction': __version__}


def main(argv=None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    if args.echo_server:
        return _echo_server(*args.echo_server)
    try:
        res = run(args)
        write_json(args.out, res)
    except CliError as exc:
        eprint(f'benchmark: error: {exc}')
        return exc.code
    except KeyboardInterrupt:
        eprint('benchmark: interrupted')
        return 130
    if args.json:
        print(dumps(res))
    else:
        _print_report(res)
        print(f'written: {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
