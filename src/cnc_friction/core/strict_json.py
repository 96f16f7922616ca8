"""
Strict JSON: the one NaN-safe writer (messages, files, the report, the CLI).

NaN and inf (an axis without reversals, a value not measured) become null, as strict JSON
has no such numbers; tuples become lists; numpy scalars and arrays become Python numbers and
lists; floats keep every digit (repr).
"""
from __future__ import annotations

from collections.abc import Mapping
import json
import math


def json_safe(value):
    """``value`` as plain JSON data (see the module's docstring); unknown objects as str."""
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, int):
        return int(value)
    if hasattr(value, 'tolist'):                 # numpy scalar or array
        return json_safe(value.tolist())
    if isinstance(value, float):
        return float(value) if math.isfinite(value) else None
    try:
        f = float(value)
    except (TypeError, ValueError):
        return str(value)
    return f if math.isfinite(f) else None


def dumps(obj, **kwargs) -> str:
    """``json.dumps`` of ``json_safe(obj)``; refuses NaN that got past it."""
    return json.dumps(json_safe(obj), allow_nan=False, **kwargs)


def finite_or_none(value) -> float | None:
    """Return a number of a JSON object as a finite float; None for null, NaN or no number."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def null_to_nan(obj):
    """Inverse of the NaN -> null, for numbers read back (indicators)."""
    if obj is None:
        return math.nan
    if isinstance(obj, dict):
        return {k: null_to_nan(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [null_to_nan(v) for v in obj]
    return obj
