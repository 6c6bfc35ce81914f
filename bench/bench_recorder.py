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
Benchmark: the MCAP writer and reader on the rig's traffic (no ROS, no network).

    .venv/bin/python bench/bench_recorder.py [--seconds 10]

Writes what a rig run of SECONDS at 1 kHz sends (5 Float64 topics as real CDR, and a
joint_states payload of about the real size, zeros), then reads it back; prints write and
read throughput, bytes per simulated second and the peak memory of the writer (tracemalloc).
"""
import argparse
import os
import struct
import tempfile
import time
import tracemalloc

from shimmy_ros.recording.bag import BagWriter, qos_entry
from shimmy_ros.recording.bag_reader import bag_info

JS = (b'\x00\x01\x00\x00' + b'\x00' * 8 + b'\x01\x00\x00\x00\x00' + b'\x00' * 3 +
      b'\x02\x00\x00\x00' + b'\x11\x00\x00\x00king_pin_lateral\x00' + b'\x00' * 3 +
      b'\x0b\x00\x00\x00fork_steer\x00' + b'\x00' +
      b'\x02\x00\x00\x00' + b'\x00' * 4 + b'\x00' * 16 + b'\x02\x00\x00\x00' + b'\x00' * 4 +
      b'\x00' * 16 + b'\x02\x00\x00\x00' + b'\x00' * 4 + b'\x00' * 16)
TOPICS = [('/joint_states', 'sensor_msgs/msg/JointState'),
          ('/king_pin_displacement', 'std_msgs/msg/Float64'),
          ('/fork_angle', 'std_msgs/msg/Float64'), ('/fork_rate', 'std_msgs/msg/Float64'),
          ('/tyre_force', 'std_msgs/msg/Float64'), ('/steer_torque', 'std_msgs/msg/Float64')]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--seconds', type=float, default=10.0)
    a = ap.parse_args()
    steps = int(a.seconds * 1000)
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, 'bench.mcap')
        tracemalloc.start()
        t0 = time.perf_counter()
        w = BagWriter(path)
        for name, typ in TOPICS:
            w.add_topic(name, typ, [qos_entry(1, 100, 1, 2)])
        t_ns = 1_700_000_000_000_000_000
        for i in range(steps):
            t = t_ns + i * 1_000_000
            w.write('/joint_states', JS, t, t)
            for name, _ in TOPICS[1:]:
                w.write(name, b'\x00\x01\x00\x00' + struct.pack('<d', i * 1e-3), t, t)
            if i % 500 == 0:
                w.flush()  # the recorder's 0.5 s cadence
        w.close()
        t_write = time.perf_counter() - t0
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        n = steps * len(TOPICS)
        size = os.path.getsize(path)
        t0 = time.perf_counter()
        info = bag_info(path)
        t_read = time.perf_counter() - t0
        assert info['messages'] == n
    print(f'write: {n} messages ({a.seconds:g} s of rig traffic) in {t_write:.2f} s = '
          f'{n / t_write:,.0f} msg/s ({n / t_write / 6000:.1f}x what the rig sends)')
    print(f'read back (every record, CRCs checked): {t_read:.2f} s = {n / t_read:,.0f} msg/s')
    print(f'file: {size / 1024:.0f} KiB = {size / a.seconds / 1024:.0f} KiB per simulated second; '
          f'writer peak memory {peak / 1024 / 1024:.1f} MiB')


if __name__ == '__main__':
    main()
