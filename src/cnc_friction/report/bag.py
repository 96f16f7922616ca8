"""
Recording runs as a rosbag2 (with the rosbags package).

A bag is for ros2 bag, PlotJuggler or Foxglove to replay.

Each run of the experiments becomes three topics under its name, one message per servo
sample, stamped with the machine time the run started at plus k Ts:
  /<run>/joint_states     sensor_msgs/JointState  grating position (m), encoder velocity (m/s),
                          current command as effort (A) - what the slave saw and sent
  /<run>/joint_command    sensor_msgs/JointState  position and velocity command (m, m/s),
                          compensation pulse as effort (velocity pulse, m/s)
  /<run>/tracking_error   sensor_msgs/JointState  position = command - feedback (m)
Runs follow each other in time with a gap of one second.
"""
from __future__ import annotations

from pathlib import Path
import shutil

from ..core.record import AXES

GAP_S = 1.0
BAG_VERSION = 8   # read by ros2 bag on Jazzy


def write_bag(path: str, records: dict, progress=None) -> str:
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import get_typestore, Stores

    store = get_typestore(Stores.ROS2_JAZZY)
    JointState = store.types['sensor_msgs/msg/JointState']
    Header = store.types['std_msgs/msg/Header']
    Time = store.types['builtin_interfaces/msg/Time']
    import numpy as np

    out = Path(path)
    if out.exists():
        shutil.rmtree(out)   # the writer refuses an existing folder; a bag is rewritten whole
    names = list(AXES)
    t0_ns = 0
    with Writer(out, version=BAG_VERSION) as writer:
        for i, (run, rec) in enumerate(records.items()):
            topic = '/' + run.replace('.', '_')
            conns = {kind: writer.add_connection(f'{topic}/{kind}', JointState.__msgtype__,
                                                 typestore=store)
                     for kind in ('joint_states', 'joint_command', 'tracking_error')}
            cols = {(a, c): rec.get(a, c) for a in AXES for c in (
                'position_feedback_m', 'velocity_feedback_m_s', 'current_command_A',
                'position_command_m', 'velocity_command_m_s', 'velocity_pulse_m_s')}
            ts_ns = int(round(rec.sample_period_s * 1e9))
            for k in range(len(rec)):
                stamp_ns = t0_ns + k * ts_ns
                header = Header(stamp=Time(sec=stamp_ns // 1_000_000_000,
                                           nanosec=stamp_ns % 1_000_000_000), frame_id=run)

                def msg(p, v, e):
                    return JointState(header=header, name=names,
                                      position=np.array(p, dtype=np.float64),
                                      velocity=np.array(v, dtype=np.float64),
                                      effort=np.array(e, dtype=np.float64))
                fb = msg([cols[a, 'position_feedback_m'][k] for a in AXES],
                         [cols[a, 'velocity_feedback_m_s'][k] for a in AXES],
                         [cols[a, 'current_command_A'][k] for a in AXES])
                cmd = msg([cols[a, 'position_command_m'][k] for a in AXES],
                          [cols[a, 'velocity_command_m_s'][k] for a in AXES],
                          [cols[a, 'velocity_pulse_m_s'][k] for a in AXES])
                err = msg([cols[a, 'position_command_m'][k] - cols[a, 'position_feedback_m'][k]
                           for a in AXES], [], [])
                for kind, m in (('joint_states', fb), ('joint_command', cmd),
                                ('tracking_error', err)):
                    writer.write(conns[kind], stamp_ns,
                                 store.serialize_cdr(m, JointState.__msgtype__))
            t0_ns += len(rec) * ts_ns + int(GAP_S * 1e9)
            if progress is not None:
                progress(f'bag: {run} ({i + 1}/{len(records)})')
    return str(out)
