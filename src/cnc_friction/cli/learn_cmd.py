"""
``learn``: start, follow and cancel pulse characteristic parameter learning.

It works on a running graph, through the learning supervisor's ~/start_learning,
~/cancel_learning and latched ~/state; with ``--machine core`` on the core runner of the
machine (``--machine-file``, e.g. a twin from ``cnc-friction fit``), without ROS, writing the
learned functions to ``--out``.
"""
from __future__ import annotations

import math

from . import graph_link
from .common import assignments, CliError, dumps, eprint, learning_settings, machine_config
from .progress import PERCENT, StageProgress


def add_arguments(sub) -> None:
    from ..core import modes

    p = sub.add_parser('learn', help='start, follow or cancel learning on a running graph',
                       description='Figure 6 of the paper on the learning supervisor: pulse '
                                   'duration learning, coarse and fine amplitude learning, '
                                   'the GRNN; then the functions go to the slave and '
                                   'compensation is enabled. Returns once started unless '
                                   '--wait.')
    p.add_argument('--learner', choices=('efficient', 'paper'),
                   help="learner (default: the supervisor's learning.learner, efficient "
                        "unless changed; paper: the paper's grid, ~10x the trials)")
    p.add_argument('--mode', choices=modes.learned_modes(),
                   help="pulse to learn (default: the supervisor's learning.mode)")
    p.add_argument('--fresh', action='store_true',
                   help='learn from scratch instead of warm-starting from the functions in use')
    p.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                   help='a learning setting, e.g. --set coarse_iterations=8')
    p.add_argument('--wait', action='store_true', help='follow the progress until it ends')
    p.add_argument('--cancel', action='store_true', help='cancel the learning that runs')
    p.add_argument('--namespace', default='', help="the graph's namespace")
    p.add_argument('--timeout-s', type=float, default=10.0,
                   help='how long to wait for the graph (default 10 s)')
    p.add_argument('--json', action='store_true', help='print the final state as JSON')
    p.add_argument('--machine-file', metavar='YAML',
                   help="set the machine file's parameters (e.g. from `cnc-friction fit`) on "
                        'the running graph before learning; for the whole machine, nominal '
                        'model included, start the graph with `up --machine-file`; with '
                        '--machine core, the machine learned on')
    p.add_argument('--machine', choices=('graph', 'core'), default='graph',
                   help='graph: the running graph (default); core: the core runner in this '
                        'process, no ROS, learns from scratch and writes the functions file')
    p.add_argument('--out', metavar='DIR', default='out',
                   help='--machine core: the directory for learned_<mode>.json '
                        '(default: ./out)')


def _progress_bar(progress: StageProgress):
    """Return show(p): a LearningProgress as a bar (off a terminal, a line per stage)."""
    def show(p) -> None:
        a = p.reverse_acceleration_m_s2 * 1e3
        a = f'{a:.3g}' if math.isfinite(a) else '-'   # nan: no trial asked (finished)
        frac = p.fraction_done if math.isfinite(p.fraction_done) else 0.0
        progress.update(frac, 1, f'{p.stage} a = {a} mm/s^2  trial {p.trial_count}',
                        stage=p.stage)
    return show


def _progress_sink(progress: StageProgress):
    """on_progress for wait_learning: the supervisor's state as a bar (a line per stage)."""
    from ..core.learning import LearningProgress

    show = _progress_bar(progress)
    # The state is republished after every trial; its progress fields are the learner's.
    return lambda state: show(LearningProgress.from_dict(state))


def _set_machine(client, path: str) -> None:
    """Set a machine file's node parameters on the running graph; refuse with the reason."""
    from ..nodes.launch.bring_up import machine_config_overrides
    from ..nodes.params.slave_params import NOMINAL_PREFIX

    overrides = machine_config_overrides(machine_config(machine_file=path))
    for node, values in overrides.items():
        # The slave's nominal model is read-only on a running graph (fixed at start-up).
        values = {k: v for k, v in values.items() if not k.startswith(NOMINAL_PREFIX)}
        if not values:
            continue
        try:
            client.set_parameters(node, values)
        except Exception as exc:   # the node's refusal carries the reason
            raise CliError(f'--machine-file refused by {node}: {exc}', 2) from None
        eprint(f'{path}: {len(values)} parameters set on {node}')


def _learning_settings(args):
    """Return the learning settings of --set and --learner; refuse with name and reason."""
    return learning_settings(args.set, '--set',
                             **({'learner': args.learner} if args.learner else {}))


def cmd_learn_core(args) -> int:
    """Learn on the core runner of the machine file's machine; write learned_<mode>.json."""
    import os
    import time

    from ..experiments import fit_twin

    if args.cancel:
        raise CliError('--cancel is for a running graph; a core learning ends with its '
                       'command', 2)
    config = machine_config(machine_file=args.machine_file)
    settings = _learning_settings(args)
    mode = args.mode or 'pulse'
    path = os.path.join(args.out, f'learned_{mode}.json')
    progress = StageProgress(bar_format=PERCENT)
    t0 = time.monotonic()
    try:
        learned, stats = fit_twin.learn_on(config, mode, settings, _progress_bar(progress))
    finally:
        progress.close()
    try:
        fit_twin.save(path, learned, settings, config, mode)
    except OSError as exc:
        raise CliError(f'cannot write {path}: {exc.strerror or exc}') from None
    summary = {'machine': 'core', 'machine_file': args.machine_file, 'mode': mode,
               'learner': settings.learner, 'trials': stats['trials'],
               'machine_time_s': stats['machine_time_s'],
               'wall_time_s': time.monotonic() - t0, 'functions_file': path,
               'notes': stats['notes']}
    if args.json:
        print(dumps(summary))
    else:
        print(f"learned {mode} on the core runner ({args.machine_file or 'default machine'}): "
              f"{settings.learner} learner, {stats['trials']} trials, "
              f"{stats['machine_time_s']:.1f} s machine time, "
              f"{summary['wall_time_s']:.1f} s wall; functions in {path}")
    return 0


def cmd_learn(args) -> int:
    if args.machine == 'core':
        return cmd_learn_core(args)
    client = graph_link.find_graph(args.timeout_s, required=True, namespace=args.namespace)
    try:
        if args.cancel:
            ok, why = client.cancel_learning()
            if not ok:
                raise CliError(f'cancel refused: {why}')
            print(why)
            return 0
        values = {f'learning.{name}': value
                  for name, value in assignments(args.set, '--set').items()}
        if args.learner:
            values['learning.learner'] = args.learner
        if args.mode:
            values['learning.mode'] = args.mode
        values['learning.warm_start'] = not args.fresh
        if args.machine_file:
            _set_machine(client, args.machine_file)
        try:
            client.set_parameters('learning_supervisor', values)
        except Exception as exc:   # the supervisor's refusal carries the reason
            raise CliError(f'settings refused: {exc}', 2) from None
        ok, why = client.start_learning()
        if not ok:
            raise CliError(f'learning refused: {why}')
        eprint(why)
        if not args.wait:
            return 0
        progress = StageProgress(bar_format=PERCENT)
        try:
            state = client.wait_learning(on_progress=_progress_sink(progress))
        finally:
            progress.close()
        if args.json:
            print(dumps(state))
        else:
            print(f"learning {state.get('state')}: {state.get('reason') or ''}".rstrip(': '))
            learned = state.get('learned') or {}
            if learned:
                print(f"{learned.get('learner')} learner: {learned.get('trial_count')} trials, "
                      f"{learned.get('machine_time_s', 0):.1f} s machine time; functions in "
                      f"{state.get('functions_file')}")
        return 0 if state.get('state') == 'SUCCEEDED' else 1
    finally:
        graph_link.close(client)
