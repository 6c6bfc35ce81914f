# Copyright 2026 The shimmy_ros authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
Recordings made by the plant's own code and written by writers that are not ours.

:func:`simulate_run` is what the plant publishes (its :class:`Simulator` at 1 kHz, the
controller's torque applied a step later), with 1% sensor noise. The writers are the `mcap`
library's raw Writer, `mcap_ros2`'s Writer and `rosbags`' rosbag2 Writer (MCAP storage),
with CDR from `rosbags`' serializer: independent of this package's writer and packer. The
corpus of odd files the readers must survive is built from these in ``wild_corpus.py``.
"""
import json

import numpy as np
from shimmy_ros.model.simulator import Simulator

T0_NS = 1_700_000_000_000_000_000
JOINTS = ('king_pin_lateral', 'fork_steer')


def simulate_run(p, seconds=4.0, delta0=0.01, lam=0.0, noise=0.01, seed=0, rate=250.0,
                 plant_rate=1000.0):
    """(t, y, delta, torque) as the plant publishes them, decimated to rate, with noise."""
    sim = Simulator(p, dt=1.0 / plant_rate, delta0=delta0)
    rows, T = [], 0.0
    for _ in range(int(round(seconds * plant_rate))):
        state = sim.step(T)
        rows.append((sim.time, state[0], state[2], T))
        T = -lam * state[3]   # the controller's answer, applied in the next step
    a = np.array(rows)
    every = int(round(plant_rate / rate))
    a = a[every - 1::every]
    rng = np.random.default_rng(seed)
    y = a[:, 1] + noise * 0.5 * np.ptp(a[:, 1]) * rng.standard_normal(len(a))
    d = a[:, 2] + noise * 0.5 * np.ptp(a[:, 2]) * rng.standard_normal(len(a))
    return a[:, 0], y, d, a[:, 3]


def typestore():
    from rosbags.typesys import get_typestore, Stores
    return get_typestore(Stores.ROS2_JAZZY)


def joint_state_cdr(ts, stamp_ns: int, y: float, delta: float, torque: float,
                    names=JOINTS) -> bytes:
    """Serialize a sensor_msgs/JointState with rosbags (not with this package)."""
    JointState = ts.types['sensor_msgs/msg/JointState']
    Header = ts.types['std_msgs/msg/Header']
    Time = ts.types['builtin_interfaces/msg/Time']
    msg = JointState(header=Header(stamp=Time(sec=stamp_ns // 10 ** 9,
                                              nanosec=stamp_ns % 10 ** 9), frame_id=''),
                     name=list(names), position=np.array([y, delta]),
                     velocity=np.array([0.0, 0.0]), effort=np.array([0.0, torque]))
    return bytes(ts.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))


def joint_state_json(stamp_ns: int, y: float, delta: float, torque: float) -> bytes:
    """Encode a JointState as Foxglove's JSON encoding carries it (``nsec``, as it writes)."""
    return json.dumps({'header': {'stamp': {'sec': stamp_ns // 10 ** 9,
                                            'nsec': stamp_ns % 10 ** 9}, 'frame_id': ''},
                       'name': list(JOINTS), 'position': [y, delta], 'velocity': [0.0, 0.0],
                       'effort': [0.0, torque]}).encode()


def ros2msg(type_name: str) -> bytes:
    """Return the schema text of a type as rosbag2 embeds it (from the installed .msg)."""
    from shimmy_ros.wire.msgdefs import full_text
    return full_text(type_name).encode()


class RawFile:
    """An MCAP file written with the `mcap` library's own Writer: any layout at all."""

    def __init__(self, path):
        from mcap.writer import Writer
        self.fh = open(path, 'wb')
        self.w = Writer(self.fh)
        self.w.start(profile='ros2', library='test corpus (mcap Writer)')

    def schema(self, name: str, encoding: str = 'ros2msg', data: bytes = None) -> int:
        return self.w.register_schema(name=name, encoding=encoding,
                                      data=ros2msg(name) if data is None else data)

    def channel(self, topic: str, schema_id: int, encoding: str = 'cdr') -> int:
        return self.w.register_channel(topic=topic, message_encoding=encoding,
                                       schema_id=schema_id)

    def message(self, channel: int, log_ns: int, data: bytes, sequence: int = 0) -> None:
        self.w.add_message(channel_id=channel, log_time=log_ns, data=data, publish_time=log_ns,
                           sequence=sequence)

    def close(self) -> None:
        self.w.finish()
        self.fh.close()


def write_run(path, t, y, delta, torque, order=None, sequence_from=1, stamp=None) -> None:
    """Write a rig's joint states on /joint_states: raw mcap Writer, rosbags CDR, ``order``."""
    ts = typestore()
    f = RawFile(path)
    ch = f.channel('/joint_states', f.schema('sensor_msgs/msg/JointState'))
    order = range(len(t)) if order is None else order
    for i in order:
        ns = T0_NS + int(round(t[i] * 1e9)) if stamp is None else stamp(i)
        f.message(ch, ns, joint_state_cdr(ts, ns, y[i], delta[i], torque[i]), sequence_from + i)
    f.close()


def write_rosbag2(folder, t, y, delta, torque) -> None:
    """Write the same with rosbags' rosbag2 Writer (MCAP storage): a folder with its .mcap."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    ts = typestore()
    with Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection('/joint_states', 'sensor_msgs/msg/JointState', typestore=ts)
        for ti, yi, di, Ti in zip(t, y, delta, torque):
            ns = T0_NS + int(round(ti * 1e9))
            w.write(conn, ns, joint_state_cdr(ts, ns, yi, di, Ti))
