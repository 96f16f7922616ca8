"""
Parameter sets as dataclasses: one place for default, description, range and unit.

A field made with :func:`param` carries its description and allowed range as metadata.
The nodes turn that metadata into ROS parameter descriptors; the core uses the same
dataclasses directly. Nested dataclasses flatten to dotted names (``x.friction.coulomb_N``).
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any


def param(default: Any, description: str, lo: float | None = None, hi: float | None = None,
          read_only: bool = False, choices: tuple | None = None):
    """Return a dataclass field with a description, an inclusive range and optional choices."""
    meta = {'description': description, 'lo': lo, 'hi': hi, 'read_only': read_only,
            'choices': choices}
    if isinstance(default, (list, dict)):
        return dataclasses.field(default_factory=lambda: type(default)(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def nested(cls):
    """Return a field holding a nested parameter dataclass with its own defaults."""
    return dataclasses.field(default_factory=cls)


@dataclasses.dataclass(frozen=True)
class ParamSpec:
    name: str
    default: Any
    description: str
    lo: float | None
    hi: float | None
    read_only: bool
    choices: tuple | None


def specs(obj_or_cls, prefix: str = '') -> list[ParamSpec]:
    """Return the flattened specs, with dotted names, of a parameter dataclass or instance."""
    out = []
    inst = obj_or_cls if not isinstance(obj_or_cls, type) else obj_or_cls()
    for f in dataclasses.fields(inst):
        value = getattr(inst, f.name)
        name = prefix + f.name
        if dataclasses.is_dataclass(value):
            out.extend(specs(value, name + '.'))
        else:
            m = f.metadata
            out.append(ParamSpec(name, value, m.get('description', ''), m.get('lo'),
                                 m.get('hi'), m.get('read_only', False), m.get('choices')))
    return out


def flatten(obj, prefix: str = '') -> dict[str, Any]:
    """Dotted name -> value for every leaf of a parameter dataclass instance."""
    return {s.name: s.default for s in specs(obj, prefix)}


def differences(obj, reference) -> dict[str, Any]:
    """Dotted name -> value of every leaf in which ``obj`` differs from ``reference``."""
    ref = flatten(reference)
    return {k: v for k, v in flatten(obj).items() if v != ref.get(k)}


def check_value(spec: ParamSpec, value: Any) -> str | None:
    """Return a reason when ``value`` is not allowed for ``spec``, else None."""
    if isinstance(spec.default, bool):
        if not isinstance(value, bool):
            return f'{spec.name}: expected a bool, got {value!r}'
        return None
    if isinstance(spec.default, (int, float)) and not isinstance(spec.default, bool):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f'{spec.name}: expected a number, got {value!r}'
        if not math.isfinite(float(value)):
            return f'{spec.name}: must be finite, got {value!r}'
        if spec.lo is not None and value < spec.lo:
            return f'{spec.name}: {value} is below the minimum {spec.lo}'
        if spec.hi is not None and value > spec.hi:
            return f'{spec.name}: {value} is above the maximum {spec.hi}'
    if isinstance(spec.default, str):
        if not isinstance(value, str):
            return f'{spec.name}: expected a string, got {value!r}'
        if spec.choices and value not in spec.choices:
            return f"{spec.name}: {value!r} is not one of {', '.join(spec.choices)}"
    if isinstance(spec.default, list):
        if not isinstance(value, (list, tuple)):
            return f'{spec.name}: expected a list, got {value!r}'
        for v in value:
            if isinstance(v, (int, float)) and not math.isfinite(float(v)):
                return f'{spec.name}: list entries must be finite'
    return None


def replace(obj, updates: dict[str, Any]):
    """
    Return a copy of ``obj`` with dotted-name updates applied; raise ValueError with a reason.

    Every update is checked against its spec before anything changes, so a bad set
    changes nothing.
    """
    table = {s.name: s for s in specs(obj)}
    for name, value in updates.items():
        if name not in table:
            raise ValueError(f'unknown parameter {name!r}')
        reason = check_value(table[name], value)
        if reason:
            raise ValueError(reason)
    return _apply(obj, updates, '')


def _apply(obj, updates, prefix):
    changes = {}
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        name = prefix + f.name
        if dataclasses.is_dataclass(value):
            sub = {k: v for k, v in updates.items() if k.startswith(name + '.')}
            if sub:
                changes[f.name] = _apply(value, sub, name + '.')
        elif name in updates:
            new = updates[name]
            if isinstance(f.default, float) or isinstance(value, float):
                new = float(new)
            elif isinstance(value, list):
                new = list(new)
            changes[f.name] = new
    return dataclasses.replace(obj, **changes) if changes else obj
