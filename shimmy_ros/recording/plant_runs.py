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
Where one recording holds more than one run of the plant, and which part is which (numpy).

A recorder that outlived its rig (killed with SIGKILL, say) records whatever rig comes next
on its domain into the same file. Each plant is a new DDS writer of joint_states, which
counts its messages from 1: a recorded sequence number that goes back to a new count is a
new plant's start. A report of such a file reads one run at a time: :class:`PlantRuns` says
where each begins, by log time.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

#: a new writer's first number the recorder may see (it may match a few messages late)
NEW_COUNT = 100
#: a gap of the states this many times their median interval is a silence (a plant gone)
SILENCE = 20
#: more restarts than this are two writers interleaving on one channel, not restarts
MOST_RESTARTS = 20


@dataclass(frozen=True)
class PlantRuns:
    """The log times [ns] at which each run of the plant begins, in order (one: one run)."""

    starts: tuple
    #: where two writers' numbers interleave on one channel: how often they went back (0:
    #: they do not; the states are then two publishers', not one run)
    interleaved: int = 0

    def __len__(self) -> int:
        return len(self.starts)

    def window(self, number: int) -> tuple:
        """Return [from, to) in log time [ns] of run ``number`` (1-based); to is inf at the end."""
        if not 1 <= number <= len(self.starts):
            raise ValueError(f'--run {number}: the recording holds {len(self.starts)} run(s) '
                             'of the plant')
        end = self.starts[number] if number < len(self.starts) else math.inf
        return self.starts[number - 1], end

    def text(self, number: int, first_log_ns: int) -> str:
        """Say that the file holds several runs, and which one is read ('' for one run)."""
        if len(self.starts) < 2:
            return ''
        at = ', '.join(f'{(s - first_log_ns) * 1e-9:.3f} s' for s in self.starts[1:])
        return (f'this recording holds {len(self.starts)} runs of the plant (its joint_states '
                f'start again at {at} into the file: another plant, or the next pass of a '
                f'looped replay); this is run {number} of {len(self.starts)} (--run N for '
                'another)')


def plant_runs(log_ns: np.ndarray, sequence: np.ndarray, channel=None,
               plant_starts=(), stamp_ns=None) -> PlantRuns:
    """
    Find the plant's starts from its states' log times [ns] and sequence numbers.

    ``channel``: each state's channel id. A recorder that writes each publisher to a channel
    of its own makes a later channel a new plant's, whatever number it was first seen with
    (a recorder that discovers a new plant late, 0.45 s at 1 kHz, sees it from about 450).
    ``plant_starts``: the log times [ns] of the plant's start messages. Where a writer
    stores no sequence numbers (rosbag2, rosbags), a plant that started in a silence of the
    states (:func:`started_in_silence`) begins a run at the state after it. ``stamp_ns``:
    the states' stamps; where they go back in the order they came (a recording of
    ``replay --loop``: each pass the same states again), the states from there are a run.
    """
    log_ns = np.asarray(log_ns, dtype=np.int64)
    if not len(log_ns):
        return PlantRuns(())
    order = np.argsort(log_ns, kind='stable')
    seq = np.asarray(sequence, dtype=np.int64)[order]
    first = int(log_ns[order[0]])
    new = set()
    if channel is not None:
        ch = np.asarray(channel, dtype=np.int64)[order]
        new = {int(i) for i in np.nonzero(ch[1:] != ch[:-1])[0] + 1}
    if stamp_ns is not None:
        stamp = np.asarray(stamp_ns, dtype=np.int64)[order]
        new |= {int(i) for i in np.nonzero(stamp[1:] < stamp[:-1])[0] + 1}
    if seq.any():   # a writer that stores no sequence numbers: nothing to tell by
        back = np.nonzero(seq[1:] < seq[:-1])[0] + 1
        if len(back) > MOST_RESTARTS:
            return PlantRuns((first,), interleaved=len(back))
        new |= {int(i) for i in back if seq[i] <= NEW_COUNT}
    else:
        new |= started_in_silence(log_ns[order], plant_starts)
    return PlantRuns((first,) + tuple(int(log_ns[order[i]]) for i in sorted(new)))


def started_in_silence(log_ns: np.ndarray, plant_starts) -> set:
    """
    Return the indices of the states (log order) that follow a plant's start in a silence.

    A silence: a gap between two states longer than :data:`SILENCE` times their median
    interval (a plant killed, another started). A plant that starts while the states go on
    is another one beside this (a second rig), not a new run of this one.
    """
    if len(log_ns) < 3 or not len(plant_starts):
        return set()
    step = float(np.median(np.diff(log_ns)))
    out = set()
    for s in plant_starts:
        i = int(np.searchsorted(log_ns, s))
        if 0 < i < len(log_ns) and log_ns[i] - log_ns[i - 1] > SILENCE * max(step, 1.0):
            out.add(i)
    return out
