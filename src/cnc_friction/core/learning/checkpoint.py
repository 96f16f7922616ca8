"""
Checkpoint of a learning session: every told trial with its result, one JSON line each.

It lets an interrupted session (a restart, a crash) resume without repeating a trial.

A learner is deterministic given its settings, channels, warm-start functions and the
results it is told, so replaying the told results into a fresh Learner brings it back to
where it was; each replayed trial is checked against the one the learner asks for.

File: a header line (format, version, mode, settings, channels, warm-start functions), then
one line per told trial, appended and fsync'ed. A torn last line (a crash mid-write) is
dropped on resume; the file is rewritten with the good lines before appending again.
"""
from __future__ import annotations

from collections.abc import Iterable
import dataclasses
import json
import math
import os

from .learner import Learner
from .types import (channel_key, ChannelResult, LearnedFunctions, parse_channel_key, PulseSetting,
                    Trial, TrialResult)

FORMAT = 'cnc_friction.learning_checkpoint'
VERSION = 1

_RESULT_FIELDS = ('J_m', 'J_D_m', 'peak_error_m', 'transition_time_s', 'decay_time_s')


def _num(value: float):
    # Strict JSON has no NaN/inf; repr-exact floats otherwise, so a replay is bit for bit.
    v = float(value)
    return v if math.isfinite(v) else repr(v)


def _float(value) -> float:
    return math.nan if value is None else float(value)


def trial_to_dict(trial: Trial) -> dict:
    pulses = {channel_key(ch): None if p is None else
              [_num(p.amplitude_m_s), _num(p.duration_s), _num(p.rise_time_s)]
              for ch, p in trial.pulses.items()}
    return {'a': _num(trial.reverse_acceleration_m_s2), 'pulses': pulses,
            'monitoring_time_s': _num(trial.monitoring_time_s), 'stage': trial.stage,
            'note': trial.note}


def trial_from_dict(data: dict) -> Trial:
    pulses = {parse_channel_key(k): None if v is None else
              PulseSetting(_float(v[0]), _float(v[1]), _float(v[2]))
              for k, v in data['pulses'].items()}
    return Trial(_float(data['a']), pulses, _float(data['monitoring_time_s']),
                 str(data['stage']), str(data.get('note', '')))


def result_to_dict(result: TrialResult) -> dict:
    return {'per_channel': {channel_key(ch): {f: _num(getattr(r, f)) for f in _RESULT_FIELDS}
                            for ch, r in result.per_channel.items()},
            'machine_time_s': _num(result.machine_time_s), 'valid': bool(result.valid),
            'reason': result.reason}


def result_from_dict(data: dict) -> TrialResult:
    per = {parse_channel_key(k): ChannelResult(**{f: _float(v[f]) for f in _RESULT_FIELDS})
           for k, v in data['per_channel'].items()}
    return TrialResult(per, _float(data['machine_time_s']), bool(data['valid']),
                       str(data.get('reason', '')))


def _write_atomically(path: str, lines: Iterable[str]) -> None:
    from ..persistence import write_atomically  # one atomic writer for what is kept on disk
    write_atomically(path, ''.join(line + '\n' for line in lines), prefix='.checkpoint-')


class LearningCheckpoint:
    """The checkpoint of one learning session at ``path``."""

    def __init__(self, path: str, settings, mode: str, channels: Iterable,
                 initial: LearnedFunctions | None = None):
        self.path = path
        header = {'format': FORMAT, 'version': VERSION, 'mode': mode,
                  'settings': dataclasses.asdict(settings),
                  'channels': [channel_key(ch) for ch in channels],
                  'initial': None if initial is None else initial.to_dict()}
        # Through JSON once, so that it compares equal to a header read back from a file.
        self.header = json.loads(json.dumps(header, allow_nan=False))
        self._file = None

    def start(self) -> None:
        """Start a new, empty checkpoint (replaces any old one)."""
        self.close()
        _write_atomically(self.path, [json.dumps(self.header, allow_nan=False)])
        self._file = open(self.path, 'a', encoding='utf-8')

    def resume(self, learner: Learner) -> tuple[int, str]:
        """
        Replay a checkpoint of the same session into ``learner``.

        The learner is fresh, with the same settings, channels and warm start; returns (trials
        replayed, why none were when 0). Afterwards the checkpoint holds exactly the replayed
        trials and takes new ones.
        """
        lines, why = self._read()
        replayed = []
        for line in lines:
            try:
                data = json.loads(line)
                trial, result = trial_from_dict(data['trial']), result_from_dict(data['result'])
            except (ValueError, KeyError, TypeError, IndexError):
                why = 'a damaged line ends the replay'
                break
            if learner.ask() != trial:
                why = (f'the learner asks a different trial at {len(replayed) + 1}: the '
                       'checkpoint is from another program version; replay stopped there')
                break
            learner.tell(result)
            replayed.append(line)
        self.close()
        _write_atomically(self.path, [json.dumps(self.header, allow_nan=False)] + replayed)
        self._file = open(self.path, 'a', encoding='utf-8')
        return len(replayed), ('' if replayed else why)

    def _read(self) -> tuple[list[str], str]:
        try:
            with open(self.path, encoding='utf-8') as f:
                text = f.read()
        except FileNotFoundError:
            return [], 'no checkpoint'
        except OSError as exc:
            return [], f'checkpoint unreadable ({exc})'
        lines = text.split('\n')
        try:
            header = json.loads(lines[0])
        except ValueError:
            return [], 'checkpoint header damaged'
        if header != self.header:
            return [], 'checkpoint of other settings, mode or warm-start functions'
        # A torn last line (no newline yet) is not a told trial.
        body = lines[1:-1] if not text.endswith('\n') else lines[1:]
        return [line for line in body if line.strip()], ''

    def append(self, trial: Trial, result: TrialResult) -> None:
        """One told trial, on disk before the next trial starts."""
        if self._file is None:
            self._file = open(self.path, 'a', encoding='utf-8')
        line = json.dumps({'trial': trial_to_dict(trial), 'result': result_to_dict(result)},
                          allow_nan=False)
        self._file.write(line + '\n')
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        if self._file is not None:
            try:
                self._file.close()
            finally:
                self._file = None

    def remove(self) -> None:
        self.close()
        try:
            os.unlink(self.path)
        except FileNotFoundError:
            pass


def checkpoint_path(functions_file: str) -> str:
    """
    Return the checkpoint beside a functions file.

    learned_pulse.json -> learned_pulse.checkpoint.jsonl.
    """
    base = functions_file[:-5] if functions_file.endswith('.json') else functions_file
    return base + '.checkpoint.jsonl'
