"""
The friction-model reference of any current feed-forward (the report's residual table).

The plant's own friction models, driven by the command, give the friction current a
feed-forward would need if the axis moved exactly as commanded; issued with the feed-forward's
look-ahead, it is what knowing the friction exactly buys. What it leaves above the
friction-free floor is what the axis does apart from the command (backlash crossing,
presliding while it departs from the command), not the learning's. Not a strict bound:
where the error is not friction alone, a profile tuned on the measured error can do better
(at 500 mm/min a search on the circle itself does; docs/method-beyond.md).

Computed on the core runner with the machine's configuration (the default machine for the
node graph, whose nodes start from the same defaults).
"""
from __future__ import annotations

import copy

import numpy as np

from ..core.friction import model_friction_along_N
from ..core.record import AXES
from ..core.runner import MachineConfig, ServoLoop

BOUND_MODE = 'friction_model_bound'


def friction_model_current_A(program, config: MachineConfig) -> np.ndarray:
    """Return the model friction current along ``program``, samples x axes (A)."""
    ts = program.sample_period_s
    columns = []
    for i, axis in enumerate(AXES):
        force = model_friction_along_N(program.velocity_m_s[:, i], config.plant.axis(axis), ts,
                                       config.plant.substeps)
        # Issued by the controller, so through its nominal force constant.
        columns.append(np.asarray(force) / config.controller.axis(axis).force_constant_N_A)
    return np.column_stack(columns)


def friction_model_bound(program, config: MachineConfig | None = None):
    """Return the servo record of ``program`` with the model friction current fed forward."""
    config = copy.deepcopy(config or MachineConfig())
    table = friction_model_current_A(program, config)
    return ServoLoop(config).run(program, 'feedforward', None, reset_plant=True,
                                 feedforward_A=table)
