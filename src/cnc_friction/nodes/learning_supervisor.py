"""
The learning supervisor node: the host computer's side of the open CNC (Figure 6).

``~/run_test`` runs the motion of the ``test.*`` parameters; ``~/evaluate`` runs it and
compares J with J_r (is learning necessary?); ``~/set_compensation`` pushes
``set_compensation.mode`` to the slave. The node holds its parts and wires them: the motion
runner (motion_runner.py), the learning (learning_run.py: ``~/start_learning``,
``~/cancel_learning``, the core ``Learner`` trial by trial through the graph), the kept
functions (kept_functions.py: ``functions_file``, ``~/enable_compensation``,
``~/get_functions``), online monitoring and automatic (re)learning (online_monitoring.py),
the service clients (service_calls.py) and ``~/state`` with its ``/diagnostics`` entry
(supervisor_state.py). What follows a motion's or a learning's end is decided here. Service
callbacks return at once and never raise: every call to another node is asynchronous (this
rclpy cannot run ``async def`` service callbacks). No learning logic of its own: the core
decides every trial. Parameters: supervisor_params.py.
"""
from __future__ import annotations

import time
import uuid

from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically
from rclpy.node import Node
from std_msgs.msg import String
from std_srvs.srv import Trigger

from . import LATCHED_READER_QOS, MONITOR, PLANT, run_node, SLAVE, STREAM_QOS, SUPERVISOR
# experiments/ imports default_functions_file and learning_parameter_values from here.
from .host.kept_functions import default_functions_file, KeptFunctionsFile  # noqa: F401
from .host.learning_run import learning_parameter_values, LearningRuns  # noqa: F401
from .host.motion_runner import MotionRunner, summary
from .host.online_monitoring import AutomaticLearning, OnlineMonitoring
from .host.service_calls import ServiceClients
from .host.supervisor_state import SupervisorState
from .params.ros_params import MODE_PARAMETER, mode_value, NodeParameters
from .params.supervisor_params import (declare_supervisor_parameters, MONITORING_PREFIX,
                                       SET_COMPENSATION_MODE, test_motion_program)
from .protocol.diagnostics import DIAGNOSTICS_PERIOD_S
from .protocol.messages import EXECUTING, SUCCEEDED
from .protocol.record_stream import RecordStream
from ..core import modes
from ..core.learning.monitor import learning_necessary
from ..core.record import AXES
from ..core.strict_json import finite_or_none

WATCHDOG_PERIOD_S = 0.25
# The other nodes' services the supervisor calls, by the name its parts use.
SERVICES = {'plant_reset': (Trigger, f'{PLANT}/reset'),
            'plant_params': (SetParameters, f'{PLANT}/set_parameters'),
            'plant_get': (GetParameters, f'{PLANT}/get_parameters'),
            'slave_atomic': (SetParametersAtomically, f'{SLAVE}/set_parameters_atomically'),
            'slave_get': (GetParameters, f'{SLAVE}/get_parameters'),
            'slave_reset_fault': (Trigger, f'{SLAVE}/reset_fault')}


class LearningSupervisor(Node):
    def __init__(self, **kwargs):
        self._destroyed = False
        super().__init__(SUPERVISOR, **kwargs)
        p = NodeParameters(self)
        declare_supervisor_parameters(p)
        self.params = p
        self.extend_parameters(p)
        p.start()
        self._slave_state: dict | None = None
        session = uuid.uuid4().hex[:6]
        live = self._live
        self.state = SupervisorState(self, p['learning'].required_J_m)
        self.calls = ServiceClients(self, SERVICES, live, lambda: p['service_timeout_s'])
        self.runner = MotionRunner(self, self.calls, self.state, p, lambda: self._slave_state,
                                   self._after_motion, session)
        self.kept = KeptFunctionsFile(self, p, self.state, self.calls, self._slave_free,
                                      lambda: self.learning.current and self.learning.current.id)
        self.learning = LearningRuns(
            self, p, self.state, self.calls, self.runner, self.kept,
            busy_reason=self._busy_reason, slave_state=lambda: self._slave_state,
            reset_monitoring=lambda keep: self.monitoring.reset(keep_references=keep),
            on_finished=self._after_learning, session=session)
        self.monitoring = OnlineMonitoring(
            self, p, self.state,
            lambda motion_id: self.learning.current is not None
            or self.learning.is_trial(motion_id),
            lambda: self.auto.arm_relearn(self.learning.current is not None))
        self.auto = AutomaticLearning(self, p, self.state,
                                      lambda trigger: self.learning.start(trigger, warm=True),
                                      self._may_start_learning)
        # Checked on changes only: a bad file at start-up is reported, not fatal.
        p.add_check(self.kept.check_file)
        p.add_listener(self._on_parameters)

        # The slave's states; the record of a learning trial is rebuilt from its streams.
        self._stream = RecordStream(self, self._on_slave_state, self.runner.record_complete,
                                    live)
        self.create_subscription(String, f'{MONITOR}/indicators',
                                 live(self.runner.on_indicators), LATCHED_READER_QOS)
        self.create_subscription(String, f'{MONITOR}/reversal_indicators',
                                 live(self.monitoring.on_reversal_indicators), STREAM_QOS)
        for name, callback in (('run_test', self._on_run_test),
                               ('set_compensation', self._on_set_compensation),
                               ('evaluate', self._on_evaluate),
                               ('start_learning', self.learning.on_start_learning),
                               ('cancel_learning', self.learning.on_cancel_learning),
                               ('enable_compensation', self._on_enable_compensation),
                               ('get_functions', self.kept.on_get_functions)):
            self.create_service(Trigger, f'~/{name}', live(callback, service=True))
        self.create_timer(WATCHDOG_PERIOD_S, live(self._on_watchdog))
        self.create_timer(DIAGNOSTICS_PERIOD_S, live(self.state.publish_diagnostics))
        self.kept.load(startup=True)
        self.state.publish()

    # -- life ------------------------------------------------------------------------------------
    def _live(self, callback, service: bool = False):
        """
        Return the callback, or nothing once the node is destroyed.

        An executor shared with other nodes may still deliver events queued for this one (a
        restart in-process).
        """
        if service:
            return lambda request, response: (response if self._destroyed
                                              else callback(request, response))
        return lambda *args: None if self._destroyed else callback(*args)

    def destroy_node(self):
        self._destroyed = True
        self.learning.close()   # its checkpoint kept on disk: a new supervisor resumes it
        return super().destroy_node()

    def set_slave_parameters(self, values: dict, on_done=None, on_lost=None) -> str | None:
        """Set slave parameters in one atomic set (ServiceClients.set_slave_parameters)."""
        return self.calls.set_slave_parameters(values, on_done, on_lost)

    # -- parameters --------------------------------------------------------------------------
    def extend_parameters(self, params: NodeParameters) -> None:
        """Let extensions declare their parameters before start() (a hook)."""

    def _on_parameters(self, changed: set) -> None:
        if 'functions_file' in changed or 'learning.mode' in changed:
            self.kept.load(startup=False)
            self.monitoring.reset()   # other functions: references set anew
        monitoring = any(n.startswith(MONITORING_PREFIX) for n in changed)
        if 'learning.required_J_m' in changed or monitoring:
            self.monitoring.renew()
        if 'learning.auto_relearn' in changed:
            self.auto.arm_relearn(self.learning.current is not None)
        self.state.publish(J_r_um=self.params['learning'].required_J_m * 1e6)

    # -- the node's policy -----------------------------------------------------------------------
    @property
    def busy(self) -> bool:
        return self.runner.run is not None or self.learning.current is not None

    def _busy_reason(self) -> str | None:
        learning, run = self.learning.current, self.runner.run
        if learning is not None:
            return f'learning {learning.id} is running'
        if run is not None:
            return f'{run.label} ({run.motion_id}) is running'
        return None

    def _slave_free(self) -> bool:
        """Return whether the slave has reported and nothing of ours uses it (pushes may go)."""
        return self._slave_state is not None and not self.busy

    def _may_start_learning(self) -> bool:
        """Also no other host's motion runs on the slave: an automatic learning may start."""
        return self._slave_free() and self._slave_state.get('state') != EXECUTING

    def _after_motion(self) -> None:
        """No motion in flight any more: kept functions to push, a pending learning to start."""
        self.kept.maybe_push()
        self.auto.maybe_start()

    def _after_learning(self, necessary: bool) -> None:
        if necessary:
            self.auto.arm_relearn(False)

    def _on_slave_state(self, state: dict, completed) -> None:
        first = self._slave_state is None
        self._slave_state = state
        self.monitoring.note_slave_state(state)
        if first or state.get('compensation_mode') != self.state['compensation_mode']:
            # wait_for_graph waits for slave_seen
            self.state.publish(slave_seen=True, compensation_mode=state.get('compensation_mode'))
        if first:
            self.kept.maybe_push()
        self.runner.on_slave_state(state, completed)
        if self.runner.run is None and state.get('state') != EXECUTING:
            self.auto.maybe_start()

    def _on_watchdog(self) -> None:
        peers = self.calls.peers_ready()
        if peers != self.state['peers_ready']:
            # wait_for_graph waits for these too: a client seeing the plant's services is no
            # proof that this process does (discovery between two processes may lag)
            self.state.publish(peers_ready=peers)
        self.kept.maybe_push()
        self.auto.maybe_start()
        self.calls.check(time.monotonic())
        self.runner.check(time.monotonic())

    # -- test motions -----------------------------------------------------------------------------
    def test_program(self):
        """The MotionProgram the test.* parameters describe (ValueError when impossible)."""
        return test_motion_program(self.params)

    def _start_test(self, task: str, on_done=None) -> str | None:
        reason = self._busy_reason()
        if reason:
            return reason
        try:
            program = self.test_program()
        except ValueError as exc:
            return f'test motion impossible: {exc}'
        return self.runner.start(program, f'{task} {program.name}', on_done, task=task)

    def _test_service(self, task: str, on_done, response, started: str):
        try:
            reason = self._start_test(task, on_done)
        except Exception as exc:   # never raise from a service callback
            reason = f'internal error: {exc}'
        response.success = reason is None
        run = self.runner.run
        response.message = (f'started {run.motion_id}: {run.program.name}{started}'
                            if reason is None else reason)
        return response

    def _on_run_test(self, request, response):
        return self._test_service('test', lambda s, i, r: self._test_done('test', s, i, r),
                                  response, '')

    def _on_evaluate(self, request, response):
        return self._test_service('evaluate', self._evaluate_done, response,
                                  ', J compared with J_r when it is done')

    def _test_done(self, task: str, state: str, indicators, reason: str) -> None:
        self.state.publish(state=state, task=task, reason=reason,
                           indicators=summary(indicators) if indicators else None)

    def _evaluate_done(self, state: str, indicators, reason: str) -> None:
        """Figure 6's first box: J of the test motion against J_r."""
        if state != SUCCEEDED:
            self._test_done('evaluate', state, None, reason)
            return
        last = {a: finite_or_none(indicators.get(f'J_{a}_um')) for a in AXES}
        necessary, text = learning_necessary(last, self.params['learning'].required_J_m)
        self.state.publish(state=SUCCEEDED, task='evaluate', reason=text,
                           indicators=summary(indicators), last_J_um=last,
                           learning_necessary=necessary)
        self.state.publish_diagnostics()
        if necessary and self.params['learning.auto_start']:
            self.auto.arm('auto_start')

    # -- the slave's compensation ----------------------------------------------------------------
    def _on_set_compensation(self, request, response):
        try:
            reason = self._set_compensation()
        except Exception as exc:   # never raise from a service callback
            reason = f'internal error: {exc}'
        mode = self.params[SET_COMPENSATION_MODE]
        response.success = reason is None
        response.message = (f'{MODE_PARAMETER} = {mode!r} sent to {SLAVE}' if reason is None
                            else reason)
        return response

    def _set_compensation(self) -> str | None:
        mode = self.params[SET_COMPENSATION_MODE]
        reason = self._busy_reason()
        if reason is None and self._slave_state is None:
            reason = f'{SLAVE} has not reported its state yet'
        elif reason is None and modes.mode(mode).learned and \
                not self._slave_state.get('pulse_channels'):
            reason = (f'{SLAVE} has no pulse functions (set its pulse.* parameters, or learn '
                      f'them) so mode {mode!r} would apply no pulse')
        if reason is None:
            # One atomic set, as every other writer of the slave's mode.
            reason = self.calls.set_slave_parameters(
                mode_value(mode), lambda ok, why: self._after_set_compensation(mode, ok, why),
                lambda why: self.get_logger().error(f'setting {MODE_PARAMETER} failed: {why}'))
        return reason

    def _after_set_compensation(self, mode: str, successful: bool, why: str) -> None:
        if successful:
            self.get_logger().info(f'{SLAVE} {MODE_PARAMETER} = {mode!r}')
        else:
            self.get_logger().warn(f'{SLAVE} refused {MODE_PARAMETER} = {mode!r}: {why}')
            self.state.publish(reason=f'{SLAVE} refused {MODE_PARAMETER}: {why}')

    def _on_enable_compensation(self, request, response):
        try:
            reason = self._busy_reason()
            if reason is None and self.kept.kept is not None and self._slave_state is None:
                reason = f'{SLAVE} has not reported its state yet'
            if reason is None:
                reason = self.kept.enable()
                if reason is None:
                    self.monitoring.reset()
        except Exception as exc:
            reason = f'internal error: {exc}'
        kept = self.kept.kept
        response.success = reason is None
        response.message = (f'learned functions ({kept.learned_at}) and '
                            f'{MODE_PARAMETER} = {kept.mode!r} sent to {SLAVE}'
                            if reason is None else reason)
        return response


def main(args=None):
    run_node(LearningSupervisor, args)


if __name__ == '__main__':
    main()
