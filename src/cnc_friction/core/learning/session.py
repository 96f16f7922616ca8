"""
One learning session on a machine, without I/O.

What to do next, and what follows from what the machine answered.

The session drives a Learner (ask / tell) through the machine's steps. It emits a command;
its driver carries it out and hands the answer back, which gives the next command:

    cmd = session.start()
    while not isinstance(cmd, Finish):
        cmd = <carry cmd out and call the session's answer method for it>

Configure   set the trial's pulse functions, mode and rise time  -> configured / lost
RunMotion   run the trial's motion, from a machine put at rest     -> motion_done(outcome)
            first (reset) or from where it is
ResetFault  reset the fault the trial caused                       -> fault_reset
ReadFrictionState  the plant's friction state, kept with the result -> friction_state
Save        keep the learned functions                              -> saved
Finish      the session is over: SUCCEEDED, ABORTED or CANCELED

``learn_offline`` (the core runner) and the learning supervisor (the node graph) both drive
it, so the trials, their order, their starts and what a failure means cannot part.
"""
from __future__ import annotations

from collections.abc import Callable, Collection
from dataclasses import dataclass, field

from .learner import Learner
from .settings import LearningSettings, relearning_for_mode
from .trials import evaluate_trial, trial_functions, trial_program
from .types import default_channels, LearnedFunctions, LearningError, Trial, TrialResult
from ..compensation import PulseFunctions
from ..record import AXES, ServoRecord
from ..safety import CURRENT_SATURATION, FOLLOWING_ERROR
from ..states import ABORTED, CANCELED, SUCCEEDED
from ..trajectory import MotionProgram
from ..validation import MotionLimits

# Faults a learning trial itself may cause (its pulses, its motion): reset and the trial
# taken as invalid. An emergency stop, lost or bad feedback stop the learning.
TRIAL_FAULTS = (FOLLOWING_ERROR, CURRENT_SATURATION)
# The slave's limits.start_tolerance_m by default (core MotionLimits).
DEFAULT_START_TOLERANCE_M = MotionLimits().start_tolerance_m
# Where every learning puts the machine at rest for a trial that starts from a reset: a fixed
# point of the learning, so what it learns does not depend on where an earlier motion (a test
# circle) happened to start. learn_offline and the learning supervisor both start from here.
LEARNING_HOME_M = (0.0, 0.0)


# -- commands ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Configure:
    functions: PulseFunctions
    mode: str
    rise_time_s: float
    trial: int                     # the trial's number, from 1, retries counted


@dataclass(frozen=True)
class RunMotion:
    program: MotionProgram
    reset: bool                    # put the machine at rest at the program's start first
    trial: int


@dataclass(frozen=True)
class ResetFault:
    trial: int
    reason: str                    # why the motion ended


@dataclass(frozen=True)
class ReadFrictionState:
    pass


@dataclass(frozen=True)
class Save:
    learned: LearnedFunctions
    friction_state: dict


@dataclass(frozen=True)
class Finish:
    state: str                     # SUCCEEDED, ABORTED or CANCELED
    reason: str = ''
    resumable: bool = False        # stopped on the machine's account: resume from the trials
    keep_checkpoint: bool = False  # what was told stays (resumable, or the result not kept)
    error: Exception | None = None  # the core's exception, when one ended it
    fault_latched: bool = False    # a fault the session may not reset holds the machine


# -- what a motion came to ----------------------------------------------------------------------
@dataclass(frozen=True)
class MotionOutcome:
    """
    How a motion ended: succeeded, refused, fault or lost.

    succeeded (with the record), refused (the machine ran it not, or ended it without a
    fault: an invalid trial), fault (with its code), or lost (the machine did not answer:
    no trial can run until it does).
    """

    kind: str
    record: ServoRecord | None = None
    reason: str = ''               # why the motion ended
    fault_code: str | None = None
    fault_reason: str = ''         # the fault's own reason

    @classmethod
    def succeeded(cls, record: ServoRecord) -> 'MotionOutcome':
        return cls('succeeded', record)

    @classmethod
    def refused(cls, reason: str) -> 'MotionOutcome':
        return cls('refused', reason=reason)

    @classmethod
    def fault(cls, code: str, fault_reason: str, reason: str) -> 'MotionOutcome':
        return cls('fault', reason=reason, fault_code=code, fault_reason=fault_reason)

    @classmethod
    def lost(cls, reason: str) -> 'MotionOutcome':
        return cls('lost', reason=reason)


@dataclass
class LearningSession:
    """
    A learner's trials on one machine.

    home_m: where the machine is put at rest for a trial that starts from a reset
    (LEARNING_HOME_M);
    start_tolerance_m: a trial ending farther than this from its program's end makes the next
    start from a reset (a slave checks the start against the measured position); fault_reset:
    a trial's TRIAL_FAULTS are reset and the trial is invalid (else they stop the learning);
    on_told(trial, result) after each tell (a checkpoint, progress); note(text): what a driver
    should tell its people.
    """

    learner: Learner
    settings: LearningSettings
    mode: str = 'pulse'
    home_m: tuple = LEARNING_HOME_M
    start_tolerance_m: float = DEFAULT_START_TOLERANCE_M
    reset_trial_faults: bool = True
    slave: str = 'the slave'       # names in the reasons given
    plant: str = 'the plant'
    host: str = 'the host'
    on_told: Callable[[Trial, TrialResult], None] | None = None
    note: Callable[[str], None] | None = None
    reset_trials: int = 0          # trials that began with a machine put at rest
    canceled: bool = False
    stage: str = 'preparing'       # preparing, trials, saving, enabling (the driver's), done
    _next_start_m: tuple | None = None   # None: the next trial starts from a reset
    _trial: Trial | None = field(default=None, repr=False)
    _program: MotionProgram | None = field(default=None, repr=False)
    _reset: bool = False
    _learned: LearnedFunctions | None = field(default=None, repr=False)
    _fault_reason: str = ''

    @property
    def trial_number(self) -> int:
        return self.learner.trial_count + 1

    @property
    def trial(self) -> Trial | None:
        return self._trial

    @property
    def program(self) -> MotionProgram | None:
        return self._program

    def cancel(self) -> None:
        """Stop after the current step (what is in flight comes back first)."""
        self.canceled = True

    # -- the steps -----------------------------------------------------------------------------
    def start(self, start_tolerance_m: float | None = None):
        """Return the first command; start_tolerance_m as the machine reports it."""
        if start_tolerance_m is not None:
            self.start_tolerance_m = float(start_tolerance_m)
        self.stage = 'trials'
        return self._next()

    def configured(self, ok: bool, reason: str = ''):
        """Take the machine's answer to Configure: refused pulses make an invalid trial."""
        if self.canceled:
            return self._canceled()
        if not ok:
            # Retried once, then skipped; the next starts from a reset machine, as after any
            # invalid trial.
            self._next_start_m = None
            return self._tell(evaluate_trial(
                None, self._trial, self._program, valid=False,
                reason=f"{self.slave} refused the trial's pulse parameters: {reason}"))
        return RunMotion(self._program, self._reset, self.trial_number)

    def configure_lost(self, reason: str):
        """Configure got no answer: the machine is gone, so no trial can run."""
        return self.stop(f"trial {self.trial_number}: {self.slave} did not answer the trial's "
                         f'parameters: {reason}')

    def motion_done(self, outcome: MotionOutcome):
        n = self.trial_number
        if outcome.kind == 'succeeded':
            record, program = outcome.record, self._program
            end = [float(v) for v in program.position_m[-1]]
            fb = [float(record.columns[f'{a}.position_feedback_m'][-1]) for a in AXES]
            # The servo holds the program's end point; the next trial starts there if the
            # machine is there.
            near = all(abs(f - e) <= self.start_tolerance_m for f, e in zip(fb, end))
            self._next_start_m = tuple(end) if near else None
            return self._tell(evaluate_trial(record, self._trial, program))
        # An aborted motion never gives a valid J; what follows depends on why.
        self._next_start_m = None
        if outcome.kind == 'fault':
            if outcome.fault_code in TRIAL_FAULTS and self.reset_trial_faults:
                self._fault_reason = outcome.reason
                return ResetFault(n, outcome.reason)
            return self.stop(f'trial {n} ended in a fault ({outcome.fault_code}: '
                             f'{outcome.fault_reason})', fault_latched=True)
        if outcome.kind == 'lost':
            # Stop, keeping the trials done, rather than skip them all.
            return self.stop(f'trial {n} could not run: {outcome.reason}')
        return self._tell(evaluate_trial(None, self._trial, self._program, valid=False,
                                         reason=outcome.reason))

    def fault_reset(self, ok: bool, refusal: str = ''):
        """Take the answer to ResetFault: the trial is invalid, a retry follows; refused: stop."""
        n = self.trial_number
        if not ok:
            return self.stop(f'the fault of trial {n} was not reset: {refusal}')
        why = self._fault_reason
        text = (f'trial {n} ended in a fault, reset by {self.host}; the trial is invalid (a '
                f'retry follows): {why}')
        self.learner.note(text)
        if self.note is not None:
            self.note(text)
        return self._tell(evaluate_trial(None, self._trial, self._program, valid=False,
                                         reason=f'{why} (fault reset by {self.host})'))

    def stop(self, reason: str, fault_latched: bool = False):
        """
        Stop on the machine's account, keeping what was told: it is not done again.

        fault_latched: a fault the session may not reset holds the machine.
        """
        return Finish(ABORTED, reason, resumable=True, keep_checkpoint=True,
                      fault_latched=fault_latched)

    def friction_state(self, values: dict | None, reason: str = ''):
        if values is None:
            return Finish(ABORTED, f'reading the friction state of {self.plant}: {reason}',
                          keep_checkpoint=True)
        return Save(self._learned, dict(values))

    def saved(self, ok: bool, reason: str = ''):
        if not ok:
            return Finish(ABORTED, f'learned, but {reason}', keep_checkpoint=True)
        self.stage = 'done'
        return Finish(SUCCEEDED)

    # -- inside --------------------------------------------------------------------------------
    def _next(self):
        if self.canceled:
            return self._canceled()
        trial = self.learner.ask()
        if trial is None:
            return self._conclude()
        # The first trial (and any after a failed one) puts the machine at rest at home; the
        # others start where the last one left it.
        start_m = self._next_start_m if self._next_start_m is not None else self.home_m
        self._reset = self._next_start_m is None
        if self._reset:
            self.reset_trials += 1
            if self.reset_trials > 1 and self.note is not None:
                self.note(f'trial {self.trial_number} starts from a reset machine (the last '
                          'one did not end within the start tolerance of its end point, or '
                          'failed)')
        try:
            program = trial_program(trial, self.settings, start_m)
            functions = trial_functions(trial, self.mode)
        except ValueError as exc:
            return Finish(ABORTED, f'trial {self.trial_number}: {exc}', error=exc)
        self._trial, self._program = trial, program
        return Configure(functions, self.mode, float(self.settings.rise_time_s),
                         self.trial_number)

    def _tell(self, result: TrialResult):
        trial = self.learner.ask()
        self.learner.tell(result)
        if self.on_told is not None:
            self.on_told(trial, result)
        return self._next()

    def _conclude(self):
        try:
            self._learned = self.learner.result()
        except LearningError as exc:
            return Finish(ABORTED, f'learning failed: {exc}', error=exc)
        self.stage = 'saving'
        return ReadFrictionState()

    def _canceled(self):
        return Finish(CANCELED, 'canceled')


def learn_offline(settings: LearningSettings, loop, initial: LearnedFunctions | None = None,
                  progress: Callable | None = None, mode: str = 'pulse', *,
                  resets: Collection[int] = (), invalid: Collection[int] = (),
                  history: list | None = None) -> tuple[LearnedFunctions, Learner]:
    """
    Run a whole learning session on a core ``ServoLoop`` (no ROS).

    It is the reference the graph's learning supervisor must agree with, and a quick way to
    study settings.

    resets / invalid replay what interrupted a learning on the machine: trials (numbered
    from 1, retries included) that started from a machine put at rest, and trials that gave
    an invalid result (a fault; the next trial then starts from rest, as the session has
    it). history: a list to which each (trial, result) told is appended.
    """
    if initial is not None:
        settings = relearning_for_mode(settings, mode)
    learner = Learner(settings, channels=default_channels(settings.per_direction),
                      initial=initial)

    def told(trial, result):
        if history is not None:
            history.append((trial, result))
        if progress is not None:
            progress(learner.progress)

    session = LearningSession(learner, settings, mode, on_told=told)
    functions = None
    cmd = session.start()
    while not isinstance(cmd, Finish):
        if isinstance(cmd, Configure):
            functions = cmd.functions
            loop.config.compensation.rise_time_s = cmd.rise_time_s
            cmd = session.configured(True)
        elif isinstance(cmd, RunMotion):
            if cmd.trial in invalid:
                cmd = session.motion_done(MotionOutcome.refused(
                    f'trial {cmd.trial} replayed as invalid'))
            else:
                record = loop.run(cmd.program, mode=mode, functions=functions,
                                  reset_plant=True if cmd.reset or cmd.trial in resets
                                  else None)
                cmd = session.motion_done(MotionOutcome.succeeded(record))
        elif isinstance(cmd, ReadFrictionState):
            cmd = session.friction_state({})
        elif isinstance(cmd, Save):
            cmd = session.saved(True)
        else:   # ResetFault: a core ServoLoop runs without faults
            cmd = session.fault_reset(True)
    if cmd.state != SUCCEEDED:
        raise cmd.error if cmd.error is not None else LearningError(cmd.reason)
    return learner.result(), learner
