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
parameter history together (:mod:`.run_params`: the recorder's snapshot, each node's
``start_parameters``, then ``/parameter_events``, one run of the plant at a time), and
align the states and the torque's arrivals on one time base (:func:`_align`). Times are
seconds from the first joint state (its stamp). The run is a
:class:`shimmy_ros.recording.run_data.RunData`.
"""
from __future__ import annotations

from array import array
import json
import math
import struct
from types import SimpleNamespace
from typing import Optional

import numpy as np
from shimmy_ros import names
from shimmy_ros.recording.bag_reader import BagContents, read_messages, SequenceGaps
from shimmy_ros.recording.plant_runs import plant_runs
from shimmy_ros.recording.run_data import parameter_event, RunData
from shimmy_ros.recording.run_params import history, loop_values, parameter_snapshots, RunSpan
from shimmy_ros.wire.cdr import float64_value, JointStateReader


#: the plant reports its loop once a second: a run's last report comes at most this long
#: after its last state [ns]
LOOP_REPORT_SLACK_NS = 1_500_000_000


class _States:
    """The joint states read from one channel, in arrays (a long run holds millions)."""

    def __init__(self):
        self.stamp = array('q')     #: [ns]
        self.y = array('d')
        self.delta = array('d')
        self.y_dot = array('d')     #: [m/s] (NaN where a state carries no velocity)
        self.delta_dot = array('d')   #: [rad/s] (NaN likewise)
        self.log = array('q')       #: log time [ns]
        self.effort = array('d')
        self.seq = array('q')       #: the publisher's sequence numbers
        self.channel = array('q')   #: the channel (with the recorder's, the publisher) of each

    def __len__(self) -> int:
        return len(self.stamp)

    def span(self) -> tuple:
        return min(self.stamp), max(self.stamp)

    def extend(self, other: '_States') -> None:
        for name in FIELDS:
            getattr(self, name).extend(getattr(other, name))

    def within(self, lo: float, hi: float) -> '_States':
        """Return the states received in [lo, hi) of log time [ns]."""
        log = np.frombuffer(self.log, dtype=np.int64)
        keep = np.nonzero((log >= lo) & (log < hi))[0]
        out = _States()
        for name in FIELDS:
            mine = getattr(self, name)
            getattr(out, name).extend(np.frombuffer(mine, dtype=mine.typecode)[keep].tolist())
        return out


#: the arrays a _States holds
FIELDS = ('stamp', 'y', 'delta', 'y_dot', 'delta_dot', 'log', 'effort', 'seq', 'channel')


class _Decoder:
    """
    One pass over a recording: the states of two joints, torques, parameter events, loop reports.

    ``topic`` matches the states' topic by its full name, or a bare name by its last part in
    any namespace. A state whose names are empty is read by position (lateral first); one
    without the joints is skipped. Messages are CDR (the JointStates read by
    :func:`shimmy_ros.wire.cdr.joint_state`, the rest by mcap_ros2 from the file's
    schema) or JSON; a message that cannot be decoded is left out and counted, and a channel
    that cannot be decoded at all (no schema, an unknown encoding) is named in ``problems``.
    """

    def __init__(self, topic: str, joints):
        from mcap_ros2.decoder import DecoderFactory
        self.topic, self.joints = topic, tuple(joints)
        self.factory = DecoderFactory()
        self.decoders = {}
        self.contents = BagContents()
        self.gaps = SequenceGaps()
        self.states = {}      #: channel id -> _States
        self.torques = (array('q'), array('q'), array('d'))   #: log time, sequence, torque
        self.events = []      #: [ParameterEvent]
        self.starts = []      #: [ParameterEvent] of start_parameters (each node's start)
        #: [(log time ns, the plant's control-loop report, its writer's participant)]
        self.loop_reports = []
        self.first_log = None
        self.undecodable = {}   #: topic -> messages that could not be decoded
        self.unreadable = {}    #: channel id -> why none of its messages can be decoded
        self.kinds = {}         #: channel id -> what it carries (see _kind)
        self.joint_states = JointStateReader()

    def read(self, path) -> '_Decoder':
        handlers = {names.JOINT_STATES.short: self._joint_state,
                    names.PARAMETER_EVENTS.short: self._parameter_event,
                    names.START_PARAMETERS.short: self._start_parameters,
                    names.DIAGNOSTICS.short: self._diagnostics}
        torque, kinds = names.STEER_TORQUE.short, self.kinds
        for m in read_messages(path, contents=self.contents):
            self.gaps.add(m)
            if self.first_log is None or m.log_time < self.first_log:
                self.first_log = m.log_time
            kind = kinds.get(m.channel.id)
            if kind is None:
                kind = kinds[m.channel.id] = self._kind(m.topic)
            if not kind:
                continue
            try:
                if kind == torque:
                    self._torque(m)
                elif kind in handlers:
                    handlers[kind](m)
            except _Unreadable as exc:
                self.unreadable.setdefault(m.channel.id, [m.topic, str(exc), 0])[2] += 1
            except (ValueError, TypeError, KeyError, AttributeError, IndexError,
                    struct.error, UnicodeDecodeError):
                self.undecodable[m.topic] = self.undecodable.get(m.topic, 0) + 1
        return self

    def problems(self) -> list:
        """Say what was left out, one line each."""
        lines = [f'{n} messages on {topic} could not be decoded (cut short or malformed): left '
                 'out' for topic, n in sorted(self.undecodable.items())]
        for cid, (topic, why, count) in sorted(self.unreadable.items()):
            lines.append(f'channel {cid} ({topic}): {why}: its {count} messages were left out')
        return lines

    def _kind(self, topic: str) -> str:
        """Return what a recorded topic carries: the last part of its name ('' to skip it)."""
        short = topic.rsplit('/', 1)[-1]
        bare = self.topic.strip('/')
        if topic == self.topic or ('/' not in bare and short == bare):
            return names.JOINT_STATES.short
        if short == names.JOINT_STATES.short:
            return ''   # another joint_states topic than the one asked for
        known = (names.STEER_TORQUE.short, names.PARAMETER_EVENTS.short, names.DIAGNOSTICS.short,
                 names.START_PARAMETERS.short)
        return short if short in known else ''   # the rest is not read

    def _decode(self, m):
        """Return the message as an object with the fields of its type (CDR or JSON)."""
        encoding = m.channel.message_encoding
        if encoding == 'json':
            return json.loads(m.data, object_hook=_json_fields)
        if encoding != 'cdr':
            raise _Unreadable(f'message encoding {encoding!r} is not one this reader knows '
                              '(cdr, json)')
        if m.schema is None or not m.schema.data:
            raise _Unreadable('it has no schema, so its cdr cannot be decoded')
        dec = self.decoders.get(m.channel.id)
        if dec is None:
            try:
                dec = self.decoders[m.channel.id] = self.factory.decoder_for('cdr', m.schema)
            except Exception as exc:  # noqa: BLE001 - any schema mcap_ros2 cannot read
                raise _Unreadable(f'its schema {m.schema.name!r} cannot be read ({exc})') \
                    from None
        if dec is None:
            raise _Unreadable(f'its schema encoding {m.schema.encoding!r} is not ros2msg')
        return dec(m.data)

    def _torque(self, m) -> None:
        try:
            value = float64_value(m.data) if m.channel.message_encoding == 'cdr' else \
                float(self._decode(m).data)
        except (ValueError, TypeError, AttributeError):
            value = math.nan
        log, seq, torque = self.torques
        log.append(m.log_time)
        seq.append(m.sequence)
        torque.append(value)

    def _joint_state(self, m) -> None:
        if m.channel.message_encoding == 'cdr' and m.schema is not None and \
                m.schema.name.replace('/msg/', '/') == 'sensor_msgs/JointState':
            stamp, names_in, position, velocity, effort = self.joint_states.read(m.data)
        else:
            msg = self._decode(m)
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            names_in, position, effort = tuple(msg.name), msg.position, msg.effort
            velocity = getattr(msg, 'velocity', ())
        if names_in:
            if self.joints[0] not in names_in or self.joints[1] not in names_in:
                return
            i, j = names_in.index(self.joints[0]), names_in.index(self.joints[1])
        else:
            i, j = 0, 1
        if len(position) > max(i, j):
            st = self.states.get(m.channel.id)
            if st is None:
                st = self.states[m.channel.id] = _States()
            st.stamp.append(int(stamp))
            st.y.append(float(position[i]))
            st.delta.append(float(position[j]))
            st.y_dot.append(float(velocity[i]) if len(velocity) > i else math.nan)
            st.delta_dot.append(float(velocity[j]) if len(velocity) > j else math.nan)
            st.log.append(m.log_time)
            st.effort.append(float(effort[j]) if len(effort) > j else math.nan)
            st.seq.append(m.sequence or 0)
            st.channel.append(m.channel.id)

    def _parameter_event(self, m) -> None:
        event = parameter_event(self._decode(m))
        event.log_ns = m.log_time
        self.events.append(event)

    def _start_parameters(self, m) -> None:
        event = parameter_event(self._decode(m))
        event.log_ns = m.log_time
        event.writer = m.channel.metadata.get('publisher_gid', '')
        self.starts.append(event)

    def _diagnostics(self, m) -> None:
        for status in self._decode(m).status:
            if status.name.endswith('control loop'):
                self.loop_reports.append((m.log_time, loop_values(status.values),
                                          m.channel.metadata.get('publisher_gid', '')[:24]))

    def loop_in(self, lo: float, hi: float, last_state: float = math.inf,
                plants: frozenset = frozenset()) -> dict:
        """
        Return the plant's last control-loop report of a run: received in [lo, hi) of log time.

        Of a run that another follows (``last_state``: its last state's log time), a report
        received more than a report's period after its last state is the next plant's, and
        so is one whose step count went down (a new plant counts from 0 again). ``plants``:
        the participants (GID prefixes) of the run's states; a report on a channel of
        another participant is another plant's (one beside it), left out.
        """
        upto = min(hi, last_state + LOOP_REPORT_SLACK_NS)
        within = sorted((r for r in self.loop_reports if lo <= r[0] < upto and
                         (not r[2] or not plants or r[2] in plants)), key=lambda r: r[0])
        kept = []
        for report in within:
            if kept and report[1].get('steps', 0) < kept[-1][1].get('steps', 0):
                break
            kept.append(report)
        return kept[-1][1] if kept else {}


class _Unreadable(Exception):
    """None of a channel's messages can be decoded (no schema, unknown encoding)."""


class _Fields(SimpleNamespace):
    """A JSON object read as a message: its keys as attributes."""


def _json_fields(obj: dict):
    """Make a JSON object a message object (Foxglove writes ``nsec`` for ``nanosec``)."""
    if 'nsec' in obj and 'nanosec' not in obj:
        obj = {**obj, 'nanosec': obj['nsec']}
    return _Fields(**{str(k): v for k, v in obj.items()})


def _chosen_states(d: _Decoder, channel: Optional[int]) -> Optional[_States]:
    """
    Return the states to read: the channel asked for, else the one channel that has any.

    Channels one after the other in time (a publisher that came back) are read as one; two
    at the same time are two publishers, perhaps two rigs, which one run cannot mix:
    ValueError, saying how to choose.
    """
    chans = d.states
    topic_of = {cid: d.contents.channels[cid].topic for cid in chans}
    if channel is not None:
        if channel not in chans:
            have = ', '.join(f'{cid} ({topic_of[cid]})' for cid in sorted(chans)) or 'none'
            raise ValueError(f'--channel {channel}: no joint states of {", ".join(d.joints)} '
                             f'on it (channels with them: {have})')
        return chans[channel]
    if len(chans) <= 1:
        return next(iter(chans.values()), None)
    spans = sorted((st.span(), cid) for cid, st in chans.items())
    if any(later[0][0] <= earlier[0][1] for earlier, later in zip(spans, spans[1:])):
        which = ', '.join(f'{cid}: {len(chans[cid])} states' for _, cid in spans)
        raise ValueError(f'{topic_of[spans[0][1]]} has {len(chans)} channels of joint states '
                         f'at the same time ({which}): two publishers, perhaps two rigs, which '
                         'one run cannot mix; choose one with --channel ID')
    merged = _States()
    for _, cid in spans:
        merged.extend(chans[cid])
    return merged


def _align(run: RunData, st: _States, torques: tuple, has_torque_topic: bool) -> None:
    """
    Put the states in stamp order on the run's time base, and the torque arrivals onto it.

    Arrival (log) times go onto the states' time base through the states' own log times: the
    same in real time and in lockstep, where stamps are simulated time. Times stay integer
    nanoseconds until they are made relative (float64 holds 1.7e18 ns only to 256 ns).
    """
    stamp = np.frombuffer(st.stamp, dtype=np.int64)
    order = np.argsort(stamp, kind='stable')
    run.t0_ns = int(stamp[order[0]])
    run.t = (stamp[order] - run.t0_ns) * 1e-9
    run.y = np.frombuffer(st.y)[order]
    run.delta = np.frombuffer(st.delta)[order]
    run.y_dot = np.frombuffer(st.y_dot)[order]
    run.delta_dot = np.frombuffer(st.delta_dot)[order]
    run.effort = np.frombuffer(st.effort)[order]
    if not has_torque_topic:
        return
    log = np.frombuffer(st.log, dtype=np.int64)[order]
    by_log = np.argsort(log, kind='stable')
    log_times, sequences, values = torques
    t_log = np.frombuffer(log_times, dtype=np.int64)
    seq, value = np.frombuffer(sequences, dtype=np.int64), np.frombuffer(values)
    by_arrival = np.argsort(t_log, kind='stable')
    ref = int(log[by_log[0]])
    run.torque_t = np.interp((t_log[by_arrival] - ref).astype(float),
                             (log[by_log] - ref).astype(float), run.t[by_log])
    run.torque_seq = seq[by_arrival].astype(float)
    run.torque_value = value[by_arrival]


def load_run(path, topic: str = names.JOINT_STATES.name, joints=names.JOINTS,
             channel: Optional[int] = None, run_number: int = 1) -> RunData:
    """
    Read a recorded run: the states of ``joints`` (lateral, steer) on ``topic``, and more.

    ``topic`` matches the recorded topic's full name or its last part; ``channel`` picks one
    of several channels that carry it (ValueError, saying so, when they overlap and none is
    picked). A file that holds several runs of the plant (:mod:`.plant_runs`) is read one
    run at a time: ``run_number`` (1-based). What could not be decoded is in ``problems``.
    """
    d = _Decoder(topic, joints).read(path)
    run = RunData(complete=d.contents.complete, lost=dict(d.gaps.lost),
                  damage=d.contents.damage, first_log_ns=d.first_log, problems=d.problems())
    run.states_before_first = next((n for t, n in d.gaps.before_first.items()
                                    if t.rsplit('/', 1)[-1] == names.JOINT_STATES.short), 0)
    states = _chosen_states(d, channel)
    lo, hi, span = -math.inf, math.inf, RunSpan()
    if states:
        states, lo, hi, span = _one_run(run, states, run_number, [
            e.log_ns for e in d.starts + d.events if e.node == names.PLANT and e.new])
        if len(run.plant_runs) > 1:   # what this run lost, not the whole file
            run.lost, before = d.gaps.within(lo, hi)
            run.states_before_first = next(
                (n for t, n in before.items() if t.rsplit('/', 1)[-1] ==
                 names.JOINT_STATES.short), 0)
    elif run_number != 1:
        raise ValueError(f'--run {run_number}: the recording holds no run of the plant')
    plants = frozenset(d.contents.channels[c].metadata.get('publisher_gid', '')[:24]
                       for c in set(states.channel)) if states else frozenset()
    run.loop = d.loop_in(lo, hi, span.last_log, frozenset() if '' in plants else plants)
    if states is not None and len(states) > 1 and min(states.stamp) == max(states.stamp):
        raise ValueError(f'its {len(states)} joint states are all stamped '
                         f'{states.stamp[0] * 1e-9:.9f} s: their stamps give no time base')
    # times from the first state: stamps and parameter events share the plant's clock (the
    # wall clock in real time, simulated time from 0 in lockstep); log times are wall
    run.t0_ns = min(states.stamp) if states else (d.first_log or 0)
    starts, several = _of_these_plants(d, channel)
    snapshots = [s for s in parameter_snapshots(d.contents.metadata)
                 if not several or s[0] != names.PLANT]   # of which plant? either
    params = history(snapshots, starts, d.events, span, run.t0_ns)
    run.initial, run.changes = params.initial, params.changes
    if params.unknown_plant:
        run.parameters_note = (
            f'run {run_number} of {len(run.plant_runs)}: its plant said nothing of its '
            'parameters (no start_parameters, no snapshot, no declaration after run '
            f'{run_number - 1} ended), so they are unknown')
    if states:
        run.topic = topic
        has_torque = any(ch.topic.rsplit('/', 1)[-1] == names.STEER_TORQUE.short
                         for ch in d.contents.channels.values())
        _align(run, states, _torques_within(d.torques, lo, hi), has_torque)
    return run


def _of_these_plants(d: _Decoder, channel: Optional[int]) -> tuple:
    """
    Return (the start messages, less those of another plant; whether there were several).

    Where the recorder wrote each publisher to a channel of its own with its GID, a plant's
    start message and its states come from one DDS participant (the GID's first 12 bytes):
    of two plants at once, each channel of states has its own plant's parameters (and the
    recorder's snapshot of a node named plant may be either's).
    """
    plants = {e.writer[:24] for e in d.starts if e.node == names.PLANT and e.writer}
    chans = [channel] if channel is not None else list(d.states)
    prefixes = {d.contents.channels[cid].metadata.get('publisher_gid', '')[:24] for cid in chans}
    if not chans or '' in prefixes:
        return d.starts, False
    return [e for e in d.starts if e.node != names.PLANT or not e.writer or
            e.writer[:24] in prefixes], len(plants - prefixes) > 0 and len(plants) > 1


def _one_run(run: RunData, states: _States, number: int, plant_starts=()) -> tuple:
    """
    Find the plant's runs and keep run ``number``'s states: (states, lo, hi, RunSpan).

    [lo, hi) is the run's window of log time (lo -inf for run 1: what came before it is its
    own); the span says when its states came, and when the run before it ended.
    """
    log = np.frombuffer(states.log, dtype=np.int64)
    run.plant_runs = plant_runs(log, np.frombuffer(states.seq, dtype=np.int64),
                                np.frombuffer(states.channel, dtype=np.int64), plant_starts,
                                np.frombuffer(states.stamp, dtype=np.int64))
    if run.plant_runs.interleaved:
        raise ValueError(
            f"two publishers' joint states interleave on one channel (their sequence numbers "
            f'go back {run.plant_runs.interleaved} times: two plants at once, recorded with '
            'one channel for both): they cannot be told apart, so none is read as a run')
    run.run_number = number
    lo, hi = run.plant_runs.window(number)
    if len(run.plant_runs) < 2:
        return states, -math.inf, math.inf, RunSpan(first_log=int(log.min()))
    previous = -math.inf
    if number > 1:
        p_lo, p_hi = run.plant_runs.window(number - 1)
        previous = int(log[(log >= p_lo) & (log < p_hi)].max())
    mine = log[(log >= lo) & (log < hi)]
    span = RunSpan(int(mine.min()), int(mine.max()) if hi < math.inf else math.inf, previous)
    return states.within(lo, hi), (lo if number > 1 else -math.inf), hi, span


def _torques_within(torques: tuple, lo: float, hi: float) -> tuple:
    """Return the (log times, sequence numbers, torques) received in [lo, hi) of log time."""
    log = np.frombuffer(torques[0], dtype=np.int64)
    if not len(log) or (lo == -math.inf and hi == math.inf):
        return torques
    keep = (log >= lo) & (log < hi)
    return tuple(array(a.typecode, np.frombuffer(a, dtype=a.typecode)[keep].tolist())
                 for a in torques)
