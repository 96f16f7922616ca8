"""
The learned functions a host node keeps (a part the learning supervisor holds).

Which file, loading it (a refused file is reported, never used), pushing it to the slave,
and handing it to a client over ``~/get_functions``.
"""
from __future__ import annotations

from collections.abc import Callable
import os

from .. import SLAVE
from ..params.ros_params import mode_value, pulse_function_values
from ...core.learning import channel_key
from ...core.learning.trials import learned_pulse_functions
from ...core.persistence import dumps_kept, KeptFunctions, load_learned, PersistenceError
from ...core.record import AXES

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
    """
    ``functions_file`` and the functions in use (``kept``) of the node.

    Takes the node (namespace, logging), its parameters, its state, its service clients and
    two questions it cannot answer itself: ``can_push()`` (nothing else is using the slave
    now) and ``learning_id()`` (the learning running, or None: it will write the file).
    """

    def __init__(self, node, params, state, calls, can_push: Callable[[], bool],
                 learning_id: Callable[[], str | None]):
        self._node = node
        self._params = params
        self._state = state
        self._calls = calls
        self._can_push = can_push
        self._learning_id = learning_id
        self._kept: KeptFunctions | None = None
        self._push_pending = False

    @property
    def kept(self) -> KeptFunctions | None:
        """Return the functions in use, or None."""
        return self._kept

    def path(self, file_param: str | None = None, mode: str | None = None) -> str:
        path = self._params['functions_file'] if file_param is None else file_param
        mode = self._params['learning.mode'] if mode is None else mode
        if path:
            return os.path.abspath(os.path.expanduser(path))
        return default_functions_file(self._node.get_namespace(), mode)

    def check_file(self, proposed) -> str | None:
        """Refuse a functions_file that exists but cannot be used (a parameter check)."""
        new_file, new_mode = proposed.value('functions_file'), proposed.value('learning.mode')
        if new_file == self._params['functions_file'] and \
                new_mode == self._params['learning.mode']:
            return None
        learning = self._learning_id()
        if learning is not None:
            return (f'learning {learning} is running; change functions_file and '
                    'learning.mode after it')
        if new_file == self._params['functions_file']:
            return None   # a mode change reads the mode's own file; a bad one is reported
        try:
            self.read(self.path(new_file, new_mode), new_mode)
        except FileNotFoundError:
            return None   # the next learning writes it
        except Exception as exc:   # PersistenceError, or a file the core did not foresee
            return f'functions_file refused, the functions in use stay: {exc}'
        return None

    # -- kept functions ------------------------------------------------------------------------
    @staticmethod
    def read(path: str, mode: str) -> KeptFunctions:
        kept = load_learned(path, AXES)
        if kept.mode != mode:
            raise PersistenceError(f'{path}: learned for mode {kept.mode!r}, learning.mode '
                                   f'is {mode!r}')
        return kept

    def load(self, startup: bool) -> None:
        """
        Load functions_file.

        A good file gives the functions in use (pushed to the slave); a bad one is refused with
        the reason and left where it is.
        """
        path = self.path()
        refused = ''
        kept = None
        try:
            kept = self.read(path, self._params['learning.mode'])
        except FileNotFoundError:
            pass
        except Exception as exc:   # PersistenceError, or a file the core did not foresee
            refused = str(exc) if isinstance(exc, PersistenceError) else \
                f'{path}: unusable ({exc!r})'
            self._node.get_logger().error(f'learned functions refused, none in use: {refused}')
        self._kept = kept
        self._push_pending = kept is not None
        fields = self._fields(path)
        fields['functions_refused'] = refused
        if refused and startup:
            fields['reason'] = f'functions file refused: {refused}'
        if kept is not None:
            self._node.get_logger().info(f'learned functions in use: {path} (learned '
                                         f'{kept.learned_at}, {kept.learned.trial_count} '
                                         'trials)')
        if not startup:
            self._state.publish(**fields)
            self.maybe_push()
        else:
            self._state.update(**fields)

    def adopt(self, kept: KeptFunctions, path: str) -> None:
        """Use ``kept``, just saved to ``path`` by a learning (a refused file is gone)."""
        self._kept = kept
        self._state.publish(functions_refused='', **self._fields(path))

    def _fields(self, path: str) -> dict:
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

    @staticmethod
    def values(kept: KeptFunctions, enable: bool) -> dict:
        """Return the slave parameters that put ``kept`` in (with its mode when ``enable``)."""
        values = pulse_function_values(learned_pulse_functions(kept.learned, kept.mode))
        # The pulse shape the functions were learned with.
        values['compensation.rise_time_s'] = float(kept.learned.rise_time_s)
        if enable:
            values.update(mode_value(kept.mode))
        return values

    def maybe_push(self) -> None:
        """
        Send kept functions to the slave once it is up.

        Compensation stays as it is unless learning.enable_on_start.
        """
        if not (self._push_pending and self._kept is not None and self._can_push()
                and self._calls.ready('slave_atomic')):
            return
        self._push_pending = False
        values = self.values(self._kept, self._params['learning.enable_on_start'])
        log = self._node.get_logger()

        def done(ok: bool, reason: str) -> None:
            if ok:
                log.info(f'kept functions loaded into {SLAVE}')
            else:
                log.error(f'kept functions not loaded into {SLAVE}: {reason}')
                self._state.publish(reason=f'kept functions not loaded into {SLAVE}: {reason}')

        reason = self._calls.set_slave_parameters(values, done)
        if reason:
            self._push_pending = True   # tried again by the watchdog

    def enable(self) -> str | None:
        """
        Push the functions in use, their rise time and mode to the slave (~/enable_compensation).

        None when sent, else the reason not. The caller checks that the slave is free.
        """
        kept = self._kept
        if kept is None:
            refused = self._state['functions_refused']
            return ('no learned functions in use' + (f' ({refused})' if refused else '')
                    + '; learn them first')
        log = self._node.get_logger()

        def done(ok: bool, why: str) -> None:
            if not ok:
                log.error(f'{SLAVE} refused the learned functions: {why}')
                self._state.publish(reason=f'{SLAVE} refused the learned functions: {why}')

        reason = self._calls.set_slave_parameters(self.values(kept, True), done)
        if reason is None:
            self._push_pending = False
        return reason

    def on_get_functions(self, request, response):
        """
        ~/get_functions: the functions in use, as the text of their file (core persistence).

        A Trigger answering with the file's JSON, as performance_monitor/get_indicators does,
        rather than a parameter: the functions are a result, not a setting, and a reader on
        another computer cannot open our files. Checksummed, so the reader checks what it got
        as a file is checked.
        """
        try:
            kept = self._kept
            response.success = kept is not None
            if kept is None:
                refused = self._state['functions_refused']
                response.message = ('no learned functions in use'
                                    + (f' ({refused})' if refused else ''))
            else:
                response.message = dumps_kept(kept)
        except Exception as exc:   # never raise from a service callback
            response.success = False
            response.message = f'internal error: {exc}'
        return response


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
