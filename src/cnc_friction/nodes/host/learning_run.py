"""
Pulse characteristic parameter learning on the graph (a part the learning supervisor holds).

The core LearningSession decides every step; this carries its commands out through the
other nodes and hands their answers back.
"""
from __future__ import annotations

from collections.abc import Callable
import dataclasses
import datetime as _dt
import os
import time

from std_srvs.srv import Trigger

from .motion_runner import MotionRun
from .. import PLANT, SLAVE, SUPERVISOR
from ..params.ros_params import MODE_PARAMETER, mode_value, pulse_function_values
from ..params.supervisor_params import LEARNING_PREFIX
from ..protocol.messages import ABORTED, CANCELED, EXECUTING, SUCCEEDED
from ...core import params as core_params
from ...core.learning import default_channels, Learner, LearningSettings
from ...core.learning.checkpoint import checkpoint_path, LearningCheckpoint
from ...core.learning.session import (Configure, Finish, LearningSession, MotionOutcome,
                                      ReadFrictionState, ResetFault, RunMotion, Save)
from ...core.learning.settings import relearning_for_mode
from ...core.persistence import save_learned
from ...core.plant import WorktableParams
from ...core.record import AXES

# Slave parameters a learning changes and puts back when it is canceled or fails.
_RESTORED = tuple(pulse_function_values(None)) + (MODE_PARAMETER, 'compensation.rise_time_s')
# The plant's friction state kept with learned functions: what they were learned against.
_FRICTION_NAMES = tuple(n for n in core_params.flatten(WorktableParams())
                        if n.startswith(('x.friction.', 'y.friction.', 'drift.')))


def learning_parameter_values(settings: LearningSettings) -> dict:
    """Return the supervisor's ``learning.*`` parameter values that give ``settings``."""
    return {LEARNING_PREFIX + k: v for k, v in dataclasses.asdict(settings).items()}


def friction_change(before: dict | None, after: dict | None) -> str:
    """Return how the plant's friction parameters differ ('' when equal or not known)."""
    if not before or not after:
        return ''
    return ', '.join(f'{name} {before[name]!r} -> {after[name]!r}' for name in sorted(after)
                     if name in before and before[name] != after[name])


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).strftime('%Y%m%dT%H%M%SZ')


class Learning:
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
        # The plant's friction when the learning started, and how it differed at its end: a
        # drift during a learning leaves functions that fit neither state.
        self.friction_at_start: dict | None = None
        self.friction_changed = ''
        self.checkpoint_ok = True
        self.keep_checkpoint = False
        self.restore: dict | None = None   # slave parameters before the learning
        self.run: MotionRun | None = None     # the current trial's motion
        self.resumed = 0
        self.enabling = False            # saved; the functions go to the slave
        self.started = time.monotonic()

    @property
    def stage(self) -> str:
        return 'enabling' if self.enabling else self.session.stage


class LearningRuns:
    """
    The learning in flight (``current``): its services, its start, every step.

    Takes the node (logging), its parameters, its state, its service clients, its motion
    runner, its kept functions, ``busy_reason()`` and ``slave_state()`` of the node,
    ``reset_monitoring(keep_references)`` and ``on_finished(necessary)``: what the node does
    after a learning ended (its policy; necessary: the end itself says learning is necessary
    again, a friction that changed during it). ``session`` makes learning ids unique across
    restarts.
    """

    def __init__(self, node, params, state, calls, runner, kept, *,
                 busy_reason: Callable[[], str | None],
                 slave_state: Callable[[], dict | None],
                 reset_monitoring: Callable[[bool], None], on_finished: Callable[[bool], None],
                 session: str):
        self._node = node
        self._params = params
        self._state = state
        self._calls = calls
        self._runner = runner
        self._kept = kept
        self._busy_reason = busy_reason
        self._slave_state = slave_state
        self._reset_monitoring = reset_monitoring
        self._on_finished = on_finished
        self._session = session
        self._learnings = 0
        self._learning: Learning | None = None
        # Motion ids of learning trials, oldest first (a dict keeps the order of insertion).
        self._trial_motions: dict[str, None] = {}

    @property
    def current(self) -> Learning | None:
        """Return the learning running, or None."""
        return self._learning

    def is_trial(self, motion_id: str) -> bool:
        """Whether the motion was one of our learning trials."""
        return motion_id in self._trial_motions

    def close(self) -> None:
        """Close the checkpoint, kept on disk: the node goes, a new supervisor resumes it."""
        if self._learning is not None:
            self._learning.checkpoint.close()

    def _progress_fields(self, L: Learning, stage: str | None = None) -> dict:
        """Return the state's fields of the learner's progress (LearningProgress.to_dict)."""
        progress = L.learner.progress
        if stage is None:
            stage = L.stage if L.stage in ('preparing', 'saving', 'enabling') else progress.stage
        return dataclasses.replace(progress, stage=stage, reset_trials=L.session.reset_trials,
                                   notes=progress.notes[-5:]).to_dict()

    # -- learning ---------------------------------------------------------------------------------
    def on_start_learning(self, request, response):
        try:
            reason, text = self.start('start_learning',
                                      warm=self._params['learning.warm_start'])
        except Exception as exc:   # never raise from a service callback
            reason, text = f'internal error: {exc}', ''
        response.success = reason is None
        response.message = text if reason is None else reason
        return response

    def on_cancel_learning(self, request, response):
        L = self._learning
        if L is None:
            response.success = False
            response.message = 'no learning is running'
        elif L.session.canceled:
            response.success = True
            response.message = f'learning {L.id}: cancel already requested'
        else:
            L.session.cancel()
            response.success = True
            response.message = (f'learning {L.id}: stops after the current trial; the '
                                'functions in use stay')
            self._node.get_logger().info(response.message)
            # Something is always in flight (a parameter set, a motion); what comes back
            # next sees the flag. Once saving has begun the learning completes.
        return response

    def start(self, trigger: str, warm: bool) -> tuple[str | None, str]:
        """
        Start a learning: return (reason not started or None, message).

        Checks, a Learner (resumed from the checkpoint when it fits), then the asynchronous chain
        of trials.
        """
        reason = self._busy_reason()
        slave = self._slave_state()
        if reason is None:
            if slave is None:
                reason = f'{SLAVE} has not reported its state yet'
            elif slave.get('fault'):
                f = slave['fault']
                reason = (f"{SLAVE} has a fault latched ({f.get('code')}: {f.get('reason')}); "
                          'reset it first')
            elif slave.get('state') == EXECUTING:
                reason = f"a motion ({slave.get('motion_id')}) is running on {SLAVE}"
        if reason is None:
            reason = self._calls.unavailable('plant_params', 'plant_reset', 'plant_get',
                                             'slave_atomic', 'slave_get')
        if reason is not None:
            return reason, ''
        settings = dataclasses.replace(self._params['learning'])
        problems = settings.validate()
        if problems:
            return 'inconsistent learning settings: ' + '; '.join(problems), ''
        mode = self._params['learning.mode']
        kept = self._kept.kept
        initial = (kept.learned if warm and kept is not None and kept.mode == mode
                   and settings.learner == 'efficient' else None)
        if initial is not None:   # learning.relearning 'by_mode': the mode table's choice
            settings = relearning_for_mode(settings, mode)
        try:
            learner = Learner(settings, default_channels(settings.per_direction), initial)
        except ValueError as exc:
            return str(exc), ''
        path = self._kept.path()
        checkpoint = LearningCheckpoint(checkpoint_path(path), settings, mode, learner.channels,
                                        initial)
        resumed, why = 0, ''
        try:
            if self._params['learning.resume']:
                resumed, why = checkpoint.resume(learner)
            else:
                checkpoint.start()
        except OSError as exc:
            return f'cannot write the checkpoint {checkpoint.path}: {exc}', ''
        self._learnings += 1
        lid = f'{self._session}-L{self._learnings}'
        session = LearningSession(
            learner, settings, mode, reset_trial_faults=self._params['trial_fault_reset'],
            slave=SLAVE, plant=PLANT, host=SUPERVISOR,
            on_told=lambda trial, result: self._told(L, trial, result),
            note=lambda text: self._node.get_logger().warn(f'learning {lid}: {text}'))
        L = Learning(lid, 'relearning' if initial is not None else 'learning', session, path,
                     checkpoint)
        L.resumed = resumed
        self._learning = L
        verb = 'resumed' if resumed else 'started'
        text = (f'{verb} learning {L.id}: {L.kind}, learner {settings.learner}, mode {mode}'
                + (f', {resumed} trials replayed from {checkpoint.path}' if resumed else '')
                + (f' ({trigger})' if trigger != 'start_learning' else ''))
        self._node.get_logger().info(text + (f'; not resumed: {why}' if why and
                                             self._params['learning.resume'] and
                                             why != 'no checkpoint' else ''))
        self._state.publish(state=EXECUTING, task='learning', reason='', learning_id=L.id,
                            learning_kind=L.kind, learning_mode=mode, learner=settings.learner,
                            resumed_trials=resumed, indicators=None, test='', motion_id='',
                            program='', **self._progress_fields(L))
        self._state.publish_diagnostics()
        self._calls.get_parameters('plant_get', _FRICTION_NAMES,
                                   lambda values, why: setattr(L, 'friction_at_start', values))
        self._prepare(L)
        return None, text

    def _prepare(self, L: Learning) -> None:
        """
        Read what the learning changes on the slave, check the plant answers; start the session.

        What the learning changes is put back on cancel or failure. A plant that does not
        answer stops the learning here, before any trial. The first trial starts at the
        session's home (core LEARNING_HOME_M, as in learn_offline), not at the plant's
        initial_position_m: every reset motion sets that to its own start, so a learning
        after a test circle would start where the circle did.
        """
        names = list(_RESTORED) + ['limits.start_tolerance_m']

        def got_slave(values, reason):
            if self._learning is not L:
                return
            if values is None:
                self._finish_session(L, L.session.stop(f'reading {SLAVE} parameters: {reason}'))
                return
            tolerance = values.pop('limits.start_tolerance_m')
            L.restore = {n: v for n, v in values.items() if v is not None}
            why = self._calls.get_parameters('plant_get', ['clock_mode'],
                                             lambda v, r: got_plant(v, r, tolerance))
            if why:
                self._finish_session(L, L.session.stop(why))

        def got_plant(values, reason, tolerance):
            if self._learning is not L:
                return
            if values is None:
                self._finish_session(L, L.session.stop(f'reading {PLANT} parameters: {reason}'))
                return
            self._do(L, L.session.start(start_tolerance_m=float(tolerance or 1.0e-6)))

        why = self._calls.get_parameters('slave_get', names, got_slave)
        if why:
            self._finish_session(L, L.session.stop(why))

    def _do(self, L: Learning, cmd) -> None:
        """
        Carry out the session's command on the graph.

        Its answer goes back to the session, which gives the next command.
        """
        if self._learning is not L:
            return
        S = L.session
        self._state.publish(**self._progress_fields(L))
        if isinstance(cmd, Finish):
            self._finish_session(L, cmd)
        elif isinstance(cmd, Configure):
            values = pulse_function_values(cmd.functions)
            values.update(mode_value(cmd.mode))
            values['compensation.rise_time_s'] = cmd.rise_time_s
            # No answer is no refusal: the slave is gone, so no trial can run.
            why = self._calls.set_slave_parameters(
                values, lambda ok, r: self._answer(L, S.configured, ok, r),
                lambda r: self._answer(L, S.configure_lost, r))
            if why is not None:
                self._finish_session(L, S.stop(why))
        elif isinstance(cmd, RunMotion):
            n, program = cmd.trial, cmd.program
            info = {'learning_id': L.id, 'trial': n, 'stage': S.trial.stage}
            why = self._runner.start(program, f'learning trial {n}',
                                     lambda st, rec, r: self._trial_done(L, st, rec, r), info,
                                     reset=cmd.reset, record=True, task='learning')
            if why is not None:
                self._finish_session(L, S.stop(f'trial {n} could not start: {why}'))
                return
            L.run = self._runner.run
            self._trial_motions[L.run.motion_id] = None
            while len(self._trial_motions) > 200:   # forget the oldest
                del self._trial_motions[next(iter(self._trial_motions))]
        elif isinstance(cmd, ResetFault):
            self._calls.call('slave_reset_fault', Trigger.Request(),
                             lambda r: self._answer(L, S.fault_reset, bool(r.success),
                                                    r.message),
                             lambda why: self._answer(L, S.stop, f'{SLAVE}/reset_fault: {why}'))
        elif isinstance(cmd, ReadFrictionState):
            why = self._calls.get_parameters('plant_get', _FRICTION_NAMES,
                                             lambda v, r: self._answer(L, S.friction_state, v, r))
            if why:
                self._do(L, S.friction_state(None, why))
        elif isinstance(cmd, Save):
            self._save(L, cmd.learned, cmd.friction_state)

    def _answer(self, L: Learning, step, *answer) -> None:
        """Hand an answer to L's session, unless L is over: then it is for nobody."""
        if self._learning is L:
            self._do(L, step(*answer))

    def _trial_done(self, L: Learning, state: str, record, reason: str) -> None:
        """Handle the motion's end, as the session understands it."""
        if self._learning is not L:
            return
        run = L.run
        fault = (run.slave_state or {}).get('fault') if run is not None else None
        if state == SUCCEEDED:
            outcome = MotionOutcome.succeeded(record)
        elif fault:
            outcome = MotionOutcome.fault(fault.get('code'), fault.get('reason'), reason)
        elif run is None or run.lost:
            # The machine did not answer (a node gone, a service down).
            outcome = MotionOutcome.lost(reason)
        else:
            # The slave refused or ended the motion without a fault (e.g. its start check).
            outcome = MotionOutcome.refused(reason)
        self._do(L, L.session.motion_done(outcome))

    def _told(self, L: Learning, trial, result) -> None:
        if L.checkpoint_ok:
            try:
                L.checkpoint.append(trial, result)
            except (OSError, ValueError) as exc:
                L.checkpoint_ok = False   # the learning goes on; only resuming is lost
                self._node.get_logger().error(f'checkpoint {L.checkpoint.path} not written, '
                                              f'this learning cannot be resumed: {exc}')

    def _finish_session(self, L: Learning, fin: Finish) -> None:
        """Handle the end of the session: what it says, with where its trials are kept."""
        if self._learning is not L:
            return
        reason = 'canceled on ~/cancel_learning' if fin.state == CANCELED else fin.reason
        if fin.fault_latched:
            reason += f'; call {SLAVE}/reset_fault'
        if fin.resumable:
            told = L.learner.trial_count
            if L.checkpoint_ok:
                L.keep_checkpoint = True
                reason += (f'; learning stopped after {told} trials, kept in '
                           f'{L.checkpoint.path}: ~/start_learning resumes from there')
            else:
                reason += '; learning stopped (no checkpoint: it cannot be resumed)'
        elif fin.keep_checkpoint:
            L.keep_checkpoint = True
            reason += '; the checkpoint is kept: ~/start_learning replays it without motions'
        self._finish_learning(fin.state, reason)

    def _save(self, L: Learning, learned, friction_state: dict) -> None:
        try:
            if self._state['functions_refused'] and os.path.exists(L.path):
                # The refused file is kept for inspection, under another name.
                aside = f'{L.path}.refused-{_now()}'
                os.replace(L.path, aside)
                self._node.get_logger().warn(f'refused functions file moved to {aside}')
            save_learned(L.path, learned, L.settings, friction_state, L.mode)
            L.friction_changed = friction_change(L.friction_at_start, friction_state)
            kept = self._kept.read(L.path, L.mode)   # in use = what a restart loads
        except (OSError, ValueError) as exc:
            self._do(L, L.session.saved(False, f'{L.path} could not be written: {exc}'))
            return
        L.session.saved(True)
        L.checkpoint.remove()
        self._kept.adopt(kept, L.path)
        L.enabling = True

        def enabled(ok: bool, why: str) -> None:
            if self._learning is not L:
                return
            self._finish_learning(SUCCEEDED, '' if ok else
                                  f'saved to {L.path}, but {SLAVE} refused the functions: '
                                  f'{why}')

        # Figure 6: "enable friction compensation".
        why = self._calls.set_slave_parameters(self._kept.values(kept, True), enabled)
        if why:
            self._finish_learning(SUCCEEDED, f'saved to {L.path}, but not enabled: {why}')

    def _finish_learning(self, state: str, reason: str) -> None:
        L = self._learning
        if L is None:
            return
        self._learning = None
        if state != SUCCEEDED:
            if L.restore:
                # Whatever the trials left on the slave goes back: the functions in use stay.
                log = self._node.get_logger()

                def restored(ok: bool, why: str) -> None:
                    if not ok:
                        log.error(f'{SLAVE} parameters not restored: {why}')
                if self._calls.set_slave_parameters(L.restore, restored):
                    log.error(f'{SLAVE} parameters not restored: service down')
            if not L.keep_checkpoint:
                L.checkpoint.remove()
            else:
                L.checkpoint.close()
        fields = self._progress_fields(
            L, {SUCCEEDED: 'finished', CANCELED: 'canceled'}.get(state, 'failed'))
        # Monitoring starts over: new functions get new references; after a failed
        # relearning the old functions keep theirs and auto_relearn waits for a new majority
        # of bad reversals rather than retrying after every motion.
        self._reset_monitoring(state != SUCCEEDED)
        if state == SUCCEEDED:
            fields.update(learning_necessary=False, last_J_um=dict.fromkeys(AXES))
            if L.friction_changed:
                why = (f'the friction changed during the learning ({L.friction_changed}): the '
                       'functions fit neither state, learning is necessary again')
                reason = f'{reason}; {why}' if reason else why
                fields.update(learning_necessary=True, monitoring_reasons=[why])
        text = (f'learning {L.id} {state} after {L.learner.trial_count} trials '
                f'({time.monotonic() - L.started:.1f} s)' + (f': {reason}' if reason else ''))
        # One call site per severity: rclpy refuses a site whose severity changes.
        if state == ABORTED:
            self._node.get_logger().error(text)
        else:
            self._node.get_logger().info(text)
        self._state.publish(state=state, task='learning', reason=reason, **fields)
        self._state.publish_diagnostics()
        self._on_finished(bool(fields.get('learning_necessary')))
