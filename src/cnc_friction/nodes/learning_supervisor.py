"""The learning supervisor node: the host computer's side of the open CNC (Figure 6).

* ``~/run_test`` runs the motion of the ``test.*`` parameters; ``~/evaluate`` runs it too
  and compares J with J_r (the flowchart's first box: is learning necessary?);
  ``~/set_compensation`` pushes ``compensation.mode`` to the slave.
* ``~/start_learning`` runs pulse characteristic parameter learning (core ``Learner``, ask /
  tell) through the graph: per trial the trial's pulse functions go to the slave's
  ``pulse.*`` parameters, the trial motion to the slave, and the record streamed back is
  evaluated by the core (``evaluate_trial``) and told to the learner. At the end the
  functions are saved (core ``persistence``), pushed to the slave and compensation is
  enabled. ``~/cancel_learning`` stops after the current trial; ``~/enable_compensation``
  pushes the learned functions and switches the learning mode on.
* Kept functions: ``functions_file`` is loaded at start; a told trial is appended to a
  checkpoint beside it, so an interrupted learning resumes where it was.
* Online monitoring: per-reversal J from the performance monitor goes into core
  ``OnlineMonitor``s (one per axis) while compensation is on; with ``learning.auto_relearn``
  relearning starts by itself when they say learning is necessary.

Progress and outcome: the latched ``~/state`` (JSON) and a ``/diagnostics`` entry. Service
callbacks return at once and never raise: every call to another node is asynchronous and
continues in a done-callback (this rclpy cannot run ``async def`` service callbacks).
The node holds no learning logic of its own: the core decides every trial.
"""
from __future__ import annotations

import dataclasses
import datetime as _dt
import math
import os
import time
import uuid
from collections.abc import Callable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from std_msgs.msg import String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from ..core import params as core_params
from ..core import trajectory as core_trajectory
from ..core.compensation import MODES
from ..core.indicators import INDICATOR_KEYS
from ..core.learning import (AxisMonitors, LearningSettings, Learner, channel_key,
                             default_channels)
from ..core.learning.checkpoint import LearningCheckpoint, checkpoint_path
from ..core.learning.monitor import learning_necessary
from ..core.learning.session import (Configure, Finish, LearningSession,
                                     MotionOutcome, ReadFrictionState, ResetFault, RunMotion,
                                     Save)
from ..core.learning.trials import learned_pulse_functions
from ..core.persistence import KeptFunctions, PersistenceError, load_learned, save_learned
from ..core.plant import WorktableParams
from ..core.record import AXES
from ..core.strict_json import null_to_nan
from . import (DIAGNOSTICS_QOS, LATCHED_QOS, LATCHED_READER_QOS, MONITOR, PLANT, PROGRAM_QOS,
               PROGRAM_RESEND_S, SLAVE, STREAM_QOS, SUPERVISOR, run_node)
from . import messages
from .messages import ABORTED, CANCELED, EXECUTING, IDLE, SUCCEEDED
from .record_stream import RecordStream
from .ros_params import NodeParameters, parameter, pulse_function_values, python_value

TEST_MOTIONS = ("circle", "s_curve", "sinusoid")
PULSE_MODES = ("pulse", "position_pulse")
WATCHDOG_PERIOD_S = 0.25
DIAGNOSTICS_PERIOD_S = 1.0     # diagnostic_updater's default rate
_PARAMETER_SETS = (SetParameters.Request, SetParametersAtomically.Request)
RESET_RETRY_S = 0.25    # a reset refused on a dead slave's word: asked again after this
PROGRAM_SENDS = 10
HOME_ENV = "CNC_FRICTION_HOME"
# Slave parameters a learning changes and puts back when it is canceled or fails.
_RESTORED = tuple(pulse_function_values(None)) + ("compensation.mode",
                                                  "compensation.rise_time_s")
# The plant's friction state kept with learned functions: what they were learned against.
_FRICTION_NAMES = tuple(n for n in core_params.flatten(WorktableParams())
                        if n.startswith(("x.friction.", "y.friction.", "drift.")))


LEARNING_PREFIX = "learning."


def learning_parameter_values(settings: LearningSettings) -> dict:
    """The supervisor's ``learning.*`` parameter values that give ``settings``."""
    return {LEARNING_PREFIX + k: v for k, v in dataclasses.asdict(settings).items()}


def summary(indicators: dict) -> dict:
    """The pooled numbers of a motion's indicators (no per-reversal lists)."""
    keys = [f"{a}_{k}" for a in AXES for k in INDICATOR_KEYS]
    keys += [f"J_{a}_um" for a in AXES] + [f"{a}_reversal_count" for a in AXES]
    return {k: indicators.get(k) for k in keys}


def default_functions_file(namespace: str, mode: str) -> str:
    """``$CNC_FRICTION_HOME`` (or ``~/.cnc_friction``) / <namespace or "default"> /
    learned_<mode>.json: one file per machine and compensation mode."""
    home = os.environ.get(HOME_ENV) or os.path.join(os.path.expanduser("~"), ".cnc_friction")
    machine = namespace.strip("/") or "default"
    return os.path.join(home, machine, f"learned_{mode}.json")


def _um(value_m) -> float | None:
    return None if value_m is None or not math.isfinite(value_m) else value_m * 1e6


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%dT%H%M%SZ")


class _Run:
    """One program on its way through the machine."""

    def __init__(self, motion_id: str, label: str, program, on_done, task: str,
                 reset: bool, want_record: bool, timeout_s: float | None):
        self.motion_id = motion_id
        self.label = label
        self.program = program
        self.on_done = on_done
        self.task = task
        self.reset = reset
        self.want_record = want_record
        self.timeout_s = timeout_s
        self.info: dict = {}
        self.message = None
        self.sends = 0
        self.phase = "positioning"
        self.deadline = 0.0
        self.slave_state: dict | None = None
        self.indicators: dict | None = None
        self.record = None
        self.last_progress = 0.0
        self.last_heard = 0.0            # when the slave last reported this motion
        self.reset_retry_until = None    # resets refused on a gone slave's word: retried
        self.retry_at = 0.0              # until then, every RESET_RETRY_S


class ServiceCall:
    """One asynchronous service call of another node, with a deadline per attempt.

    Retried when no answer comes: the first answers to a client that was just created can be
    lost while the server has not yet discovered its response reader ("failed to send
    response"). Every call made this way may be repeated (parameter sets and gets, a reset);
    only the answer to the latest attempt counts: a late one to an earlier reset names a
    sample that has passed.
    """

    ATTEMPTS = 3

    def __init__(self, client, request, then, fail, timeout_s: float):
        self.client = client
        self.request = request
        self.then = then
        self.fail = fail
        self.timeout_s = timeout_s / self.ATTEMPTS
        self.attempts = 0
        self.done = False
        self.silent = False              # gave up: no attempt was answered
        self.deadline = math.inf

    def send(self) -> None:
        self.attempts += 1
        self.deadline = time.monotonic() + self.timeout_s
        attempt = self.attempts
        self.client.call_async(self.request).add_done_callback(
            lambda f: self._answered(f, attempt))

    def _answered(self, future, attempt: int) -> None:
        if self.done or attempt != self.attempts:
            return   # an earlier attempt's late answer, or after giving up
        self.done = True
        try:
            response = future.result()
        except Exception as exc:   # the answer could not be read
            self.fail(f"{self.client.srv_name}: {exc}")
            return
        self.then(response)

    def supersede(self, reason: str) -> None:
        """No more attempts: a later call makes this one moot (its attempts already sent
        reach the server before the later call's, in the order they were sent)."""
        if not self.done:
            self.done = True
            self.fail(reason)

    def check(self, now: float) -> None:
        if self.done or now < self.deadline:
            return
        if self.attempts < self.ATTEMPTS:
            self.send()
            return
        self.done = self.silent = True
        self.fail(f"no answer from {self.client.srv_name} ({self.attempts} attempts in "
                  f"{self.timeout_s * self.attempts:.3g} s)")


class ServiceCalls:
    """The node's service calls in flight (``ServiceCall``), checked by its watchdog."""

    def __init__(self):
        self._calls: list[ServiceCall] = []
        self._deaf: set = set()          # clients whose last ended call got no answer

    def start(self, call: ServiceCall, supersede: bool = False) -> None:
        """Send ``call``. supersede (parameter sets): the newest call to a server wins; an
        earlier one still retried (a restore after a learning that lost its slave, say)
        would otherwise land on a restarted node after this one."""
        if supersede:
            for other in self._calls:
                if other.client is call.client:
                    other.supersede(f"superseded by a later call of {call.client.srv_name}")
        self._calls.append(call)
        call.send()

    def check(self, now: float) -> list:
        """Retry or give up what is due; the clients to renew: those whose last call that
        ended got no answer at all, once no call in flight uses them."""
        for call in list(self._calls):
            call.check(now)
        for call in self._calls:
            if call.done and call.silent:
                self._deaf.add(call.client)
            elif call.done:
                self._deaf.discard(call.client)
        self._calls = [c for c in self._calls if not c.done]
        renew = self._deaf - {c.client for c in self._calls}
        self._deaf -= renew
        return list(renew)

    def __len__(self) -> int:
        return len(self._calls)


class _Learning:
    """One learning on this node: the core session and what the node needs to run it."""

    def __init__(self, learning_id: str, kind: str, session: LearningSession, path: str,
                 checkpoint: LearningCheckpoint):
        self.id = learning_id
        self.kind = kind                 # "learning" or "relearning" (warm-started)
        self.session = session
        self.learner = session.learner
        self.settings = session.settings
        self.mode = session.mode
        self.path = path                 # where the functions go
        self.checkpoint = checkpoint
        self.checkpoint_ok = True
        self.keep_checkpoint = False
        self.restore: dict | None = None   # slave parameters before the learning
        self.run: _Run | None = None     # the current trial's motion
        self.resumed = 0
        self.enabling = False            # saved; the functions go to the slave
        self.started = time.monotonic()

    @property
    def stage(self) -> str:
        return "enabling" if self.enabling else self.session.stage


class LearningSupervisor(Node):
    def __init__(self, **kwargs):
        self._destroyed = False
        self._learning = None
        super().__init__(SUPERVISOR, **kwargs)
        p = NodeParameters(self)
        p.add("test.motion", "circle", "the motion ~/run_test and ~/evaluate run",
              choices=TEST_MOTIONS)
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
        p.add("result_timeout_s", 30.0, "wait for the monitor's indicators (or the record) "
              "after the slave finished (s)", 0.1, 600.0)
        p.add("slave_timeout_s", 5.0, f"a motion of which {SLAVE} says nothing for this long "
              "ends ABORTED (it reports at least every 0.5 s while executing) (s)", 1.0, 600.0)
        p.add("trial_fault_reset", True, "a learning trial that ends in a following_error or "
              f"current_saturation fault: reset it ({SLAVE}/reset_fault) and go on, the trial "
              "invalid (retried once, then skipped); false: such a fault stops the learning "
              "as every other fault does (the checkpoint keeps what was done)")
        self._declare_learning_parameters(p)
        self.params = p
        self.extend_parameters(p)
        p.start()
        # Checked on changes only: a bad file at start-up is reported, not fatal.
        p.add_check(self._check_functions_file)
        p.add_listener(self._on_parameters)

        self._run: _Run | None = None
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
        self._monitors: AxisMonitors | None = None
        ns = self.get_namespace()
        self._label = "cnc_friction" + ("" if ns == "/" else f" {ns}")
        self._state = {"state": IDLE, "task": "", "test": "", "motion_id": "", "program": "",
                       "reason": "", "slave_seen": False, "stage": "",
                       "learning_id": "", "learning_kind": "", "learning_mode": "",
                       "learner": "", "reverse_acceleration_m_s2": None, "trial_count": 0,
                       "expected_trials": None, "fraction_done": None, "best_J_um": {},
                       "machine_time_s": 0.0, "resumed_trials": 0, "notes": [],
                       "learning_necessary": False, "last_J_um": {a: None for a in AXES},
                       "J_r_um": p["learning"].required_J_m * 1e6,
                       "functions_file": "", "functions_mode": None,
                       "functions_learned_at": None, "learned": None,
                       "functions_refused": "", "compensation_mode": None}

        self._pub_state = self.create_publisher(String, "~/state", LATCHED_QOS)
        self._pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        self._pub_program = self.create_publisher(JointTrajectory, f"{SLAVE}/joint_trajectory",
                                                  PROGRAM_QOS)
        # Service clients by attribute: (type, service), so that one can be renewed.
        self._client_specs = {
            "_plant_reset": (Trigger, f"{PLANT}/reset"),
            "_plant_params": (SetParameters, f"{PLANT}/set_parameters"),
            "_plant_get": (GetParameters, f"{PLANT}/get_parameters"),
            "_slave_params": (SetParameters, f"{SLAVE}/set_parameters"),
            "_slave_atomic": (SetParametersAtomically, f"{SLAVE}/set_parameters_atomically"),
            "_slave_get": (GetParameters, f"{SLAVE}/get_parameters"),
            "_slave_reset_fault": (Trigger, f"{SLAVE}/reset_fault")}
        for attr, (srv_type, service) in self._client_specs.items():
            setattr(self, attr, self.create_client(srv_type, service))
        live = self._live
        # The slave's states; the record of a learning trial is rebuilt from its streams.
        self._stream = RecordStream(self, self._on_slave_state, self._record_complete, live)
        self.create_subscription(String, f"{MONITOR}/indicators", live(self._on_indicators),
                                 LATCHED_READER_QOS)
        self.create_subscription(String, f"{MONITOR}/reversal_indicators",
                                 live(self._on_reversal_indicators), STREAM_QOS)
        for name, callback in (("run_test", self._on_run_test),
                               ("set_compensation", self._on_set_compensation),
                               ("evaluate", self._on_evaluate),
                               ("start_learning", self._on_start_learning),
                               ("cancel_learning", self._on_cancel_learning),
                               ("enable_compensation", self._on_enable_compensation)):
            self.create_service(Trigger, f"~/{name}", live(callback, service=True))
        self.create_timer(WATCHDOG_PERIOD_S, live(self._on_watchdog))
        self.create_timer(DIAGNOSTICS_PERIOD_S, live(self._publish_diagnostics))
        self._new_monitors()
        self._load_kept(startup=True)
        self._publish_state()

    # -- life ------------------------------------------------------------------------------------
    def _live(self, callback, service: bool = False):
        """The callback, or nothing once the node is destroyed: an executor shared with
        other nodes may still deliver events queued for this one (a restart in-process)."""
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
    def _declare_learning_parameters(self, p: NodeParameters) -> None:
        p.add_dataclass("learning", LearningSettings(), prefix=LEARNING_PREFIX)
        p.add("learning.mode", "pulse", "compensation the learning tunes: pulse (velocity "
              "pulse) or position_pulse", choices=PULSE_MODES)
        p.add("learning.warm_start", True, "~/start_learning relearns from the functions in "
              "use when there are any (efficient learner)")
        p.add("learning.resume", True, "~/start_learning resumes from the checkpoint of an "
              "interrupted learning with the same settings")
        p.add("learning.auto_start", False, "start learning by itself when ~/evaluate finds "
              "J > J_r")
        p.add("learning.auto_relearn", False, "relearn (warm-started) by itself when online "
              "monitoring finds learning necessary")
        p.add("learning.monitor_window", 3, "online monitoring: consecutive reversals of an "
              "axis with J > J_r before learning is necessary", 1, 1000)
        p.add("learning.enable_on_start", False, "switch compensation on with the kept "
              "functions at start-up (otherwise they are only loaded into the slave)")
        p.add("functions_file", "", "learned functions file; empty = $CNC_FRICTION_HOME "
              "(default ~/.cnc_friction)/<namespace or default>/learned_<mode>.json")

        def check_settings(proposed) -> str | None:
            reasons = proposed.group("learning").validate()
            return "inconsistent learning settings: " + "; ".join(reasons) if reasons else None

        p.add_check(check_settings)

    def extend_parameters(self, params: NodeParameters) -> None:
        """Hook for extensions to declare their parameters before start()."""

    def _functions_path(self, file_param: str | None = None, mode: str | None = None) -> str:
        path = self.params["functions_file"] if file_param is None else file_param
        mode = self.params["learning.mode"] if mode is None else mode
        if path:
            return os.path.abspath(os.path.expanduser(path))
        return default_functions_file(self.get_namespace(), mode)

    def _check_functions_file(self, proposed) -> str | None:
        new_file, new_mode = proposed.value("functions_file"), proposed.value("learning.mode")
        if new_file == self.params["functions_file"] and new_mode == self.params["learning.mode"]:
            return None
        if self._learning is not None:
            return (f"learning {self._learning.id} is running; change functions_file and "
                    "learning.mode after it")
        if new_file == self.params["functions_file"]:
            return None   # a mode change reads the mode's own file; a bad one is reported
        try:
            self._read_kept(self._functions_path(new_file, new_mode), new_mode)
        except FileNotFoundError:
            return None   # the next learning writes it
        except Exception as exc:   # PersistenceError, or a file the core did not foresee
            return f"functions_file refused, the functions in use stay: {exc}"
        return None

    def _on_parameters(self, changed: set) -> None:
        if "functions_file" in changed or "learning.mode" in changed:
            self._load_kept(startup=False)
        if changed & {"learning.required_J_m", "learning.monitor_window"}:
            self._new_monitors()
        if "learning.auto_relearn" in changed:
            self._arm_auto_relearn()
        self._publish_state(J_r_um=self.params["learning"].required_J_m * 1e6)

    # -- kept functions ------------------------------------------------------------------------
    @staticmethod
    def _read_kept(path: str, mode: str) -> KeptFunctions:
        kept = load_learned(path, AXES)
        if kept.mode != mode:
            raise PersistenceError(f"{path}: learned for mode {kept.mode!r}, learning.mode "
                                   f"is {mode!r}")
        return kept

    def _load_kept(self, startup: bool) -> None:
        """Load functions_file: a good file gives the functions in use (pushed to the
        slave); a bad one is refused with the reason and left where it is."""
        path = self._functions_path()
        refused = ""
        kept = None
        try:
            kept = self._read_kept(path, self.params["learning.mode"])
        except FileNotFoundError:
            pass
        except Exception as exc:   # PersistenceError, or a file the core did not foresee
            refused = str(exc) if isinstance(exc, PersistenceError) else \
                f"{path}: unusable ({exc!r})"
            self.get_logger().error(f"learned functions refused, none in use: {refused}")
        self._kept = kept
        self._push_pending = kept is not None
        fields = self._kept_fields(path)
        fields["functions_refused"] = refused
        if refused and startup:
            fields["reason"] = f"functions file refused: {refused}"
        if kept is not None:
            self.get_logger().info(f"learned functions in use: {path} (learned "
                                   f"{kept.learned_at}, {kept.learned.trial_count} trials)")
        if not startup:
            self._publish_state(**fields)
            self._maybe_push_kept()
        else:
            self._state.update(fields)

    def _kept_fields(self, path: str) -> dict:
        kept = self._kept
        return {"functions_file": path,
                "functions_mode": kept.mode if kept else None,
                "functions_learned_at": kept.learned_at if kept else None,
                "learned": None if kept is None else {
                    "trial_count": kept.learned.trial_count,
                    "machine_time_s": kept.learned.machine_time_s,
                    "learner": kept.learned.learner,
                    "channels": [channel_key(ch) for ch in kept.learned.channels]}}

    def _function_values(self, kept: KeptFunctions, enable: bool) -> dict:
        values = pulse_function_values(learned_pulse_functions(kept.learned, kept.mode))
        # The pulse shape the functions were learned with.
        values["compensation.rise_time_s"] = float(kept.learned.rise_time_s)
        if enable:
            values["compensation.mode"] = kept.mode
        return values

    def _maybe_push_kept(self) -> None:
        """Kept functions go to the slave once it is up (compensation stays as it is unless
        learning.enable_on_start)."""
        if not (self._push_pending and self._kept is not None and self._slave_state is not None
                and self._run is None and self._learning is None
                and self._slave_atomic.service_is_ready()):
            return
        self._push_pending = False
        kept = self._kept
        values = self._function_values(kept, self.params["learning.enable_on_start"])

        def done(ok: bool, reason: str) -> None:
            if ok:
                self.get_logger().info(f"kept functions loaded into {SLAVE}")
            else:
                self.get_logger().error(f"kept functions not loaded into {SLAVE}: {reason}")
                self._publish_state(reason=f"kept functions not loaded into {SLAVE}: {reason}")

        reason = self.set_slave_parameters(values, done)
        if reason:
            self._push_pending = True   # tried again by the watchdog

    # -- state -----------------------------------------------------------------------------------
    @property
    def busy(self) -> bool:
        return self._run is not None or self._learning is not None

    def _busy_reason(self) -> str | None:
        if self._learning is not None:
            return f"learning {self._learning.id} is running"
        if self._run is not None:
            return f"{self._run.label} ({self._run.motion_id}) is running"
        return None

    def _publish_state(self, **fields) -> None:
        self._state.update(fields)
        self._pub_state.publish(messages.json_message(self._state))

    def _progress_fields(self, L: _Learning) -> dict:
        progress = L.learner.progress
        a = progress.reverse_acceleration_m_s2
        return {"stage": L.stage if L.stage in ("preparing", "saving", "enabling")
                else progress.stage,
                "reverse_acceleration_m_s2": a if math.isfinite(a) else None,
                "trial_count": progress.trial_count,
                "expected_trials": int(L.learner.expected_total_trials),
                "fraction_done": progress.fraction_done,
                "best_J_um": {channel_key(ch): _um(v) for ch, v in progress.best_J_m.items()},
                "machine_time_s": progress.machine_time_s,
                "reset_trials": L.session.reset_trials,
                "notes": list(progress.notes[-5:])}

    def _publish_diagnostics(self) -> None:
        s = self._state
        level = DiagnosticStatus.OK
        if s["learning_necessary"]:
            level = DiagnosticStatus.WARN
        if s["functions_refused"] or (s["task"] == "learning" and s["state"] == ABORTED):
            level = DiagnosticStatus.ERROR
        if s["task"] == "learning" and s["state"] == EXECUTING:
            message = (f"learning {s['learning_id']}: {s['stage']}, trial {s['trial_count']}"
                       f" of about {s['expected_trials']}")
        elif s["learning_necessary"]:
            message = f"J > J_r = {s['J_r_um']:g} um: learning is necessary"
        elif s["reason"]:
            message = f"{s['task'] or 'idle'} {s['state']}: {s['reason']}"
        else:
            message = f"{s['task'] or 'idle'} {s['state']}"
        values = [("state", s["state"]), ("task", s["task"]), ("stage", s["stage"]),
                  ("trials", s["trial_count"]), ("expected trials", s["expected_trials"]),
                  ("fraction done", s["fraction_done"]),
                  ("reverse acceleration (mm/s^2)",
                   None if s["reverse_acceleration_m_s2"] is None
                   else s["reverse_acceleration_m_s2"] * 1e3),
                  ("machine time (s)", s["machine_time_s"]),
                  ("learning necessary", s["learning_necessary"]),
                  ("J_r (um)", s["J_r_um"])]
        values += [(f"best J {ch} (um)", v) for ch, v in sorted(s["best_J_um"].items())]
        values += [(f"last J {a} (um)", v) for a, v in sorted(s["last_J_um"].items())]
        values += [("functions file", s["functions_file"]),
                   ("functions learned at", s["functions_learned_at"] or "")]
        status = messages.node_status(f"{self._label}: learning",
                                      self.get_fully_qualified_name(), level, message, values)
        self._pub_diag.publish(messages.diagnostic_array([status],
                                                         self.get_clock().now().to_msg()))

    # -- running one program ---------------------------------------------------------------------
    def start_program(self, program, label: str,
                      on_done: Callable[[str, object, str], None] | None = None,
                      info: dict | None = None, reset: bool = True, record: bool = False,
                      timeout_s: float | None = None, task: str | None = None) -> str | None:
        """Run ``program`` on the machine; None when started, else the reason not.

        reset: put the plant at rest at the program's start first (the slave starts afresh
        too); otherwise the program starts at the next sample where the machine is.
        record: wait for the record rebuilt from the slave's sample blocks instead of the
        monitor's indicators. ``on_done(state, result, reason)`` is called with SUCCEEDED
        and the indicators (or the ServoRecord), or ABORTED, None and the reason.
        timeout_s: longest execution (None: as long as it takes).
        task: the task the motion belongs to; None: the motion is a task of its own and its
        outcome is the supervisor's state.
        """
        if self._run is not None:
            return f"{self._run.label} ({self._run.motion_id}) is running"
        needed = [(self._pub_program.get_subscription_count() > 0,
                   f"{SLAVE} is not listening on joint_trajectory")]
        if reset:
            needed = [(self._plant_params.service_is_ready(),
                       f"service {PLANT}/set_parameters is not available"),
                      (self._plant_reset.service_is_ready(),
                       f"service {PLANT}/reset is not available")] + needed
        for ok, reason in needed:
            if not ok:
                return reason
        self._counter += 1
        # Unique across restarts: the slave ignores a motion id it already has.
        motion_id = f"{self.get_name()}-{self._session}-{self._counter}"
        task = task or "motion"
        run = _Run(motion_id, label, program, on_done, task, reset, record, timeout_s)
        run.info = messages.program_info(program, motion_id)
        # Reset: the plant is put at rest below, so the slave starts afresh too; otherwise
        # integrators and reversal detectors carry over, as in the core's ServoLoop.
        run.info["reset"] = bool(reset)
        run.info.update(info or {})
        self._run = run
        fields = {"test": label, "motion_id": motion_id, "program": program.name,
                  "samples_done": 0, "samples_total": len(program)}
        if task != "learning":
            fields.update(state=EXECUTING, task=task, reason="", indicators=None, stage="")
        self._publish_state(**fields)
        if reset:
            start = [float(v) for v in program.start_position_m]
            request = SetParameters.Request(
                parameters=[parameter("initial_position_m", start).to_parameter_msg()])
            self._await(self._plant_params, request, self._after_positioning)
        else:
            run.phase = "sending"
            # Stamp 0: the next sample the slave has not answered, where the last motion left
            # the machine (the core's ServoLoop.run without a reset).
            run.message = messages.program_to_trajectory(program, run.info, 0)
            self._send_program()
        return None

    def _await(self, client, request, then) -> None:
        run = self._run
        run.deadline = math.inf   # the call has its own deadline

        def answered(response):
            if self._run is not run:
                return   # the run ended before the answer came
            try:
                then(response)
            except Exception as exc:   # an answer we cannot use ends the run, not the node
                self._end(ABORTED, None, f"{run.phase}: {exc}")

        def failed(reason):
            if self._run is run:
                self._end(ABORTED, None, f"{run.phase}: {reason}")

        self._call(client, request, answered, failed)

    def _after_positioning(self, response) -> None:
        result = response.results[0]
        if not result.successful:
            self._end(ABORTED, None, f"{PLANT} refused the start position: {result.reason}")
            return
        self._run.phase = "resetting"
        self._await(self._plant_reset, Trigger.Request(), self._after_reset)

    def _after_reset(self, response) -> None:
        run = self._run
        if not response.success:
            running = messages.running_in_reset_refusal(SLAVE, response.message)
            now = time.monotonic()
            first = run.reset_retry_until is None
            if first:
                run.reset_retry_until = now + self.params["service_timeout_s"]
            if (running is not None and now < run.reset_retry_until
                    and running != (self._slave_state or {}).get("executing_motion_id")):
                # The plant goes by the last state it has of the slave; that of a slave just
                # restarted may not have reached it yet, so it speaks for the dead one, whose
                # motion we know has ended: ask again shortly.
                if first:
                    self.get_logger().info(
                        f"{PLANT} refused the reset: it still has {SLAVE} executing {running} "
                        f"(a slave restarted?); asking again for up to "
                        f"{self.params['service_timeout_s']:g} s")
                run.phase, run.retry_at = "reset_wait", now + RESET_RETRY_S
                return
            self._end(ABORTED, None, f"{PLANT} reset failed: {response.message}")
            return
        stamp_ns = messages.start_stamp_after_reset(response.message)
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

    def _on_slave_state(self, state: dict, completed) -> None:
        first = self._slave_state is None
        self._slave_state = state
        motion_id = str(state.get("motion_id", ""))
        if state.get("motion_mode") and motion_id:
            self._motion_modes[motion_id] = state["motion_mode"]
            while len(self._motion_modes) > 50:
                del self._motion_modes[next(iter(self._motion_modes))]
        if first or state.get("compensation_mode") != self._state["compensation_mode"]:
            # wait_for_graph waits for slave_seen
            self._publish_state(slave_seen=True,
                                compensation_mode=state.get("compensation_mode"))
        if first:
            self._maybe_push_kept()
        run = self._run
        if run is not None and motion_id == run.motion_id:
            self._run_state(run, state)
            if completed is not None:
                self._record_complete(completed)
        elif completed is not None:
            self._record_complete(completed)
        if self._run is None and state.get("state") != EXECUTING:
            self._maybe_auto_start()

    def _run_state(self, run: _Run, state: dict) -> None:
        run.slave_state = state
        run.last_heard = time.monotonic()
        if run.phase == "sending":
            run.phase = "executing"
            run.deadline = (math.inf if run.timeout_s is None
                            else time.monotonic() + run.timeout_s)
        if state.get("state") == ABORTED:
            self._end(ABORTED, None, f"{SLAVE}: {state.get('reason', '')}")
        elif state.get("state") == SUCCEEDED:
            run.phase = "evaluating"
            run.deadline = time.monotonic() + self.params["result_timeout_s"]
            self._maybe_done()
        elif time.monotonic() - run.last_progress > 0.5:
            run.last_progress = time.monotonic()
            self._publish_state(samples_done=state.get("samples_done"),
                                samples_total=state.get("samples_total"))

    def _record_complete(self, assembly) -> None:
        run = self._run
        if assembly is None or run is None or assembly.motion_id != run.motion_id \
                or not run.want_record:
            return
        if assembly.final.get("state") == SUCCEEDED:
            run.record = assembly.record()
            self._maybe_done()

    def _on_indicators(self, msg: String) -> None:
        try:
            indicators = null_to_nan(messages.read_json(msg))
        except ValueError:
            return
        run = self._run
        if run is not None and not run.want_record \
                and indicators.get("motion_id") == run.motion_id:
            run.indicators = indicators
            self._maybe_done()

    def _maybe_done(self) -> None:
        run = self._run
        if run is None or run.slave_state is None \
                or run.slave_state.get("state") != SUCCEEDED:
            return
        if run.want_record and run.record is not None:
            self._end(SUCCEEDED, run.record, "")
        elif not run.want_record and run.indicators is not None:
            self._end(SUCCEEDED, run.indicators, "")

    def _end(self, state: str, result, reason: str) -> None:
        run, self._run = self._run, None
        if reason:
            self.get_logger().warn(f"{run.label} ({run.motion_id}) {state}: {reason}")
        if run.task == "motion":
            self._publish_state(state=state, reason=reason, indicators=summary(result)
                                if isinstance(result, dict) else None)
        if run.on_done is not None:
            try:
                run.on_done(state, result, reason)
            except Exception as exc:   # a bug in a continuation must not stop the node
                self.get_logger().error(f"after {run.motion_id}: {exc!r}")
        if self._run is None:
            self._maybe_push_kept()
            self._maybe_auto_start()

    def _on_watchdog(self) -> None:
        self._maybe_push_kept()
        self._maybe_auto_start()
        now = time.monotonic()
        for client in self._calls.check(now):
            self._renew_client(client)
        run = self._run
        if run is not None and run.phase == "reset_wait" and now >= run.retry_at:
            run.phase = "resetting"
            self._await(self._plant_reset, Trigger.Request(), self._after_reset)
            return
        if run is not None and run.phase == "sending" and time.monotonic() > run.deadline \
                and run.sends < PROGRAM_SENDS:
            self._send_program()
            return
        if run is not None and run.phase == "executing" \
                and now - run.last_heard > self.params["slave_timeout_s"]:
            run.phase = "silent"   # the machine is not answering: no verdict on the trial
            self._end(ABORTED, None, f"no word from {SLAVE} for "
                                     f"{now - run.last_heard:.1f} s during the motion (it "
                                     "reports every 0.5 s while executing): is it running?")
            return
        if run is not None and time.monotonic() > run.deadline:
            what = {"sending": f"{SLAVE} to take the program",
                    "executing": f"{SLAVE} to finish the motion",
                    "evaluating": "the record" if run.want_record
                    else f"{MONITOR} indicators"}.get(run.phase, run.phase)
            if run.phase == "executing":
                # The motion may still run: stop it, so the next program is not refused.
                self._pub_program.publish(JointTrajectory(joint_names=messages.JOINT_NAMES))
            self._end(ABORTED, None, f"timed out waiting for {what}")

    def _renew_client(self, client) -> None:
        """A new client for a service whose last call got no answer. A restarted node has
        been seen to stay deaf to a client for over a minute (about once in a hundred runs
        of SIGKILL and restart); a new client goes through discovery afresh."""
        for attr, (srv_type, service) in self._client_specs.items():
            if getattr(self, attr) is client:
                self.destroy_client(client)
                setattr(self, attr, self.create_client(srv_type, service))
                self.get_logger().info(f"no answer from {client.srv_name}: client renewed")
                return

    def _call(self, client, request, then: Callable, fail: Callable[[str], None]) -> None:
        """client.call_async(request) with retries; then(response) or fail(reason), once. A
        parameter set supersedes one still retried (ServiceCalls.start)."""
        self._calls.start(ServiceCall(client, request, self._live(then), self._live(fail),
                                      self.params["service_timeout_s"]),
                          supersede=isinstance(request, _PARAMETER_SETS))

    def set_slave_parameters(self, values: dict,
                             on_done: Callable[[bool, str], None] | None = None,
                             on_lost: Callable[[str], None] | None = None) -> str | None:
        """Set parameters of the slave in one atomic set (e.g. a trial's pulse functions,
        from ros_params.pulse_function_values, and compensation.mode), asynchronously;
        ``on_done(successful, reason)``; with ``on_lost``, a set the slave never answered
        goes there instead. None when sent, else the reason not."""
        if not self._slave_atomic.service_is_ready():
            return f"service {SLAVE}/set_parameters_atomically is not available"
        request = SetParametersAtomically.Request(
            parameters=[parameter(n, v).to_parameter_msg() for n, v in values.items()])
        report = on_done if on_done is not None else (lambda ok, reason: None)
        self._call(self._slave_atomic, request,
                   lambda r: report(bool(r.result.successful), r.result.reason),
                   on_lost if on_lost is not None else (lambda reason: report(False, reason)))
        return None

    def _get_parameters(self, client, names, on_done: Callable[[dict | None, str], None]):
        """Asynchronous get_parameters of another node: on_done(values or None, reason)."""
        if not client.service_is_ready():
            return f"service {client.srv_name} is not available"
        names = list(names)

        def got(response):
            try:
                out = {n: (None if v.type == ParameterType.PARAMETER_NOT_SET
                           else python_value(parameter_value_to_python(v)))
                       for n, v in zip(names, response.values)}
            except Exception as exc:   # not values we can read
                on_done(None, f"{client.srv_name}: {exc}")
                return
            on_done(out, "")

        self._call(client, GetParameters.Request(names=names), got,
                   lambda reason: on_done(None, reason))
        return None

    # -- test motions ------------------------------------------------------------------------------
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

    def _start_test(self, task: str, on_done=None) -> str | None:
        reason = self._busy_reason()
        if reason:
            return reason
        try:
            program = self.test_program()
        except ValueError as exc:
            return f"test motion impossible: {exc}"
        return self.start_program(program, f"{task} {program.name}", on_done, task=task)

    def _test_done(self, task: str, state: str, indicators, reason: str) -> None:
        self._publish_state(state=state, task=task, reason=reason,
                            indicators=summary(indicators) if indicators else None)

    def _on_run_test(self, request, response):
        try:
            reason = self._start_test("test", lambda s, i, r: self._test_done("test", s, i, r))
        except Exception as exc:   # never raise from a service callback
            reason = f"internal error: {exc}"
        response.success = reason is None
        response.message = (f"started {self._run.motion_id}: {self._run.program.name}"
                            if reason is None else reason)
        return response

    def _on_evaluate(self, request, response):
        try:
            reason = self._start_test("evaluate", self._evaluate_done)
        except Exception as exc:
            reason = f"internal error: {exc}"
        response.success = reason is None
        response.message = (f"started {self._run.motion_id}: {self._run.program.name}, "
                            "J compared with J_r when it is done" if reason is None else reason)
        return response

    def _evaluate_done(self, state: str, indicators, reason: str) -> None:
        """Figure 6's first box: J of the test motion against J_r."""
        if state != SUCCEEDED:
            self._test_done("evaluate", state, None, reason)
            return
        last = {a: _finite(indicators.get(f"J_{a}_um")) for a in AXES}
        necessary, text = learning_necessary(last, self.params["learning"].required_J_m)
        self._publish_state(state=SUCCEEDED, task="evaluate", reason=text,
                            indicators=summary(indicators), last_J_um=last,
                            learning_necessary=necessary)
        self._publish_diagnostics()
        if necessary and self.params["learning.auto_start"]:
            self._auto_pending = "auto_start"
            self._maybe_auto_start()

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
        reason = self._busy_reason()
        if reason is not None:
            pass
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
            self._call(self._slave_params, request_msg,
                       lambda r: self._after_set_compensation(mode, r.results[0]),
                       lambda why: self.get_logger().error(
                           f"setting compensation.mode failed: {why}"))
        return reason

    def _after_set_compensation(self, mode: str, result) -> None:
        if result.successful:
            self.get_logger().info(f"{SLAVE} compensation.mode = {mode!r}")
        else:
            self.get_logger().warn(f"{SLAVE} refused compensation.mode = {mode!r}: "
                                   f"{result.reason}")
            self._publish_state(reason=f"{SLAVE} refused compensation.mode: {result.reason}")

    def _on_enable_compensation(self, request, response):
        try:
            kept = self._kept
            reason = self._busy_reason()
            if reason is None and kept is None:
                reason = ("no learned functions in use" + (
                    f" ({self._state['functions_refused']})"
                    if self._state["functions_refused"] else "") + "; learn them first")
            elif reason is None and self._slave_state is None:
                reason = f"{SLAVE} has not reported its state yet"
            if reason is None:
                def done(ok: bool, why: str) -> None:
                    if not ok:
                        self.get_logger().error(f"{SLAVE} refused the learned functions: {why}")
                        self._publish_state(reason=f"{SLAVE} refused the learned functions: "
                                                   f"{why}")
                reason = self.set_slave_parameters(self._function_values(kept, True), done)
                if reason is None:
                    self._push_pending = False
                    self._reset_monitors()
        except Exception as exc:
            reason = f"internal error: {exc}"
        response.success = reason is None
        response.message = (f"learned functions ({self._kept.learned_at}) and "
                            f"compensation.mode = {self._kept.mode!r} sent to {SLAVE}"
                            if reason is None else reason)
        return response

    # -- online monitoring ---------------------------------------------------------------------
    def _new_monitors(self) -> None:
        s = self.params["learning"]
        self._monitors = AxisMonitors(s.required_J_m, self.params["learning.monitor_window"],
                                      AXES)

    def _reset_monitors(self) -> None:
        self._monitors.reset()

    def _on_reversal_indicators(self, msg: String) -> None:
        try:
            row = messages.read_json(msg)
        except ValueError:
            return
        motion_id = str(row.get("motion_id", ""))
        axis = row.get("axis")
        # Learning trials are not the machine at work; only compensated motions count.
        if self._learning is not None or motion_id in self._learning_motions \
                or axis not in self._monitors.monitors \
                or self._motion_modes.get(motion_id) not in PULSE_MODES:
            return
        j_um = _finite(row.get("J_um"))
        before = self._state["learning_necessary"]
        necessary = self._monitors.update(axis, math.nan if j_um is None else j_um * 1e-6)
        last = dict(self._state["last_J_um"], **{axis: j_um})
        self._publish_state(last_J_um=last, learning_necessary=necessary)
        if necessary != before:
            if necessary:
                self.get_logger().warn(
                    f"online monitoring: J > J_r at the last {self._monitors.window} "
                    f"reversals of {axis}: learning is necessary")
            self._publish_diagnostics()
        if necessary:
            self._arm_auto_relearn()

    def _arm_auto_relearn(self) -> None:
        if self.params["learning.auto_relearn"] and self._state["learning_necessary"] \
                and self._learning is None:
            self._auto_pending = "auto_relearn"
            self._maybe_auto_start()

    def _maybe_auto_start(self) -> None:
        """Start a pending automatic (re)learning once the current motion has finished."""
        if self._auto_pending is None or self.busy or self._slave_state is None \
                or self._slave_state.get("state") == EXECUTING:
            return
        trigger, self._auto_pending = self._auto_pending, None
        try:
            reason, text = self._start_learning(trigger, warm=True)
        except Exception as exc:
            reason = f"internal error: {exc}"
        if reason:
            self.get_logger().warn(f"{trigger}: learning not started: {reason}")
            self._publish_state(reason=f"{trigger}: learning not started: {reason}")
        else:
            self.get_logger().info(f"{trigger}: {text}")

    # -- learning ----------------------------------------------------------------------------------
    def _on_start_learning(self, request, response):
        try:
            reason, text = self._start_learning("start_learning",
                                                warm=self.params["learning.warm_start"])
        except Exception as exc:   # never raise from a service callback
            reason, text = f"internal error: {exc}", ""
        response.success = reason is None
        response.message = text if reason is None else reason
        return response

    def _on_cancel_learning(self, request, response):
        L = self._learning
        if L is None:
            response.success = False
            response.message = "no learning is running"
        elif L.session.canceled:
            response.success = True
            response.message = f"learning {L.id}: cancel already requested"
        else:
            L.session.cancel()
            response.success = True
            response.message = (f"learning {L.id}: stops after the current trial; the "
                                "functions in use stay")
            self.get_logger().info(response.message)
            # Something is always in flight (a parameter set, a motion); what comes back
            # next sees the flag. Once saving has begun the learning completes.
        return response

    def _start_learning(self, trigger: str, warm: bool) -> tuple[str | None, str]:
        """(reason not started or None, message): checks, a Learner (resumed from the
        checkpoint when it fits), then the asynchronous chain of trials."""
        reason = self._busy_reason()
        slave = self._slave_state
        if reason is None:
            if slave is None:
                reason = f"{SLAVE} has not reported its state yet"
            elif slave.get("fault"):
                f = slave["fault"]
                reason = (f"{SLAVE} has a fault latched ({f.get('code')}: {f.get('reason')}); "
                          "reset it first")
            elif slave.get("state") == EXECUTING:
                reason = f"a motion ({slave.get('motion_id')}) is running on {SLAVE}"
        if reason is None:
            for client in (self._plant_params, self._plant_reset, self._plant_get,
                           self._slave_atomic, self._slave_get):
                if not client.service_is_ready():
                    reason = f"service {client.srv_name} is not available"
                    break
        if reason is not None:
            return reason, ""
        settings = dataclasses.replace(self.params["learning"])
        problems = settings.validate()
        if problems:
            return "inconsistent learning settings: " + "; ".join(problems), ""
        mode = self.params["learning.mode"]
        kept = self._kept
        initial = (kept.learned if warm and kept is not None and kept.mode == mode
                   and settings.learner == "efficient" else None)
        try:
            learner = Learner(settings, default_channels(settings.per_direction), initial)
        except ValueError as exc:
            return str(exc), ""
        path = self._functions_path()
        checkpoint = LearningCheckpoint(checkpoint_path(path), settings, mode, learner.channels,
                                        initial)
        resumed, why = 0, ""
        try:
            if self.params["learning.resume"]:
                resumed, why = checkpoint.resume(learner)
            else:
                checkpoint.start()
        except OSError as exc:
            return f"cannot write the checkpoint {checkpoint.path}: {exc}", ""
        self._learnings += 1
        lid = f"{self._session}-L{self._learnings}"
        session = LearningSession(
            learner, settings, mode, reset_trial_faults=self.params["trial_fault_reset"],
            slave=SLAVE, plant=PLANT, host=SUPERVISOR,
            on_told=lambda trial, result: self._told(L, trial, result),
            note=lambda text: self.get_logger().warn(f"learning {lid}: {text}"))
        L = _Learning(lid, "relearning" if initial is not None else "learning", session, path,
                      checkpoint)
        L.resumed = resumed
        self._learning = L
        self._auto_pending = None
        verb = "resumed" if resumed else "started"
        text = (f"{verb} learning {L.id}: {L.kind}, learner {settings.learner}, mode {mode}"
                + (f", {resumed} trials replayed from {checkpoint.path}" if resumed else "")
                + (f" ({trigger})" if trigger != "start_learning" else ""))
        self.get_logger().info(text + (f"; not resumed: {why}" if why and
                                       self.params["learning.resume"] and
                                       why != "no checkpoint" else ""))
        self._publish_state(state=EXECUTING, task="learning", reason="", learning_id=L.id,
                            learning_kind=L.kind, learning_mode=mode, learner=settings.learner,
                            resumed_trials=resumed, indicators=None, test="", motion_id="",
                            program="", **self._progress_fields(L))
        self._publish_diagnostics()
        self._prepare(L)
        return None, text

    def _prepare(self, L: _Learning) -> None:
        """Read what the learning changes on the slave (put back on cancel or failure) and
        where the plant starts (its initial_position_m), then start the session."""
        names = list(_RESTORED) + ["limits.start_tolerance_m"]

        def got_slave(values, reason):
            if self._learning is not L:
                return
            if values is None:
                self._finish_session(L, L.session.stop(f"reading {SLAVE} parameters: {reason}"))
                return
            tolerance = values.pop("limits.start_tolerance_m")
            L.restore = {n: v for n, v in values.items() if v is not None}
            why = self._get_parameters(self._plant_get, ["initial_position_m"],
                                       lambda v, r: got_plant(v, r, tolerance))
            if why:
                self._finish_session(L, L.session.stop(why))

        def got_plant(values, reason, tolerance):
            if self._learning is not L:
                return
            if values is None or values.get("initial_position_m") is None:
                self._finish_session(L, L.session.stop(
                    f"reading {PLANT} initial_position_m: {reason}"))
                return
            self._do(L, L.session.start(values["initial_position_m"],
                                        float(tolerance or 1.0e-6)))

        why = self._get_parameters(self._slave_get, names, got_slave)
        if why:
            self._finish_session(L, L.session.stop(why))

    def _do(self, L: _Learning, cmd) -> None:
        """Carry out the session's command on the graph; its answer goes back to the
        session, which gives the next command."""
        if self._learning is not L:
            return
        S = L.session
        self._publish_state(**self._progress_fields(L))
        if isinstance(cmd, Finish):
            self._finish_session(L, cmd)
        elif isinstance(cmd, Configure):
            values = pulse_function_values(cmd.functions)
            values["compensation.mode"] = cmd.mode
            values["compensation.rise_time_s"] = cmd.rise_time_s
            # No answer is no refusal: the slave is gone, so no trial can run.
            why = self.set_slave_parameters(values,
                                            lambda ok, r: self._answer(L, S.configured, ok, r),
                                            lambda r: self._answer(L, S.configure_lost, r))
            if why is not None:
                self._finish_session(L, S.stop(why))
        elif isinstance(cmd, RunMotion):
            n, program = cmd.trial, cmd.program
            info = {"learning_id": L.id, "trial": n, "stage": S.trial.stage}
            why = self.start_program(program, f"learning trial {n}",
                                     lambda st, rec, r: self._trial_done(L, st, rec, r), info,
                                     reset=cmd.reset, record=True,
                                     timeout_s=60.0 + 20.0 * program.duration_s,
                                     task="learning")
            if why is not None:
                self._finish_session(L, S.stop(f"trial {n} could not start: {why}"))
                return
            L.run = self._run
            self._learning_motions[self._run.motion_id] = None
            while len(self._learning_motions) > 200:   # forget the oldest
                del self._learning_motions[next(iter(self._learning_motions))]
        elif isinstance(cmd, ResetFault):
            self._call(self._slave_reset_fault, Trigger.Request(),
                       lambda r: self._answer(L, S.fault_reset, bool(r.success), r.message),
                       lambda why: self._answer(L, S.stop, f"{SLAVE}/reset_fault: {why}"))
        elif isinstance(cmd, ReadFrictionState):
            why = self._get_parameters(self._plant_get, _FRICTION_NAMES,
                                       lambda v, r: self._answer(L, S.friction_state, v, r))
            if why:
                self._do(L, S.friction_state(None, why))
        elif isinstance(cmd, Save):
            self._save(L, cmd.learned, cmd.friction_state)

    def _answer(self, L: _Learning, step, *answer) -> None:
        """Hand an answer to L's session, unless L is over: then it is for nobody."""
        if self._learning is L:
            self._do(L, step(*answer))

    def _trial_done(self, L: _Learning, state: str, record, reason: str) -> None:
        """The motion's end, as the session understands it."""
        if self._learning is not L:
            return
        run = L.run
        fault = (run.slave_state or {}).get("fault") if run is not None else None
        if state == SUCCEEDED:
            outcome = MotionOutcome.succeeded(record)
        elif fault:
            outcome = MotionOutcome.fault(fault.get("code"), fault.get("reason"), reason)
        elif run is None or run.phase not in ("executing", "evaluating"):
            # The machine did not answer (a node gone, a service down).
            outcome = MotionOutcome.lost(reason)
        else:
            # The slave refused or ended the motion without a fault (e.g. its start check).
            outcome = MotionOutcome.refused(reason)
        self._do(L, L.session.motion_done(outcome))

    def _told(self, L: _Learning, trial, result) -> None:
        if L.checkpoint_ok:
            try:
                L.checkpoint.append(trial, result)
            except (OSError, ValueError) as exc:
                L.checkpoint_ok = False   # the learning goes on; only resuming is lost
                self.get_logger().error(f"checkpoint {L.checkpoint.path} not written, this "
                                        f"learning cannot be resumed: {exc}")

    def _finish_session(self, L: _Learning, fin: Finish) -> None:
        """The session is over: what it says, with where its trials are kept."""
        if self._learning is not L:
            return
        reason = "canceled on ~/cancel_learning" if fin.state == CANCELED else fin.reason
        if fin.fault_latched:
            reason += f"; call {SLAVE}/reset_fault"
        if fin.resumable:
            told = L.learner.trial_count
            if L.checkpoint_ok:
                L.keep_checkpoint = True
                reason += (f"; learning stopped after {told} trials, kept in "
                           f"{L.checkpoint.path}: ~/start_learning resumes from there")
            else:
                reason += "; learning stopped (no checkpoint: it cannot be resumed)"
        elif fin.keep_checkpoint:
            L.keep_checkpoint = True
            reason += "; the checkpoint is kept: ~/start_learning replays it without motions"
        self._finish_learning(fin.state, reason)

    def _save(self, L: _Learning, learned, friction_state: dict) -> None:
        try:
            if self._state["functions_refused"] and os.path.exists(L.path):
                # The refused file is kept for inspection, under another name.
                aside = f"{L.path}.refused-{_now()}"
                os.replace(L.path, aside)
                self.get_logger().warn(f"refused functions file moved to {aside}")
            save_learned(L.path, learned, L.settings, friction_state, L.mode)
            kept = self._read_kept(L.path, L.mode)   # in use = what a restart loads
        except (OSError, ValueError) as exc:
            self._do(L, L.session.saved(False, f"{L.path} could not be written: {exc}"))
            return
        L.session.saved(True)
        L.checkpoint.remove()
        self._kept = kept
        self._publish_state(functions_refused="", **self._kept_fields(L.path))
        L.enabling = True

        def enabled(ok: bool, why: str) -> None:
            if self._learning is not L:
                return
            self._finish_learning(SUCCEEDED, "" if ok else
                                  f"saved to {L.path}, but {SLAVE} refused the functions: "
                                  f"{why}")

        # Figure 6: "enable friction compensation".
        why = self.set_slave_parameters(self._function_values(kept, True), enabled)
        if why:
            self._finish_learning(SUCCEEDED, f"saved to {L.path}, but not enabled: {why}")

    def _finish_learning(self, state: str, reason: str) -> None:
        L = self._learning
        if L is None:
            return
        self._learning = None
        if state != SUCCEEDED:
            if L.restore:
                # Whatever the trials left on the slave goes back: the functions in use stay.
                def restored(ok: bool, why: str) -> None:
                    if not ok:
                        self.get_logger().error(f"{SLAVE} parameters not restored: {why}")
                if self.set_slave_parameters(L.restore, restored):
                    self.get_logger().error(f"{SLAVE} parameters not restored: service down")
            if not L.keep_checkpoint:
                L.checkpoint.remove()
            else:
                L.checkpoint.close()
        fields = self._progress_fields(L)
        fields["stage"] = {SUCCEEDED: "finished", CANCELED: "canceled"}.get(state, "failed")
        # Monitoring starts over: after a failed relearning, auto_relearn waits for a full
        # window of bad reversals again rather than retrying after every motion.
        self._reset_monitors()
        if state == SUCCEEDED:
            fields.update(learning_necessary=False, last_J_um={a: None for a in AXES})
        text = (f"learning {L.id} {state} after {L.learner.trial_count} trials "
                f"({time.monotonic() - L.started:.1f} s)" + (f": {reason}" if reason else ""))
        # One call site per severity: rclpy refuses a site whose severity changes.
        if state == ABORTED:
            self.get_logger().error(text)
        else:
            self.get_logger().info(text)
        self._publish_state(state=state, task="learning", reason=reason, **fields)
        self._publish_diagnostics()


def _finite(value) -> float | None:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def main(args=None):
    run_node(LearningSupervisor, args)


if __name__ == "__main__":
    main()
