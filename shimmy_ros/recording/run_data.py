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
A run of the rig in memory: its states and its parameter history (no rclpy).

:class:`RunData` is what a report reads: the states on one time base (seconds from the first
joint state), the parameters at the start and every change, the loop's last report. It is
read from a file (:func:`shimmy_ros.recording.run.load_run`) or built from what a process
kept (:func:`run_from_states`); :func:`clipped` is a part of one.

:func:`parameter_event` reads a ``rcl_interfaces/ParameterEvent``, whether rclpy made it (the
rig's own node) or mcap_ros2 decoded it from a file.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from shimmy_ros import names, table
from shimmy_ros.recording.plant_runs import PlantRuns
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
    #: [m/s], the king pin's lateral velocity (NaN where the states carry none)
    y_dot: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: [rad/s], the fork rate (NaN where the states carry none)
    delta_dot: np.ndarray = field(default_factory=lambda: np.zeros(0))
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
    #: what could not be read, in words (undecodable messages, channels without a schema)
    problems: list = field(default_factory=list)
    #: where each run of the plant in the file begins (more than one: another rig recorded
    #: into it), and which of them this is (1-based)
    plant_runs: PlantRuns = field(default_factory=lambda: PlantRuns(()))
    run_number: int = 1
    #: why the recording does not say the run's parameters ('' where it does)
    parameters_note: str = ''
    #: a part of a longer run (:func:`clipped`): the parameters {(node, name): value} in
    #: force just before it, so its first segment says what changed at its start
    before: Optional[dict] = None

    def assumed(self) -> list:
        """Return the loop nodes' parameters the recording lacks (the defaults stand in)."""
        return [f'{node}/{row.name}' for (node, _), row in table.BY_NODE.items()
                if node in names.LOOP_NODES and (node, row.name) not in self.initial]


@dataclass
class ParameterEvent:
    stamp_ns: int
    node: str          #: the node's short name
    new: dict          #: {name: value} declared
    changed: dict      #: {name: value} set
    log_ns: int = 0    #: when a recorder received it [ns] (0: not from a file)
    #: the GID (hex) of the publisher that sent it, where the file says ('' where not)
    writer: str = ''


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


def run_from_states(initial: dict, rows, events, t0_ns: Optional[int] = None) -> RunData:
    """
    Build the RunData a report reads from a file, from what a process kept in memory.

    ``initial``: {(node, name): value} at the start; ``rows``: (stamp ns, y, delta[, y_dot])
    of each state; ``events``: (stamp ns, node, {name: value}) of each change of a loop node;
    ``t0_ns``: the stamp of t = 0 (default: the first state's, as a report reads a file).
    """
    run = RunData(initial=dict(initial))
    if t0_ns is not None:
        run.t0_ns = int(t0_ns)
    if len(rows):
        arr = np.array(rows, dtype=float)
        run.t0_ns = int(arr[0, 0]) if t0_ns is None else int(t0_ns)
        run.t = (arr[:, 0] - run.t0_ns) * 1e-9
        run.y, run.delta = arr[:, 1], arr[:, 2]
        run.y_dot = arr[:, 3] if arr.shape[1] > 3 else np.full(len(arr), np.nan)
    run.changes = [Change((s - run.t0_ns) * 1e-9, n, v)
                   for s, n, v in sorted(events, key=lambda e: e[0])]
    return run


def clipped(run: RunData, t_start: float, t_end: float,
            earlier: Optional[int] = None) -> RunData:
    """
    Return the part of ``run`` in [t_start, t_end] [s], on the same time base.

    Its start holds the parameters in force at t_start; the changes are the ones inside it.
    What is measured in it is measured over it alone (a stretch of a test). ``earlier``: how
    many of the changes came before it (default: those stamped before t_start); the rest up
    to t_start are what changed at its start.
    """
    sel = (run.t >= t_start - 1e-9) & (run.t <= t_end + 1e-9)
    upto = changes_until(run.changes, t_start)
    if earlier is None:
        earlier = sum(1 for c in run.changes if c.t < t_start - 1e-9)
    part = RunData(t0_ns=run.t0_ns, t=run.t[sel], y=run.y[sel], delta=run.delta[sel],
                   y_dot=run.y_dot[sel] if len(run.y_dot) == len(run.t) else run.y_dot,
                   initial=params_at(run.initial, run.changes, upto, defaults=False),
                   changes=[c for c in run.changes[upto:] if c.t <= t_end],
                   complete=run.complete, loop=run.loop, topic=run.topic,
                   before=params_at(run.initial, run.changes, earlier, defaults=False))
    if len(run.effort) == len(run.t):
        part.effort = run.effort[sel]
    if len(run.delta_dot) == len(run.t):
        part.delta_dot = run.delta_dot[sel]
    return part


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
