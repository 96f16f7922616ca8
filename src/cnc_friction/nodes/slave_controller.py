"""
The slave controller node: the slave computer's servo loop (core ``ServoController``).

One ServoController lives as long as the node, as the core runner's ``ServoLoop`` keeps one
across motions. A program on ``~/joint_trajectory`` is checked by the core (``validation``:
points, stroke and limits, the start point once the start sample is there); then every
feedback sample on ``joint_states`` is one ``ServoController.step``, its currents go out on
``current_command`` with the sample's stamp, the record streams in blocks on
``~/servo_samples`` and ``~/reversals`` (record_stream.py), the motion's state is latched on
``~/motion_state`` (slave_status.py); the last block always goes out before the final state.
Faults (core ``safety``) end the motion with the core's controlled stop, ABORTED with the
fault's reason; silent feedback and the buttons ``~/emergency_stop`` and ``~/reset_fault``
are the held part of slave_faults.py. Parameters: slave_params.py; changes take effect
with the next program.
"""
from __future__ import annotations

import time

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from . import LOCK_STEP_QOS, PROGRAM_QOS, run_node, SLAVE
from .params.ros_params import NodeParameters, pulse_functions_from_values
from .params.slave_params import declare_slave_parameters, motion_limits, new_servo, SERVO_GROUPS
from .protocol import cdr, programs
from .protocol.diagnostics import DIAGNOSTICS_PERIOD_S
from .protocol.messages import ABORTED, SUCCEEDED
from .protocol.record_stream import RecordSender
from .slave.slave_faults import SlaveFaults
from .slave.slave_status import MotionStatus, SlaveReport
from ..core.safety import STALE_FEEDBACK
from ..core.validation import validate_program

CONNECTION_CHECK_PERIOD_S = 0.1


class SlaveController(Node):
    def __init__(self, **kwargs):
        super().__init__(SLAVE, **kwargs)
        p = NodeParameters(self)
        declare_slave_parameters(p)
        p.add_listener(self._on_parameters)
        p.start()
        self.params = p
        self._functions = pulse_functions_from_values(lambda n: p[n])
        self._ts = p['controller'].sample_period_s
        self.servo = new_servo(p, self._functions)
        self._rebuild_servo = False

        self._sample = None            # (stamp ns, feedback) of the newest sample
        self._last_answered_ns = -1
        self._last_command = (0.0, 0.0)
        self._running = False
        self._waiting_start = False
        self._program = None
        self._program_reset = False
        self._start_ns = 0
        self._counter = 0
        self._started_at = None
        self.faults = SlaveFaults(
            self._ts, p, servo=lambda: self.servo, phase=self._phase,
            stamp=lambda: self._sample[0] if self._sample is not None else None,
            abort=lambda reason: self._finish(ABORTED, reason),
            cut_current=lambda: self._send_command(self._sample[0], 0.0, 0.0),
            end_motion=lambda: self._end_of_program(), publish_state=lambda: self._publish_state(),
            after_reset=self._after_fault_reset)

        # Lock step publishes and takes serialized messages (cdr.command_cdr, ...):
        # message objects cost more than the servo step.
        self._pub_cmd = self.create_publisher(JointState, 'current_command', LOCK_STEP_QOS)
        self._record = RecordSender(self)
        self.create_subscription(JointState, 'joint_states', self._on_feedback, LOCK_STEP_QOS,
                                 raw=True)
        # Serialized too: a program of 10^4 points takes ~10x longer as a message object.
        self._sub_program = self.create_subscription(JointTrajectory, '~/joint_trajectory',
                                                     self._on_trajectory, PROGRAM_QOS, raw=True)
        self.create_service(Trigger, '~/emergency_stop', self.faults.on_emergency_stop)
        self.create_service(Trigger, '~/reset_fault', self.faults.on_reset_fault)
        self.status = MotionStatus(self, self._report, self._count_connections)
        self._publish_state = self.status.publish
        self.create_timer(CONNECTION_CHECK_PERIOD_S, self._on_connection_check)
        self._lock_step = p['clock_mode'] == 'lock_step'
        if not self._lock_step:
            self.create_timer(self._ts, self.faults.on_staleness_check)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self.status.publish_diagnostics)
        self._publish_state()

    # -- state -----------------------------------------------------------------------------------
    @property
    def running(self) -> bool:
        return self._running

    def _phase(self) -> str:
        return 'idle' if not self._running else 'waiting' if self._waiting_start else 'stepping'

    def _report(self) -> SlaveReport:
        return SlaveReport(self.servo, self._running, self.params['compensation'].mode,
                           self._functions, self._ts, self._sample[0] if self._sample else None,
                           self.params['clock_mode'])

    def _count_connections(self) -> dict:
        return dict(self._record.reader_counts(),
                    program_writers=self._sub_program.get_publisher_count())

    def _on_connection_check(self) -> None:
        if self._lock_step:
            self.faults.on_lock_step_check(CONNECTION_CHECK_PERIOD_S)
        if self.running:
            # Progress even without samples (waiting for the start, a silent plant).
            self.status.publish_progress(self.servo.k if not self._waiting_start else 0,
                                         self._record.reversal_count)
        if self.status.connections_changed() and not self.running:
            self._publish_state()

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
        self.servo = new_servo(self.params, self._functions)
        self._rebuild_servo = False

    def _after_fault_reset(self) -> None:
        if self._rebuild_servo:
            self._replace_servo()
        if not self.running:
            self._publish_state()

    # -- programs ------------------------------------------------------------------------------
    def _on_trajectory(self, data: bytes) -> None:
        try:
            msg = cdr.read_trajectory_cdr(data)
        except ValueError as exc:
            self.get_logger().warn(f'ignored a program: {exc}', throttle_duration_sec=5.0)
            return
        info = programs.read_program_info(msg)
        self._counter += 1
        if info.get('motion_id') and str(info['motion_id']) == self.status.motion['motion_id']:
            # A host's repeat of a program we have (it did not see our state yet).
            self._publish_state()
            return
        motion_id = str(info.get('motion_id') or f'{self.get_name()}-{self._counter}')
        if not msg.point_count and self.running:
            # The joint_trajectory_controller convention: an empty trajectory stops.
            self._finish(ABORTED, 'canceled by an empty trajectory')
            return
        fault, program, reason = self.servo.fault, None, None
        if self.running:
            reason = f"motion {self.status.motion['motion_id']} is running"
        elif fault is not None:
            reason = f'fault latched ({fault.code}: {fault.reason}); call ~/reset_fault'
        else:
            try:
                program, info = programs.trajectory_to_program(msg, self._ts)
            except ValueError as exc:
                reason = str(exc)
            else:
                reason = '; '.join(validate_program(program, motion_limits(self.params),
                                                    sample_period_s=self._ts)) or None
        if reason is not None:
            self.status.refuse(motion_id, info, reason)
            return
        self._running = True
        self._program = program
        # The host put the machine at rest at the program's start: the controller starts
        # afresh too (core ServoLoop.run with reset_plant).
        self._program_reset = bool(info.get('reset', False))
        self._record.start()
        self._start_ns = msg.stamp_ns
        self._waiting_start = True
        self.faults.watch.program_arrived(time.monotonic())
        self.status.start(motion_id, program, info, self.params['compensation'].mode,
                          self._start_ns)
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
        reasons = validate_program(self._program, motion_limits(self.params),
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
        self.status.motion['start_stamp_ns'] = stamp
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
        self.faults.watch.sample_arrived(time.monotonic())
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
            self._record.send_reversals(servo, k, self.status.motion['motion_id'])
        if servo.k - self._record.rows_sent >= self.params['block_size']:
            self._flush()
        if servo.finished:
            self._end_of_program()
        else:
            self.status.publish_progress(servo.k, self._record.reversal_count)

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
                                  self.status.motion['motion_id'])

    def _finish(self, state: str, reason: str) -> None:
        """Every block out first, then the final state: a host waiting for it has it all."""
        self._flush()
        self.status.finish(state, reason, self.servo.k if not self._waiting_start else 0,
                           self._record.reversal_count, self._started_at)
        self._started_at = None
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
