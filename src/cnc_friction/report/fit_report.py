"""
The fit of an axis to measured traces, end to end: result dict, machine file, report, figure.

``run_fit`` reads the traces (the last of several held out), fits (experiments/fit.py),
checks the fitted axis in closed loop on every file, and returns a JSON-ready result with
the fitted MachineConfig; ``write_outputs`` writes machine.yaml, fit.json, fit_report.md and
fit_report.png. Nothing is written before every trace has been read and checked.
"""
from __future__ import annotations

import math
import os

import matplotlib

matplotlib.use('Agg')  # files only; never open a window (headless runs, CI)

from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
import numpy as np  # noqa: E402

from ..core import identification as idim  # noqa: E402
from ..core import machine_file, output_error, runner, trace as trace_mod  # noqa: E402
from ..core.friction import stribeck_force_N  # noqa: E402
from ..core.plant import TWO_PI  # noqa: E402
from ..experiments import fit, fit_twin  # noqa: E402
from ..experiments.calibration import _clean  # noqa: E402

SCHEMA = 'cnc_friction.fit/1'


def read(paths, config: runner.MachineConfig, axis: str):
    """Read and check every trace with the machine's lead, torque constant and force limit."""
    p = config.plant.axis(axis)
    limit = config.controller.axis(axis).current_limit_A * p.force_constant_N_A
    return trace_mod.read_traces(paths, screw_lead_m=p.screw_lead_m,
                                 torque_constant_Nm_A=p.torque_constant_Nm_A,
                                 force_limit_N=limit)


def _parameters(config, axis, out) -> list:
    """Return the fitted axis's parameters with +- one std and where each came from."""
    s1, s2 = out['stage1'], out['stage2']
    p = out['config'].plant.axis(axis)
    rows = []
    s1_std = {'table_mass_kg': s1.std['mass_kg'], 'friction.coulomb_N': s1.std['coulomb_N'],
              'friction.sigma2_Ns_m': s1.std['viscous_Ns_m']}
    values = output_error.physical_values(p)
    for name in output_error.FROM_STAGE1 + output_error.REFINED:
        if name in output_error.FROM_STAGE1:
            source, std = 'stage 1 (IDIM-LS)', s1_std[name]
        elif name in s2.determined:
            source, std = 'stage 2 (output error)', s2.std.get(name)
        else:
            source, std = 'base machine (not determined)', None
        if name == 'friction.static_excess_N':
            excess_std = std
            std = (math.hypot(s1_std['friction.coulomb_N'], excess_std)
                   if excess_std is not None else None)
            rows.append({'name': f'plant.{axis}.friction.static_N',
                         'value': p.friction.static_N, 'std': std, 'source': source})
            continue
        rows.append({'name': f'plant.{axis}.{name}', 'value': values[name], 'std': std,
                     'source': source})
    return rows


def run_fit(paths, config: runner.MachineConfig | None = None, axis: str = 'x',
            processes: int = 2, max_iterations: int = 15, progress=None) -> dict:
    """
    Fit ``axis`` of ``config`` to the trace files ``paths``; return the result.

    The result's 'config' is the fitted MachineConfig (not JSON); everything else is. Raises
    core.trace.TraceError for a refused trace, before any work.
    """
    config = config or runner.MachineConfig()
    fitted_traces, held = read(paths, config, axis)
    out = fit.fit_axis(fitted_traces, config, axis, processes, max_iterations, progress)
    if progress:
        progress('closed-loop check', 0, None)
    check = {
        'fitted': [fit.closed_loop_errors(out['config'], axis, t, out['stage1'])
                   for t in fitted_traces],
        'held_out': (fit.closed_loop_errors(out['config'], axis, held, out['stage1'])
                     if held is not None else None),
        'base_machine': [fit.closed_loop_errors(config, axis, t) for t in
                         fitted_traces + ([held] if held is not None else [])],
    }
    s2 = out['stage2']
    result = {
        'schema': SCHEMA,
        'axis': axis,
        'traces': [t.summary() for t in fitted_traces],
        'held_out': held.summary() if held is not None else None,
        'stage1': out['stage1'].as_dict(),
        'stage2': {'values': s2.values, 'start': s2.start, 'std': s2.std,
                   'determined': s2.determined, 'not_determined': s2.not_determined,
                   'sensitivity': s2.sensitivity, 'simulation_noise': s2.noise,
                   'cost_start': s2.cost_start, 'cost': s2.cost,
                   'evaluations': s2.evaluations, 'notes': s2.notes},
        'parameters': _parameters(config, axis, out),
        'check': check,
        'controller': ("the machine's controller.* (default: the project's slave); "
                       'velocity from the motor encoder by backward difference'),
    }
    result = _clean(result)
    result['config'] = out['config']
    result['_traces'] = (fitted_traces, held)
    result['_stage1'] = out['stage1']
    return result


def learned_file(out_dir: str, mode: str) -> str:
    """Return where ``fit --learn`` keeps the functions of ``mode`` learned on the twin."""
    return os.path.join(out_dir, f'learned_{mode}.json')


def add_twin(result: dict, base: runner.MachineConfig, learned: dict, files: dict,
             feeds_mm_min=None, settings=None, processes: int = 2) -> dict:
    """
    Add the section 'learned on the twin' to ``result`` (and return it).

    ``learned``: {mode: (LearnedFunctions, stats)}, stats None for functions read from a
    file; ``files``: {mode: path}. The functions learned here are written by write_outputs.
    """
    fitted_traces, held = result['_traces']
    traces = fitted_traces + ([held] if held is not None else [])
    section = fit_twin.twin_section(result['config'], base, result['axis'], traces, learned,
                                    files, feeds_mm_min, settings, processes)
    result['learned_on_twin'] = _clean(section)
    result['_learned'] = {m: (f, files[m], settings) for m, (f, stats) in learned.items()
                          if stats is not None}
    return result


def write_outputs(result: dict, base: runner.MachineConfig, out_dir: str) -> dict:
    """
    Write machine.yaml, fit.json, fit_report.md and fit_report.png; return their paths.

    With functions learned on the twin (add_twin), learned_<mode>.json too.
    """
    from ..core import strict_json

    os.makedirs(out_dir, exist_ok=True)
    paths = {'machine_file': os.path.join(out_dir, 'machine.yaml'),
             'json': os.path.join(out_dir, 'fit.json'),
             'report': os.path.join(out_dir, 'fit_report.md'),
             'figure': os.path.join(out_dir, 'fit_report.png')}
    for mode, (functions, path, settings) in result.get('_learned', {}).items():
        paths[f'learned_{mode}'] = fit_twin.save(path, functions, settings, result['config'],
                                                 mode)
    notes = [f"fitted to {', '.join(t['file'] for t in result['traces'])} "
             f"(axis {result['axis']})"] + [f'not determined: {n}' for n in
                                            result['stage2']['not_determined']]
    machine_file.write(paths['machine_file'], result['config'], runner.MachineConfig(), notes)
    figure(result, paths['figure'])
    public = {k: v for k, v in result.items() if k != 'config' and not k.startswith('_')}
    public['outputs'] = paths
    with open(paths['report'] + '.tmp', 'w', encoding='utf-8') as fh:
        fh.write(markdown(public))
    os.replace(paths['report'] + '.tmp', paths['report'])
    with open(paths['json'] + '.tmp', 'w', encoding='utf-8') as fh:
        fh.write(strict_json.dumps(public, indent=2) + '\n')
    os.replace(paths['json'] + '.tmp', paths['json'])
    return paths


def _pct(x) -> str:
    return '-' if x is None else f'{100.0 * x:.1f} %'


def markdown(result: dict) -> str:
    """Return the fit report as markdown."""
    s1 = result['stage1']
    lines = [f"# Fit of axis {result['axis']}", '']
    for t in result['traces']:
        lines.append(f"- fitted: `{t['file']}`: {t['samples']} samples, {t['duration_s']:.2f} s "
                     f"at {t['sample_period_s'] * 1e3:g} ms, position step "
                     f"{t['position_step_m'] * 1e6:.3g} um, {t['reversal_count']} reversals")
    h = result['held_out']
    lines.append(f"- held out: `{h['file']}`" if h else '- held out: none (one file given)')
    lines += ['', '## Stage 1: IDIM-LS', '',
              '| quantity | value | +- std |', '| --- | ---: | ---: |']
    for k, unit in (('mass_kg', 'kg'), ('viscous_Ns_m', 'N s/m'), ('coulomb_N', 'N'),
                    ('coulomb_positive_N', 'N'), ('coulomb_negative_N', 'N'),
                    ('offset_N', 'N')):
        lines.append(f"| {k} | {s1[k]:.4g} {unit} | {s1['std'][k]:.2g} |")
    lines += ['', f"relative force error {_pct(s1['relative_force_error'])}, condition number "
              f"{s1['condition_number']:.3g}, {s1['samples']} samples (cutoff "
              f"{s1['cutoff_hz']:g} Hz, decimation {s1['decimation']}, force delay "
              f"{s1['delay_s'] * 1e3:.3g} ms)", '',
              '## The fitted axis (machine file)', '',
              '| parameter | value | +- std | from |', '| --- | ---: | ---: | --- |']
    for row in result['parameters']:
        std = '-' if row['std'] is None else f"{row['std']:.2g}"
        lines.append(f"| `{row['name']}` | {row['value']:.5g} | {std} | {row['source']} |")
    s2 = result['stage2']
    lines += ['', f"Stage 2: cost {s2['cost_start']:.4g} -> {s2['cost']:.4g} in "
              f"{s2['evaluations']} simulations; simulation noise {s2['simulation_noise']:.2g}.",
              '']
    lines += [f'- {n}' for n in s2['notes']]
    lines += ['', '## Closed-loop check', '',
              '| file | force error | position error error | IDIM-LS force error |',
              '| --- | ---: | ---: | ---: |']
    for kind, rows in (('fitted', result['check']['fitted']),
                       ('held out', [result['check']['held_out']]
                        if result['check']['held_out'] else [])):
        for r in rows:
            lines.append(f"| {kind}: `{r['file']}` | {_pct(r['force_relative_error'])} | "
                         f"{_pct(r['position_error_relative_error'])} | "
                         f"{_pct(r.get('idim_force_relative_error'))} |")
    for r in result['check']['base_machine']:
        lines.append(f"| base machine: `{r['file']}` | {_pct(r['force_relative_error'])} | "
                     f"{_pct(r['position_error_relative_error'])} | - |")
    lines += ['', 'Relative errors of the signals low-passed at the IDIM cutoff '
              '(docs/method-fit.md).', '',
              f"![fit]({os.path.basename(result.get('outputs', {}).get('figure', ''))})", '']
    if result.get('learned_on_twin'):
        lines += twin_markdown(result['learned_on_twin'], result['axis'])
    return '\n'.join(lines)


def _value(row) -> str:
    v, name = row['value'], row['name']
    if isinstance(v, str):
        return v
    # The --set names carry SI units; the gains' units are those of docs/usage.md "fit".
    for suffix, unit in (('_hz', 'Hz'), ('_Nm_A', 'N m/A'), ('_A', 'A'),
                         ('position.p', '1/s'), ('velocity.p', 'A/(m/s)'),
                         ('velocity.i', 'A/m'), ('_per_rev', 'counts/rev'),
                         ('_periods', 'servo period(s)'), ('_bits', 'bits')):
        if name.endswith(suffix):
            return f'{v:.5g} {unit}'
    if name.endswith('sample_period_s'):
        return f'{v * 1e3:g} ms'
    if name.endswith('_m'):
        return f'{v * 1e6:.4g} um' if v < 1e-3 else f'{v * 1e3:.4g} mm'
    return f'{v:g}'


def twin_markdown(section: dict, axis: str) -> list:
    """Return the report's lines of the section 'learned on the twin'."""
    modes = list(section['functions'])
    lines = ['## Learned on the twin', '',
             f'The compensation learned on the fitted twin, and what it predicts for your axis: '
             f"circles R = {section['radius_m'] * 1e3:g} mm at the feeds of "
             + ("the traces' strokes" if section['feeds_from'] == 'traces'
                else '--feeds-mm-min')
             + f', run on the twin; the peak {axis} contour error at the reversals (um), '
             'without compensation and with each learned function. A prediction as good as the '
             'twin: check the drive settings below.', '']
    for m, f in section['functions'].items():
        how = 'learned here' if f['learned_here'] else 'read'
        lines.append(f"- {m}: `{f['file']}` ({how}; {f['learner']} learner, {f['trials']} "
                     f"trials, {f['machine_time_s']:.1f} s machine time)")
    lines += ['', '| feed (mm/min) | reverse acceleration (mm/s^2) | none (um) | '
              + ' | '.join(f'{m} (um)' for m in modes) + ' |',
              '| ---: | ---: | ---: | ' + ' | '.join('---:' for _ in modes) + ' |']
    for r in section['rows']:
        a = f"{r['reverse_acceleration_m_s2'] * 1e3:.4g}" + (
            '' if r['within_learned_range'] else ' (outside the learned range)')
        lines.append(f"| {r['feed_mm_min']:g} | {a} | {r['none_um']:.2f} | "
                     + ' | '.join(f"{r[f'{m}_um']:.2f}" for m in modes) + ' |')
    lines += ['', '### Drive settings to check against your drive', '',
              'The emulated drive the twin assumed rather than identified from the trace: '
              "set each to your drive's value (`--set`) and fit again where it differs.", '',
              '| setting | value used | from | the trace says | why it matters |',
              '| --- | ---: | --- | --- | --- |']
    for row in section['drive_settings']:
        lines.append(f"| `{row['name']}` | {_value(row)} | {row['source']} | "
                     f"{row['trace_says'] or '-'} | {row['why']} |")
    return lines + ['']


def figure(result: dict, path: str) -> str:
    """
    Write the fit figure; return its path.

    Measured against fitted force (whole trace, zoom at the reversals), the residuals, the
    friction-velocity curve with the measured points, the errors per file.
    """
    config, axis = result['config'], result['axis']
    fitted_traces, held = result['_traces']
    stage1 = result['_stage1']
    tr = fitted_traces[0]
    force, _ = output_error.simulate(config, axis, output_error.TraceData.of(tr))
    ts = tr.sample_period_s
    f_meas = idim._lowpass(tr.force_N, stage1.cutoff_hz, ts)
    f_fit = idim._lowpass(force, stage1.cutoff_hz, ts)
    t = tr.time_s
    fig = Figure(figsize=(12, 10), dpi=90)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(3, 2, (1, 2))
    ax.plot(t, f_meas, lw=0.8, label='measured (low-passed)')
    ax.plot(t, f_fit, lw=0.8, label='fitted twin, closed loop')
    ax.set_xlabel('t (s)')
    ax.set_ylabel('force (N)')
    ax.set_title(f'{os.path.basename(tr.path)}: force')
    ax.legend(loc='upper right', fontsize=8)
    # Zoom: every reversal of the commanded velocity, aligned, +-60 ms.
    ax = fig.add_subplot(3, 2, 3)
    v = tr.commanded_velocity_m_s()
    s = np.sign(v)
    flips = np.flatnonzero((s[1:] != s[:-1]) & (s[1:] != 0) & (s[:-1] != 0)) + 1
    w = int(round(0.06 / ts))
    for i, k in enumerate(flips):
        if k - w < 0 or k + w >= len(t):
            continue
        tt = (np.arange(-w, w + 1)) * ts * 1e3
        ax.plot(tt, f_meas[k - w:k + w + 1], color='C0', lw=0.7,
                label='measured' if i == 0 else None)
        ax.plot(tt, f_fit[k - w:k + w + 1], color='C1', lw=0.7,
                label='fitted' if i == 0 else None)
    ax.set_xlabel('time from reversal (ms)')
    ax.set_ylabel('force (N)')
    ax.set_title(f'zoom at the {len(flips)} reversals')
    ax.legend(fontsize=8)
    ax = fig.add_subplot(3, 2, 4)
    ax.plot(t, f_fit - f_meas, lw=0.6, color='C3')
    ax.set_xlabel('t (s)')
    ax.set_ylabel('fitted - measured (N)')
    ax.set_title('force residual')
    ax = fig.add_subplot(3, 2, 5)
    vel, acc, fl = idim.filtered_motion(tr, stage1.cutoff_hz, stage1.delay_s)
    keep = idim._kept_samples(vel, ts, stage1.cutoff_hz)
    idx = np.arange(0, len(vel), stage1.decimation)
    idx = idx[keep[idx]]
    ax.plot(vel[idx] * 1e3, fl[idx] - stage1.mass_kg * acc[idx], '.', ms=2, alpha=0.4,
            label='measured: F - m a')
    p = config.plant.axis(axis)
    vmax = float(np.max(np.abs(vel)))
    grid = np.linspace(-vmax, vmax, 801)
    m_fc = p.motor_coulomb_torque_Nm * TWO_PI / p.screw_lead_m
    m_b = p.motor_viscous_Nms_rad * (TWO_PI / p.screw_lead_m) ** 2
    curve = [stribeck_force_N(g, p.friction) + m_fc * np.sign(g) + m_b * g for g in grid]
    ax.plot(grid * 1e3, curve, color='C1', label='fitted: table LuGre + motor side')
    ax.set_xlabel('velocity (mm/s)')
    ax.set_ylabel('friction (N)')
    ax.set_title('friction against velocity (steady state)')
    ax.legend(fontsize=8)
    ax = fig.add_subplot(3, 2, 6)
    rows = result['check']['fitted'] + ([result['check']['held_out']]
                                        if result['check']['held_out'] else [])
    labels = [('held out' if r is result['check']['held_out'] else 'fitted') + '\n'
              + os.path.basename(r['file']) for r in rows]
    x = np.arange(len(rows))
    ax.bar(x - 0.2, [100 * r['force_relative_error'] for r in rows], 0.4, label='twin')
    ax.bar(x + 0.2, [100 * r['idim_force_relative_error'] for r in rows], 0.4,
           label='IDIM-LS linear')
    ax.set_xticks(x)
    ax.set_xticklabels(labels, fontsize=7)
    ax.set_ylabel('relative force error (%)')
    ax.set_title('errors, fitted and held-out files')
    ax.legend(fontsize=8)
    fig.tight_layout()
    tmp = path + '.tmp.png'
    fig.savefig(tmp)
    os.replace(tmp, path)
    return path
