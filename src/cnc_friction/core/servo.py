"""The slave computer's servo loop for both axes: program interpolation output in,
current commands out, every sample recorded for the host.

The slave controller node and the core runner both drive this class, one call of
``step`` per servo period, so the graph and the core give the same numbers.
"""
from __future__ import annotations

import numpy as np

from .compensation import AxisCompensator, CompensationParams, PulseFunctions
from .controller import AxisController, ControllerParams
from .record import AXES, AXIS_COLUMNS, Reversal, ServoRecord
from .trajectory import MotionProgram


class ServoController:
    def __init__(self, controller: ControllerParams, compensation: CompensationParams,
                 functions: PulseFunctions | None = None,
                 observer_bandwidth_rad_s: tuple[float, float] = (0.0, 0.0)):
        self.params = controller
        self.ts = controller.sample_period_s
        self.observer_bandwidth_rad_s = tuple(observer_bandwidth_rad_s)
        self.axes = []
        self.comp = []
        self.configure(compensation, functions)
        self.program: MotionProgram | None = None
        self.k = 0
        self._loaded_once = False

    def configure(self, compensation: CompensationParams,
                  functions: PulseFunctions | None = None) -> None:
        """Select the compensation (and its pulse functions) between motions.

        The velocity-loop integrators carry over, as on a machine whose servo never stops;
        the observer exists only in its own mode, so the pulse modes run without it.
        """
        self.compensation = compensation
        dob = self.observer_bandwidth_rad_s if compensation.mode == "dob" else (0.0, 0.0)
        old = self.axes
        self.axes = [AxisController(self.params.axis(a), self.ts, g) for a, g in zip(AXES, dob)]
        for new, prev in zip(self.axes, old):
            new.integral_A = prev.integral_A
            new.current_A = prev.current_A
        if functions is None and self.comp:
            functions = self.comp[0].functions
        prev = self.comp
        self.comp = [AxisCompensator(a, compensation, self.ts, functions) for a in AXES]
        for new, old_c in zip(self.comp, prev):
            new.detector = old_c.detector

    @property
    def functions(self) -> PulseFunctions:
        return self.comp[0].functions

    def load(self, program: MotionProgram, reset: bool = False) -> None:
        """Start executing ``program`` from its first sample; clears the record.

        ``reset`` clears the controller states too (with a plant put at rest)."""
        if abs(program.sample_period_s - self.ts) > 1e-12:
            raise ValueError(f"program sampled at {program.sample_period_s} s, servo period is {self.ts} s")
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
        self._loaded_once = True
        self._log = {f"{a}.{c}": [] for a in AXES for c in AXIS_COLUMNS}
        self._reversals: list[Reversal] = []

    @property
    def finished(self) -> bool:
        return self.program is None or self.k >= len(self.program)

    def step(self, px: float, vx: float, py: float, vy: float) -> tuple[float, float]:
        """One servo period: feedback at sample k in, currents for [k, k+1) out."""
        k = self.k
        out = []
        for i, (fb_p, fb_v) in enumerate(((px, vx), (py, vy))):
            pc, vc, ac = self._pos[i][k], self._vel[i][k], self._acc[i][k]
            comp = self.comp[i]
            vp, pp = comp.update(k, pc)
            if comp.last_reversal is not None and comp.last_reversal[0] == k:
                _, d, a, _, _ = comp.last_reversal
                self._reversals.append(Reversal(AXES[i], k, k * self.ts, d, a))
            cur = self.axes[i].step(pc, vc, ac, fb_p, fb_v, vp, pp)
            a = AXES[i]
            log = self._log
            log[a + ".position_command_m"].append(pc)
            log[a + ".velocity_command_m_s"].append(vc)
            log[a + ".acceleration_command_m_s2"].append(ac)
            log[a + ".position_feedback_m"].append(fb_p)
            log[a + ".velocity_feedback_m_s"].append(fb_v)
            log[a + ".velocity_pulse_m_s"].append(vp)
            log[a + ".position_pulse_m"].append(pp)
            log[a + ".current_command_A"].append(cur)
            out.append(cur)
        self.k = k + 1
        return out[0], out[1]

    def record(self) -> ServoRecord:
        n = self.k
        cols = {name: np.asarray(v, dtype=float) for name, v in self._log.items()}
        return ServoRecord(self.ts, np.arange(n) * self.ts, cols,
                           sorted(self._reversals, key=lambda r: (r.index, r.axis)))
