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

"""Each recorded state's side force, from the recording's ``tyre_force`` (no rclpy)."""
from __future__ import annotations

import numpy as np
from shimmy_ros import names
from shimmy_ros.recording.bag_reader import read_messages
from shimmy_ros.recording.run_data import RunData
from shimmy_ros.wire.cdr import float64_value, header_stamp_ns


def side_force_at_states(path, run: RunData) -> np.ndarray:
    """
    Return Y [N] at each state of ``run`` from the recording's ``tyre_force`` (NaN: none).

    A tyre_force and its joint_states go out in the same step: each state takes the
    tyre_force published nearest in time (publish time: the plant's clock, in lockstep the
    stamp itself). A second read of the file, for animations.
    """
    state_pub, state_stamp, force_pub, force = [], [], [], []
    for m in read_messages(path):
        short = m.topic.rsplit('/', 1)[-1]
        try:
            if short == names.JOINT_STATES.short and m.channel.message_encoding == 'cdr':
                state_stamp.append(header_stamp_ns(m.data))
                state_pub.append(m.publish_time)
            elif short == names.TYRE_FORCE.short and m.channel.message_encoding == 'cdr':
                force.append(float64_value(m.data))
                force_pub.append(m.publish_time)
        except ValueError:
            continue
    out = np.full(len(run.t), np.nan)
    if not force or not state_pub:
        return out
    order = np.argsort(force_pub)
    fp, fv = np.asarray(force_pub, dtype=float)[order], np.asarray(force)[order]
    sp = np.asarray(state_pub, dtype=float)
    if len(fp) > 1:   # the nearer of the two around each state
        j = np.clip(np.searchsorted(fp, sp), 1, len(fp) - 1)
        j = np.where(np.abs(fp[j - 1] - sp) < np.abs(fp[j] - sp), j - 1, j)
    else:
        j = np.zeros(len(sp), dtype=int)
    by_stamp = dict(zip(state_stamp, fv[j]))
    stamps = np.round(run.t * 1e9).astype(np.int64) + run.t0_ns
    return np.array([by_stamp.get(int(s), np.nan) for s in stamps])
