"""
The worktable plant node: the core ``Worktable`` behind ``joint_states`` / ``current_command``.

The Worktable: amplifiers, ball screws, table, LuGre friction, sensors.

Lock step (``clock_mode: lock_step``): the plant holds feedback sample n (stamp n Ts) until
the command with that stamp arrives, then integrates one servo period with it, measures
sample n + 1 and publishes it at once - as fast as the computer allows, and exactly the
order of the core runner. Idle costs nothing but a heartbeat that republishes the current
sample (unchanged, not re-measured) so late joiners see where the machine is.

Real time (``clock_mode: real_time``): a wall timer at Ts steps the plant with the last
command held (zero once it is older than ``command_timeout_s``: the amplifier's watchdog).

Simulated time is the sample counter times Ts; a reset counts as one period, so every
sample has its own stamp and a slave can tell the sample after a reset from the one before.

``~/reset`` is the simulator's hand on the table, not a machine function: it is refused while
the slave controller reports a motion executing (its latched ``motion_state``), as a real
table cannot be moved under a running servo. A reset drops the held command, so nothing of
the last motion drives the axes afterwards. A non-finite current command is ignored.
"""
from __future__ import annotations

import copy
import time

from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger

from . import CLOCK_MODES, CLOCK_QOS, LATCHED_READER_QOS, LOCK_STEP_QOS, PLANT, run_node, SLAVE
from .params.ros_params import NodeParameters
from .protocol import cdr, messages, stamps
from ..core.plant import Worktable, WorktableParams


# Worktable.set_params takes every physical parameter on the running plant (friction, drift,
# masses, sensors, friction_free); only the integration grid is fixed when it is built.
_STRUCTURAL = ('sample_period_s', 'substeps')


def _live(name: str) -> bool:
    return name not in _STRUCTURAL


class WorktablePlant(Node):
    def __init__(self, **kwargs):
        super().__init__(PLANT, **kwargs)
        p = NodeParameters(self)
        p.add_dataclass('plant', WorktableParams(), read_only=lambda n: not _live(n))
        p.add('clock_mode', 'lock_step', 'lock_step: one period per command, as fast as '
              'possible; real_time: a wall timer at Ts', choices=CLOCK_MODES, read_only=True)
        p.add('initial_position_m', [0.0, 0.0], 'where ~/reset puts the axes at rest [x, y] (m)')
        p.add('heartbeat_period_s', 0.2, 'idle republish period of the current sample '
              '(wall time)', 0.01, 10.0, read_only=True)
        p.add('command_timeout_s', 0.01, 'real_time: a command older than this is dropped '
              'to zero current (amplifier watchdog)', 1.0e-4, 10.0)
        p.add('publish_clock', True, 'publish the simulated time on /clock (disable, or '
              'remap, when several plants share a graph)', read_only=True)
        p.add_check(self._check_position)
        p.add_listener(self._on_parameters)
        p.start()
        self.params = p
        self._plant_names = set(p.ros_names('plant').values())

        # A copy: the Worktable writes into its parameters (set_drift).
        self.worktable = Worktable(copy.deepcopy(p['plant']))
        self._ts_ns = stamps.seconds_to_ns(p['plant'].sample_period_s)
        self._sample_index = 0
        self._feedback = (0.0, 0.0, 0.0, 0.0)
        self._last_publish = 0.0
        self._held = (0.0, 0.0)
        self._held_at = -1.0
        self.stale_commands = 0
        self.refused_commands = 0
        self._slave_executing = ''   # the motion id the slave last reported executing

        # Lock step publishes and takes serialized messages (cdr.feedback_cdr, ...):
        # message objects cost more than the servo step.
        self._pub_state = self.create_publisher(JointState, 'joint_states', LOCK_STEP_QOS)
        self._pub_clock = (self.create_publisher(Clock, '/clock', CLOCK_QOS)
                           if p['publish_clock'] else None)
        self.create_subscription(JointState, 'current_command', self._on_command,
                                 LOCK_STEP_QOS, raw=True)
        self.create_service(Trigger, '~/reset', self._on_reset)
        # The interlock of ~/reset: is the slave executing a motion?
        self._sub_slave = self.create_subscription(String, f'{SLAVE}/motion_state',
                                                   self._on_slave_state, LATCHED_READER_QOS)
        self._lock_step = p['clock_mode'] == 'lock_step'
        self.create_timer(p['heartbeat_period_s'], self._on_heartbeat)
        if not self._lock_step:
            self.create_timer(p['plant'].sample_period_s, self._on_tick)

        self.worktable.reset(tuple(p['initial_position_m']))
        self._measure_and_publish()
        self.get_logger().info(f"worktable ready ({p['clock_mode']}, Ts = "
                               f"{p['plant'].sample_period_s} s)")

    # -- parameters --------------------------------------------------------------------------
    @staticmethod
    def _check_position(proposed) -> str | None:
        pos = proposed.value('initial_position_m')
        if len(pos) != 2:
            return f'initial_position_m: needs 2 values [x, y], got {len(pos)}'
        plant = proposed.group('plant')
        for value, axis in zip(pos, ('x', 'y')):
            ap = plant.axis(axis)
            if not ap.stroke_min_m <= value <= ap.stroke_max_m:
                return (f'initial_position_m: {axis} = {value} m is outside the stroke '
                        f'[{ap.stroke_min_m}, {ap.stroke_max_m}] m')
        return None

    def _on_parameters(self, changed: set) -> None:
        if not any(n in self._plant_names for n in changed):
            return
        # Friction, sensor noise and drift change on the running plant; the structural
        # fields cannot differ (they are read-only).
        self.worktable.set_params(copy.deepcopy(self.params['plant']))

    # -- the servo period ------------------------------------------------------------------
    def _measure_and_publish(self) -> None:
        self._feedback = self.worktable.measure()
        self._publish()

    def _publish(self) -> None:
        stamp_ns = self._sample_index * self._ts_ns
        px, vx, py, vy = self._feedback
        self._pub_state.publish(cdr.feedback_cdr(stamp_ns, px, vx, py, vy))
        if self._pub_clock is not None:
            self._pub_clock.publish(cdr.clock_cdr(stamp_ns))
        self._last_publish = time.monotonic()

    def _step(self, ix: float, iy: float) -> None:
        self.worktable.step(ix, iy)
        self._sample_index += 1
        self._measure_and_publish()

    def _on_command(self, data: bytes) -> None:
        try:
            stamp_ns, (ix, iy) = cdr.read_command_cdr(data)
        except ValueError as exc:
            self.refused_commands += 1
            self.get_logger().warn(f'ignored a current command: {exc}',
                                   throttle_duration_sec=5.0)
            return
        if not self._lock_step:
            self._held = (ix, iy)
            self._held_at = time.monotonic()
            return
        if stamp_ns != self._sample_index * self._ts_ns:
            # A repeat (heartbeat recovery) or an answer to an older sample: not for us.
            self.stale_commands += 1
            return
        self._step(ix, iy)

    def _on_tick(self) -> None:
        age = time.monotonic() - self._held_at
        ix, iy = self._held if age <= self.params['command_timeout_s'] else (0.0, 0.0)
        self._step(ix, iy)

    def _on_heartbeat(self) -> None:
        if time.monotonic() - self._last_publish >= 0.99 * self.params['heartbeat_period_s']:
            self._publish()   # the same sample again: no new noise drawn

    # -- services ----------------------------------------------------------------------------
    def _on_slave_state(self, msg: String) -> None:
        try:
            state = messages.read_json(msg)
        except ValueError:
            return
        self._slave_executing = str(state.get('executing_motion_id') or '')

    def motion_running(self) -> str | None:
        """
        Return the slave's running motion id, or None.

        Also None when the slave is gone: its latched state then speaks for nobody.
        """
        if self._slave_executing and self._sub_slave.get_publisher_count() > 0:
            return self._slave_executing
        return None

    def _on_reset(self, request, response):
        try:
            running = self.motion_running()
            if running is not None:
                response.success = False
                response.message = messages.reset_refusal_running(SLAVE, running)
                return response
            pos = tuple(float(v) for v in self.params['initial_position_m'])
            # Nothing of the last motion drives the reset axes (real time holds commands).
            self._held, self._held_at = (0.0, 0.0), -1.0
            self.worktable.reset(pos)   # at rest, noise re-seeded: repeats the core runner
            self._sample_index += 1     # the reset takes one period: a new, unique stamp
            self._measure_and_publish()
            stamp_ns = self._sample_index * self._ts_ns
            response.success = True
            response.message = messages.reset_answer(stamp_ns, self.params['clock_mode'], pos,
                                                     self._feedback)
        except Exception as exc:   # a service callback reports, it never raises
            response.success = False
            response.message = f'reset failed: {exc}'
        return response

    @property
    def stamp_ns(self) -> int:
        """Stamp of the current (last published) sample."""
        return self._sample_index * self._ts_ns


def main(args=None):
    run_node(WorktablePlant, args)


if __name__ == '__main__':
    main()
