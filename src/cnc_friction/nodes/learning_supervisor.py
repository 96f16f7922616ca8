"""
The learning supervisor node: the host computer's side of the open CNC (Figure 6).

* ``~/run_test`` runs the motion of the ``test.*`` parameters; ``~/evaluate`` runs it too
  and compares J with J_r (the flowchart's first box: is learning necessary?);
  ``~/set_compensation`` pushes ``set_compensation.mode`` to the slave's ``compensation.mode``.
* ``~/start_learning`` runs pulse characteristic parameter learning (core ``Learner``, ask /
  tell) through the graph: per trial the trial's pulse functions go to the slave's
  ``pulse.*`` parameters, the trial motion to the slave, and the record streamed back is
  evaluated by the core (``evaluate_trial``) and told to the learner. At the end the
  functions are saved (core ``persistence``), pushed to the slave and compensation is
  enabled. ``~/cancel_learning`` stops after the current trial; ``~/enable_compensation``
  pushes the learned functions and switches the learning mode on.
* Kept functions: ``functions_file`` is loaded at start; a told trial is appended to a
  checkpoint beside it, so an interrupted learning resumes where it was.
* Online monitoring (online_monitoring.py): each reversal's indicators from the performance
  monitor go into the core ``OnlineMonitor`` (per axis and reversal direction, J > J_r beside
  a degradation against what the learned functions reached) while compensation is on; with
  ``learning.auto_relearn`` relearning starts by itself when it says learning is necessary.

Progress and outcome: the latched ``~/state`` (JSON) and a ``/diagnostics`` entry. Service
callbacks return at once and never raise: every call to another node is asynchronous and
continues in a done-callback (this rclpy cannot run ``async def`` service callbacks).
The node holds no learning logic of its own: the core decides every trial. Its parameters
are declared in supervisor_params.py.
"""
from __future__ import annotations

import time
import uuid

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically
from rclpy.node import Node
from std_msgs.msg import String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from . import (DIAGNOSTICS_QOS, LATCHED_QOS, LATCHED_READER_QOS, MONITOR, PLANT, PROGRAM_QOS,
               run_node, SLAVE, STREAM_QOS, SUPERVISOR)
from . import messages
from .diagnostics import diagnostic_array, DIAGNOSTICS_PERIOD_S, learning_status, status_label
# experiments/ imports default_functions_file and learning_parameter_values from here.
from .kept_functions import default_functions_file, KeptFunctionsFile  # noqa: F401
from .learning_run import _Learning, learning_parameter_values, LearningRuns  # noqa: F401
from .messages import EXECUTING, IDLE, SUCCEEDED
from .motion_runner import MotionRun, MotionRunner, summary
from .online_monitoring import OnlineMonitoring
from .record_stream import RecordStream
from .ros_params import MODE_PARAMETER, mode_value, NodeParameters
from .service_calls import ServiceCalls, ServiceClients
from .supervisor_params import (declare_supervisor_parameters, MONITORING_PREFIX,
                                SET_COMPENSATION_MODE, test_motion_program)
from ..core import modes
from ..core.learning import OnlineMonitor
from ..core.learning.monitor import learning_necessary
from ..core.persistence import KeptFunctions
from ..core.record import AXES
from ..core.strict_json import finite_or_none

WATCHDOG_PERIOD_S = 0.25


class LearningSupervisor(OnlineMonitoring, LearningRuns, MotionRunner, KeptFunctionsFile,
                         ServiceClients, Node):
    def __init__(self, **kwargs):
        self._destroyed = False
        self._learning = None
        super().__init__(SUPERVISOR, **kwargs)
        p = NodeParameters(self)
        declare_supervisor_parameters(p)
        self.params = p
        self.extend_parameters(p)
        p.start()
        # Checked on changes only: a bad file at start-up is reported, not fatal.
        p.add_check(self._check_functions_file)
        p.add_listener(self._on_parameters)

        self._run: MotionRun | None = None
        self._calls = ServiceCalls()
        self._learning: _Learning | None = None
        self._task: str | None = None
        self._counter = 0
        self._learnings = 0
        self._session = uuid.uuid4().hex[:6]
        self._slave_state: dict | None = None
        self._motion_modes: dict[str, str] = {}     # motion id -> the slave's mode for it
        # Motion ids of learning trials, oldest first (a dict keeps the order of insertion).
        self._learning_motions: dict[str, None] = {}
        self._kept: KeptFunctions | None = None
        self._push_pending = False
        self._auto_pending: str | None = None
        self._monitors: OnlineMonitor | None = None
        self._label = status_label(self.get_namespace())
        self._state = {'state': IDLE, 'task': '', 'test': '', 'motion_id': '', 'program': '',
                       'reason': '', 'slave_seen': False, 'stage': '',
                       'learning_id': '', 'learning_kind': '', 'learning_mode': '',
                       'learner': '', 'reverse_acceleration_m_s2': None, 'trial_count': 0,
                       'expected_trials': None, 'fraction_done': None, 'best_J_um': {},
                       'machine_time_s': 0.0, 'resumed_trials': 0, 'notes': [],
                       'learning_necessary': False, 'last_J_um': dict.fromkeys(AXES),
                       'monitoring': {}, 'monitoring_reasons': [],
                       'J_r_um': p['learning'].required_J_m * 1e6,
                       'functions_file': '', 'functions_mode': None,
                       'functions_learned_at': None, 'learned': None,
                       'functions_refused': '', 'compensation_mode': None}

        self._pub_state = self.create_publisher(String, '~/state', LATCHED_QOS)
        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        self._pub_program = self.create_publisher(JointTrajectory, f'{SLAVE}/joint_trajectory',
                                                  PROGRAM_QOS)
        # Service clients by attribute: (type, service), so that one can be renewed.
        self._client_specs = {
            '_plant_reset': (Trigger, f'{PLANT}/reset'),
            '_plant_params': (SetParameters, f'{PLANT}/set_parameters'),
            '_plant_get': (GetParameters, f'{PLANT}/get_parameters'),
            '_slave_atomic': (SetParametersAtomically, f'{SLAVE}/set_parameters_atomically'),
            '_slave_get': (GetParameters, f'{SLAVE}/get_parameters'),
            '_slave_reset_fault': (Trigger, f'{SLAVE}/reset_fault')}
        for attr, (srv_type, service) in self._client_specs.items():
            setattr(self, attr, self.create_client(srv_type, service))
        live = self._live
        # The slave's states; the record of a learning trial is rebuilt from its streams.
        self._stream = RecordStream(self, self._on_slave_state, self._record_complete, live)
        self.create_subscription(String, f'{MONITOR}/indicators', live(self._on_indicators),
                                 LATCHED_READER_QOS)
        self.create_subscription(String, f'{MONITOR}/reversal_indicators',
                                 live(self._on_reversal_indicators), STREAM_QOS)
        for name, callback in (('run_test', self._on_run_test),
                               ('set_compensation', self._on_set_compensation),
                               ('evaluate', self._on_evaluate),
                               ('start_learning', self._on_start_learning),
                               ('cancel_learning', self._on_cancel_learning),
                               ('enable_compensation', self._on_enable_compensation)):
            self.create_service(Trigger, f'~/{name}', live(callback, service=True))
        self.create_timer(WATCHDOG_PERIOD_S, live(self._on_watchdog))
        self.create_timer(DIAGNOSTICS_PERIOD_S, live(self._publish_diagnostics))
        self._new_monitors()
        self._load_kept(startup=True)
        self._publish_state()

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
        if self._learning is not None:
            self._learning.checkpoint.close()   # kept on disk: a new supervisor resumes it
        return super().destroy_node()

    # -- parameters --------------------------------------------------------------------------
    def extend_parameters(self, params: NodeParameters) -> None:
        """Let extensions declare their parameters before start() (a hook)."""

    def _on_parameters(self, changed: set) -> None:
        if 'functions_file' in changed or 'learning.mode' in changed:
            self._load_kept(startup=False)
            self._reset_monitors()   # other functions: references set anew
        monitoring = any(n.startswith(MONITORING_PREFIX) for n in changed)
        if 'learning.required_J_m' in changed or monitoring:
            self._new_monitors()
        if 'learning.auto_relearn' in changed:
            self._arm_auto_relearn()
        self._publish_state(J_r_um=self.params['learning'].required_J_m * 1e6)

    # -- state -----------------------------------------------------------------------------------
    @property
    def busy(self) -> bool:
        return self._run is not None or self._learning is not None

    def _busy_reason(self) -> str | None:
        if self._learning is not None:
            return f'learning {self._learning.id} is running'
        if self._run is not None:
            return f'{self._run.label} ({self._run.motion_id}) is running'
        return None

    def _publish_state(self, **fields) -> None:
        self._state.update(fields)
        self._pub_state.publish(messages.json_message(self._state))

    def _publish_diagnostics(self) -> None:
        status = learning_status(f'{self._label}: learning', self.get_fully_qualified_name(),
                                 self._state)
        self._pub_diag.publish(diagnostic_array([status], self.get_clock().now().to_msg()))

    def _on_slave_state(self, state: dict, completed) -> None:
        first = self._slave_state is None
        self._slave_state = state
        motion_id = str(state.get('motion_id', ''))
        if state.get('motion_mode') and motion_id:
            self._motion_modes[motion_id] = state['motion_mode']
            while len(self._motion_modes) > 50:
                del self._motion_modes[next(iter(self._motion_modes))]
        if first or state.get('compensation_mode') != self._state['compensation_mode']:
            # wait_for_graph waits for slave_seen
            self._publish_state(slave_seen=True,
                                compensation_mode=state.get('compensation_mode'))
        if first:
            self._maybe_push_kept()
        run = self._run
        if run is not None and motion_id == run.motion_id:
            self._run_state(run, state)
            if completed is not None:
                self._record_complete(completed)
        elif completed is not None:
            self._record_complete(completed)
        if self._run is None and state.get('state') != EXECUTING:
            self._maybe_auto_start()

    def _on_watchdog(self) -> None:
        self._maybe_push_kept()
        self._maybe_auto_start()
        for client in self._calls.check(time.monotonic()):
            self._renew_client(client)
        self._check_run(time.monotonic())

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
        return self.start_program(program, f'{task} {program.name}', on_done, task=task)

    def _test_done(self, task: str, state: str, indicators, reason: str) -> None:
        self._publish_state(state=state, task=task, reason=reason,
                            indicators=summary(indicators) if indicators else None)

    def _on_run_test(self, request, response):
        try:
            reason = self._start_test('test', lambda s, i, r: self._test_done('test', s, i, r))
        except Exception as exc:   # never raise from a service callback
            reason = f'internal error: {exc}'
        response.success = reason is None
        response.message = (f'started {self._run.motion_id}: {self._run.program.name}'
                            if reason is None else reason)
        return response

    def _on_evaluate(self, request, response):
        try:
            reason = self._start_test('evaluate', self._evaluate_done)
        except Exception as exc:
            reason = f'internal error: {exc}'
        response.success = reason is None
        response.message = (f'started {self._run.motion_id}: {self._run.program.name}, '
                            'J compared with J_r when it is done' if reason is None else reason)
        return response

    def _evaluate_done(self, state: str, indicators, reason: str) -> None:
        """Figure 6's first box: J of the test motion against J_r."""
        if state != SUCCEEDED:
            self._test_done('evaluate', state, None, reason)
            return
        last = {a: finite_or_none(indicators.get(f'J_{a}_um')) for a in AXES}
        necessary, text = learning_necessary(last, self.params['learning'].required_J_m)
        self._publish_state(state=SUCCEEDED, task='evaluate', reason=text,
                            indicators=summary(indicators), last_J_um=last,
                            learning_necessary=necessary)
        self._publish_diagnostics()
        if necessary and self.params['learning.auto_start']:
            self._auto_pending = 'auto_start'
            self._maybe_auto_start()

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
        if reason is not None:
            pass
        elif self._slave_state is None:
            reason = f'{SLAVE} has not reported its state yet'
        elif modes.mode(mode).learned and not self._slave_state.get('pulse_channels'):
            reason = (f'{SLAVE} has no pulse functions (set its pulse.* parameters, or learn '
                      f'them) so mode {mode!r} would apply no pulse')
        if reason is None:
            # One atomic set, as every other writer of the slave's mode.
            reason = self.set_slave_parameters(
                mode_value(mode), lambda ok, why: self._after_set_compensation(mode, ok, why),
                lambda why: self.get_logger().error(f'setting {MODE_PARAMETER} failed: {why}'))
        return reason

    def _after_set_compensation(self, mode: str, successful: bool, why: str) -> None:
        if successful:
            self.get_logger().info(f'{SLAVE} {MODE_PARAMETER} = {mode!r}')
        else:
            self.get_logger().warn(f'{SLAVE} refused {MODE_PARAMETER} = {mode!r}: {why}')
            self._publish_state(reason=f'{SLAVE} refused {MODE_PARAMETER}: {why}')

    def _on_enable_compensation(self, request, response):
        try:
            kept = self._kept
            reason = self._busy_reason()
            if reason is None and kept is None:
                reason = ('no learned functions in use' + (
                    f" ({self._state['functions_refused']})"
                    if self._state['functions_refused'] else '') + '; learn them first')
            elif reason is None and self._slave_state is None:
                reason = f'{SLAVE} has not reported its state yet'
            if reason is None:
                def done(ok: bool, why: str) -> None:
                    if not ok:
                        self.get_logger().error(f'{SLAVE} refused the learned functions: {why}')
                        self._publish_state(reason=f'{SLAVE} refused the learned functions: '
                                                   f'{why}')
                reason = self.set_slave_parameters(self._function_values(kept, True), done)
                if reason is None:
                    self._push_pending = False
                    self._reset_monitors()
        except Exception as exc:
            reason = f'internal error: {exc}'
        response.success = reason is None
        response.message = (f'learned functions ({self._kept.learned_at}) and '
                            f'{MODE_PARAMETER} = {self._kept.mode!r} sent to {SLAVE}'
                            if reason is None else reason)
        return response


def main(args=None):
    run_node(LearningSupervisor, args)


if __name__ == '__main__':
    main()
