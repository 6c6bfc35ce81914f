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
A lockstep run recorded by the plant itself, in its own process (no ROS import).

Off real time the recorder's process costs the loop most of its speed: every step pays
four synchronous deliveries to another process (1.7-3.8x real time recorded against 10-15x
without). In lockstep nothing needs them: the plant already holds the bytes it sends, and
simulated time is the only clock that means anything. :class:`LockstepRecording` writes
them into the same rosbag2-compatible MCAP the recorder writes (:class:`BagWriter`), with
log time = publish time = the simulated stamp, and per-topic sequence numbers 1, 2, 3, ...:

* ``joint_states``, ``fork_rate``, ``tyre_force``: each state as it is published;
* ``steer_torque``: each torque as it arrives, at the simulated time of the state it answers;
* ``/parameter_events``: every event as it reaches the plant, restamped with the
  simulated time it arrived at (a node's own stamp is wall-clock time, or a /clock sample
  that lags);
* ``/diagnostics``: the plant's control-loop counts, every simulated second and at the
  end, without the figures that measure the machine rather than the run (latency, wall
  time, step time: the rig's summary and the test fixture report those);
* the parameters in force at the start, as the recorder's ``shimmy_parameters`` metadata.

Chunks are closed by size and every :data:`FLUSH_EVERY_S` of simulated time (not of wall
time, which would put the chunk boundaries somewhere else in every run); each flush puts
the file on disk, so a killed run loses at most that much.

So two runs with the same inputs give the same file, byte for byte. ``/rosout`` is not
recorded: log lines carry wall-clock stamps (the recorder process records them).

A failed write (disk full, file size limit) stops the recording, never the run:
:attr:`LockstepRecording.failure` says why and what the file kept, as the recorder does.
"""
from __future__ import annotations

from pathlib import Path

from shimmy_ros import names
from shimmy_ros.recording.bag import BagWriter
from shimmy_ros.wire import cdr
from shimmy_ros.wire.msgdefs import type_hash

#: the plant's diagnostics keys that depend on the simulated run only (recorded in lockstep)
RUN_KEYS = ('sim_time_s', 'steps', 'published', 'real_time_factor', 'answered', 'missed',
            'extra_torques', 'answered_pct', 'slips', 'torque_Nm', 'bad_torque_msgs',
            'state_resets')
#: simulated time between two recorded diagnostics [s]
DIAGNOSTICS_PERIOD_S = 1.0
#: simulated time between two flushes to disk [s] (at 10-20x real time: under 0.5 s of wall)
FLUSH_EVERY_S = 5.0


def value_text(value) -> str:
    """Say a diagnostics value as the plant publishes it (6 significant digits for floats)."""
    return f'{value:.6g}' if isinstance(value, float) else str(value)


class LockstepRecording:
    """
    The plant's own recording of a lockstep run.

    ``topics``: {full topic name: (type name, [offered QoS entries])} for the plant's topics,
    ``steer_torque``, ``/parameter_events`` and ``/diagnostics``.
    """

    def __init__(self, path: Path, topics: dict):
        self.bag = BagWriter(path)
        self.path = self.bag.path
        self._write = {}
        self._sequence = {}
        for topic, (type_name, qos) in topics.items():
            self.bag.add_topic(topic, type_name, qos, type_hash(type_name))
            self._write[topic] = self.bag.channel_writer(topic)
            self._sequence[topic] = 0
        self.topic_by_short = {t.rsplit('/', 1)[-1]: t for t in topics}
        self._write_state = self.bag.group_writer(tuple(
            self.topic_by_short[t.short] for t in
            (names.FORK_RATE, names.JOINT_STATES, names.TYRE_FORCE)))
        self._states = 0
        self._write_torque = self._write[self.topic_by_short[names.STEER_TORQUE.short]]
        self._torques = 0
        self.next_diagnostics_ns = 0
        self.next_flush_ns = int(FLUSH_EVERY_S * 1e9)
        #: why the recording stopped during the run (None while it goes on)
        self.failure = None

    def state(self, stamp_ns: int, fork_rate: bytes, joint_states: bytes,
              tyre_force: bytes) -> None:
        """One published state: its three messages, in the order the plant sends them."""
        if self.failure is not None:
            return
        self._states += 1
        try:
            self._write_state(stamp_ns, (fork_rate, joint_states, tyre_force), stamp_ns,
                              self._states)
        except OSError as exc:
            self._fail(exc)

    def torque(self, stamp_ns: int, data: bytes) -> None:
        """One steer_torque as it arrived, at the simulated time of the state it answers."""
        if self.failure is not None:
            return
        self._torques += 1
        try:
            self._write_torque(stamp_ns, data, stamp_ns, self._torques)
        except OSError as exc:
            self._fail(exc)

    def message(self, short: str, stamp_ns: int, data: bytes) -> None:
        """One message on the topic named ``short`` (its last part), at ``stamp_ns``."""
        if self.failure is not None:
            return
        topic = self.topic_by_short[short]
        self._sequence[topic] += 1
        try:
            self._write[topic](stamp_ns, data, stamp_ns, self._sequence[topic])
        except OSError as exc:
            self._fail(exc)

    def _fail(self, exc: OSError) -> None:
        """Stop writing after a failed write; keep what is on disk and say why."""
        self.bag.abandon()
        self.failure = self.bag.stopped_text(exc)

    def parameter_event(self, stamp_ns: int, data: bytes) -> None:
        """One /parameter_events message as it reached the plant, restamped to ``stamp_ns``."""
        self.message(names.PARAMETER_EVENTS.short, stamp_ns, cdr.restamped(data, stamp_ns))

    def diagnostics(self, stamp_ns: int, node: str, d: dict, problems: list) -> None:
        """Write the plant's control-loop counts (the keys of :data:`RUN_KEYS` in ``d``)."""
        level = 1 if problems else 0
        values = [(k, value_text(d[k])) for k in RUN_KEYS if k in d]
        status = (level, f'{node}: control loop',
                  '; '.join(problems) if problems else 'every state answered',
                  'shimmy_ros', values)
        self.message(names.DIAGNOSTICS.short, stamp_ns, cdr.diagnostic_array(stamp_ns, [status]))
        self.next_diagnostics_ns = stamp_ns + int(DIAGNOSTICS_PERIOD_S * 1e9)

    def snapshot(self, node: str, values: dict, stamp_ns: int = 0) -> None:
        """Write the parameters of ``node`` (its full name) in force at the start."""
        self._guarded(self.bag.add_parameters, node, values, stamp_ns)

    def _guarded(self, write, *args) -> None:
        if self.failure is None:
            try:
                write(*args)
            except OSError as exc:
                self._fail(exc)

    def maybe_flush(self, stamp_ns: int) -> None:
        """Put the open chunk on disk once FLUSH_EVERY_S of simulated time has passed."""
        if stamp_ns >= self.next_flush_ns:
            self.next_flush_ns = stamp_ns + int(FLUSH_EVERY_S * 1e9)
            self.flush()

    def flush(self) -> None:
        self._guarded(self.bag.flush)

    def close(self) -> None:
        """Finish the file: the rosbag2 metadata, the summary and indexes (kept on a failure)."""
        self._guarded(self.bag.close)
