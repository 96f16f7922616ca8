"""The machine an experiment runs on: the core runner in this process, or the node graph.

Both offer the same few operations, so the paper's experiments are written once
(experiments/paper.py) and the graph and the core can be checked against each other.
"""
from __future__ import annotations

import copy
import time

from ..core.indicators import motion_indicators
from ..core.learning import LearningSettings, OnlineMonitor
from ..core.learning.trials import learn_offline
from ..core.runner import MachineConfig, ServoLoop
from ..core.trajectory import MotionProgram

MONITORING_TIME_S = 0.2


def indicators_for(record, program: MotionProgram, monitoring_time_s: float = MONITORING_TIME_S):
    """The eight indicators with the contour error the motion calls for."""
    md = program.metadata
    if md.get("motion") == "circle" or "radius_m" in md:
        return motion_indicators(record, monitoring_time_s, contour="circle",
                                 center_m=tuple(md.get("center_m", (0.0, 0.0))),
                                 radius_m=md["radius_m"])
    if md.get("motion") == "s_curve":
        return motion_indicators(record, monitoring_time_s, contour=None)
    return motion_indicators(record, monitoring_time_s, contour="path")


class CoreMachine:
    """The emulated machine without ROS: a persisting ServoLoop (plus a friction-free twin)."""

    name = "core"

    def __init__(self, config: MachineConfig | None = None):
        self.config = copy.deepcopy(config or MachineConfig())
        self.loop = ServoLoop(self.config)
        free = copy.deepcopy(self.config)
        free.plant.friction_free = True
        self.free_loop = ServoLoop(free)

    def run(self, program, mode="none", functions=None, friction_free=False):
        """(record, indicators) of ``program`` from rest at its start, noise re-seeded."""
        loop = self.free_loop if friction_free else self.loop
        record = loop.run(program, mode, functions, reset_plant=True)
        return record, indicators_for(record, program)

    def learn(self, settings: LearningSettings, initial=None, mode="pulse", progress=None):
        t0 = time.perf_counter()
        learned, learner = learn_offline(settings, self.loop, initial, progress, mode)
        return learned, {"learner": settings.learner, "trials": learned.trial_count,
                         "machine_time_s": learned.machine_time_s,
                         "wall_time_s": time.perf_counter() - t0, "notes": list(learned.notes)}

    def set_friction_scale(self, coulomb_scale: float) -> None:
        drift = copy.deepcopy(self.loop.plant.params.drift)
        drift.step_coulomb_scale = float(coulomb_scale)
        self.loop.plant.set_drift(drift)

    def close(self) -> None:
        pass


__all__ = ["CoreMachine", "indicators_for", "MONITORING_TIME_S", "OnlineMonitor"]
