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
A recorded run's parameters at its start and every change of them, one plant's run each.

Four sources say what the loop's nodes ran with (no rclpy):

* the recorder's snapshot of each node it saw (an MCAP metadata record, stamped with the
  recorder's clock when it asked);
* each node's own message at its start on the latched ``start_parameters`` topic (every
  parameter; stamped with the node's clock then);
* declarations on ``/parameter_events`` (``new_parameters``);
* sets on ``/parameter_events`` (``changed_parameters``).

Of a run (:class:`RunSpan`: when its plant's first and last states were received), what came
before its first state (and up to :data:`START_SLACK_NS` after, where the recorder joined
the nodes late) is its start, the latest stamp winning for each parameter; a set during the
run is a change, and so is a start of a node during the run (a controller restarted with
other values), but not of a plant: a run is one plant's, and another that starts meanwhile
(a second one in the domain) is not this run's. A plant makes a new run: from run 2 of a
file on, the plant's own values must come from after the run before it ended, else they are
not known (:attr:`History.unknown_plant`) and the defaults stand in, said so.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import json
import math

from shimmy_ros import names
from shimmy_ros.recording.bag import PARAMETERS_METADATA
from shimmy_ros.recording.run_data import Change, params_at

#: how long after a run's first state a start message still counts as its start [ns] (a
#: recorder that joined the running nodes gets their latched messages about then)
START_SLACK_NS = 1_000_000_000


@dataclass(frozen=True)
class RunSpan:
    """When one run's states were received [ns of log time] (-inf/inf: not bounded)."""

    first_log: float = -math.inf
    last_log: float = math.inf
    #: the last state of the run before it (-inf: this is the file's first run)
    previous_last_log: float = -math.inf

    @property
    def start_until(self) -> float:
        """Return the last log time at which a start message is still this run's start."""
        return min(self.first_log + START_SLACK_NS, self.last_log)


@dataclass
class History:
    initial: dict = field(default_factory=dict)   #: {(node, name): value} at the start
    changes: list = field(default_factory=list)   #: [Change], in time order
    #: True where this run's plant said nothing of its parameters (run 2 on of a file)
    unknown_plant: bool = False


@dataclass(frozen=True)
class _Source:
    stamp: int          #: [ns] on the clock of whoever took it
    log: float          #: when it reached the file [ns] (a snapshot: its stamp)
    node: str
    values: dict
    snapshot: bool      #: the recorder's snapshot (it may postdate a change in the run)


def history(snapshots: list, starts: list, events: list, span: RunSpan,
            t0_ns: int) -> History:
    """
    Put one run's parameters together.

    ``snapshots``: (node, stamp ns, {name: value}) of the recorder; ``starts``: the
    ParameterEvents of ``start_parameters``; ``events``: those of ``/parameter_events`` (each
    with its ``log_ns``); ``t0_ns``: the stamp of the run's first state (changes' times are
    seconds from it).
    """
    sources, late, in_run = _sorted_sources(snapshots, starts, events, span)
    out = History()
    if span.previous_last_log > -math.inf:   # a later run: its plant's own values only
        mine = [s for s in sources if s.node != names.PLANT or s.log > span.previous_last_log]
        out.unknown_plant = not any(s.node == names.PLANT for s in mine) and \
            any(s.node == names.PLANT for s in sources)
        sources = mine
    changed_before = {}
    for e in in_run:
        for k in e.changed:
            key = (e.node, k)
            changed_before[key] = min(changed_before.get(key, e.stamp_ns), e.stamp_ns)
    for s in sorted(sources, key=lambda s: s.stamp):
        for k, v in s.values.items():
            if v is None:   # a value of no type (PARAMETER_NOT_SET): says nothing
                continue
            # a value set in the run before the snapshot was taken is left to that set
            if s.snapshot and changed_before.get((s.node, k), math.inf) < s.stamp:
                continue
            out.initial[(s.node, k)] = v
    out.changes = [Change((e.stamp_ns - t0_ns) * 1e-9, e.node, e.changed) for e in in_run
                   if e.node not in names.BESIDE_LOOP]
    out.changes.sort(key=lambda c: c.t)
    _add_restarts(out, late, t0_ns)
    return out


def _sorted_sources(snapshots: list, starts: list, events: list, span: RunSpan) -> tuple:
    """Return (the start's sources, starts of nodes during the run, sets during the run)."""
    sources = [_Source(stamp, stamp, node, values, True) for node, stamp, values in snapshots
               if stamp <= span.last_log]
    late, in_run = [], []
    for e in list(starts) + [e for e in events if e.new]:
        if e.log_ns <= span.start_until:
            sources.append(_Source(e.stamp_ns, e.log_ns, e.node, e.new, False))
        elif e.log_ns <= span.last_log and e.node not in names.BESIDE_LOOP + (names.PLANT,):
            late.append(e)   # a plant that starts during a run is another one's, not a change
    for e in events:
        if not e.changed or e.log_ns > span.last_log:
            continue
        if e.log_ns < span.first_log:   # set before the run: part of its start
            sources.append(_Source(e.stamp_ns, e.log_ns, e.node, e.changed, False))
        else:
            in_run.append(e)
    return sources, late, in_run


def _add_restarts(out: History, late: list, t0_ns: int) -> None:
    """Make each node that started during the run a change of what differs from before."""
    for e in sorted(late, key=lambda e: e.stamp_ns):
        t = (e.stamp_ns - t0_ns) * 1e-9
        before = params_at(out.initial, out.changes,
                           sum(1 for c in out.changes if c.t <= t), defaults=False)
        differ = {k: v for k, v in e.new.items() if before.get((e.node, k)) != v}
        if differ:
            out.changes.append(Change(t, e.node, differ))
            out.changes.sort(key=lambda c: c.t)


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


def parameter_snapshots(metadata: list, full_names: bool = False) -> list:
    """
    Return the recording's parameter snapshots: (node short name, time ns, {name: value}).

    ``full_names``: the node's full name as recorded. A snapshot that does not read (not a
    JSON object of values, a time that is no integer: another writer's) is left out.
    """
    out = []
    for md in metadata:
        if md.name != PARAMETERS_METADATA:
            continue
        node = md.metadata.get('node', '')
        try:
            values = json.loads(md.metadata.get('values', '{}'))
            stamp = int(md.metadata.get('time_ns', 0))
        except ValueError:
            continue
        if isinstance(values, dict):
            out.append((node if full_names else node.rsplit('/', 1)[-1], stamp, values))
    return out
