"""
A machine file: the emulated machine as YAML, one ``--set`` parameter name per key.

    # cnc-friction machine file
    plant.x.table_mass_kg: 31.2
    plant.x.friction.coulomb_N: 25.1

Only the names it lists differ from the default machine. Reading checks every key and value
against the parameter dataclasses (core/params.py) before anything is used: an unknown
name or a value out of range is refused with the file and the key named.
"""
from __future__ import annotations

import os

import yaml

from . import params

HEADER = '# cnc-friction machine file: --set parameter names (dotted), SI units\n'


class MachineFileError(ValueError):
    """A refused machine file; the message names the file and the key."""


def read_updates(path: str, template) -> dict:
    """
    Return the machine file's {dotted name: value}, each checked against ``template``.

    ``template`` is a MachineConfig (its parameter specs). Raises MachineFileError.
    """
    name = os.fspath(path)
    try:
        with open(name, encoding='utf-8') as fh:
            data = yaml.safe_load(fh)
    except OSError as exc:
        raise MachineFileError(f'{name}: cannot read: {exc.strerror or exc}') from None
    except yaml.YAMLError as exc:
        raise MachineFileError(f'{name}: not YAML: {exc}') from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise MachineFileError(f'{name}: expected a mapping of parameter names to values, '
                               f'got {type(data).__name__}')
    table = {s.name: s for s in params.specs(template)}
    updates = {}
    for key, value in data.items():
        if not isinstance(key, str) or key not in table:
            raise MachineFileError(f'{name}: key {key!r}: unknown parameter (the names of '
                                   '--set, e.g. plant.x.friction.coulomb_N)')
        reason = params.check_value(table[key], value)
        if reason:
            raise MachineFileError(f'{name}: key {key!r}: {reason}')
        updates[key] = value
    return updates


def load(path: str, config):
    """Return ``config`` with the machine file applied (a new object; ``config`` unchanged)."""
    return params.replace(config, read_updates(path, config))


def dumps(config, reference, notes=()) -> str:
    """Return the machine file text of ``config``: every leaf that differs from ``reference``."""
    lines = [HEADER] + [f'# {n}\n' for n in notes]
    for key, value in params.differences(config, reference).items():
        lines.append(yaml.safe_dump({key: value}, default_flow_style=False))
    return ''.join(lines)


def write(path: str, config, reference, notes=()) -> str:
    """Write the machine file of ``config`` (atomically); return the path."""
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    tmp = path + '.tmp'
    with open(tmp, 'w', encoding='utf-8') as fh:
        fh.write(dumps(config, reference, notes))
    os.replace(tmp, path)
    return path
