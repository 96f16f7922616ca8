"""
The learned functions a host node keeps (a mixin of the learning supervisor).

Which file, loading it (a refused file is reported, never used), and pushing it to the
slave.
"""
from __future__ import annotations

import os

from . import SLAVE
from .ros_params import mode_value, pulse_function_values
from ..core.learning import channel_key
from ..core.learning.trials import learned_pulse_functions
from ..core.persistence import KeptFunctions, load_learned, PersistenceError
from ..core.record import AXES

HOME_ENV = 'CNC_FRICTION_HOME'


def default_functions_file(namespace: str, mode: str) -> str:
    """
    Return the default functions file: one file per machine and compensation mode.

    ``$CNC_FRICTION_HOME`` (or ``~/.cnc_friction``) / <namespace or "default"> /
    learned_<mode>.json.
    """
    home = os.environ.get(HOME_ENV) or os.path.join(os.path.expanduser('~'), '.cnc_friction')
    machine = namespace.strip('/') or 'default'
    return os.path.join(home, machine, f'learned_{mode}.json')


class KeptFunctionsFile:
    """``functions_file`` and the functions in use (``_kept``) of the node."""

    def _functions_path(self, file_param: str | None = None, mode: str | None = None) -> str:
        path = self.params['functions_file'] if file_param is None else file_param
        mode = self.params['learning.mode'] if mode is None else mode
        if path:
            return os.path.abspath(os.path.expanduser(path))
        return default_functions_file(self.get_namespace(), mode)

    def _check_functions_file(self, proposed) -> str | None:
        new_file, new_mode = proposed.value('functions_file'), proposed.value('learning.mode')
        if new_file == self.params['functions_file'] and new_mode == self.params['learning.mode']:
            return None
        if self._learning is not None:
            return (f'learning {self._learning.id} is running; change functions_file and '
                    'learning.mode after it')
        if new_file == self.params['functions_file']:
            return None   # a mode change reads the mode's own file; a bad one is reported
        try:
            self._read_kept(self._functions_path(new_file, new_mode), new_mode)
        except FileNotFoundError:
            return None   # the next learning writes it
        except Exception as exc:   # PersistenceError, or a file the core did not foresee
            return f'functions_file refused, the functions in use stay: {exc}'
        return None

    # -- kept functions ------------------------------------------------------------------------
    @staticmethod
    def _read_kept(path: str, mode: str) -> KeptFunctions:
        kept = load_learned(path, AXES)
        if kept.mode != mode:
            raise PersistenceError(f'{path}: learned for mode {kept.mode!r}, learning.mode '
                                   f'is {mode!r}')
        return kept

    def _load_kept(self, startup: bool) -> None:
        """
        Load functions_file.

        A good file gives the functions in use (pushed to the slave); a bad one is refused with
        the reason and left where it is.
        """
        path = self._functions_path()
        refused = ''
        kept = None
        try:
            kept = self._read_kept(path, self.params['learning.mode'])
        except FileNotFoundError:
            pass
        except Exception as exc:   # PersistenceError, or a file the core did not foresee
            refused = str(exc) if isinstance(exc, PersistenceError) else \
                f'{path}: unusable ({exc!r})'
            self.get_logger().error(f'learned functions refused, none in use: {refused}')
        self._kept = kept
        self._push_pending = kept is not None
        fields = self._kept_fields(path)
        fields['functions_refused'] = refused
        if refused and startup:
            fields['reason'] = f'functions file refused: {refused}'
        if kept is not None:
            self.get_logger().info(f'learned functions in use: {path} (learned '
                                   f'{kept.learned_at}, {kept.learned.trial_count} trials)')
        if not startup:
            self._publish_state(**fields)
            self._maybe_push_kept()
        else:
            self._state.update(fields)

    def _kept_fields(self, path: str) -> dict:
        kept = self._kept
        return {'functions_file': path,
                'functions_mode': kept.mode if kept else None,
                'functions_learned_at': kept.learned_at if kept else None,
                'learned': None if kept is None else {
                    'trial_count': kept.learned.trial_count,
                    'machine_time_s': kept.learned.machine_time_s,
                    'learner': kept.learned.learner,
                    'channels': [channel_key(ch) for ch in kept.learned.channels]},
                # The reconstructed Tm(a) the functions were learned over: the monitor judges
                # over the same windows (docs/method-indicators.md).
                'monitoring_time_anchors': _monitoring_anchors(kept)}

    def _function_values(self, kept: KeptFunctions, enable: bool) -> dict:
        values = pulse_function_values(learned_pulse_functions(kept.learned, kept.mode))
        # The pulse shape the functions were learned with.
        values['compensation.rise_time_s'] = float(kept.learned.rise_time_s)
        if enable:
            values.update(mode_value(kept.mode))
        return values

    def _maybe_push_kept(self) -> None:
        """
        Send kept functions to the slave once it is up.

        Compensation stays as it is unless learning.enable_on_start.
        """
        if not (self._push_pending and self._kept is not None and self._slave_state is not None
                and self._run is None and self._learning is None
                and self._slave_atomic.service_is_ready()):
            return
        self._push_pending = False
        kept = self._kept
        values = self._function_values(kept, self.params['learning.enable_on_start'])

        def done(ok: bool, reason: str) -> None:
            if ok:
                self.get_logger().info(f'kept functions loaded into {SLAVE}')
            else:
                self.get_logger().error(f'kept functions not loaded into {SLAVE}: {reason}')
                self._publish_state(reason=f'kept functions not loaded into {SLAVE}: {reason}')

        reason = self.set_slave_parameters(values, done)
        if reason:
            self._push_pending = True   # tried again by the watchdog


def _monitoring_anchors(kept: KeptFunctions | None) -> dict | None:
    """Return Tm at the learning's anchor accelerations, when the kept functions know them."""
    if kept is None or not kept.learned.monitoring_times_s:
        return None
    # The settings kept beside the functions name the anchors (a_min, a_1, a_2, a_max).
    names = ('a_min_m_s2', 'a_1_m_s2', 'a_2_m_s2', 'a_max_m_s2')
    accelerations = [kept.settings.get(n) for n in names]
    if any(not isinstance(a, (int, float)) for a in accelerations) or \
            len(accelerations) != len(kept.learned.monitoring_times_s):
        return None
    return {'accelerations_m_s2': [float(a) for a in accelerations],
            'monitoring_times_s': [float(t) for t in kept.learned.monitoring_times_s]}
