"""
The slave computer's servo loop for both axes.

Program interpolation output in, current commands out, every sample recorded for the host.

The slave controller node and the core runner both drive this class, one call of
``step`` per servo period, so the graph and the core give the same numbers.

With ``safety`` (core/safety.py) the loop also fails safe: a latched fault aborts the
program, a controlled stop (or, without usable feedback, an immediate one) runs instead,
and the amplifiers switch off; while no fault happens the numbers are those without it.
"""
from __future__ import annotations

import numpy as np

from . import modes
from .compensation import AxisCompensator, CompensationParams, PulseFunctions
from .controller import AxisController, ControllerParams
from .record import AXES, AXIS_COLUMNS, Reversal, ServoRecord
from .safety import (ControlledStop, CURRENT_SATURATION, Fault, FaultMonitor, FOLLOWING_ERROR,
                     SafetyParams)
from .trajectory import MotionProgram


def observer_bandwidths_rad_s(mode: str, controller: ControllerParams,
                              designed_rad_s: tuple[float, float]) -> tuple[float, float]:
    """
    Return the observer bandwidth per axis that ``mode`` runs with (0: no observer).

    ``designed_rad_s`` is the design rule's (observer_tuning.observer_bandwidth_rad_s); the
    paper's observer has one calibrated bandwidth, from the controller's parameters.
    """
    observer = modes.mode(mode).observer
    if observer == modes.OBSERVER_DESIGNED:
        return tuple(designed_rad_s)
    if observer == modes.OBSERVER_PAPER:
        return (controller.observer.paper_bandwidth_rad_s,) * 2
    return (0.0, 0.0)


class ServoController:
    def __init__(self, controller: ControllerParams, compensation: CompensationParams,
                 functions: PulseFunctions | None = None,
                 observer_bandwidth_rad_s: tuple[float, float] = (0.0, 0.0),
                 safety: SafetyParams | None = None):
        self.params = controller
        self.ts = controller.sample_period_s
        self.observer_bandwidth_rad_s = tuple(observer_bandwidth_rad_s)
        self.axes = []
        self.comp = []
        self.configure(compensation, functions)
        self.program: MotionProgram | None = None
        self.k = 0
        self._loaded_once = False
        # None: no fault rules at all, so the fault-free loop is the plain one.
        self.safety = safety
        self.monitor = FaultMonitor(safety, self.ts) if safety is not None else None
        self._clear_abort()

    def configure(self, compensation: CompensationParams,
                  functions: PulseFunctions | None = None) -> None:
        """
        Select the compensation (and its pulse functions) between motions.

        The velocity-loop integrators carry over, as on a machine whose servo never stops;
        the observer exists only in the modes that use it (core/modes.py), so the pulse modes
        and the plain feed-forward run without it.
        """
        self.compensation = compensation
        dob = observer_bandwidths_rad_s(compensation.mode, self.params,
                                        self.observer_bandwidth_rad_s)
        old = self.axes
        self.axes = [AxisController(self.params.axis(a), self.ts, g) for a, g in zip(AXES, dob)]
        for new, prev in zip(self.axes, old):
            new.integral_A = prev.integral_A
            new.current_A = prev.current_A
        if functions is None and self.comp:
            functions = self.comp[0].functions
        prev = self.comp
        self.comp = [AxisCompensator(a, compensation, self.ts, functions) for a in AXES]
        for i, (new, old_c) in enumerate(zip(self.comp, prev)):
            new.detector = old_c.detector
            new.feedforward_end_A = old_c.feedforward_end_A
            if getattr(self, 'program', None) is not None and self.k == 0:
                # Configured between load and the first sample: plan the program anew.
                new.prepare(*self._plan_inputs(i), start_A=old_c.feedforward_start_A)
        self._imax = tuple(ax.imax for ax in self.axes)

    @property
    def functions(self) -> PulseFunctions:
        return self.comp[0].functions

    def load(self, program: MotionProgram, reset: bool = False) -> None:
        """
        Start executing ``program`` from its first sample; clears the record.

        ``reset`` clears the controller states too (with a plant put at rest).
        """
        if self.fault is not None:
            raise ValueError(f'fault latched ({self.fault.code}: {self.fault.reason}); '
                             'reset it before loading a program')
        if abs(program.sample_period_s - self.ts) > 1e-12:
            raise ValueError(f'program sampled at {program.sample_period_s} s, '
                             f'servo period is {self.ts} s')
        self.program = program
        self.k = 0
        p = program.position_m
        self._pos = (p[:, 0].tolist(), p[:, 1].tolist())
        self._vel = (program.velocity_m_s[:, 0].tolist(), program.velocity_m_s[:, 1].tolist())
        self._acc = (program.acceleration_m_s2[:, 0].tolist(),
                     program.acceleration_m_s2[:, 1].tolist())
        if reset:
            for ax in self.axes:
                ax.reset()
        # The detectors remember the last direction across programs: a program that starts
        # against the previous motion starts with a reversal, as the friction sees it.
        if reset or not self._loaded_once:
            for i, c in enumerate(self.comp):
                c.reset(self._pos[i][0])
        for i, c in enumerate(self.comp):
            c.prepare(*self._plan_inputs(i))
        self._loaded_once = True
        self._log = {f'{a}.{c}': [] for a in AXES for c in AXIS_COLUMNS}
        self._reversals: list[Reversal] = []
        self._clear_abort()

    def _plan_inputs(self, i: int) -> tuple:
        """Axis i's position and acceleration commands, what the feed-forward is planned on."""
        return self.program.position_m[:, i], self.program.acceleration_m_s2[:, i]

    @property
    def finished(self) -> bool:
        """Return whether the program is done, or it was aborted and the amplifiers are off."""
        if self._aborted:
            return not self._amplifiers_enabled
        return self.program is None or self.k >= len(self.program)

    def step(self, px: float, vx: float, py: float, vy: float) -> tuple[float, float]:
        """One servo period: feedback at sample k in, currents for [k, k+1) out."""
        if self.monitor is None:
            return self._step_program(px, vx, py, vy)
        return self._step_safe(px, vx, py, vy)

    def _step_program(self, px: float, vx: float, py: float, vy: float) -> tuple[float, float]:
        """Sample k of the program: the plain servo loop, unchanged by the safety layer."""
        k = self.k
        out = []
        for i, (fb_p, fb_v) in enumerate(((px, vx), (py, vy))):
            pc, vc, ac = self._pos[i][k], self._vel[i][k], self._acc[i][k]
            comp = self.comp[i]
            vp, pp = comp.update(k, pc)
            if comp.last_reversal is not None and comp.last_reversal[0] == k:
                _, d, a, _, _ = comp.last_reversal
                self._reversals.append(Reversal(AXES[i], k, k * self.ts, d, a))
            iff = comp.feedforward_current_A(k)
            cur = self.axes[i].step(pc, vc, ac, fb_p, fb_v, vp, pp, iff)
            a = AXES[i]
            log = self._log
            log[a + '.position_command_m'].append(pc)
            log[a + '.velocity_command_m_s'].append(vc)
            log[a + '.acceleration_command_m_s2'].append(ac)
            log[a + '.position_feedback_m'].append(fb_p)
            log[a + '.velocity_feedback_m_s'].append(fb_v)
            log[a + '.velocity_pulse_m_s'].append(vp)
            log[a + '.position_pulse_m'].append(pp)
            log[a + '.current_command_A'].append(cur)
            log[a + '.current_feedforward_A'].append(iff)
            out.append(cur)
        self.k = k + 1
        return out[0], out[1]

    def rows(self, start: int, stop: int) -> np.ndarray:
        """
        Return samples start..stop-1 as rows [k, then AXIS_COLUMNS for x, then for y].

        These are the blocks the slave streams to the host, without rebuilding the whole record.
        """
        out = np.empty((stop - start, 1 + len(AXES) * len(AXIS_COLUMNS)))
        out[:, 0] = np.arange(start, stop)
        j = 1
        for a in AXES:
            for c in AXIS_COLUMNS:
                out[:, j] = self._log[f'{a}.{c}'][start:stop]
                j += 1
        return out

    def record(self) -> ServoRecord:
        n = self.k
        cols = {name: np.asarray(v, dtype=float) for name, v in self._log.items()}
        return ServoRecord(self.ts, np.arange(n) * self.ts, cols,
                           sorted(self._reversals, key=lambda r: (r.index, r.axis)))

    # -- safety: fault latch, controlled stop, amplifiers off -------------------------------
    @property
    def fault(self) -> Fault | None:
        """Return the latched fault, or None."""
        return self.monitor.fault if self.monitor is not None else None

    @property
    def aborted(self) -> bool:
        """Return whether a fault ended the program (True after a reset until the next load)."""
        return self._aborted

    @property
    def amplifiers_enabled(self) -> bool:
        return self._amplifiers_enabled

    @property
    def stopping(self) -> bool:
        """Aborted and still braking or holding with the amplifiers on."""
        return self._aborted and self._amplifiers_enabled

    @property
    def controlled_stop(self) -> ControlledStop | None:
        return self._stop

    def emergency_stop(self, reason: str) -> Fault:
        """Latch an emergency stop; the next ``step`` starts the controlled stop."""
        if self.monitor is None:
            # An e-stop must work with the safety layer off too: default rules from here on.
            self.safety = SafetyParams()
            self.monitor = FaultMonitor(self.safety, self.ts)
        fault = self.monitor.emergency_stop(reason, self.k)
        self._abort()
        return fault

    def report_stale_feedback(self, periods: int) -> Fault | None:
        """
        Take the node's measure of the feedback's age in servo periods (0 = fresh).

        Past the limit the amplifiers are off at once (``amplifiers_enabled`` turns False now, so
        the node can send zero currents without waiting for a sample).
        """
        if self.monitor is None:
            return None
        fault = self.monitor.report_stale_feedback(periods, self.k)
        if fault is not None:
            self._abort()
            if self.monitor.sample_fault is not None and self._amplifiers_enabled:
                # Stale during a controlled stop: it cannot brake without feedback either.
                self._power_off()
        return fault

    def reset_fault(self) -> str | None:
        """
        Clear the latched fault; return the reason when refused.

        Only a machine at rest with the amplifiers off is re-armed, and only once the cause is
        gone.
        """
        if self.fault is None:
            return None
        if self._amplifiers_enabled:
            return (f'reset refused ({self.fault.code} latched): the controlled stop is still '
                    'running (amplifiers on)')
        return self.monitor.reset()

    def _clear_abort(self) -> None:
        self._aborted = False
        self._abort_fault: Fault | None = None
        self._amplifiers_enabled = True
        self._off_logged = False
        self._stop: ControlledStop | None = None
        self._stop_j = 0
        self._stop_axes = None

    def _abort(self) -> None:
        """End the program here; the stop is built at the next step from what it brings."""
        if self._aborted:
            return
        self._aborted = True
        self._abort_fault = self.monitor.fault
        if self.program is None or self.k >= len(self.program):
            # Idle: nothing was ever commanded, or the program ended at rest and nothing
            # steps the servo until the next one. Nothing to brake: amplifiers off now,
            # and the finished program's record stays as it was.
            self._power_off()
            self._off_logged = True
        elif self._abort_fault.stop_category == 0:
            self._power_off()

    def _power_off(self) -> None:
        self._amplifiers_enabled = False
        # Powered down: integrators and observers start from zero when re-armed, and the
        # reversal detectors from the next program's start.
        for ax in self.axes:
            ax.reset()
        self._stop_axes = None
        self._loaded_once = False
        self.monitor.clear_current_runs()

    def _last_command(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """(position, velocity) last sent to the axes; the program's start before any."""
        log = self._log
        if self.k == 0:
            return (self._pos[0][0], self._pos[1][0]), (0.0, 0.0)
        return ((log['x.position_command_m'][-1], log['y.position_command_m'][-1]),
                (log['x.velocity_command_m_s'][-1], log['y.velocity_command_m_s'][-1]))

    def _make_stop(self, px: float, vx: float, py: float, vy: float) -> ControlledStop:
        if self._abort_fault.code in (FOLLOWING_ERROR, CURRENT_SATURATION):
            # The axis is not where the command is: brake from where it is and how fast it
            # moves, or the position loop would first chase the command at full current.
            return ControlledStop((px, py), (vx, vy), self.safety, self.ts, offset=0)
        p, v = self._last_command()
        return ControlledStop(p, v, self.safety, self.ts, offset=1 if self.k > 0 else 0)

    def _step_safe(self, px: float, vx: float, py: float, vy: float) -> tuple[float, float]:
        if not self._aborted:
            mon = self.monitor
            if mon.fault is None:
                k = self.k
                # Before the currents: a bad sample must not produce any.
                if mon.check_feedback_xy(k, self._pos[0][k], self._pos[1][k],
                                         px, vx, py, vy) is None:
                    out = self._step_program(px, vx, py, vy)
                    lx, ly = self._imax
                    if mon.check_current_xy(k, out[0], out[1], lx, ly) is not None:
                        # Within the limit and computed already: these currents go out, the
                        # stop starts next sample from the feedback that sample brings.
                        self._abort()
                    return out
            self._abort()
        return self._step_stop(px, vx, py, vy)

    def _step_stop(self, px: float, vx: float, py: float, vy: float) -> tuple[float, float]:
        """
        Run a sample of the stop: brake and hold under control, then amplifiers off.

        Amplifiers off is one logged sample with zero currents; after that only the fault
        conditions update.
        """
        mon = self.monitor
        k = self.k
        if self._off_logged:
            mon.check_feedback(k, None, (px, py), (vx, vy))
            return 0.0, 0.0
        hold = None
        if self._amplifiers_enabled:
            if self._stop is None:
                self._stop = self._make_stop(px, vx, py, vy)
                # Pulses and the observer off: plain PI on the commanded stop, keeping the
                # integrators and the current the loop has now.
                self._stop_axes = []
                for a, ax in zip(AXES, self.axes):
                    sa = AxisController(self.params.axis(a), self.ts, 0.0)
                    sa.integral_A, sa.current_A = ax.integral_A, ax.current_A
                    self._stop_axes.append(sa)
            s = self._stop.sample(self._stop_j)
            hold = s.position_m
            if s.amplifiers_enabled:
                # The stop is watched by the same rules; if it fails, power off at once.
                mon.check_feedback(k, s.position_m, (px, py), (vx, vy))
                if mon.sample_fault is None:
                    p, v, acc = s.position_m, s.velocity_m_s, s.acceleration_m_s2
                    out = (self._stop_axes[0].step(p[0], v[0], acc[0], px, vx),
                           self._stop_axes[1].step(p[1], v[1], acc[1], py, vy))
                    mon.check_current(k, out, self._imax)
                    if mon.sample_fault is None:
                        self._log_stop_sample(p, v, acc, (px, py), (vx, vy), out)
                        self._stop_j += 1
                        self.k = k + 1
                        return out
        if hold is None:
            hold = self._last_command()[0]
        self._power_off()
        zero = (0.0, 0.0)
        self._log_stop_sample(hold, zero, zero, (px, py), (vx, vy), zero)
        self._off_logged = True
        self.k = k + 1
        mon.check_feedback(k, None, (px, py), (vx, vy))
        return 0.0, 0.0

    def _log_stop_sample(self, position_m, velocity_m_s, acceleration_m_s2, feedback_m,
                         feedback_m_s, current_A) -> None:
        log = self._log
        for i, a in enumerate(AXES):
            log[a + '.position_command_m'].append(position_m[i])
            log[a + '.velocity_command_m_s'].append(velocity_m_s[i])
            log[a + '.acceleration_command_m_s2'].append(acceleration_m_s2[i])
            log[a + '.position_feedback_m'].append(feedback_m[i])
            log[a + '.velocity_feedback_m_s'].append(feedback_m_s[i])
            log[a + '.velocity_pulse_m_s'].append(0.0)
            log[a + '.position_pulse_m'].append(0.0)
            log[a + '.current_command_A'].append(current_A[i])
            log[a + '.current_feedforward_A'].append(0.0)
