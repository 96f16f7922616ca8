"""
Learned functions kept on disk: versioned, checksummed, written atomically.

A machine must not lose what it learned, nor run on a file someone truncated or edited by
hand. The file holds the learned functions with the learning settings, the plant's friction
state and the date they were learned under; a SHA-256 of the canonical payload detects any
change. Writes go to a temporary file in the same folder, are flushed to disk and renamed
over the old file, so a crash leaves either the old or the new file, never half of one.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
import datetime as _dt
import hashlib
import json
import os
import tempfile

from . import modes
from .learning.types import LearnedFunctions, parse_channel_key
from .strict_json import json_safe

FORMAT = 'cnc_friction.learned_functions'
VERSION = 1


class PersistenceError(ValueError):
    """A learned-functions file that must not be used; the message says why."""


@dataclass(frozen=True)
class KeptFunctions:
    learned: LearnedFunctions
    mode: str                 # "pulse" (velocity) or "position_pulse"
    settings: dict            # LearningSettings as plain data
    friction_state: dict      # the plant's friction parameters when learned
    learned_at: str           # ISO 8601, UTC
    path: str = ''
    # The machine learned on, as its differences from the default machine (--set names);
    # None when the file does not say (the graph's files: their plant is not known whole).
    machine: dict | None = None


def _canonical(payload: dict) -> str:
    return json.dumps(payload, sort_keys=True, separators=(',', ':'), allow_nan=False)


def write_atomically(path: str, text: str, prefix: str = '.tmp-') -> None:
    """
    Write ``text`` to ``path`` via a flushed temporary file renamed over it.

    A crash leaves the old file or the new one, never half of one.
    """
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=prefix, suffix='.tmp', dir=folder)
    try:
        with os.fdopen(fd, 'w') as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def save_learned(path: str, learned: LearnedFunctions, settings, friction_state: dict,
                 mode: str = 'pulse', learned_at: str | None = None,
                 machine: dict | None = None) -> str:
    """
    Write atomically; returns the path written.

    ``machine``: the machine learned on, as --set names and values (its differences from
    the default machine), so that a reader can refuse functions of another machine.
    """
    if mode not in modes.learned_modes():
        raise ValueError(f'mode must be one of {", ".join(modes.learned_modes())}, '
                         f'got {mode!r}')
    write_atomically(path, _document(learned, mode, learned_at or _dt.datetime.now(
        _dt.timezone.utc).isoformat(timespec='seconds'), settings, friction_state, machine),
        prefix='.learned-')
    return path


def dumps_kept(kept: KeptFunctions) -> str:
    """
    Return the text of the file ``kept`` was loaded from (or would be saved to).

    The same document, checksum included, so what a reader gets over the wire is checked
    as a file is (:func:`loads_learned`).
    """
    return _document(kept.learned, kept.mode, kept.learned_at, kept.settings,
                     kept.friction_state, kept.machine)


def _document(learned: LearnedFunctions, mode: str, learned_at: str, settings,
              friction_state: dict, machine: dict | None = None) -> str:
    payload = {
        'mode': mode,
        'learned_at': learned_at,
        'settings': json_safe(dataclasses.asdict(settings)
                              if dataclasses.is_dataclass(settings) else dict(settings)),
        'friction_state': json_safe(dict(friction_state)),
        'functions': json_safe(learned.to_dict()),
    }
    if machine is not None:
        payload['machine'] = json_safe(dict(machine))
    body = _canonical(payload)
    document = {'format': FORMAT, 'version': VERSION,
                'sha256': hashlib.sha256(body.encode()).hexdigest(), 'payload': payload}
    return json.dumps(document, indent=1, sort_keys=True, allow_nan=False) + '\n'


def load_learned(path: str, axes=('x', 'y')) -> KeptFunctions:
    """Read and check a file; PersistenceError with the reason when it must not be used."""
    try:
        with open(path) as f:
            text = f.read()
    except FileNotFoundError:
        raise
    except OSError as error:
        raise PersistenceError(f'{path}: cannot be read ({error})') from error
    return loads_learned(text, axes, path)


def loads_learned(text: str, axes=('x', 'y'), path: str = '') -> KeptFunctions:
    """
    Check and read the text of a learned-functions file (``path``: where it came from).

    PersistenceError with the reason when it must not be used.
    """
    try:
        document = json.loads(text)
    except json.JSONDecodeError as error:
        raise PersistenceError(f'{path}: not valid JSON (truncated or damaged?): {error}') \
            from error
    if not isinstance(document, dict) or document.get('format') != FORMAT:
        raise PersistenceError(f'{path}: not a cnc_friction learned-functions file')
    if document.get('version') != VERSION:
        raise PersistenceError(f"{path}: file version {document.get('version')!r}, this "
                               f'program reads version {VERSION}')
    payload = document.get('payload')
    if not isinstance(payload, dict):
        raise PersistenceError(f'{path}: no payload')
    digest = hashlib.sha256(_canonical(payload).encode()).hexdigest()
    if digest != document.get('sha256'):
        raise PersistenceError(f'{path}: checksum mismatch: the file was changed after it '
                               f'was written')
    try:
        learned = LearnedFunctions.from_dict(payload['functions'])
    except (KeyError, TypeError, ValueError) as error:
        raise PersistenceError(f'{path}: learned functions are invalid: {error}') from error
    file_axes = sorted({parse_channel_key(k) if isinstance(parse_channel_key(k), str)
                        else parse_channel_key(k)[0] for k in payload['functions']['channels']})
    if file_axes != sorted(axes):
        raise PersistenceError(f'{path}: learned for axes {file_axes}, this machine has '
                               f'{sorted(axes)}')
    mode = payload.get('mode')
    if mode not in modes.learned_modes():
        raise PersistenceError(f'{path}: unknown compensation mode {mode!r}')
    return KeptFunctions(learned, mode, dict(payload.get('settings', {})),
                         dict(payload.get('friction_state', {})),
                         str(payload.get('learned_at', '')), path,
                         dict(payload['machine']) if isinstance(payload.get('machine'), dict)
                         else None)
