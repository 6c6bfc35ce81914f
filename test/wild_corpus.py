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
The corpus of recordings from the wild: one rig's run written as files come from the wild.

Written by the `mcap` library's raw Writer, `mcap_ros2` and `rosbags` (not this package's
writer): out of log-time order, with two channels on one topic, as JSON, without a schema,
with payloads cut short, ROS 1 type names, NaN and inf samples, stamps that never advance, a
stamp jump, no parameters. ``test_wild_files`` reads and analyses them (no ROS, beside the
other tests); ``test_wild_replays`` replays them to ROS and to Foxglove (real time).
"""
import math
import random

import numpy as np
from recordings import (joint_state_cdr, joint_state_json, RawFile, simulate_run, T0_NS, typestore,
                        write_rosbag2, write_run)
from shimmy_ros.model.parameters import ShimmyParams

#: the rig of issue 21's first item
P = ShimmyParams(k=72000.0, sigma=0.25, C=45000.0)
TYRE = ('--set', f'sigma={P.sigma}', '--set', f'C={P.C}')


def rig_run():
    """3 s of the rig at 1 kHz with 1% sensor noise: (t, y, delta, torque)."""
    return simulate_run(P, seconds=3.0, rate=1000.0, seed=21)


def _nan_every(x, n, value=math.nan):
    x = np.array(x, dtype=float)
    x[::n] = value
    return x


def _build(name: str, path, run):
    """Write corpus file ``name`` at ``path`` (a folder for the rosbag2 one)."""
    t, y, d, T = run
    n = len(t)
    if name == 'plain':
        write_run(path, t, y, d, T)
    elif name == 'shuffled':
        order = list(range(n))
        random.Random(5).shuffle(order)
        write_run(path, t, y, d, T, order=order)
    elif name == 'reversed':
        write_run(path, t, y, d, T, order=range(n - 1, -1, -1))
    elif name == 'nan_1_in_100':
        write_run(path, t, _nan_every(y, 100), _nan_every(d, 100), T)
    elif name == 'inf_1_in_100':
        write_run(path, t, _nan_every(y, 100, math.inf), _nan_every(d, 100, -math.inf), T)
    elif name == 'all_nan':
        write_run(path, t, y * math.nan, d * math.nan, T)
    elif name == 'zero_stamps':
        write_run(path, t, y, d, T, stamp=lambda i: 0)
    elif name == 'stamp_jump':   # 3e8 s of nothing in the middle (a clock that jumped)
        write_run(path, t, y, d, T, stamp=lambda i: T0_NS + int(round(t[i] * 1e9)) +
                  (300_000_000 * 10 ** 9 if i >= n // 2 else 0))
    elif name == 'rosbags':
        write_rosbag2(path, t, y, d, T)
    else:
        _build_raw(name, path, run)


def _build_raw(name, path, run):
    """Write the layouts only a raw writer makes: channels, encodings, schemas, payloads."""
    t, y, d, T = run
    ts = typestore()
    f = RawFile(path)
    stamp = [T0_NS + int(round(ti * 1e9)) for ti in t]
    if name == 'two_counters':   # one rig, two publishers counting on their own
        sid = f.schema('sensor_msgs/msg/JointState')
        chans = (f.channel('/joint_states', sid), f.channel('/joint_states', sid))
        for i in range(len(t)):
            f.message(chans[i % 2], stamp[i], joint_state_cdr(ts, stamp[i], y[i], d[i], T[i]),
                      (1 if i % 2 == 0 else 5001) + i // 2)
    elif name == 'two_rigs':     # two rigs, k = 72000 and k = 30000, on one topic
        other = simulate_run(P.with_(k=30000.0), seconds=3.0, rate=1000.0, seed=22)
        sid = f.schema('sensor_msgs/msg/JointState')
        for rig, ch in ((run, f.channel('/joint_states', sid)),
                        (other, f.channel('/joint_states', sid))):
            for i, ti in enumerate(rig[0]):
                ns = T0_NS + int(round(ti * 1e9))
                f.message(ch, ns, joint_state_cdr(ts, ns, rig[1][i], rig[2][i], rig[3][i]),
                          i + 1)
    elif name == 'json':         # Foxglove-style: JSON messages, a jsonschema schema
        sid = f.schema('sensor_msgs/msg/JointState', 'jsonschema', b'{"type": "object"}')
        ch = f.channel('/joint_states', sid, 'json')
        for i in range(len(t)):
            f.message(ch, stamp[i], joint_state_json(stamp[i], y[i], d[i], T[i]), i + 1)
    elif name in ('no_schema', 'unknown_encoding'):
        ch = f.channel('/joint_states', 0) if name == 'no_schema' else \
            f.channel('/joint_states', f.schema('sensor_msgs/msg/JointState'), 'protobuf')
        for i in range(len(t)):
            f.message(ch, stamp[i], joint_state_cdr(ts, stamp[i], y[i], d[i], T[i]), i + 1)
    elif name in ('cut_payloads', 'ros1_names'):
        type_name = 'sensor_msgs/JointState' if name == 'ros1_names' else \
            'sensor_msgs/msg/JointState'
        sid = f.schema(type_name, data=_ros2msg('sensor_msgs/msg/JointState'))
        ch = f.channel('/joint_states', sid)
        for i in range(len(t)):
            data = joint_state_cdr(ts, stamp[i], y[i], d[i], T[i])
            if name == 'cut_payloads' and i % 10 == 5:
                data = data[:20]
            f.message(ch, stamp[i], data, i + 1)
    elif name == 'mcap_ros2':    # mcap_ros2's own writer and encoder
        f.close()
        _write_mcap_ros2(path, run)
        return
    f.close()


def _ros2msg(type_name):
    from recordings import ros2msg
    return ros2msg(type_name)


def _write_mcap_ros2(path, run):
    from mcap_ros2.writer import Writer
    t, y, d, T = run
    with open(path, 'wb') as fh:
        w = Writer(fh)
        schema = w.register_msgdef('sensor_msgs/msg/JointState',
                                   _ros2msg('sensor_msgs/msg/JointState').decode())
        for i, ti in enumerate(t):
            ns = T0_NS + int(round(ti * 1e9))
            w.write_message('/joint_states', schema, {
                'header': {'stamp': {'sec': ns // 10 ** 9, 'nanosec': ns % 10 ** 9},
                           'frame_id': ''},
                'name': ['king_pin_lateral', 'fork_steer'], 'position': [y[i], d[i]],
                'velocity': [0.0, 0.0], 'effort': [0.0, T[i]]}, log_time=ns, publish_time=ns,
                sequence=i + 1)
        w.finish()


#: each file, and what a report of it must say: the rig's growth, or exit 2 with these words
CORPUS = {
    'plain': 'rig', 'shuffled': 'rig', 'reversed': 'rig', 'mcap_ros2': 'rig', 'rosbags': 'rig',
    'json': 'rig', 'ros1_names': 'rig', 'nan_1_in_100': 'rig', 'inf_1_in_100': 'rig',
    'stamp_jump': 'rig', 'cut_payloads': 'rig',
    'two_counters': 'two publishers', 'two_rigs': 'two publishers',
    'no_schema': 'no schema', 'unknown_encoding': 'protobuf',
    'zero_stamps': 'no time base', 'all_nan': 'not measured',
}


def build_corpus(top, run) -> dict:
    """Write every file of CORPUS into the folder ``top``; {name: path}."""
    files = {}
    for name in CORPUS:
        path = top / (name if name == 'rosbags' else f'{name}.mcap')
        _build(name, path, run)
        files[name] = path
    return files
