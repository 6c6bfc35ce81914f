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
A recorded run read back: its states, the torque's arrivals, its parameter history (no rclpy).

:func:`load_run` reads a recording (messages decoded with mcap_ros2 from the schemas embedded
in the file) in three steps: decode the messages of interest (:class:`_Decoder`), put the
parameter history together (:func:`_parameter_history`: the recorder's snapshot, then
``/parameter_events``), and align the states and the torque's arrivals on one time base
(:func:`_align`). Times are seconds from the first joint state (its stamp).

:func:`parameter_event` reads a ``rcl_interfaces/ParameterEvent``, whether rclpy made it (the
rig's own node) or mcap_ros2 decoded it from a file.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import json
import math
from typing import Optional

import numpy as np
from shimmy_ros import names
from shimmy_ros import params as table
from shimmy_ros.recording.bag import BagContents, read_messages, SequenceGaps
from shimmy_ros.recording.cdr import float64_value
from shimmy_ros.recording.salvage import Damage


@dataclass
class Change:
    t: float           #: [s] from the first joint state
    node: str          #: short node name (one of names.LOOP_NODES)
    values: dict       #: {name: new value}


@dataclass
class RunData:
    t0_ns: int = 0
    t: np.ndarray = field(default_factory=lambda: np.zeros(0))       #: [s] from t0
    y: np.ndarray = field(default_factory=lambda: np.zeros(0))       #: [m]
    delta: np.ndarray = field(default_factory=lambda: np.zeros(0))   #: [rad]
    initial: dict = field(default_factory=dict)    #: {(node, name): value} at the start
    changes: list = field(default_factory=list)    #: [Change], in time order
    complete: bool = True
    #: the plant's last control-loop report on /diagnostics ({key: value}; answered, missed,
    #: latency_p99_ms, ...), {} when the recording has none
    loop: dict = field(default_factory=dict)
    #: {topic: messages missing from its publisher's sequence numbers} (lost in transit)
    lost: dict = field(default_factory=dict)
    #: joint_states the plant had sent before the recording's first one (0: none missed)
    states_before_first: int = 0
    #: what the read skipped in a damaged file (shimmy_ros.recording.salvage.Damage)
    damage: Optional[Damage] = None
    first_log_ns: Optional[int] = None
    #: times [s, run time base] at which steer_torque messages arrived; None when the
    #: recording has no steer_torque topic (nothing known about the controller)
    torque_t: Optional[np.ndarray] = None
    torque_seq: Optional[np.ndarray] = None   #: their publication sequence numbers
    torque_value: Optional[np.ndarray] = None   #: their torques [N m]
    #: the steer joint's effort in each state [N m]: the torque the plant applied in the
    #: step that led to it (NaN where a state carries no effort)
    effort: np.ndarray = field(default_factory=lambda: np.zeros(0))
    topic: str = ''                            #: the joint_states topic read


# ------------------------------------------------------------------------ parameter events

@dataclass
class ParameterEvent:
    stamp_ns: int
    node: str          #: the node's short name
    new: dict          #: {name: value} declared
    changed: dict      #: {name: value} set


#: ParameterValue.type -> the field that holds the value (rcl_interfaces/msg/ParameterType)
_VALUE_FIELD = {1: 'bool_value', 2: 'integer_value', 3: 'double_value', 4: 'string_value',
                5: 'byte_array_value', 6: 'bool_array_value', 7: 'integer_array_value',
                8: 'double_array_value', 9: 'string_array_value'}


def parameter_value(pv):
    """Return the Python value of an rcl_interfaces/ParameterValue (None when not set)."""
    name = _VALUE_FIELD.get(pv.type)
    if name is None:
        return None
    value = getattr(pv, name)
    return value if pv.type <= 4 else list(value)


def parameter_event(msg) -> ParameterEvent:
    """Read an rcl_interfaces/ParameterEvent (rclpy's message or mcap_ros2's decoded one)."""
    return ParameterEvent(
        stamp_ns=msg.stamp.sec * 1_000_000_000 + msg.stamp.nanosec,
        node=msg.node.rsplit('/', 1)[-1],
        new={p.name: parameter_value(p.value) for p in msg.new_parameters},
        changed={p.name: parameter_value(p.value) for p in msg.changed_parameters})


def params_at(initial: dict, changes: list, upto: int, defaults: bool = True) -> dict:
    """
    All parameters {(node, name): value} in force after the first ``upto`` changes.

    With ``defaults`` False, only what the recording itself says (no table defaults).
    """
    out = {key: row.default for key, row in table.BY_NODE.items()
           if key[0] in names.LOOP_NODES} if defaults else {}
    out.update(initial)
    for ch in changes[:upto]:
        for k, v in ch.values.items():
            out[(ch.node, k)] = v
    return out


def changes_until(changes: list, t: float) -> int:
    """Count the changes made at or before ``t`` [s]."""
    return sum(1 for c in changes if c.t <= t)


# ------------------------------------------------------------------------ reading a file

class _Decoder:
    """
    One pass over a recording: the states of two joints, torques, parameter events, loop reports.

    ``topic`` matches the states' topic by its full name, or a bare name by its last part in
    any namespace. A state whose names are empty is read by position (lateral first); one
    without the joints is skipped.
    """

    def __init__(self, topic: str, joints):
        from mcap_ros2.decoder import DecoderFactory
        self.topic, self.joints = topic, joints
        self.factory = DecoderFactory()
        self.decoders = {}
        self.contents = BagContents()
        self.gaps = SequenceGaps()
        self.rows = []        #: (stamp ns, y, delta, log time ns, effort)
        self.torques = []     #: (log time ns, sequence, torque)
        self.events = []      #: [ParameterEvent]
        self.loop = {}
        self.first_log = None

    def read(self, path) -> '_Decoder':
        handlers = {names.JOINT_STATES.short: self._joint_state,
                    names.PARAMETER_EVENTS.short: self._parameter_event,
                    names.DIAGNOSTICS.short: self._diagnostics}
        for m in read_messages(path, contents=self.contents):
            self.gaps.add(m)
            self.first_log = m.log_time if self.first_log is None else \
                min(self.first_log, m.log_time)
            kind = self._kind(m.topic)
            if kind == names.STEER_TORQUE.short:
                self._torque(m)
            elif kind in handlers:
                handlers[kind](m, self._decode(m))
        return self

    def _kind(self, topic: str) -> str:
        """Return what a recorded topic carries: the last part of its name ('' to skip it)."""
        short = topic.rsplit('/', 1)[-1]
        bare = self.topic.strip('/')
        if topic == self.topic or ('/' not in bare and short == bare):
            return names.JOINT_STATES.short
        if short == names.JOINT_STATES.short:
            return ''   # another joint_states topic than the one asked for
        return short

    def _decode(self, m):
        dec = self.decoders.get(m.channel.id)
        if dec is None:
            dec = self.decoders[m.channel.id] = self.factory.decoder_for('cdr', m.schema)
        return dec(m.data)

    def _torque(self, m) -> None:
        try:
            value = float64_value(m.data)
        except ValueError:
            value = math.nan
        self.torques.append((m.log_time, m.sequence, value))

    def _joint_state(self, m, msg) -> None:
        names_in = list(msg.name)
        if names_in:
            if self.joints[0] not in names_in or self.joints[1] not in names_in:
                return
            i, j = names_in.index(self.joints[0]), names_in.index(self.joints[1])
        else:
            i, j = 0, 1
        if len(msg.position) > max(i, j):
            effort = msg.effort[j] if len(msg.effort) > j else math.nan
            self.rows.append((msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
                              msg.position[i], msg.position[j], m.log_time, effort))

    def _parameter_event(self, m, msg) -> None:
        self.events.append(parameter_event(msg))

    def _diagnostics(self, m, msg) -> None:
        for status in msg.status:
            if status.name.endswith('control loop'):
                self.loop = loop_values(status.values)


def loop_values(key_values) -> dict:
    """Read a diagnostic status's key-values as the plant wrote them: counts, figures, words."""
    out = {}
    for kv in key_values:
        for kind in (int, float, str):
            try:
                out[kv.key] = kind(kv.value)
                break
            except ValueError:
                continue
    return out


def _parameter_history(run: RunData, metadata: list, events: list) -> None:
    """
    Fill ``run.initial`` and ``run.changes``.

    Initial values are the recorder's snapshot of each loop node (a value changed before the
    snapshot was taken is left to the event that changed it), then the declarations seen in
    /parameter_events; every later set of a loop node's parameter is a change.
    """
    for md in metadata:
        if md.name != 'shimmy_parameters':
            continue
        node = md.metadata.get('node', '').rsplit('/', 1)[-1]
        stamp = int(md.metadata.get('time_ns', 0))
        for k, v in json.loads(md.metadata.get('values', '{}')).items():
            if not any(e.node == node and k in e.changed and e.stamp_ns < stamp for e in events):
                run.initial[(node, k)] = v
    for e in sorted(events, key=lambda e: e.stamp_ns):
        for k, v in e.new.items():
            run.initial[(e.node, k)] = v
        if e.changed and e.node in names.LOOP_NODES:
            run.changes.append(Change((e.stamp_ns - run.t0_ns) * 1e-9, e.node, e.changed))


def _align(run: RunData, rows: list, torques: list, has_torque_topic: bool) -> None:
    """
    Put the states in stamp order on the run's time base, and the torque arrivals onto it.

    Arrival (log) times go onto the states' time base through the states' own log times: the
    same in real time and in lockstep, where stamps are simulated time.
    """
    arr = np.array(sorted(rows), dtype=float)
    run.t = (arr[:, 0] - run.t0_ns) * 1e-9
    run.y, run.delta, run.effort = arr[:, 1], arr[:, 2], arr[:, 4]
    if not has_torque_topic:
        return
    by_log = np.argsort(arr[:, 3], kind='stable')
    torques = sorted(torques)
    run.torque_t = np.interp(np.array([t for t, _, _ in torques], dtype=float),
                             arr[by_log, 3], run.t[by_log])
    run.torque_seq = np.array([q for _, q, _ in torques], dtype=float)
    run.torque_value = np.array([v for _, _, v in torques], dtype=float)


def load_run(path, topic: str = names.JOINT_STATES.name, joints=names.JOINTS) -> RunData:
    """
    Read a recorded run: the states of ``joints`` (lateral, steer) on ``topic``, and more.

    ``topic`` matches the recorded topic's full name or its last part.
    """
    d = _Decoder(topic, joints).read(path)
    run = RunData(complete=d.contents.complete, loop=d.loop, lost=dict(d.gaps.lost),
                  damage=d.contents.damage, first_log_ns=d.first_log)
    run.states_before_first = next((n for t, n in d.gaps.before_first.items()
                                    if t.rsplit('/', 1)[-1] == names.JOINT_STATES.short), 0)
    # times from the first state: stamps and parameter events share the plant's clock (the
    # wall clock in real time, simulated time from 0 in lockstep); log times are wall
    run.t0_ns = min(r[0] for r in d.rows) if d.rows else (d.first_log or 0)
    _parameter_history(run, d.contents.metadata, d.events)
    if d.rows:
        run.topic = topic
        has_torque = any(ch.topic.rsplit('/', 1)[-1] == names.STEER_TORQUE.short
                         for ch in d.contents.channels.values())
        _align(run, d.rows, d.torques, has_torque)
    return run
