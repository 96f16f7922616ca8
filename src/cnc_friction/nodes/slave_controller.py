"""The slave controller node: the slave computer's servo loop (core ``ServoController``).

A program arrives on ``~/joint_trajectory``; it is checked (joint names, times, NaN, stroke,
start point), turned into a core MotionProgram and loaded into a new ServoController built
from the current parameters - as the core runner builds one per motion. Then every feedback
sample on ``joint_states`` is one ``ServoController.step``; its currents go out on
``current_command`` with the sample's stamp. The record streams to the host in blocks on
``~/servo_samples``, each reversal on ``~/reversals``, and the motion's state is latched on
``~/motion_state``; the last block always goes out before the final state.

Parameter changes take effect with the next program (a running motion keeps the controller
it started with, as the core runner does).
"""
from __future__ import annotations

import time

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from trajectory_msgs.msg import JointTrajectory

from ..core.compensation import CompensationParams
from ..core.controller import ControllerParams
from ..core.observer_tuning import observer_bandwidth_rad_s
from ..core.plant import WorktableParams
from ..core.record import AXES, AXIS_COLUMNS
from ..core.runner import MachineConfig
from ..core.servo import ServoController
from . import LATCHED_QOS, LOCK_STEP_QOS, PROGRAM_QOS, SLAVE, STREAM_QOS, run_node
from . import messages
from .messages import ABORTED, EXECUTING, IDLE, SUCCEEDED
from .ros_params import (NodeParameters, declare_pulse_parameters, pulse_channel_names,
                         pulse_functions_from_values)

PROGRESS_PERIOD_S = 0.5   # wall time between progress updates of the motion state
CONNECTION_CHECK_PERIOD_S = 0.1


def controller_parameter_name(core_name: str) -> str:
    """ControllerParams field -> ROS name: axis gains under ``gains.`` (ros2_control style)."""
    return "gains." + core_name if core_name.startswith(("x.", "y.")) else core_name


def nominal_field(core_name: str) -> bool:
    """The WorktableParams fields the slave keeps as its nominal plant model: the axes."""
    return core_name.startswith(("x.", "y."))


NOMINAL_PREFIX = "nominal."


class SlaveController(Node):
    def __init__(self, **kwargs):
        super().__init__(SLAVE, **kwargs)
        p = NodeParameters(self)
        p.add_dataclass("controller", ControllerParams(), rename=controller_parameter_name)
        p.add_dataclass("compensation", CompensationParams(), prefix="compensation.")
        # The observer tuning rule and the stroke check need the plant's nominal data; the
        # controller knows the nominal model only, fixed at start-up.
        p.add_dataclass("nominal", WorktableParams(), prefix=NOMINAL_PREFIX,
                        include=nominal_field, read_only=True, note="nominal plant model")
        p.add("block_size", 100, "servo samples per ~/servo_samples message", 1, 100000)
        p.add("start_tolerance_m", 1.0e-5, "largest distance between a program's start and "
              "the measured position (per axis, m)", 0.0, 1.0)
        declare_pulse_parameters(p)
        p.add_listener(self._on_parameters)
        p.start()
        self.params = p
        self._functions = pulse_functions_from_values(lambda n: p[n])
        self._ts = p["controller"].sample_period_s

        self._sample = None            # (stamp ns, feedback) of the newest sample
        self._last_answered_ns = -1
        self._last_command = (0.0, 0.0)
        self._servo: ServoController | None = None
        self._waiting_start = False
        self._start_ns = 0
        self._rows_sent = 0
        self._reversal_count = 0
        self._counter = 0
        self._last_state_pub = 0.0
        self._started_at = None
        self._motion = {"state": IDLE, "motion_id": "", "program": "", "samples_done": 0,
                        "samples_total": 0, "reversals": 0, "reason": ""}

        self._cmd_msg = JointState()
        self._cmd_msg.name = messages.JOINT_NAMES
        self._pub_cmd = self.create_publisher(JointState, "current_command", LOCK_STEP_QOS)
        self._pub_samples = self.create_publisher(Float64MultiArray, "~/servo_samples",
                                                  STREAM_QOS)
        self._pub_reversals = self.create_publisher(Float64MultiArray, "~/reversals",
                                                    STREAM_QOS)
        self._pub_state = self.create_publisher(String, "~/motion_state", LATCHED_QOS)
        self.create_subscription(JointState, "joint_states", self._on_feedback, LOCK_STEP_QOS)
        self._sub_program = self.create_subscription(JointTrajectory, "~/joint_trajectory",
                                                     self._on_trajectory, PROGRAM_QOS)
        self._connections = self._count_connections()
        # Discovery is not symmetric in time: a host that sees us may not be seen yet. The
        # state reports what this side sees, so a host can wait until the slave hears it.
        self.create_timer(CONNECTION_CHECK_PERIOD_S, self._on_connection_check)
        self._publish_state()

    # -- state ---------------------------------------------------------------------------------
    @property
    def running(self) -> bool:
        return self._servo is not None

    def _count_connections(self) -> dict:
        return {"servo_samples_readers": self._pub_samples.get_subscription_count(),
                "reversals_readers": self._pub_reversals.get_subscription_count(),
                "program_writers": self._sub_program.get_publisher_count()}

    def _on_connection_check(self) -> None:
        counts = self._count_connections()
        if counts != self._connections:
            self._connections = counts
            if not self.running:
                self._publish_state()

    def _state_fields(self) -> dict:
        comp = self.params["compensation"]
        return {"compensation_mode": comp.mode,
                "pulse_channels": pulse_channel_names(self._functions),
                "sample_period_s": self._ts,
                "stamp_ns": self._sample[0] if self._sample else None,
                "connections": dict(self._connections)}

    def _publish_state(self, state: dict | None = None) -> None:
        msg = dict(state if state is not None else self._motion)
        msg.update(self._state_fields())
        self._pub_state.publish(messages.json_message(msg))
        self._last_state_pub = time.monotonic()

    def _on_parameters(self, changed: set) -> None:
        if any(n.startswith("pulse.") for n in changed):
            self._functions = pulse_functions_from_values(lambda n: self.params[n])
        if not self.running:
            self._publish_state()   # the host sees the new mode and pulse channels

    # -- programs ------------------------------------------------------------------------------
    def _refuse(self, motion_id: str, info: dict, reason: str) -> None:
        self.get_logger().warn(f"program {info.get('name')!r} refused: {reason}")
        self._publish_state({"state": ABORTED, "motion_id": motion_id,
                             "program": info.get("name", ""), "program_info": info,
                             "samples_done": 0, "samples_total": 0, "reversals": 0,
                             "reason": reason})

    def _check_stroke(self, program) -> str | None:
        nominal = self.params["nominal"]
        for j, axis in enumerate(AXES):
            ap = nominal.axis(axis)
            lo, hi = float(program.position_m[:, j].min()), float(program.position_m[:, j].max())
            if lo < ap.stroke_min_m or hi > ap.stroke_max_m:
                return (f"{axis} leaves the stroke [{ap.stroke_min_m}, {ap.stroke_max_m}] m "
                        f"(program spans [{lo:.6g}, {hi:.6g}] m)")
        return None

    def _new_servo(self) -> ServoController:
        controller = self.params["controller"]
        compensation = self.params["compensation"]
        dob = (0.0, 0.0)
        if compensation.mode == "dob":
            dob = observer_bandwidth_rad_s(MachineConfig(plant=self.params["nominal"],
                                                         controller=controller))
        return ServoController(controller, compensation, self._functions, dob)

    def _on_trajectory(self, msg: JointTrajectory) -> None:
        info = messages.read_program_info(msg)
        self._counter += 1
        if info.get("motion_id") and str(info["motion_id"]) == self._motion["motion_id"]:
            # A host's repeat of a program we have (it did not see our state yet).
            self._publish_state()
            return
        motion_id = str(info.get("motion_id") or f"{self.get_name()}-{self._counter}")
        if not msg.points and self.running:
            # The joint_trajectory_controller convention: an empty trajectory stops.
            self._finish(ABORTED, "canceled by an empty trajectory")
            return
        if self.running:
            self._refuse(motion_id, info, f"motion {self._motion['motion_id']} is running")
            return
        try:
            program, info = messages.trajectory_to_program(msg, self._ts)
        except ValueError as exc:
            self._refuse(motion_id, info, str(exc))
            return
        reason = self._check_stroke(program)
        if reason:
            self._refuse(motion_id, info, reason)
            return
        try:
            servo = self._new_servo()
            servo.load(program)
        except ValueError as exc:
            self._refuse(motion_id, info, str(exc))
            return
        self._servo = servo
        self._program = program
        self._rows_sent = 0
        self._reversal_count = 0
        self._start_ns = messages.time_to_ns(msg.header.stamp)
        self._waiting_start = True
        self._motion = {"state": EXECUTING, "motion_id": motion_id, "program": program.name,
                        "program_info": info, "motion_mode": self.params["compensation"].mode,
                        "start_stamp_ns": self._start_ns, "samples_done": 0,
                        "samples_total": len(program), "reversals": 0, "reason": ""}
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
            self._finish(ABORTED, f"the start sample (stamp {self._start_ns} ns) has passed; "
                                  f"the machine is at stamp {stamp} ns")
            return
        start = self._program.position_m[0]
        tol = self.params["start_tolerance_m"]
        for j, (axis, measured) in enumerate(zip(AXES, (fb[0], fb[2]))):
            if abs(measured - start[j]) > tol:
                self._finish(ABORTED, f"the program starts at {axis} = {start[j]:.9g} m but "
                                      f"the machine is at {measured:.9g} m (tolerance {tol} m)")
                return
        self._waiting_start = False
        self._motion["start_stamp_ns"] = stamp
        self._started_at = time.monotonic()
        self._step(stamp, fb)

    # -- the servo loop ------------------------------------------------------------------------
    def _on_feedback(self, msg: JointState) -> None:
        try:
            stamp, fb = messages.read_joint_state_sample(msg)
        except ValueError as exc:
            self.get_logger().warn(f"ignored feedback: {exc}", throttle_duration_sec=5.0)
            return
        last = self._sample
        if last is not None and stamp <= last[0]:
            if stamp == self._last_answered_ns and self.running:
                # The plant repeated a sample (heartbeat): the command may have been lost.
                self._pub_cmd.publish(messages.current_command(stamp, *self._last_command,
                                                               self._cmd_msg))
                return
            if stamp == last[0] or self.running:
                return
            # Time went backwards while idle: the plant was restarted.
            self._last_answered_ns = -1
        self._sample = (stamp, fb)
        if self._servo is None:
            return
        if self._waiting_start:
            self._try_start()
        else:
            self._step(stamp, fb)

    def _step(self, stamp: int, fb) -> None:
        servo = self._servo
        k = servo.k
        ix, iy = servo.step(fb[0], fb[1], fb[2], fb[3])
        self._pub_cmd.publish(messages.current_command(stamp, ix, iy, self._cmd_msg))
        self._last_answered_ns = stamp
        self._last_command = (ix, iy)
        for i, comp in enumerate(servo.comp):
            rev = comp.last_reversal
            if rev is not None and rev[0] == k:
                # rev = (index, new direction, reverse acceleration, amplitude, duration)
                row = np.array([[k, i, rev[1], rev[2], rev[3], rev[4]]], dtype=float)
                self._pub_reversals.publish(messages.reversals_block(row))
                self._reversal_count += 1
        if servo.k - self._rows_sent >= self.params["block_size"]:
            self._flush()
        if servo.finished:
            self._finish(SUCCEEDED, "")
        elif time.monotonic() - self._last_state_pub >= PROGRESS_PERIOD_S:
            self._motion["samples_done"] = servo.k
            self._motion["reversals"] = self._reversal_count
            self._publish_state()

    def _rows(self, start: int, stop: int) -> np.ndarray:
        servo = self._servo
        out = np.empty((stop - start, len(messages.SAMPLE_COLUMNS)))
        out[:, 0] = np.arange(start, stop)
        # The servo's running log (plain lists) gives a block without rebuilding the whole
        # record; the public record() is the fallback should the log change shape.
        log = getattr(servo, "_log", None)
        j = 1
        if isinstance(log, dict):
            for a in AXES:
                for c in AXIS_COLUMNS:
                    out[:, j] = log[f"{a}.{c}"][start:stop]
                    j += 1
        else:
            record = servo.record()
            for a in AXES:
                for c in AXIS_COLUMNS:
                    out[:, j] = record.get(a, c)[start:stop]
                    j += 1
        return out

    def _flush(self) -> None:
        stop = self._servo.k
        size = self.params["block_size"]
        while self._rows_sent < stop:
            end = min(stop, self._rows_sent + size)
            self._pub_samples.publish(messages.samples_block(self._rows(self._rows_sent, end)))
            self._rows_sent = end

    def _finish(self, state: str, reason: str) -> None:
        """Every block out first, then the final state: a host waiting for it has it all."""
        self._flush()
        done = self._servo.k
        self._motion.update(state=state, reason=reason, samples_done=done,
                            reversals=self._reversal_count)
        if done and self._started_at is not None:
            # Wall time of the servo loop: the lock-step rate a benchmark reports.
            elapsed = time.monotonic() - self._started_at
            self._motion.update(elapsed_s=elapsed, samples_per_s=done / elapsed)
        self._started_at = None
        if reason:
            self.get_logger().warn(f"motion {self._motion['motion_id']} {state}: {reason}")
        self._servo = None
        self._program = None
        self._waiting_start = False
        self._publish_state()


def main(args=None):
    run_node(SlaveController, args)


if __name__ == "__main__":
    main()
