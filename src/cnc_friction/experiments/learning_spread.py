"""
How reproducible is one learning, and one circle's peak? The floor under the recovery goal.

The drift study judges a relearning against one fresh learning on the drifted machine, each by
the peaks of one circle per cell. Both numbers carry luck: the circle's peak moves with the
plant's noise seed (the 1 um motor-encoder count decides when the slave sees the reversal),
and a learning's result moves with the noise its trials saw (the J_D valley has more than one
basin, and a search path that starts elsewhere ends in another). This study measures both on
one machine: fresh learnings with other noise seeds, each judged on the paper's circles with
other noise seeds. docs/method-learning.md ("Relearning after a drift") reports it.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
import statistics

from .drift import JudgedCircles, seed_restored, SUMMARY_KEYS
from ..core.learning import LearningSettings

LEARNING_SEEDS = (1, 2, 3)          # the plant's noise seed while learning
JUDGING_SEEDS = (11, 12, 13, 14, 15)
PEAK_KEYS = SUMMARY_KEYS[:2]        # x and y tracking-error peaks, um


def judged_peaks_over_seeds(machine, judged: JudgedCircles, mode: str, functions,
                            seeds: Sequence[int], restore_seed: int) -> dict:
    """
    Cell -> peak key -> the peaks (um) of ``functions`` over the noise ``seeds``, one per seed.

    The machine's noise seed is restored to ``restore_seed`` afterwards.
    """
    out: dict = {}
    with seed_restored(machine, restore_seed) as set_seed:
        for seed in seeds:
            set_seed(seed)
            for cell, row in judged.peaks(machine, mode, functions).items():
                for k in PEAK_KEYS:
                    out.setdefault(cell, {}).setdefault(k, []).append(row[k])
    return out


def _stats(values: list) -> dict:
    return {'mean_um': statistics.fmean(values),
            'sd_um': statistics.stdev(values) if len(values) > 1 else 0.0,
            'min_um': min(values), 'max_um': max(values)}


def learning_spread(make_machine: Callable, settings: LearningSettings, mode: str,
                    friction_scale: float = 1.0, learning_seeds=LEARNING_SEEDS,
                    judging_seeds=JUDGING_SEEDS,
                    say: Callable[[str], None] = lambda text: None) -> dict:
    """
    Fresh learnings of one machine with other noise seeds, each judged over other noise seeds.

    ``make_machine(seed)`` gives a machine (core runner) whose plant noise has that seed; its
    friction is scaled by ``friction_scale`` (the drift study's steps). Returns per learning
    the peaks' mean, standard deviation and range over the judging seeds, and per cell and
    axis the spread of the learnings' mean peaks (largest over smallest): what a second fresh
    learning can differ by, with the judging noise averaged out.
    """
    learnings = []
    judge_machine = make_machine(learning_seeds[0])
    judge_machine.set_friction_scale(friction_scale)
    judged = JudgedCircles(judge_machine)
    for seed in learning_seeds:
        m = make_machine(seed)
        m.set_friction_scale(friction_scale)
        functions, stats = m.learn(settings, mode=mode)
        peaks = judged_peaks_over_seeds(judge_machine, judged, mode, functions, judging_seeds,
                                        restore_seed=learning_seeds[0])
        learnings.append({'learning_seed': seed, 'trials': stats['trials'],
                          'cells': {c: {k: _stats(v) for k, v in row.items()}
                                    for c, row in peaks.items()}})
        say(f'{mode} x{friction_scale:g}: learning with noise seed {seed}, '
            f"{stats['trials']} trials, judged over {len(judging_seeds)} seeds")
    spread = {}
    for cell in learnings[0]['cells']:
        for k in PEAK_KEYS:
            means = [ln['cells'][cell][k]['mean_um'] for ln in learnings]
            spread.setdefault(cell, {})[k] = {'smallest_mean_um': min(means),
                                              'largest_mean_um': max(means),
                                              'ratio': max(means) / min(means)}
    sd = [ln['cells'][c][k]['sd_um'] for ln in learnings for c in ln['cells'] for k in PEAK_KEYS]
    ratios = [spread[c][k]['ratio'] for c in spread for k in PEAK_KEYS]
    return {'mode': mode, 'friction_scale': friction_scale,
            'learning_seeds': list(learning_seeds), 'judging_seeds': list(judging_seeds),
            'learnings': learnings, 'spread': spread,
            'largest_judging_sd_um': max(sd), 'largest_learning_ratio': max(ratios)}


def markdown(result: dict) -> list:
    """Lines of a table: one row per learning, a column per cell and axis (mean +- sd, um)."""
    cells = list(result['learnings'][0]['cells'])
    head = ['learning noise seed', 'trials'] + [
        f'{c} {k[0]} (um)' for c in cells for k in PEAK_KEYS]
    out = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    for ln in result['learnings']:
        vals = [f"{ln['cells'][c][k]['mean_um']:.2f} +- {ln['cells'][c][k]['sd_um']:.2f}"
                for c in cells for k in PEAK_KEYS]
        out.append(f"| {ln['learning_seed']} | {ln['trials']} | " + ' | '.join(vals) + ' |')
    ratio = [f"{result['spread'][c][k]['ratio']:.2f}" for c in cells for k in PEAK_KEYS]
    out.append('| largest / smallest mean | | ' + ' | '.join(ratio) + ' |')
    return out
