"""
The slave controller node: the slave computer's servo loop (core ``ServoController``).

One ServoController lives as long as the node, as the core runner's ``ServoLoop`` keeps one
across motions (integrators and reversal detectors carry over unless the host says it put
the machine at rest). A program arrives on ``~/joint_trajectory`` and is checked by the core
(``validation.validate_points``, then ``validate_program`` against the nominal stroke and
the motion limits, and the start point once the start sample is there). Then every
feedback sample on ``joint_states`` is one ``ServoController.step``; its currents go out on
``current_command`` with the sample's stamp. The record streams to the host in blocks on
``~/servo_samples``, each reversal on ``~/reversals``, and the motion's state is latched on
``~/motion_state``; the last block always goes out before the final state.

Faults (core ``safety``: following error, current saturation, non-finite or - in real time -
stale feedback, emergency stop) end the motion with the core's controlled stop; the motion
then ends ABORTED with the fault's reason. ``~/emergency_stop`` and ``~/reset_fault``
(Trigger) are the operator's buttons (stale feedback and the buttons: slave_faults.py).

The parameters are declared in slave_params.py; changes take effect with the next program.
"""
from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from . import cdr, messages, programs
from . import DIAGNOSTICS_QOS, LATCHED_QOS, LOCK_STEP_QOS, PROGRAM_QOS, run_node, SLAVE
from .diagnostics import diagnostic_array, DIAGNOSTICS_PERIOD_S, servo_status, status_label
from .messages import ABORTED, EXECUTING, IDLE, SUCCEEDED
from .record_stream import RecordSender
from .ros_params import NodeParameters, pulse_channel_names, pulse_functions_from_values
from .slave_faults import SlaveFaults
from .slave_params import declare_slave_parameters, motion_limits, new_servo, SERVO_GROUPS
from ..core.safety import STALE_FEEDBACK
from ..core.servo import ServoController
from ..core.validation import MotionLimits, validate_program

PROGRESS_PERIOD_S = 0.5   # wall time between progress updates of the motion state
CONNECTION_CHECK_PERIOD_S = 0.1


class SlaveController(SlaveFaults, Node):
    def __init__(self, **kwargs):
        super().__init__(SLAVE, **kwargs)
        p = NodeParameters(self)
        declare_slave_parameters(p)
        p.add_listener(self._on_parameters)
        p.start()
        self.params = p
        self._functions = pulse_functions_from_values(lambda n: p[n])
        self._ts = p['controller'].sample_period_s
        self.servo = self._new_servo()
        self._rebuild_servo = False

        self._sample = None            # (stamp ns, feedback) of the newest sample
        self._sample_wall = 0.0        # when it arrived (wall time)
        self._program_wall = 0.0       # when the running program arrived
        self._last_answered_ns = -1
        self._last_command = (0.0, 0.0)
        self._running = False
        self._waiting_start = False
        self._program = None
        self._program_reset = False
        self._start_ns = 0
        self._counter = 0
        self._last_state_pub = 0.0
        self._started_at = None
        self._motion = {'state': IDLE, 'motion_id': '', 'program': '', 'samples_done': 0,
                        'samples_total': 0, 'reversals': 0, 'reason': ''}

        # Lock step publishes and takes serialized messages (cdr.command_cdr, ...):
        # message objects cost more than the servo step.
        self._pub_cmd = self.create_publisher(JointState, 'current_command', LOCK_STEP_QOS)
        self._record = RecordSender(self)
        self._pub_state = self.create_publisher(String, '~/motion_state', LATCHED_QOS)
        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        self._diag_name = status_label(self.get_namespace()) + ': servo'
        self._diag_fault = None
        self.create_subscription(JointState, 'joint_states', self._on_feedback, LOCK_STEP_QOS,
                                 raw=True)
        # Serialized too: a program of 10^4 points takes ~10x longer as a message object.
        self._sub_program = self.create_subscription(JointTrajectory, '~/joint_trajectory',
                                                     self._on_trajectory, PROGRAM_QOS, raw=True)
        self.create_service(Trigger, '~/emergency_stop', self._on_emergency_stop)
        self.create_service(Trigger, '~/reset_fault', self._on_reset_fault)
        self._connections = self._count_connections()
        # Discovery is not symmetric in time: a host that sees us may not be seen yet. The
        # state reports what this side sees, so a host can wait until the slave hears it.
        self.create_timer(CONNECTION_CHECK_PERIOD_S, self._on_connection_check)
        self._checked_stamp = -1       # the staleness check: the newest stamp it saw,
        self._unchanged_checks = 0     # and at how many checks in a row since
        self._silence_key = None       # lock step: the silence the checks count (its start),
        self._silent_checks = 0        # how many checks of ours it has lasted,
        self._silence_checked_at = 0.0  # and when the last counted one ran
        self._lock_step = p['clock_mode'] == 'lock_step'
        if not self._lock_step:
            self.create_timer(self._ts, self._on_staleness_check)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics)
        self._publish_state()

    # -- the servo -------------------------------------------------------------------------------
    def _new_servo(self) -> ServoController:
        return new_servo(self.params, self._functions)

    def _limits(self) -> MotionLimits:
        return motion_limits(self.params)

    # -- state -----------------------------------------------------------------------------------
    @property
    def running(self) -> bool:
        return self._running

    def _count_connections(self) -> dict:
        return dict(self._record.reader_counts(),
                    program_writers=self._sub_program.get_publisher_count())

    def _on_connection_check(self) -> None:
        if (self._lock_step and self.running and self._sample is not None
                and self.servo.amplifiers_enabled):
            self._on_lock_step_silence_check(CONNECTION_CHECK_PERIOD_S)
        if self.running and time.monotonic() - self._last_state_pub >= PROGRESS_PERIOD_S:
            # Progress even without samples (waiting for the start, a silent plant): a host
            # takes silence for a slave that is gone.
            self._motion['samples_done'] = self.servo.k if not self._waiting_start else 0
            self._motion['reversals'] = self._record.reversal_count
            self._publish_state()
        counts = self._count_connections()
        if counts != self._connections:
            self._connections = counts
            if not self.running:
                self._publish_state()

    def _state_fields(self) -> dict:
        fault = self.servo.fault
        return {  # The motion the servo executes now, whatever motion this state is about (a
                # refusal's state names the refused one): the plant's reset interlock.
                'executing_motion_id': self._motion['motion_id'] if self._running else '',
                'compensation_mode': self.params['compensation'].mode,
                'pulse_channels': pulse_channel_names(self._functions),
                'sample_period_s': self._ts,
                'stamp_ns': self._sample[0] if self._sample else None,
                'fault': None if fault is None else {'code': fault.code, 'reason': fault.reason,
                                                     'sample_index': fault.sample_index,
                                                     'axis': fault.axis},
                'connections': dict(self._connections)}

    def _publish_state(self, state: dict | None = None) -> None:
        msg = dict(state if state is not None else self._motion)
        msg.update(self._state_fields())
        self._pub_state.publish(messages.json_message(msg))
        self._last_state_pub = time.monotonic()
        if self.servo.fault != self._diag_fault:
            self._publish_diagnostics()   # a fault latched or reset: at once, not next second

    def _publish_diagnostics(self) -> None:
        """Publish the servo's health on /diagnostics: ERROR while a fault is latched."""
        self._diag_fault = self.servo.fault
        status = servo_status(self._diag_name, self.get_fully_qualified_name(), self.servo,
                              self._motion, self.running, self.params['compensation'].mode,
                              self.params['clock_mode'], self._ts)
        self._pub_diag.publish(diagnostic_array([status], self.get_clock().now().to_msg()))

    def _on_parameters(self, changed: set) -> None:
        if any(n.startswith('pulse.') for n in changed):
            self._functions = pulse_functions_from_values(lambda n: self.params[n])
        if any(n.startswith(SERVO_GROUPS) for n in changed):
            self._rebuild_servo = True
            if not self.running:
                self._replace_servo()
        if not self.running:
            self._publish_state()   # the host sees the new mode and pulse channels

    def _replace_servo(self) -> None:
        if self.servo.fault is not None:
            return   # a latched fault stays until ~/reset_fault; rebuilt after that
        self.servo = self._new_servo()
        self._rebuild_servo = False

    # -- programs ------------------------------------------------------------------------------
    def _refuse(self, motion_id: str, info: dict, reason: str) -> None:
        self.get_logger().warn(f"program {info.get('name')!r} refused: {reason}")
        self._publish_state({'state': ABORTED, 'motion_id': motion_id,
                             'program': info.get('name', ''), 'program_info': info,
                             'samples_done': 0, 'samples_total': 0, 'reversals': 0,
                             'reason': reason})

    def _on_trajectory(self, data: bytes) -> None:
        try:
            msg = cdr.read_trajectory_cdr(data)
        except ValueError as exc:
            self.get_logger().warn(f'ignored a program: {exc}', throttle_duration_sec=5.0)
            return
        info = programs.read_program_info(msg)
        self._counter += 1
        if info.get('motion_id') and str(info['motion_id']) == self._motion['motion_id']:
            # A host's repeat of a program we have (it did not see our state yet).
            self._publish_state()
            return
        motion_id = str(info.get('motion_id') or f'{self.get_name()}-{self._counter}')
        if not msg.point_count and self.running:
            # The joint_trajectory_controller convention: an empty trajectory stops.
            self._finish(ABORTED, 'canceled by an empty trajectory')
            return
        if self.running:
            self._refuse(motion_id, info, f"motion {self._motion['motion_id']} is running")
            return
        if self.servo.fault is not None:
            self._refuse(motion_id, info, f'fault latched ({self.servo.fault.code}: '
                                          f'{self.servo.fault.reason}); call ~/reset_fault')
            return
        try:
            program, info = programs.trajectory_to_program(msg, self._ts)
        except ValueError as exc:
            self._refuse(motion_id, info, str(exc))
            return
        reasons = validate_program(program, self._limits(), sample_period_s=self._ts)
        if reasons:
            self._refuse(motion_id, info, '; '.join(reasons))
            return
        self._running = True
        self._program = program
        # The host put the machine at rest at the program's start: the controller starts
        # afresh too (core ServoLoop.run with reset_plant).
        self._program_reset = bool(info.get('reset', False))
        self._record.start()
        self._start_ns = msg.stamp_ns
        self._waiting_start = True
        self._program_wall = time.monotonic()
        self._motion = {'state': EXECUTING, 'motion_id': motion_id, 'program': program.name,
                        'program_info': info, 'motion_mode': self.params['compensation'].mode,
                        'start_stamp_ns': self._start_ns, 'samples_done': 0,
                        'samples_total': len(program), 'reversals': 0, 'reason': ''}
        self._publish_state()
        self._try_start()

    def _try_start(self) -> None:
        """Start at the requested sample (header.stamp), or at the next unanswered one."""
        if self._sample is None:
            return
        stamp, fb = self._sample
        if self._start_ns == 0:
            if stamp == self._last_answered_ns:
                return   # answered already: wait for the sample it produced
        elif stamp < self._start_ns:
            return
        elif stamp > self._start_ns:
            self._finish(ABORTED, f'the start sample (stamp {self._start_ns} ns) has passed; '
                                  f'the machine is at stamp {stamp} ns')
            return
        reasons = validate_program(self._program, self._limits(),
                                   start_position_m=(fb[0], fb[2]), sample_period_s=self._ts)
        if reasons:
            self._finish(ABORTED, '; '.join(reasons))
            return
        if self._rebuild_servo:
            self._replace_servo()
        try:
            self.servo.configure(self.params['compensation'], self._functions)
            self.servo.load(self._program, reset=self._program_reset)
        except ValueError as exc:
            self._finish(ABORTED, str(exc))
            return
        self._waiting_start = False
        self._motion['start_stamp_ns'] = stamp
        self._started_at = time.monotonic()
        self._step(stamp, fb)

    # -- the servo loop ------------------------------------------------------------------------
    def _on_feedback(self, data: bytes) -> None:
        try:
            stamp, fb = cdr.read_feedback_cdr(data)
        except ValueError as exc:
            self.get_logger().warn(f'ignored feedback: {exc}', throttle_duration_sec=5.0)
            return
        last = self._sample
        if last is not None and stamp <= last[0]:
            if stamp == self._last_answered_ns and self.running and not self._waiting_start:
                # The plant repeated a sample (heartbeat): the command may have been lost.
                self._pub_cmd.publish(cdr.command_cdr(stamp, *self._last_command))
                return
            if stamp == last[0] or self.running:
                return
            # Time went backwards while idle: the plant was restarted.
            self._last_answered_ns = -1
        self._sample = (stamp, fb)
        self._sample_wall = time.monotonic()
        if not self.running:
            fault = self.servo.fault
            if fault is not None and fault.code == STALE_FEEDBACK:
                self.servo.report_stale_feedback(0)   # fresh again: the fault may be reset
            if last is None or stamp < last[0]:
                # The first sample from a plant (stamp_ns no longer None): a host can wait
                # until the slave hears the plant, not only until it sees both.
                self._publish_state()
            return
        if self._waiting_start:
            self._try_start()
        else:
            self._step(stamp, fb)

    def _step(self, stamp: int, fb) -> None:
        servo = self.servo
        k = servo.k
        ix, iy = servo.step(fb[0], fb[1], fb[2], fb[3])
        self._send_command(stamp, ix, iy)
        if servo.k > k:   # a logged sample (the servo logs nothing once the power is off)
            self._record.send_reversals(servo, k, self._motion['motion_id'])
        if servo.k - self._record.rows_sent >= self.params['block_size']:
            self._flush()
        if servo.finished:
            self._end_of_program()
        elif time.monotonic() - self._last_state_pub >= PROGRESS_PERIOD_S:
            self._motion['samples_done'] = servo.k
            self._motion['reversals'] = self._record.reversal_count
            self._publish_state()

    def _send_command(self, stamp: int, ix: float, iy: float) -> None:
        self._pub_cmd.publish(cdr.command_cdr(stamp, ix, iy))
        self._last_answered_ns = stamp
        self._last_command = (ix, iy)

    def _end_of_program(self) -> None:
        servo = self.servo
        if servo.aborted:
            fault = servo.fault
            self._finish(ABORTED, f'fault {fault.code}: {fault.reason}' if fault is not None
                         else 'aborted by the safety layer')
        else:
            self._finish(SUCCEEDED, '')

    def _flush(self) -> None:
        stop = self.servo.k if not self._waiting_start else 0
        self._record.send_samples(self.servo, stop, self.params['block_size'],
                                  self._motion['motion_id'])

    def _finish(self, state: str, reason: str) -> None:
        """Every block out first, then the final state: a host waiting for it has it all."""
        self._flush()
        done = self.servo.k if not self._waiting_start else 0
        self._motion.update(state=state, reason=reason, samples_done=done,
                            reversals=self._record.reversal_count)
        if done and self._started_at is not None:
            # Wall time of the servo loop: the lock-step rate a benchmark reports.
            elapsed = time.monotonic() - self._started_at
            self._motion.update(elapsed_s=elapsed, samples_per_s=done / elapsed)
        self._started_at = None
        if reason:
            self.get_logger().warn(f"motion {self._motion['motion_id']} {state}: {reason}")
        self._running = False
        self._program = None
        self._waiting_start = False
        if self._rebuild_servo:
            self._replace_servo()
        self._publish_state()


def main(args=None):
    run_node(SlaveController, args)


if __name__ == '__main__':
    main()
