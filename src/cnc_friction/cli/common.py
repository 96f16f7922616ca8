"""Helpers shared by the subcommands: unit conversion at the edge, tables, JSON, errors."""
from __future__ import annotations

import math
import os
import sys

from ..core import strict_json

PROG = 'cnc-friction'

# People read micrometres, mm/min, mm/s and ms; the code underneath is SI.
MM = 1e-3
MS = 1e-3
UM = 1e-6


class CliError(Exception):
    """A user-facing failure: printed as one line, exit code ``code``, no traceback."""

    def __init__(self, message: str, code: int = 1):
        super().__init__(message)
        self.code = code


def usage_error(message: str) -> CliError:
    # Same exit code as argparse for arguments it cannot check itself.
    return CliError(message, 2)


def dumps(obj) -> str:
    return strict_json.dumps(obj, indent=2)


def write_json(path: str, obj) -> str:
    """Write ``obj`` as JSON to ``path`` (directories created); returns the path."""
    directory = os.path.dirname(os.path.abspath(path))
    try:
        os.makedirs(directory, exist_ok=True)
        tmp = path + '.tmp'
        with open(tmp, 'w', encoding='utf-8') as fh:
            fh.write(dumps(obj) + '\n')
        os.replace(tmp, path)   # no half-written file if interrupted
    except OSError as exc:
        raise CliError(f'cannot write {path}: {exc.strerror or exc}') from None
    return path


def fmt(value, digits: int = 2, width: int = 0) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        s = '-'
    elif isinstance(value, bool):
        s = 'yes' if value else 'no'
    elif isinstance(value, int):
        s = str(value)
    else:
        s = f'{value:.{digits}f}'
    return s.rjust(width) if width else s


def table(headers: list, rows: list, aligns: str | None = None) -> str:
    """Return a plain text table; ``aligns`` one of 'l'/'r' per column (default: first left)."""
    cols = len(headers)
    aligns = aligns or ('l' + 'r' * (cols - 1))
    cells = [[str(h) for h in headers]] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(cols)]

    def line(r):
        return '  '.join(c.ljust(w) if a == 'l' else c.rjust(w)
                         for c, w, a in zip(r, widths, aligns)).rstrip()

    out = [line(cells[0]), '  '.join('-' * w for w in widths)]
    out += [line(r) for r in cells[1:]]
    return '\n'.join(out)


def short_metavars(parser) -> None:
    """
    Use NUM / N instead of the upper-cased option name, so usage lines stay readable.

    The unit is already in the option's name.
    """
    for action in parser._actions:
        if action.metavar is None and action.option_strings and action.type in (float, int):
            action.metavar = 'NUM' if action.type is float else 'N'


def eprint(*args) -> None:
    print(*args, file=sys.stderr, flush=True)


def parse_value(text: str):
    """Parse a --set value: bool, int, float, or the string itself."""
    low = text.strip().lower()
    if low in ('true', 'false'):
        return low == 'true'
    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    return text


def assignments(items, option: str) -> dict:
    """Return {name: value} of ``option``'s ``NAME=VALUE`` items (values read by parse_value)."""
    out = {}
    for item in items or []:
        name, sep, value = item.partition('=')
        if not sep or not name.strip():
            raise usage_error(f'{option} expects NAME=VALUE, got {item!r}')
        out[name.strip()] = parse_value(value.strip())
    return out


def learning_settings(items, option: str = '--learning', **fixed):
    """
    Return the learning settings of ``option``'s ``NAME=VALUE`` items, ``fixed`` on top.

    On the defaults; each value range-checked and the whole set validated: a refusal names
    the option and the reason.
    """
    from ..core import params
    from ..core.learning import LearningSettings

    try:
        settings = params.replace(LearningSettings(), dict(assignments(items, option), **fixed))
    except ValueError as exc:
        raise usage_error(f'{option}: {exc}') from None
    problems = settings.validate()
    if problems:
        raise usage_error(f"{option}: {'; '.join(problems)}")
    return settings


def machine_config(settings: list | None = None, seed: int | None = None,
                   machine_file: str | None = None):
    """
    Return the default MachineConfig with ``--set name=value`` overrides (dotted names).

    Names are those of the config dataclasses, e.g. plant.x.friction.coulomb_N=40 or
    controller.observer.bandwidth_rad_s=300; each is range-checked before anything changes.
    ``machine_file`` (core/machine_file.py, the same names) applies first, --set on top.
    """
    from ..core import params
    from ..core.runner import MachineConfig

    config = MachineConfig()
    if machine_file:
        from ..core import machine_file as mf
        try:
            config = mf.load(machine_file, config)
        except ValueError as exc:
            raise usage_error(f'--machine-file: {exc}') from None
    updates = assignments(settings, '--set')
    if seed is not None:
        updates['plant.seed'] = seed
    if not updates:
        return config
    try:
        config = params.replace(config, updates)
    except ValueError as exc:
        raise usage_error(f'--set: {exc}') from None
    from ..core.compensation import compensation_refusal
    # Across fields: a control's characteristic (a1 < a2 < a3) and ISG's table.
    reason = compensation_refusal(config.compensation)
    if reason:
        raise usage_error(f'--set: {reason}')
    return config


def add_machine_file_argument(parser) -> None:
    """Add ``--machine-file`` (a machine file, e.g. from ``cnc-friction fit``) to ``parser``."""
    parser.add_argument('--machine-file', metavar='YAML',
                        help='the machine from a machine file (--set names; written by '
                             '`cnc-friction fit`); --set applies on top')
