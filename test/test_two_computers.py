"""
The paper's two computers on this machine: two network namespaces joined by a veth pair.

"slave computer" namespace: worktable_plant + slave_controller (the servo loop beside the
machine), one pair in lock step (/ls) and one in real time (/rt); "host computer"
namespace: learning_supervisor + performance_monitor of /ls and the host's client (a
GraphClient in a subprocess). Discovery crosses the link with
ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET (multicast routed onto the veth); nothing leaves the
two namespaces, which the test removes at the end whatever happens.

1. A circle from the host: the indicators are the core runner's (to 1e-9 um). Then the
   host's client asks the supervisor for its kept functions (``~/get_functions``): it gets
   them, checksummed, although the supervisor's file is gone by then and was never named
   to the client.
2. Real time: the link is cut while a motion runs. What "stops safely" means here: the
   slave has the whole program (one message) and its feedback is local, so it runs the
   program to its end, which every accepted program reaches at rest, and then commands
   nothing; the plant's watchdog leaves the axes without current. Nothing on the slave
   watches the host link, so a host-side e-stop cannot reach it during the cut: the
   e-stop must be wired on the slave side. Once the link is back, the host sees the
   motion's final state (latched).
"""
import json
import math
import os
from pathlib import Path
import queue
import shutil
import subprocess
import threading
import time
import uuid

from cnc_friction.client.machine import indicators_for
from cnc_friction.core import trajectory
from cnc_friction.core.duration_function import DurationFunction
from cnc_friction.core.grnn import GRNN
from cnc_friction.core.learning import LearningSettings
from cnc_friction.core.learning.types import ChannelFunctions, LearnedFunctions
from cnc_friction.core.persistence import dumps_kept, load_learned, save_learned
from cnc_friction.core.runner import MachineConfig, run_motion
from cnc_friction.nodes.launch.processes import process_log, start_node_process, stop_process
import pytest

REPO = Path(__file__).resolve().parents[1]
PYTHON = str(REPO / '.venv' / 'bin' / 'python')
CIRCLE = trajectory.circle(0.005, trajectory.mm_min_to_m_s(1000.0))
# About 7.5 s of real time; slow, so that a stall of the slave must last 2.4 s to put the
# table 10 mm behind (at 500 mm/min a stall beside two busy processes did, in 1.2 s).
RT_PROGRAM = {'radius_m': 0.005, 'feed_mm_min': 250.0}
SLAVE_ADDR, HOST_ADDR = '169.254.77.1', '169.254.77.2'

# The host's client: JSON lines out, commands ("cut", "restored") in.
CLIENT = r"""
import json, sys, time
from cnc_friction.core import trajectory
from cnc_friction.core.persistence import dumps_kept
from cnc_friction.nodes.protocol import messages
from cnc_friction.client.graph import GraphClient
from cnc_friction.reliability.harness import MotionTap

def say(**kw):
    print(messages.to_json(kw), flush=True)

circle = trajectory.circle(0.005, trajectory.mm_min_to_m_s(1000.0))
ls = GraphClient("/ls")
if not ls.wait_for_graph(90.0):
    say(event="error", what="lock-step graph not seen from the host"); sys.exit(1)
record, ind = ls.run_motion(circle, mode="none")
state = ls.state()["slave_controller"]
ind = {k: v for k, v in ind.items() if not k.endswith("per_reversal")}
say(event="circle", indicators=ind, samples=len(record),
    samples_per_s=state.get("samples_per_s"))
assert sys.stdin.readline().strip() == "functions"
kept = ls.kept_functions()
say(event="functions", document=None if kept is None else dumps_kept(kept))

rt = GraphClient("/rt", context=ls.context)
tap = MotionTap(rt)
if not rt.wait_for_graph(60.0, nodes=("worktable_plant", "slave_controller")):
    say(event="error", what="real-time machine not seen from the host"); sys.exit(1)
program = trajectory.circle(float(sys.argv[1]), trajectory.mm_min_to_m_s(float(sys.argv[2])))
motion_id = tap.start(program, "across-the-cut")
tap.wait(lambda: tap.state(motion_id).get("samples_done", 0) > 0, 10.0)
say(event="executing", motion_id=motion_id, state=tap.state(motion_id), t=time.monotonic())
assert sys.stdin.readline().strip() == "cut"
rt.spin_until(lambda: False, 0.3)   # what was in flight before the cut
seen = len(tap.states.get(motion_id, []))
ok = None
try:
    ok = rt.trigger("emergency_stop", timeout_s=2.0)
except TimeoutError as exc:
    ok = [False, f"TimeoutError: {exc}"]
rt.spin_until(lambda: False, 1.0)
say(event="during_cut", new_states=len(tap.states.get(motion_id, [])) - seen,
    emergency_stop=list(ok), t=time.monotonic())
assert sys.stdin.readline().strip() == "restored"
final = {}
rt.spin_until(lambda: tap.state(motion_id).get("state") in ("SUCCEEDED", "ABORTED"), 30.0)
say(event="after_restore", final=tap.state(motion_id), latest=tap.latest, t=time.monotonic())
"""

# Beside the real-time machine: what the slave does while the host is gone.
OBSERVER = r"""
import json, sys, time
import rclpy
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from cnc_friction.nodes import LATCHED_READER_QOS, LOCK_STEP_QOS
from cnc_friction.nodes.protocol import messages

rclpy.init()
node = rclpy.create_node("observer", namespace="/rt")
states, feedback, commands = [], [], []
node.create_subscription(String, "slave_controller/motion_state",
    lambda m: states.append((time.monotonic(), messages.read_json(m))), LATCHED_READER_QOS)
node.create_subscription(JointState, "joint_states",
    lambda m: feedback.append((time.monotonic(), m.position[0], m.velocity[0],
                               m.position[1], m.velocity[1])), LOCK_STEP_QOS)
node.create_subscription(JointState, "current_command",
    lambda m: commands.append((time.monotonic(), list(m.effort))), LOCK_STEP_QOS)
print(json.dumps({"event": "observing"}), flush=True)
end = time.monotonic() + float(sys.argv[1])
done_at = None
gaps = {"feedback": (0.0, 0.0), "command": (0.0, 0.0)}   # (longest gap s, when it ended)

def gap(key, series):
    for (t0, *_), (t1, *_) in zip(series[-2:-1], series[-1:]):
        if t1 - t0 > gaps[key][0]:
            gaps[key] = (t1 - t0, t1)

while time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.05)
    gap("feedback", feedback)
    gap("command", commands)
    del feedback[:-3000]
    del commands[:-10]
    if done_at is None and any(s.get("motion_id") == "across-the-cut" and
                               s.get("state") in ("SUCCEEDED", "ABORTED") for _, s in states):
        done_at = time.monotonic()
    if done_at is not None and time.monotonic() > done_at + 1.5:
        break
mine = [(t, {k: s.get(k) for k in ("state", "samples_done", "samples_total", "reason",
                                    "fault")})
        for t, s in states if s.get("motion_id") == "across-the-cut"]
print(json.dumps({"event": "observed", "states": mine, "feedback": feedback[-500:],
                  "last_command": commands[-1] if commands else None, "gaps": gaps}),
      flush=True)
"""


def _learned():
    """Learned functions as a learning leaves them (made up: what is tested is the transfer)."""
    ch = {a: ChannelFunctions(
        duration_function=DurationFunction([0.002, 0.12], [0.09, 0.02]),
        amplitude_function=GRNN([0.002, 0.01, 0.12], [4e-4, 7e-4, 1.7e-3], smoothing=0.1),
        interval_accelerations_m_s2=(0.002, 0.12), transition_times_s=(0.1, float('nan')),
        duration_accelerations_m_s2=(0.002, 0.12), optimal_durations_s=(0.09, 0.02),
        duration_J_D_m=(1e-6, 2e-6), duration_amplitudes_m_s=(4e-4, 1.7e-3),
        coarse_accelerations_m_s2=(0.002, 0.12), coarse_amplitudes_m_s=(4e-4, 1.7e-3),
        coarse_J_m=(1e-6, 1e-6), optimal_accelerations_m_s2=(0.002, 0.01, 0.12),
        optimal_amplitudes_m_s=(4e-4, 7e-4, 1.7e-3), optimal_J_m=(1e-6, float('nan'), 1e-6))
        for a in ('x', 'y')}
    return LearnedFunctions(ch, 0.002, 'efficient', 159, 174.9)


def _ip(*args, check=True):
    return subprocess.run(['ip', *args], capture_output=True, text=True, check=check)


class Lines:
    """A subprocess's stdout as JSON lines, read by a thread (so waits can time out)."""

    def __init__(self, proc):
        self.proc = proc
        self.queue = queue.Queue()
        self.text = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stdout:
            self.text.append(line)
            try:
                self.queue.put(json.loads(line))
            except ValueError:
                pass

    def next_event(self, event, timeout_s):
        end = time.monotonic() + timeout_s
        while True:
            try:
                msg = self.queue.get(timeout=max(0.1, end - time.monotonic()))
            except queue.Empty:
                raise AssertionError(f'no {event!r} within {timeout_s} s; output:\n'
                                     + ''.join(self.text[-40:])) from None
            if msg.get('event') == 'error':
                raise AssertionError(f'client: {msg}')
            if msg.get('event') == event:
                return msg
            if time.monotonic() > end:
                raise AssertionError(f'no {event!r} within {timeout_s} s')


@pytest.fixture
def two_computers(tmp_path, domain_id):
    if shutil.which('ip') is None:
        pytest.skip('iproute2 (ip) is not installed')
    tag = f'{os.getpid() % 100000}{uuid.uuid4().hex[:3]}'
    slave_ns, host_ns = f'cncslave{tag}', f'cnchost{tag}'
    slave_if, host_if = f'vs{tag}'[:15], f'vh{tag}'[:15]
    made = []
    procs = []
    try:
        try:
            _ip('netns', 'add', slave_ns)
        except subprocess.CalledProcessError as exc:
            pytest.skip(f'cannot create network namespaces here ({exc.stderr.strip()})')
        made.append(slave_ns)
        try:
            _ip('netns', 'add', host_ns)
            made.append(host_ns)
            _ip('link', 'add', slave_if, 'netns', slave_ns, 'type', 'veth', 'peer', 'name',
                host_if, 'netns', host_ns)
            for ns, dev, addr in ((slave_ns, slave_if, SLAVE_ADDR),
                                  (host_ns, host_if, HOST_ADDR)):
                _ip('-n', ns, 'addr', 'add', f'{addr}/24', 'dev', dev)
                _ip('-n', ns, 'link', 'set', 'lo', 'up')
                _ip('-n', ns, 'link', 'set', dev, 'up')
                # Discovery is multicast: route it onto the link (there is no default route).
                _ip('-n', ns, 'route', 'add', '224.0.0.0/4', 'dev', dev)
        except subprocess.CalledProcessError as exc:
            pytest.skip(f"cannot join two network namespaces here: {' '.join(exc.cmd)}: "
                        f'{exc.stderr.strip()}')
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id),
                   ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET', PYTHONUNBUFFERED='1',
                   CNC_FRICTION_HOME=str(tmp_path))
        env.pop('ROS_STATIC_PEERS', None)

        def node(name, ns, netns, **params):
            proc = start_node_process(name, ns, env, str(tmp_path / f'{ns[1:]}_{name}.log'),
                                      params, netns=netns)
            procs.append(proc)
            return proc

        def script(text, netns, *args):
            path = tmp_path / f'script{len(procs)}.py'
            path.write_text(text)
            proc = subprocess.Popen(['ip', 'netns', 'exec', netns, PYTHON, str(path), *args],
                                    cwd=REPO, env=env, stdin=subprocess.PIPE,
                                    stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                    text=True, start_new_session=True)
            proc.log = open(os.devnull)   # for stop_process
            procs.append(proc)
            return proc, Lines(proc)

        link = {'slave': (slave_ns, slave_if), 'host': (host_ns, host_if), 'tmp': tmp_path}
        yield node, script, link, procs
    finally:
        for proc in procs:
            try:
                stop_process(proc, timeout_s=3.0)
            except Exception:
                pass
        for ns in made:
            # Anything still running in there (should be nothing) goes too.
            pids = _ip('netns', 'pids', ns, check=False).stdout.split()
            for pid in pids:
                try:
                    os.kill(int(pid), 9)
                except (ProcessLookupError, ValueError):
                    pass
            _ip('netns', 'del', ns, check=False)
        assert not any(ns in _ip('netns', 'list', check=False).stdout for ns in made)


@pytest.mark.wall_clock
def test_host_and_slave_computers_across_a_link(two_computers):
    node, script, link, procs = two_computers
    slave_ns, slave_if = link['slave']
    host_ns, host_if = link['host']
    # The slave computer: both machines' plant and servo loop.
    node('worktable_plant', '/ls', slave_ns)
    node('slave_controller', '/ls', slave_ns)
    # Seven Python processes on two cores shared with other work miss tens of ms of the
    # 1 kHz loop at times (measured under a load of about 7: a 1 kHz loop woke at most
    # 33 ms late, lock-step servo steps were at most 57 ms apart), which trips the 1 mm
    # following-error limit and the 50 ms current-saturation limit by themselves (the
    # safety layer doing its job: after a stall the controller catches up at its current
    # limit). What is tested here is the cut, so the real-time slave gets slack ten times
    # the longest stall and more: 0.5 s of silence is stale, 10 mm of following error and
    # 0.5 s at the current limit are faults. The plant keeps its 10 ms command watchdog: a
    # current held through a stall drives the table far off (a 0.5 s hold gave 10 mm), no
    # current lets it stop.
    node('worktable_plant', '/rt', slave_ns, clock_mode='real_time', publish_clock=False)
    node('slave_controller', '/rt', slave_ns, clock_mode='real_time',
         **{'safety.feedback_stale_periods': 500, 'safety.following_error_limit_m': 0.01,
            'safety.current_saturation_limit_s': 0.5})
    # The host computer: learning supervisor and performance monitor of /ls. The
    # supervisor's functions file, in a folder only it is told about.
    folder = link['tmp'] / 'supervisor_only'
    functions_file = str(folder / 'learned_pulse.json')
    save_learned(functions_file, _learned(), LearningSettings(), {'x.friction.coulomb_N': 33.0},
                 learned_at='2026-12-23T12:00:00+00:00')
    kept = dumps_kept(load_learned(functions_file))
    node('learning_supervisor', '/ls', host_ns, functions_file=functions_file)
    node('performance_monitor', '/ls', host_ns)
    observer, observed = script(OBSERVER, slave_ns, '120')
    client, said = script(CLIENT, host_ns, str(RT_PROGRAM['radius_m']),
                          str(RT_PROGRAM['feed_mm_min']))
    try:
        observed.next_event('observing', 60.0)
        # 1. Lock step from the host: the core runner's numbers.
        circle = said.next_event('circle', 150.0)
        core = indicators_for(run_motion(CIRCLE, MachineConfig()), CIRCLE)
        assert circle['samples'] == len(CIRCLE)
        for key, value in core.items():
            if key.endswith('per_reversal'):
                continue
            got = circle['indicators'][key]
            got = math.nan if got is None else got
            assert got == pytest.approx(value, abs=1e-9, nan_ok=True), key
        print(f"\ncircle across the link: {circle['samples_per_s']:.0f} samples/s, "
              f"J_x = {circle['indicators']['J_x_um']:.4f} um")
        # The kept functions through the graph: the file is gone, the client never had it.
        shutil.rmtree(folder)
        client.stdin.write('functions\n')
        client.stdin.flush()
        assert said.next_event('functions', 30.0)['document'] == kept

        # 2. Real time: cut the link while the motion runs.
        executing = said.next_event('executing', 60.0)
        _ip('-n', slave_ns, 'link', 'set', slave_if, 'down')
        _ip('-n', host_ns, 'link', 'set', host_if, 'down')
        cut_at = time.monotonic()
        client.stdin.write('cut\n')
        client.stdin.flush()
        during = said.next_event('during_cut', 30.0)
        result = observed.next_event('observed', 60.0)
        for ns, dev in (link['slave'], link['host']):
            _ip('-n', ns, 'link', 'set', dev, 'up')
            _ip('-n', ns, 'route', 'replace', '224.0.0.0/4', 'dev', dev)
        client.stdin.write('restored\n')
        client.stdin.flush()
        after = said.next_event('after_restore', 60.0)
    except AssertionError:
        for proc in procs:
            if hasattr(proc, 'log_path'):
                print(f'--- {proc.args[-4:]}\n{process_log(proc)}')
        raise

    # The cut is real: no motion state reached the host, nor did its e-stop the slave.
    assert during['new_states'] == 0, during
    assert not during['emergency_stop'][0], during
    # The slave ran the program to its end on local feedback, during the cut ...
    states = result['states']
    final_t, final = states[-1]
    assert final['state'] == 'SUCCEEDED', (final['reason'], final_t - cut_at, result['gaps'])
    assert final['samples_done'] == final['samples_total'] > executing['state']['samples_done']
    assert final_t > cut_at and final['fault'] is None
    # ... and stopped at rest at the program's end point, then commanded nothing more.
    program = trajectory.circle(RT_PROGRAM['radius_m'],
                                trajectory.mm_min_to_m_s(RT_PROGRAM['feed_mm_min']))
    end_x, end_y = program.position_m[-1]
    rest = [f for f in result['feedback'] if f[0] > final_t + 0.5]
    assert len(rest) > 100
    # At rest: the encoder may still tick a count now and then (9.5 um/s per count per
    # sample) while the screw relaxes; the table does not travel.
    moving = [f for f in rest if abs(f[2]) > 2e-5 or abs(f[4]) > 2e-5]
    assert not moving, moving[:5]
    for j, end in ((1, end_x), (3, end_y)):
        positions = [f[j] for f in rest]
        assert max(positions) - min(positions) < 1e-6
        assert abs(positions[-1] - end) < 20e-6, (positions[-1], end)
    # Back on the link, the host learns how the motion ended (latched state).
    assert after['final']['state'] == 'SUCCEEDED', after
    print(f'longest gaps beside the slave (s, ended s after the cut): '
          f"{ {k: (round(g, 4), round(t - cut_at, 3)) for k, (g, t) in result['gaps'].items()} }")
    print(f"link cut {final_t - cut_at:.2f} s before the end of the motion; the host's "
          f"e-stop during the cut: {during['emergency_stop'][1]}; after the cut the host "
          f"sees {after['latest'].get('state')} {after['latest'].get('fault')}")
