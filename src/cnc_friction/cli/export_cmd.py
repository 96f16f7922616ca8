"""``cnc-friction export``: a control's parameter list from what was fitted or learned."""
from __future__ import annotations

import json
import os

from .common import CliError, dumps, table, usage_error

# The learned mode each control's values are fitted from.
FITTED_FROM = {'sinumerik': 'pulse', 'heidenhain': 'pulse', 'fagor': 'pulse',
               'isg': 'feedforward'}


def add_arguments(sub) -> None:
    from ..core.modes import CONTROL_LAW, modes_of_kind
    p = sub.add_parser(
        'export', help="a control's reversal compensation parameters, as the control names "
                       'them',
        description="Writes the parameter list of a control's own law (number, name, value, "
                    'unit; every unverified unit flagged) and the same as JSON. From '
                    "--machine-file (a demo's report.json: the values learned on that "
                    'machine), else fitted to the learned functions of --functions (default: '
                    'the kept file of the mode it is fitted from).')
    p.add_argument('--control', required=True, choices=modes_of_kind(CONTROL_LAW))
    p.add_argument('--functions', metavar='FILE',
                   help='learned functions file to fit to (pulse; feedforward for isg)')
    p.add_argument('--machine-file', metavar='FILE',
                   help="a report.json of cnc-friction demo: the control's learned values")
    p.add_argument('--out', metavar='FILE', help='write the JSON here (else only printed)')
    p.add_argument('--json', action='store_true', help='print the JSON instead of the table')
    p.set_defaults(func=cmd_export)


def _from_report(path: str, control: str) -> dict:
    try:
        with open(path) as f:
            report = json.load(f)
    except (OSError, json.JSONDecodeError) as exc:
        raise CliError(f'--machine-file {path}: cannot be read: {exc}') from None
    carried = report.get('controls') if isinstance(report, dict) else None
    if not carried or control not in carried.get('learned', {}):
        raise CliError(f'--machine-file {path}: {control} was not learned in that run (no '
                       "'controls' values for it; the full demo learns them, not --quick)")
    settings = report.get('settings', {})
    return {'values': carried['learned'][control], 'how': 'learned',
            'fitted_values': carried.get('fitted', {}).get(control),
            'learning': carried.get('learning', {}).get(control),
            'machine': {'machine': carried.get('machine'),
                        'changes': settings.get('machine_changes', {})},
            'source': os.path.abspath(path)}


def _fitted(path: str | None, control: str) -> dict:
    from ..core.learning import LearningSettings
    from ..core.learning.trials import learned_pulse_functions
    from ..core.persistence import load_learned, PersistenceError
    from ..experiments.controls import fitted, values
    from ..nodes.host.kept_functions import default_functions_file
    mode = FITTED_FROM[control]
    path = path or default_functions_file('', mode)
    try:
        kept = load_learned(path)
    except FileNotFoundError:
        raise CliError(f'{path}: no such file: {mode} was not learned, so there is nothing to '
                       f'fit {control} to (cnc-friction learn --mode {mode}, or give '
                       '--functions / --machine-file)') from None
    except PersistenceError as exc:
        raise CliError(str(exc)) from None
    if kept.mode != mode:
        raise CliError(f'{path}: holds {kept.mode} functions; {control} is fitted to the '
                       f'learned {mode} (cnc-friction learn --mode {mode})')
    names = set(LearningSettings.__dataclass_fields__)
    settings = LearningSettings(**{k: v for k, v in kept.settings.items() if k in names})
    functions = learned_pulse_functions(kept.learned, mode)
    pulse = functions if mode == 'pulse' else None
    ff = functions if mode == 'feedforward' else None
    fit = fitted(settings, pulse, ff, kept.learned.rise_time_s, 1.0e-3)[control]
    return {'values': values(fit), 'how': 'fitted', 'fitted_to': os.path.abspath(path),
            'machine': {'friction_state': kept.friction_state, 'learned_at': kept.learned_at},
            'source': os.path.abspath(path)}


def export_document(control: str, functions: str | None, machine_file: str | None) -> dict:
    """Return the export of ``control`` as a JSON-ready dict (CliError when nothing learned)."""
    from ..core import controls
    from ..experiments.controls import params_from_values
    got = _from_report(machine_file, control) if machine_file else _fitted(functions, control)
    try:
        # one list, or one per axis where the control keeps machine data per axis
        rows = controls.export_rows(control, params_from_values(control, got['values']))
    except (TypeError, ValueError) as exc:
        raise CliError(f"{got['source']}: the {control} values are refused: {exc}") from None
    return {'control': control, 'how': got['how'], 'source': got['source'],
            'machine': got['machine'], 'parameters': rows,
            'unverified': list(dict.fromkeys(r['name'] for r in rows
                                             if not r['unit_verified'])),
            'note': controls.EXPORT_NOTES[control],
            **({'learning': got['learning']} if got.get('learning') else {})}


def _value(v) -> str:
    if isinstance(v, list):
        return '[' + ', '.join(f'{x:.6g}' for x in v) + ']'
    return f'{v:.6g}' if isinstance(v, float) else str(v)


def cmd_export(args) -> int:
    if args.functions and args.machine_file:
        raise usage_error('give --functions or --machine-file, not both')
    doc = export_document(args.control, args.functions, args.machine_file)
    text = dumps(doc)
    if args.out:
        with open(args.out, 'w') as f:
            f.write(text + '\n')
    if args.json:
        print(text)
        return 0
    print(f"{args.control}: {doc['how']} ({doc['source']}); machine: "
          f"{json.dumps(doc['machine'], sort_keys=True)}")
    print(table(['axis', 'number', 'name', 'value', 'unit'],
                [[r['axis'], r['number'] or '-', r['name'], _value(r['value']),
                  r['unit'] + ('' if r['unit_verified'] else
                               '  UNVERIFIED: check against your manual')]
                 for r in doc['parameters']]))
    print(f"note: {doc['note']}")
    if args.out:
        print(f'JSON written to {args.out}')
    return 0
