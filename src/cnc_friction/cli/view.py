"""
``view``: a running graph live in Foxglove, through foxglove-sdk's WebSocket server.

A node of its own listens to the slave's sample and reversal streams, the monitor's
indicators and the supervisor's state, and logs JSON messages on Foxglove channels (one
message per servo sample on the sample channels). People read µm, mm/s and mm/s^2 there,
with the unit in every field name. docs/foxglove/cnc_friction_layout.json arranges them.

Time: every message is stamped on one clock, the machine's: a motion's samples are laid out
Ts apart from where the previous motion ended (or from the wall clock for the first one), so
a lock-step motion that runs five times faster than real time still plots at its true pace;
the other channels take the machine time of the latest sample.
"""
from __future__ import annotations

import math
import signal
import time

from .common import CliError, eprint, usage_error
from ..core.strict_json import finite_or_none

DEFAULT_PORT = 8765
LOOPBACK = '127.0.0.1'
UM = 1e6
MM = 1e3

# Channel -> (JSON schema title, properties: name -> JSON type).
_NUMBER, _STRING, _INT = {'type': 'number'}, {'type': 'string'}, {'type': 'integer'}
AXIS_FIELDS = {
    'motion_id': _STRING, 'k': _INT, 'time_s': _NUMBER,
    'position_command_um': _NUMBER, 'position_feedback_um': _NUMBER,
    'tracking_error_um': _NUMBER, 'velocity_command_mm_s': _NUMBER,
    'velocity_feedback_mm_s': _NUMBER, 'velocity_pulse_mm_s': _NUMBER,
    'position_pulse_um': _NUMBER, 'current_command_A': _NUMBER,
    'current_feedforward_A': _NUMBER,
}
CHANNELS = {
    '/x/servo': ('cnc_friction.AxisSample', AXIS_FIELDS),
    '/y/servo': ('cnc_friction.AxisSample', AXIS_FIELDS),
    '/contour': ('cnc_friction.ContourSample', {
        'motion_id': _STRING, 'k': _INT, 'time_s': _NUMBER, 'contour_error_um': _NUMBER}),
    '/circle_polar': ('cnc_friction.PolarPoint', {
        'motion_id': _STRING, 'k': _INT, 'angle_deg': _NUMBER, 'radial_error_um': _NUMBER,
        'x_display_um': _NUMBER, 'y_display_um': _NUMBER}),
    '/circle_polar_reference': ('cnc_friction.PolarPoint', {
        'motion_id': _STRING, 'angle_deg': _NUMBER, 'radial_error_um': _NUMBER,
        'x_display_um': _NUMBER, 'y_display_um': _NUMBER}),
    '/reversals': ('cnc_friction.ReversalIndicators', {}),
    '/indicators': ('cnc_friction.MotionIndicators', {}),
    '/learning': ('cnc_friction.LearningProgress', {
        'state': _STRING, 'task': _STRING, 'stage': _STRING, 'learning_id': _STRING,
        'fraction_done': _NUMBER, 'percent_done': _NUMBER, 'trial_count': _INT,
        'expected_trials': _INT, 'reverse_acceleration_mm_s2': _NUMBER,
        'last_J_x_um': _NUMBER, 'last_J_y_um': _NUMBER}),
}
# Every Nth sample on the polar trace: a revolution of thousands of points is plenty.
POLAR_EVERY = 10
REFERENCE_POINTS = 180


def add_arguments(sub) -> list:
    p = sub.add_parser(
        'view', help='live view for Foxglove (WebSocket server) over a running graph',
        description='Serve the running graph live to Foxglove on ws://127.0.0.1:PORT: per '
                    'axis command, feedback and tracking error, the contour error, the '
                    'pulse and the current command, the per-reversal indicators and J, '
                    'learning progress, and the current circle as a magnified radial-error '
                    'trace. Open Foxglove, connect to the URL, import '
                    'docs/foxglove/cnc_friction_layout.json. Ctrl-C stops.')
    p.add_argument('--port', type=int, default=DEFAULT_PORT,
                   help=f'WebSocket port on the loopback address (default {DEFAULT_PORT}; '
                        '0: any free port, printed)')
    p.add_argument('--namespace', default='', help="the graph's namespace")
    p.add_argument('--every', type=int, default=1,
                   help='log every Nth servo sample (default 1: all)')
    p.add_argument('--polar-reference-um', type=float, default=20.0,
                   help='radius of the reference circle of the radial-error trace, in µm of '
                        'error (default 20): the trace is this plus the radial error')
    p.add_argument('--duration-s', type=float, default=0.0,
                   help='stop after this long (default 0: until Ctrl-C)')
    p.set_defaults(func=cmd_view)
    return [p]


def _schema(title: str, properties: dict) -> dict:
    return {'title': title, 'type': 'object', 'properties': dict(properties)}


class LiveView:
    """The ROS side (subscriptions) and the Foxglove side (server, channels) of ``view``."""

    def __init__(self, context, namespace: str = '', port: int = DEFAULT_PORT, every: int = 1,
                 polar_reference_um: float = 20.0):
        import foxglove
        from rclpy.node import Node
        from std_msgs.msg import Float64MultiArray, String

        from .. import nodes
        from ..core.record_assembly import SAMPLE_COLUMNS
        from ..nodes.protocol import messages, tables

        self._messages = messages
        self._tables = tables
        self._sample_columns = SAMPLE_COLUMNS
        self.every = every
        self.reference_um = polar_reference_um
        self._info: dict[str, dict] = {}       # motion id -> program info and Ts
        self._base_ns: dict[str, int] = {}     # motion id -> machine time of its sample 0
        self._last_ns = 0
        self._context = foxglove.Context()     # channels of this view only, not global
        self.server = foxglove.start_server(name='cnc_friction', host=LOOPBACK, port=port,
                                            context=self._context,
                                            message_backlog_size=1 << 17)
        self.channels = {topic: foxglove.Channel(topic, message_encoding='json',
                                                 schema=_schema(*spec),
                                                 context=self._context)
                         for topic, spec in CHANNELS.items()}
        self.scene = CircleScene(self._context, polar_reference_um)
        self.node = Node(f'cnc_friction_view_{id(self) % 100000}', namespace=namespace,
                         context=context, start_parameter_services=False)
        sub = self.node.create_subscription
        sub(String, f'{nodes.SLAVE}/motion_state', self._on_motion_state,
            nodes.LATCHED_READER_QOS)
        sub(Float64MultiArray, f'{nodes.SLAVE}/servo_samples', self._on_samples,
            nodes.STREAM_QOS)
        sub(String, f'{nodes.MONITOR}/reversal_indicators', self._on_reversal, nodes.STREAM_QOS)
        sub(String, f'{nodes.MONITOR}/indicators', self._on_indicators,
            nodes.LATCHED_READER_QOS)
        sub(String, f'{nodes.SUPERVISOR}/state', self._on_supervisor, nodes.LATCHED_READER_QOS)

    @property
    def port(self) -> int:
        return self.server.port

    def close(self) -> None:
        self.server.stop()
        self.node.destroy_node()

    # -- time --------------------------------------------------------------------------------
    def _now_ns(self) -> int:
        self._last_ns = max(self._last_ns, 0) or time.time_ns()
        return self._last_ns

    def _sample_ns(self, motion_id: str, k: int, ts_ns: int) -> int:
        base = self._base_ns.get(motion_id)
        if base is None:
            start = self._last_ns + ts_ns if self._last_ns else time.time_ns()
            base = self._base_ns[motion_id] = start - k * ts_ns
        t = base + k * ts_ns
        self._last_ns = max(self._last_ns, t)
        return t

    # -- callbacks ---------------------------------------------------------------------------
    def _on_motion_state(self, msg) -> None:
        state = self._json(msg) or {}
        motion_id = str(state.get('motion_id') or '')
        if not motion_id or motion_id in self._info or not state.get('program_info'):
            return
        from ..nodes.performance_monitor import contour_of
        contour, center, radius = contour_of(state['program_info'])
        self._info[motion_id] = {'contour': contour, 'center': center, 'radius': radius,
                                 'ts': float(state.get('sample_period_s') or 1e-3)}
        while len(self._info) > 50:   # the motions of long sessions; only recent ones matter
            self._base_ns.pop(next(iter(self._info)), None)
            del self._info[next(iter(self._info))]
        if contour == 'circle':
            self._log_reference(motion_id)
            self.scene.start(motion_id, self._now_ns())

    def _log_reference(self, motion_id: str) -> None:
        t = self._now_ns()
        ref = self.reference_um
        for i in range(REFERENCE_POINTS + 1):
            a = 2.0 * math.pi * i / REFERENCE_POINTS
            self.channels['/circle_polar_reference'].log(
                {'motion_id': motion_id, 'angle_deg': math.degrees(a), 'radial_error_um': 0.0,
                 'x_display_um': ref * math.cos(a), 'y_display_um': ref * math.sin(a)},
                log_time=t)

    def _on_samples(self, msg) -> None:
        try:
            rows = self._tables.read_samples_block(msg)
        except ValueError:
            return
        motion_id = self._tables.block_motion_id(msg)
        info = self._info.get(motion_id, {'contour': None, 'ts': 1e-3})
        ts = info['ts']
        ts_ns = int(round(ts * 1e9))
        cols = {c: i for i, c in enumerate(self._sample_columns)}
        x_ch, y_ch = self.channels['/x/servo'], self.channels['/y/servo']
        for row in rows:
            k = int(row[0])
            if k % self.every:
                continue
            t = self._sample_ns(motion_id, k, ts_ns)
            for axis, channel in (('x', x_ch), ('y', y_ch)):
                channel.log(self._axis_sample(row, cols, axis, motion_id, k, ts), log_time=t)
            if info['contour'] == 'circle':
                self._log_circle(row, cols, info, motion_id, k, ts, t)
        if info['contour'] == 'circle':
            self.scene.draw(motion_id, self._last_ns)   # once per block: the trace so far

    @staticmethod
    def _axis_sample(row, cols, axis: str, motion_id: str, k: int, ts: float) -> dict:
        def col(name):
            return float(row[cols[f'{axis}.{name}']])
        command, feedback = col('position_command_m'), col('position_feedback_m')
        return {
            'motion_id': motion_id, 'k': k, 'time_s': k * ts,
            'position_command_um': command * UM, 'position_feedback_um': feedback * UM,
            # As ServoRecord.tracking_error_m: command - grating feedback.
            'tracking_error_um': (command - feedback) * UM,
            'velocity_command_mm_s': col('velocity_command_m_s') * MM,
            'velocity_feedback_mm_s': col('velocity_feedback_m_s') * MM,
            'velocity_pulse_mm_s': col('velocity_pulse_m_s') * MM,
            'position_pulse_um': col('position_pulse_m') * UM,
            'current_command_A': col('current_command_A'),
            'current_feedforward_A': col('current_feedforward_A'),
        }

    def _log_circle(self, row, cols, info, motion_id, k, ts, t) -> None:
        cx, cy = info['center']
        u = float(row[cols['x.position_feedback_m']]) - cx
        v = float(row[cols['y.position_feedback_m']]) - cy
        # The monitor's circle contour error: the radial deviation from the programmed circle.
        e_um = (math.hypot(u, v) - info['radius']) * UM
        self.channels['/contour'].log({'motion_id': motion_id, 'k': k, 'time_s': k * ts,
                                       'contour_error_um': e_um}, log_time=t)
        if k % POLAR_EVERY:
            return
        a = math.atan2(v, u)
        r = self.reference_um + e_um
        self.scene.add(motion_id, r * math.cos(a), r * math.sin(a))
        self.channels['/circle_polar'].log(
            {'motion_id': motion_id, 'k': k, 'angle_deg': math.degrees(a) % 360.0,
             'radial_error_um': e_um, 'x_display_um': r * math.cos(a),
             'y_display_um': r * math.sin(a)}, log_time=t)

    def _json(self, msg) -> dict | None:
        try:
            return self._messages.read_json(msg)
        except ValueError:   # not an object we know: nothing to show
            return None

    def _on_reversal(self, msg) -> None:
        row = self._json(msg)
        if row is not None:
            self.channels['/reversals'].log(row, log_time=self._now_ns())

    def _on_indicators(self, msg) -> None:
        ind = self._json(msg)
        if ind is None:
            return
        # The per-reversal lists went out on /reversals one by one already.
        flat = {k: v for k, v in ind.items() if not isinstance(v, (list, dict))}
        self.channels['/indicators'].log(flat, log_time=self._now_ns())

    def _on_supervisor(self, msg) -> None:
        s = self._json(msg)
        if s is None:
            return
        from ..core.learning import LearningProgress
        p = LearningProgress.from_dict(s)
        frac = finite_or_none(p.fraction_done)
        a = finite_or_none(p.reverse_acceleration_m_s2)
        last = s.get('last_J_um') or {}
        out = {'state': str(s.get('state', '')), 'task': str(s.get('task', '')),
               'stage': str(p.stage), 'learning_id': str(s.get('learning_id') or ''),
               'fraction_done': frac, 'percent_done': None if frac is None else 100.0 * frac,
               'trial_count': p.trial_count, 'expected_trials': p.expected_trials,
               'reverse_acceleration_mm_s2': None if a is None else a * MM,
               'last_J_x_um': finite_or_none(last.get('x')),
               'last_J_y_um': finite_or_none(last.get('y'))}
        self.channels['/learning'].log(out, log_time=self._now_ns())


class CircleScene:
    """
    The current circle for Foxglove's 3D panel: a magnified radial-error trace (SceneUpdate).

    The scene's unit is the µm of radial error drawn as 1 mm: the grey circle is the nominal
    radius (at ``reference_um``), the light ring 10 µm outside it, the blue line the trace.
    """

    TOPIC = '/circle_scene'
    FRAME = 'circle_test'
    SCALE = 1e-3   # scene metres per µm of error

    def __init__(self, context, reference_um: float):
        from foxglove.channels import SceneUpdateChannel
        import foxglove.messages as fm

        self._fm = fm
        self.reference_um = reference_um
        self.channel = SceneUpdateChannel(self.TOPIC, context=context)
        self._points: dict[str, list] = {}

    def _ring(self, radius_um: float, grey: float):
        fm = self._fm
        pts = [fm.Point3(x=radius_um * self.SCALE * math.cos(2 * math.pi * i / 180),
                         y=radius_um * self.SCALE * math.sin(2 * math.pi * i / 180), z=0.0)
               for i in range(180)]
        return fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineLoop, thickness=1.0,
                                scale_invariant=True, points=pts,
                                color=fm.Color(r=grey, g=grey, b=grey, a=1.0))

    def _label(self, text: str, y_um: float):
        fm = self._fm
        pose = fm.Pose(position=fm.Vector3(x=0.0, y=y_um * self.SCALE, z=0.0),
                       orientation=fm.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0))
        return fm.TextPrimitive(pose=pose, billboard=True, font_size=13.0,
                                scale_invariant=True, text=text,
                                color=fm.Color(r=0.2, g=0.2, b=0.2, a=1.0))

    def start(self, motion_id: str, log_time: int) -> None:
        """Begin a new circle: the rings and an empty trace."""
        fm = self._fm
        self._points = {motion_id: []}
        ref = self.reference_um
        rings = fm.SceneEntity(frame_id=self.FRAME, id='rings',
                               lines=[self._ring(ref, 0.45), self._ring(ref + 10.0, 0.8)],
                               texts=[self._label(f'{motion_id}: nominal radius; ring = '
                                                  '+10 um radial error', -1.25 * ref)])
        self.channel.log(fm.SceneUpdate(entities=[rings, self._trace([])]), log_time=log_time)

    def add(self, motion_id: str, x_um: float, y_um: float) -> None:
        if motion_id in self._points:
            self._points[motion_id].append((x_um, y_um))

    def _trace(self, points: list):
        fm = self._fm
        line = fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineStrip, thickness=2.0,
                                scale_invariant=True,
                                points=[fm.Point3(x=x * self.SCALE, y=y * self.SCALE, z=0.0)
                                        for x, y in points],
                                color=fm.Color(r=0.1, g=0.35, b=0.85, a=1.0))
        return fm.SceneEntity(frame_id=self.FRAME, id='trace', lines=[line])

    def draw(self, motion_id: str, log_time: int) -> None:
        points = self._points.get(motion_id)
        if points:
            self.channel.log(self._fm.SceneUpdate(entities=[self._trace(points)]),
                             log_time=log_time)


def cmd_view(args) -> int:
    if not 0 <= args.port <= 65535:
        raise usage_error('--port must lie in [0, 65535]')
    if args.every < 1:
        raise usage_error('--every must be >= 1')
    if not args.polar_reference_um > 0.0 or args.duration_s < 0.0:
        raise usage_error('--polar-reference-um must be > 0 and --duration-s >= 0')
    from rclpy.signals import SignalHandlerOptions

    from .. import nodes

    # Python's own SIGINT handling: Ctrl-C raises KeyboardInterrupt between two spins (rclpy's
    # handler would shut down only its default context, and this loop would not notice).
    with nodes.ros_context(signal_handler_options=SignalHandlerOptions.NO) as ctx:
        return _view(ctx, nodes.make_executor(ctx), args)


def _view(ctx, executor, args) -> int:
    try:
        try:
            view = LiveView(ctx, args.namespace, args.port, args.every, args.polar_reference_um)
        except RuntimeError as exc:   # the port is taken, most often
            raise CliError(f'view: cannot start the WebSocket server: {exc}') from None
        executor.add_node(view.node)
        eprint(f'view: ws://{LOOPBACK}:{view.port} (Foxglove: Open connection, Foxglove '
               'WebSocket; layout docs/foxglove/cnc_friction_layout.json); Ctrl-C stops')
        end = time.monotonic() + args.duration_s if args.duration_s else None
        stop = []
        # `kill PID` stops the view as cleanly as Ctrl-C does (the server says goodbye).
        try:
            previous = signal.signal(signal.SIGTERM, lambda *_: stop.append(True))
        except ValueError:   # not the main thread (an embedding program): its own business
            previous = None
        try:
            while ctx.ok() and not stop and (end is None or time.monotonic() < end):
                executor.spin_once(timeout_sec=0.1)
        except KeyboardInterrupt:
            pass
        finally:
            if previous is not None:
                signal.signal(signal.SIGTERM, previous)
            executor.remove_node(view.node)
            view.close()
        eprint('view: stopped')
        return 0
    finally:
        executor.shutdown()
