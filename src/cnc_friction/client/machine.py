"""
The machine an experiment runs on: the core runner in this process, or the node graph.

Both offer the same few operations, so the paper's experiments are written once
(experiments/paper.py) and the graph and the core can be checked against each other.
"""
from __future__ import annotations

import copy
import dataclasses
import os
import time

from ..core import params
from ..core.compensation import control_fields
from ..core.contour import contour_of
from ..core.indicators import motion_indicators
from ..core.learning import LearningProgress, LearningSettings
from ..core.learning.session import learn_offline
from ..core.persistence import save_learned
from ..core.runner import MachineConfig, ServoLoop
from ..core.trajectory import MotionProgram

MONITORING_TIME_S = LearningSettings().monitoring_time_s   # the core's default T_m


def indicators_for(record, program: MotionProgram, monitoring_time_s: float = MONITORING_TIME_S):
    """Return the eight indicators with the contour error the motion calls for (core.contour)."""
    contour, center, radius = contour_of(program.metadata)
    return motion_indicators(record, monitoring_time_s, contour=contour, center_m=center,
                             radius_m=radius)


def machine_changes(config: MachineConfig | None) -> dict:
    """Return the dotted names and values in which ``config`` differs from the default machine."""
    return {} if config is None else params.differences(config, MachineConfig())


class CoreMachine:
    """The emulated machine without ROS: a persisting ServoLoop (plus a friction-free twin)."""

    name = 'core'

    def __init__(self, config: MachineConfig | None = None):
        self.config = copy.deepcopy(config or MachineConfig())
        self.loop = ServoLoop(self.config)
        free = copy.deepcopy(self.config)
        free.plant.friction_free = True
        self.free_loop = ServoLoop(free)

    def run(self, program, mode='none', functions=None, friction_free=False):
        """(record, indicators) of ``program`` from rest at its start, noise re-seeded."""
        loop = self.free_loop if friction_free else self.loop
        record = loop.run(program, mode, functions, reset_plant=True)
        return record, indicators_for(record, program)

    def learn(self, settings: LearningSettings, initial=None, mode='pulse', progress=None):
        t0 = time.perf_counter()
        learned, learner = learn_offline(settings, self.loop, initial, progress, mode)
        return learned, {'learner': settings.learner, 'trials': learned.trial_count,
                         'machine_time_s': learned.machine_time_s,
                         'wall_time_s': time.perf_counter() - t0, 'notes': list(learned.notes)}

    def set_control_parameters(self, control: str, values) -> None:
        """Give a control's law (core/controls.py) its parameters, as the slave's are set."""
        fields = control_fields(control, values)
        for loop in (self.loop, self.free_loop):
            loop.config.compensation = dataclasses.replace(loop.config.compensation,
                                                           **copy.deepcopy(fields))

    def set_friction_scale(self, coulomb_scale: float) -> None:
        drift = copy.deepcopy(self.loop.plant.params.drift)
        drift.step_coulomb_scale = float(coulomb_scale)
        self.loop.plant.set_drift(drift)

    def set_plant_parameters(self, values: dict) -> None:
        """
        Change the running plant (core WorktableParams dotted names), as the plant node does.

        Friction-free twin included, except its friction_free flag; ValueError on a bad name.
        """
        for loop in (self.loop, self.free_loop):
            plant = loop.plant
            plant.set_params(params.replace(plant.params, dict(values)))

    def close(self) -> None:
        pass


__all__ = ['CoreMachine', 'GraphMachine', 'indicators_for', 'machine_changes',
           'MONITORING_TIME_S']


class GraphMachine:
    """
    The node graph as the machine.

    Motions through GraphClient.run_motion, learning by the learning supervisor (its
    ~/start_learning), friction changes as plant parameters.

    ``bring_up=True`` starts the embedded one-process graph (lock step) and owns it, as the
    machine ``config`` describes (its differences from the defaults become node parameters,
    so the graph and ``CoreMachine(config)`` are the same machine).
    """

    name = 'graph'

    def __init__(self, namespace: str = '', bring_up: bool = True, timeout_s: float = 20.0,
                 functions_dir: str | None = None, config: MachineConfig | None = None):
        import tempfile

        from . import graph as graph_mod
        # Learned functions go to functions_dir (one file per pulse kind), not the user's
        # home: an experiment should not change what a machine keeps.
        self.functions_dir = functions_dir or tempfile.mkdtemp(prefix='cnc_friction-')
        # What the core-side references (the friction-model bound) compute with.
        self.config = copy.deepcopy(config or MachineConfig())
        self._graph = graph_mod.bring_up(
            namespace=namespace,
            parameter_overrides_by_node=graph_mod.machine_config_overrides(self.config),
        ) if bring_up else None
        self.client = graph_mod.GraphClient(namespace)
        self.client.wait_for_graph(timeout_s)
        self._relearnings = 0

    def run(self, program, mode='none', functions=None, friction_free=False):
        if friction_free:
            self.client.set_plant_parameters({'friction_free': True})
        try:
            record, _ = self.client.run_motion(program, mode, functions, reset=True)
        finally:
            if friction_free:
                self.client.set_plant_parameters({'friction_free': False})
        # The indicators from the same core function as CoreMachine, from the record the
        # slave streamed (the monitor computed the same; the graph tests compare both).
        return record, indicators_for(record, program)

    def learn(self, settings: LearningSettings, initial=None, mode='pulse', progress=None):
        """
        Learn on the supervisor: settings and mode as its parameters.

        Warm start from ``initial`` when it is given: written to a functions file of its own
        that the supervisor then keeps, so that it relearns from exactly these functions (as
        CoreMachine does), whatever it learned last.
        """
        from ..nodes.learning_supervisor import learning_parameter_values
        values = learning_parameter_values(settings)
        values['learning.mode'] = mode
        values['learning.warm_start'] = initial is not None
        path = os.path.join(self.functions_dir, f'learned_{mode}.json')
        if initial is not None:
            self._relearnings += 1
            path = os.path.join(self.functions_dir, f'relearned_{mode}_{self._relearnings}.json')
            save_learned(path, initial, settings, {}, mode, learned_at='initial')
        values['functions_file'] = path
        self.client.set_parameters('learning_supervisor', values)
        t0 = time.perf_counter()
        ok, why = self.client.start_learning()
        if not ok:
            raise RuntimeError(f'learning refused: {why}')
        state = self.client.wait_learning(timeout_s=3600.0, on_progress=(
            None if progress is None else lambda s: progress(LearningProgress.from_dict(s))))
        if state.get('state') != 'SUCCEEDED':
            raise RuntimeError(f"learning ended {state.get('state')}: {state.get('reason')}")
        learned = self.client.learned_functions()
        return learned, {'learner': settings.learner, 'trials': learned.trial_count,
                         'machine_time_s': learned.machine_time_s,
                         'wall_time_s': time.perf_counter() - t0, 'notes': list(learned.notes)}

    def set_control_parameters(self, control: str, values) -> None:
        """Set a control's law's parameters on the slave (compensation.<control>.*, _y.*)."""
        flat = {}
        for field, v in control_fields(control, values).items():
            if isinstance(v, bool):
                flat[f'compensation.{field}'] = v
            else:
                flat.update({f'compensation.{field}.{k}': x
                             for k, x in dataclasses.asdict(v).items()})
        self.client.set_parameters('slave_controller', flat)

    def set_friction_scale(self, coulomb_scale: float) -> None:
        self.client.set_plant_parameters({'drift.step_coulomb_scale': float(coulomb_scale)})

    def set_plant_parameters(self, values: dict) -> None:
        self.client.set_plant_parameters(dict(values))

    def close(self) -> None:
        self.client.close()
        if self._graph is not None:
            self._graph.shutdown()
