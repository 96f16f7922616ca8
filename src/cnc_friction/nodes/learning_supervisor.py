"""The learning supervisor node: the host computer's side of the open CNC.

Today it runs test motions and switches the compensation; pulse characteristic parameter
learning (core ``learning``) is added on top of :meth:`LearningSupervisor.start_program`,
which executes one program on the machine and calls back with the outcome.

``~/run_test`` (Trigger) builds the motion its ``test.*`` parameters describe, puts the
plant at the program's start (``worktable_plant`` parameter ``initial_position_m``, then its
``~/reset``), sends the program to the slave with the reset sample's stamp as start, and
reports through the latched ``~/state`` when the performance monitor has the indicators.
``~/set_compensation`` (Trigger) pushes the ``compensation.mode`` parameter to the slave.
Both return at once; service callbacks never block (every call to another node is
asynchronous) and never raise: they refuse with a reason.
"""
from __future__ import annotations

import time
import uuid
from collections.abc import Callable

from rcl_interfaces.srv import SetParameters, SetParametersAtomically
from rclpy.node import Node
from std_msgs.msg import String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from ..core import trajectory as core_trajectory
from ..core.compensation import MODES
from ..core.indicators import INDICATOR_KEYS
from ..core.record import AXES
from . import (LATCHED_QOS, LATCHED_READER_QOS, MONITOR, PLANT, PROGRAM_QOS, SLAVE,
               SUPERVISOR, run_node)
from . import messages
from .messages import ABORTED, EXECUTING, IDLE, SUCCEEDED
from .ros_params import NodeParameters, parameter

TEST_MOTIONS = ("circle", "s_curve", "sinusoid")
PULSE_MODES = ("pulse", "position_pulse")
WATCHDOG_PERIOD_S = 0.25
PROGRAM_RESEND_S = 1.0
PROGRAM_SENDS = 10


def summary(indicators: dict) -> dict:
    """The pooled numbers of a motion's indicators (no per-reversal lists)."""
    keys = [f"{a}_{k}" for a in AXES for k in INDICATOR_KEYS]
    keys += [f"J_{a}_um" for a in AXES] + [f"{a}_reversal_count" for a in AXES]
    return {k: indicators.get(k) for k in keys}


class _Run:
    """One program on its way through the machine."""

    def __init__(self, motion_id: str, label: str, program, on_done):
        self.motion_id = motion_id
        self.label = label
        self.program = program
        self.on_done = on_done
        self.info: dict = {}
        self.message = None
        self.sends = 0
        self.phase = "positioning"
        self.deadline = 0.0
        self.slave_state: dict | None = None
        self.indicators: dict | None = None


class LearningSupervisor(Node):
    def __init__(self, **kwargs):
        super().__init__(SUPERVISOR, **kwargs)
        p = NodeParameters(self)
        p.add("test.motion", "circle", "the motion ~/run_test runs", choices=TEST_MOTIONS)
        p.add("test.radius_m", 0.025, "circle radius R (m)", 1.0e-4, 0.14)
        p.add("test.feed_mm_min", 1000.0, "circle feed F (mm/min)", 1.0, 20000.0)
        p.add("test.ccw", True, "circle counter-clockwise")
        p.add("test.s_curve", "S1", "the paper's S-shaped motion", choices=tuple(
            sorted(core_trajectory.PAPER_S_CURVES)))
        p.add("test.axis", "x", "axis of the S-curve and of the sinusoid", choices=AXES)
        p.add("test.reverse_acceleration_m_s2", 0.0111, "sinusoid: reverse acceleration "
              "at its reversal (m/s^2)", 1.0e-4, 10.0)
        p.add("compensation.mode", "none", "the mode ~/set_compensation pushes to the slave",
              choices=MODES)
        p.add("service_timeout_s", 5.0, "wait for an answer of another node (s)", 0.1, 600.0)
        p.add("result_timeout_s", 30.0, "wait for the monitor's indicators after the slave "
              "finished (s)", 0.1, 600.0)
        self.params = p
        self.extend_parameters(p)
        p.start()

        self._run: _Run | None = None
        self._counter = 0
        self._session = uuid.uuid4().hex[:6]
        self._slave_state: dict | None = None
        self._state = {"state": IDLE, "test": "", "motion_id": "", "program": "", "reason": "",
                       "slave_seen": False}

        self._pub_state = self.create_publisher(String, "~/state", LATCHED_QOS)
        self._pub_program = self.create_publisher(JointTrajectory, f"{SLAVE}/joint_trajectory",
                                                  PROGRAM_QOS)
        self._plant_reset = self.create_client(Trigger, f"{PLANT}/reset")
        self._plant_params = self.create_client(SetParameters, f"{PLANT}/set_parameters")
        self._slave_params = self.create_client(SetParameters, f"{SLAVE}/set_parameters")
        self._slave_atomic = self.create_client(SetParametersAtomically,
                                                f"{SLAVE}/set_parameters_atomically")
        self.create_subscription(String, f"{SLAVE}/motion_state", self._on_slave_state,
                                 LATCHED_READER_QOS)
        self.create_subscription(String, f"{MONITOR}/indicators", self._on_indicators,
                                 LATCHED_READER_QOS)
        self.create_service(Trigger, "~/run_test", self._on_run_test)
        self.create_service(Trigger, "~/set_compensation", self._on_set_compensation)
        self.create_timer(WATCHDOG_PERIOD_S, self._on_watchdog)
        self._publish_state()

    def extend_parameters(self, params: NodeParameters) -> None:
        """Hook for extensions (learning) to declare their parameters before start()."""

    # -- state -----------------------------------------------------------------------------------
    @property
    def busy(self) -> bool:
        return self._run is not None

    def _publish_state(self, **fields) -> None:
        self._state.update(fields)
        self._pub_state.publish(messages.json_message(self._state))

    # -- running one program ---------------------------------------------------------------------
    def start_program(self, program, label: str,
                      on_done: Callable[[str, dict | None, str], None] | None = None,
                      info: dict | None = None) -> str | None:
        """Run ``program`` from rest at its start; None when started, else the reason not.

        ``on_done(state, indicators, reason)`` is called with SUCCEEDED and the monitor's
        indicators, or ABORTED and the reason.
        """
        if self.busy:
            return f"{self._run.label} ({self._run.motion_id}) is running"
        for client, what in ((self._plant_params, f"{PLANT}/set_parameters"),
                             (self._plant_reset, f"{PLANT}/reset")):
            if not client.service_is_ready():
                return f"service {what} is not available"
        if self._pub_program.get_subscription_count() == 0:
            return f"{SLAVE} is not listening on joint_trajectory"
        self._counter += 1
        # Unique across restarts: the slave ignores a motion id it already has.
        motion_id = f"{self.get_name()}-{self._session}-{self._counter}"
        run = _Run(motion_id, label, program, on_done)
        run.info = messages.program_info(program, motion_id)
        run.info["reset"] = True   # the plant is reset below: the slave starts afresh too
        run.info.update(info or {})
        self._run = run
        self._publish_state(state=EXECUTING, test=label, motion_id=motion_id,
                            program=program.name, reason="", indicators=None)
        start = [float(v) for v in program.start_position_m]
        request = SetParameters.Request(
            parameters=[parameter("initial_position_m", start).to_parameter_msg()])
        self._await(self._plant_params.call_async(request), self._after_positioning)
        return None

    def _await(self, future, then) -> None:
        self._run.deadline = time.monotonic() + self.params["service_timeout_s"]
        run = self._run
        future.add_done_callback(lambda f: self._resume(run, f, then))

    def _resume(self, run: _Run, future, then) -> None:
        if self._run is not run:
            return   # the run ended (timeout) before the answer came
        try:
            then(future.result())
        except Exception as exc:   # an answer we cannot use ends the run, not the node
            self._end(ABORTED, None, f"{run.phase}: {exc}")

    def _after_positioning(self, response) -> None:
        result = response.results[0]
        if not result.successful:
            self._end(ABORTED, None, f"{PLANT} refused the start position: {result.reason}")
            return
        self._run.phase = "resetting"
        self._await(self._plant_reset.call_async(Trigger.Request()), self._after_reset)

    def _after_reset(self, response) -> None:
        if not response.success:
            self._end(ABORTED, None, f"{PLANT} reset failed: {response.message}")
            return
        stamp_ns = messages.start_stamp_after_reset(response.message)
        run = self._run
        run.phase = "sending"
        run.message = messages.program_to_trajectory(run.program, run.info, stamp_ns)
        self._send_program()

    def _send_program(self) -> None:
        # Repeated until the slave reports the motion: a program sent before the slave has
        # discovered our publisher is lost; the slave ignores a repeat of a motion id it has.
        run = self._run
        run.sends += 1
        run.deadline = time.monotonic() + PROGRAM_RESEND_S
        self._pub_program.publish(run.message)

    def _on_slave_state(self, msg: String) -> None:
        try:
            state = messages.read_json(msg)
        except ValueError:
            return
        first = self._slave_state is None
        self._slave_state = state
        if first:
            self._publish_state(slave_seen=True)   # wait_for_graph waits for this
        run = self._run
        if run is None or state.get("motion_id") != run.motion_id:
            return
        run.slave_state = state
        if run.phase == "sending":
            run.phase = "executing"
            run.deadline = float("inf")   # a motion takes as long as it takes
        if state.get("state") == ABORTED:
            self._end(ABORTED, None, f"{SLAVE}: {state.get('reason', '')}")
        elif state.get("state") == SUCCEEDED:
            run.phase = "evaluating"
            run.deadline = time.monotonic() + self.params["result_timeout_s"]
            self._maybe_done()
        else:
            self._publish_state(samples_done=state.get("samples_done"),
                                samples_total=state.get("samples_total"))

    def _on_indicators(self, msg: String) -> None:
        try:
            indicators = messages.null_to_nan(messages.read_json(msg))
        except ValueError:
            return
        run = self._run
        if run is not None and indicators.get("motion_id") == run.motion_id:
            run.indicators = indicators
            self._maybe_done()

    def _maybe_done(self) -> None:
        run = self._run
        if run.indicators is not None and run.slave_state is not None \
                and run.slave_state.get("state") == SUCCEEDED:
            self._end(SUCCEEDED, run.indicators, "")

    def _end(self, state: str, indicators: dict | None, reason: str) -> None:
        run, self._run = self._run, None
        if reason:
            self.get_logger().warn(f"{run.label} ({run.motion_id}) {state}: {reason}")
        self._publish_state(state=state, reason=reason,
                            indicators=summary(indicators) if indicators else None)
        if run.on_done is not None:
            run.on_done(state, indicators, reason)

    def _on_watchdog(self) -> None:
        run = self._run
        if run is not None and run.phase == "sending" and time.monotonic() > run.deadline \
                and run.sends < PROGRAM_SENDS:
            self._send_program()
            return
        if run is not None and time.monotonic() > run.deadline:
            what = {"positioning": f"{PLANT}/set_parameters", "resetting": f"{PLANT}/reset",
                    "sending": f"{SLAVE} to take the program",
                    "evaluating": f"{MONITOR} indicators"}.get(run.phase, run.phase)
            self._end(ABORTED, None, f"timed out waiting for {what}")

    def set_slave_parameters(self, values: dict,
                             on_done: Callable[[bool, str], None] | None = None) -> str | None:
        """Set parameters of the slave in one atomic set (e.g. a trial's pulse functions,
        from ros_params.pulse_function_values, and compensation.mode), asynchronously;
        ``on_done(successful, reason)``. None when sent, else the reason not."""
        if not self._slave_atomic.service_is_ready():
            return f"service {SLAVE}/set_parameters_atomically is not available"
        request = SetParametersAtomically.Request(
            parameters=[parameter(n, v).to_parameter_msg() for n, v in values.items()])

        def done(future):
            try:
                result = future.result().result
                ok, reason = bool(result.successful), result.reason
            except Exception as exc:   # the answer could not be read
                ok, reason = False, str(exc)
            if on_done is not None:
                on_done(ok, reason)

        self._slave_atomic.call_async(request).add_done_callback(done)
        return None

    # -- services ----------------------------------------------------------------------------------
    def test_program(self):
        """The MotionProgram the test.* parameters describe (ValueError when impossible)."""
        p = self.params
        motion = p["test.motion"]
        if motion == "circle":
            return core_trajectory.circle(p["test.radius_m"],
                                          core_trajectory.mm_min_to_m_s(p["test.feed_mm_min"]),
                                          ccw=p["test.ccw"])
        if motion == "s_curve":
            return core_trajectory.paper_s_curve(p["test.s_curve"], axis=p["test.axis"])
        return core_trajectory.sinusoid(p["test.reverse_acceleration_m_s2"],
                                        axes=(p["test.axis"],))

    def _on_run_test(self, request, response):
        try:
            if self.busy:
                reason = f"{self._run.label} ({self._run.motion_id}) is running"
            else:
                program = self.test_program()
                reason = self.start_program(program, f"test {program.name}")
        except ValueError as exc:
            reason = f"test motion impossible: {exc}"
        except Exception as exc:   # never raise from a service callback
            reason = f"internal error: {exc}"
        response.success = reason is None
        response.message = (f"started {self._run.motion_id}: {self._run.program.name}"
                            if reason is None else reason)
        return response

    def _on_set_compensation(self, request, response):
        try:
            reason = self._set_compensation()
        except Exception as exc:   # never raise from a service callback
            reason = f"internal error: {exc}"
        mode = self.params["compensation.mode"]
        response.success = reason is None
        response.message = (f"compensation.mode = {mode!r} sent to {SLAVE}" if reason is None
                            else reason)
        return response

    def _set_compensation(self) -> str | None:
        mode = self.params["compensation.mode"]
        reason = None
        if self.busy:
            reason = f"{self._run.label} ({self._run.motion_id}) is running"
        elif self._slave_state is None:
            reason = f"{SLAVE} has not reported its state yet"
        elif mode in PULSE_MODES and not self._slave_state.get("pulse_channels"):
            reason = (f"{SLAVE} has no pulse functions (set its pulse.* parameters, or learn "
                      f"them) so mode {mode!r} would apply no pulse")
        elif not self._slave_params.service_is_ready():
            reason = f"service {SLAVE}/set_parameters is not available"
        if reason is None:
            request_msg = SetParameters.Request(
                parameters=[parameter("compensation.mode", mode).to_parameter_msg()])
            future = self._slave_params.call_async(request_msg)
            future.add_done_callback(lambda f: self._after_set_compensation(mode, f))
        return reason

    def _after_set_compensation(self, mode: str, future) -> None:
        try:
            result = future.result().results[0]
        except Exception as exc:
            self.get_logger().error(f"setting compensation.mode failed: {exc}")
            return
        if result.successful:
            self.get_logger().info(f"{SLAVE} compensation.mode = {mode!r}")
        else:
            self.get_logger().warn(f"{SLAVE} refused compensation.mode = {mode!r}: "
                                   f"{result.reason}")
            self._publish_state(reason=f"{SLAVE} refused compensation.mode: {result.reason}")


def main(args=None):
    run_node(LearningSupervisor, args)


if __name__ == "__main__":
    main()
