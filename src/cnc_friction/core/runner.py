"""
Closed-loop runner: the worktable plant and the slave's servo loop in one process.

Both are stepped together, in the same order as the node graph in lock step.

Order within servo period k: the plant reports its sensors at t = k Ts, the servo loop
computes the currents, the plant integrates over [k Ts, (k+1) Ts) with them held.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np

from .compensation import CompensationParams, PulseFunctions
from .controller import ControllerParams
from .observer_tuning import observer_bandwidth_rad_s
from .plant import Worktable, WorktableParams
from .record import ServoRecord
from .servo import ServoController
from .trajectory import MotionProgram


@dataclass
class MachineConfig:
    """Everything that defines the emulated machine; the nodes hold the same pieces."""

    plant: WorktableParams = field(default_factory=WorktableParams)
    controller: ControllerParams = field(default_factory=ControllerParams)
    compensation: CompensationParams = field(default_factory=CompensationParams)

    def with_mode(self, mode: str) -> 'MachineConfig':
        c = copy.deepcopy(self)
        c.compensation.mode = mode
        return c


class ServoLoop:
    """
    A plant and a servo controller that persist across motions, as the machine does.

    Friction state, drift and integrators carry over between programs.
    """

    def __init__(self, config: MachineConfig | None = None):
        self.config = config or MachineConfig()
        self.plant = Worktable(copy.deepcopy(self.config.plant))
        self.servo = ServoController(self.config.controller, self.config.compensation,
                                     None, observer_bandwidth_rad_s(self.config))
        self._started = False

    def run(self, program: MotionProgram, mode: str | None = None,
            functions: PulseFunctions | None = None,
            reset_plant: bool | None = None, feedforward_A=None) -> ServoRecord:
        """
        Execute ``program``.

        By default the machine starts at rest at the program's start the first time and
        continues from where it is afterwards. ``feedforward_A`` (samples x axes), in a
        feed-forward mode: the current table to issue instead of the learned profile.
        """
        comp = copy.deepcopy(self.config.compensation)
        if mode is not None:
            comp.mode = mode
        self.servo.configure(comp, functions)
        reset = bool(reset_plant or (reset_plant is None and not self._started))
        if reset:
            self.plant.reset(program.start_position_m)
        self._started = True
        servo = self.servo
        servo.load(program, reset=reset)
        if feedforward_A is not None:
            for i, comp in enumerate(servo.comp):
                comp.issue(np.asarray(feedforward_A)[:, i])
        measure, step, sstep = self.plant.measure, self.plant.step, servo.step
        for _ in range(len(program)):
            px, vx, py, vy = measure()
            ix, iy = sstep(px, vx, py, vy)
            step(ix, iy)
        return servo.record()


def run_motion(program: MotionProgram, config: MachineConfig | None = None,
               mode: str = 'none', functions: PulseFunctions | None = None,
               friction_free: bool = False) -> ServoRecord:
    """One motion on a fresh machine starting at rest at the program's start point."""
    config = copy.deepcopy(config or MachineConfig())
    if friction_free:
        config.plant.friction_free = True
    return ServoLoop(config).run(program, mode, functions, reset_plant=True)
