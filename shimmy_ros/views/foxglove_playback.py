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
A recording served to Foxglove with its playback controls (no ROS needed).

``shimmy replay FILE.mcap --foxglove`` (:mod:`shimmy_ros.cli.replay`). The recorded messages
go out on a Foxglove WebSocket server as recorded (CDR bytes, the file's ``ros2msg``
schemas), paced by their log time, with the PlaybackControl capability: play, pause, seek and
speed from Foxglove's playback bar. It starts paused at the first message. The server's time
follows the playback.

As the SDK's own playback example is built: :class:`RecordingSource` holds the messages and
the playback's state (what to send next, and when), :class:`PlaybackListener` (the SDK's
``ServerListener``) answers the playback bar's requests by changing that state, and
:class:`Playback` runs the thread that sends what is due.
"""
from __future__ import annotations

import bisect
import fnmatch
import math
import threading
import time

import foxglove
from foxglove import Channel, Schema
from foxglove.websocket import (Capability, PlaybackCommand, PlaybackState, PlaybackStatus,
                                ServerListener)
from shimmy_ros import names
from shimmy_ros.recording.bag_reader import BagContents, read_messages
from shimmy_ros.recording.run_params import parameter_snapshots
from shimmy_ros.recording.salvage import UnusableFile
from shimmy_ros.views.foxglove_scene import GEOMETRY, log_soon, SceneChannels

MIN_SPEED, MAX_SPEED = 0.01, 100.0
TIME_PERIOD_S = 1 / 60      #: the server's time is sent this often while playing [s]
#: messages the server holds for each client that has not read them yet: a second of a
#: 1 kHz rig's topics at 100x (the server's default, 1024, is 2.5 ms of that: a client held
#: up by the others' load on a shared core lost a quarter of a fast playback)
BACKLOG = 400_000


def clamp_speed(speed: float) -> float:
    if math.isnan(speed) or speed < MIN_SPEED:
        return MIN_SPEED
    return min(speed, MAX_SPEED)


#: the schema encodings a Foxglove client decodes each message encoding with
SCHEMA_ENCODINGS = {'cdr': ('ros2msg', 'ros2idl', 'omgidl'), 'ros1': ('ros1msg',),
                    'protobuf': ('protobuf',), 'flatbuffer': ('flatbuffer',),
                    'json': ('jsonschema', '')}


def unservable(message_encoding: str, schema) -> str:
    """Say why a channel's messages cannot be decoded by a client ('' if they can)."""
    fits = SCHEMA_ENCODINGS.get(message_encoding)
    if fits is None:
        return f'its message encoding {message_encoding!r} is not one Foxglove reads'
    if schema is None:
        return '' if '' in fits else 'its channel has no schema, so no client can decode it'
    if schema.encoding not in fits:
        return (f'its {message_encoding} messages come with a {schema.encoding!r} schema, '
                'which does not describe them')
    return ''


class RecordingSource:
    """
    The messages of one recording and where the playback stands in them.

    Kept in memory in log-time order, so a seek is a bisection and never waits for a chunk.
    Not thread-safe by itself: :class:`Playback` holds its lock around every use.
    """

    def __init__(self, path: str, topics=('*',)):
        contents = BagContents()
        rows = [(m.log_time, m.topic, m.data) for m in read_messages(path, contents=contents)
                if any(fnmatch.fnmatchcase(m.topic, p) for p in topics)]
        #: topics that cannot be served, and why (no schema, or one that does not fit)
        self.unplayable = {}
        for ch in contents.channels.values():
            why = unservable(ch.message_encoding, contents.schemas.get(ch.schema_id))
            if why:
                self.unplayable.setdefault(ch.topic, why)
        played = [r for r in rows if r[1] not in self.unplayable]
        if not played:
            why = '; '.join(f'{t}: {w}' for t, w in self.unplayable.items())
            raise UnusableFile('no messages to play' + (f' ({why})' if why else ''))
        rows = played
        rows.sort(key=lambda r: r[0])   # stable: the file's order among equal times
        self.path = path
        self.rows = rows                     #: (log time [ns], topic, CDR bytes)
        self.damage = contents.damage
        self.contents = contents
        self.index = 0                       #: the next message to send
        self.current = rows[0][0]            #: playback time [ns]
        self.speed = 1.0
        self.status = PlaybackStatus.Paused
        self._anchor = (time.monotonic(), self.current)   # (wall s, log ns) of the last change

    def plant_geometry(self) -> dict:
        """Return the plant's recorded e and v (its parameter snapshot), else {}."""
        for node, _, values in parameter_snapshots(self.contents.metadata):
            if node == names.PLANT:
                return {k: values[k] for k in GEOMETRY if k in values}
        return {}

    @property
    def time_range(self) -> tuple:
        return self.rows[0][0], self.rows[-1][0]

    def channels(self, context) -> dict:
        """One Foxglove channel per played topic, with the file's schema: {topic: Channel}."""
        out = {}
        played = {r[1] for r in self.rows}
        for ch in self.contents.channels.values():
            if ch.topic in out or ch.topic not in played:
                continue
            sch = self.contents.schemas.get(ch.schema_id)
            schema = Schema(name=sch.name, encoding=sch.encoding, data=sch.data) if sch else \
                Schema(name='', encoding='', data=b'')   # a schemaless json channel
            out[ch.topic] = Channel(ch.topic, message_encoding=ch.message_encoding,
                                    schema=schema, context=context)
        return out

    def state(self, did_seek: bool = False, request_id=None) -> PlaybackState:
        return PlaybackState(status=self.status, current_time=self.current,
                             playback_speed=self.speed, did_seek=did_seek,
                             request_id=request_id)

    def apply(self, request) -> PlaybackState:
        """Take a request of the playback bar (play or pause, speed, seek); the new state."""
        self._advance_clock()
        did_seek = request.seek_time is not None
        if did_seek:
            self.seek(int(request.seek_time))
        self.speed = clamp_speed(float(request.playback_speed))
        if self.status != PlaybackStatus.Ended:
            self.status = PlaybackStatus.Playing \
                if request.playback_command == PlaybackCommand.Play else PlaybackStatus.Paused
        self._anchor = (time.monotonic(), self.current)
        return self.state(did_seek, request.request_id)

    def seek(self, log_ns: int) -> None:
        """Go to ``log_ns`` (within the recording); an ended playback is paused there."""
        lo, hi = self.time_range
        self.current = max(lo, min(log_ns, hi))
        self.index = bisect.bisect_left(self.rows, self.current, key=lambda r: r[0])
        if self.status == PlaybackStatus.Ended:
            self.status = PlaybackStatus.Paused

    def _advance_clock(self) -> None:
        """While playing, the playback time runs with the wall clock (times the speed)."""
        if self.status == PlaybackStatus.Playing:
            wall0, log0 = self._anchor
            upto = self.rows[self.index][0] if self.index < len(self.rows) else self.time_range[1]
            self.current = min(log0 + int((time.monotonic() - wall0) * self.speed * 1e9), upto)

    def wait_for_next(self) -> float:
        """Seconds of wall time until the next message is due (0: now)."""
        wall0, log0 = self._anchor
        due = wall0 + (self.rows[self.index][0] - log0) * 1e-9 / self.speed
        return max(0.0, due - time.monotonic())

    def take_next(self) -> tuple:
        """Take the next message (log time, topic, bytes); the playback time moves to it."""
        row = self.rows[self.index]
        self.index += 1
        self.current = row[0]
        return row

    def end(self) -> None:
        self.status = PlaybackStatus.Ended
        self.current = self.time_range[1]


class PlaybackListener(ServerListener):
    """Answers the playback bar's requests (in a server thread)."""

    def __init__(self, playback: 'Playback'):
        self.playback = playback

    def on_subscribe(self, client, channel) -> None:
        """Send a latched topic (the URDF) again to a client that subscribes to it."""
        self.playback.resend_latched(channel.topic)

    def on_playback_control_request(self, request) -> PlaybackState:
        return self.playback.request(request)


class Playback:
    """A recording played to a Foxglove server from a thread of its own."""

    def __init__(self, source: RecordingSource):
        self.source = source
        self.context = foxglove.Context()
        self.channels = source.channels(self.context)
        #: the 3D panel's /tf and /shimmy/scene, made from the played joint_states
        self.scene = SceneChannels(self.context, lambda on: None)
        self.scene.on_plant_parameters(source.plant_geometry())
        self.sent = 0
        #: robot_description: the last one sent (at first the file's first), for each new client
        self.latched = {topic: (data, t) for t, topic, data in reversed(source.rows)
                        if topic.rsplit('/', 1)[-1] == names.ROBOT_DESCRIPTION.short}
        self._cond = threading.Condition()
        self._stop = False
        self.server = None
        self.thread = threading.Thread(target=self._run, name='playback', daemon=True)

    def serve(self, host: str = '127.0.0.1', port: int = 8765):
        self.server = foxglove.start_server(
            name=f'shimmy_ros replay {self.source.path}', host=host, port=port,
            capabilities=[Capability.PlaybackControl, Capability.Time],
            playback_time_range=self.source.time_range, message_backlog_size=BACKLOG,
            server_listener=PlaybackListener(self), context=self.context)
        self.thread.start()
        return self.server

    def request(self, request) -> PlaybackState:
        """Apply a request of the playback bar to the source, and tell the thread."""
        with self._cond:
            state = self.source.apply(request)
            self._cond.notify_all()
            return state

    def _run(self) -> None:
        last_time_sent = 0.0
        while True:
            row = self._next_due()
            if row is None:
                return
            log_time, topic, data = row
            channel = self.channels.get(topic)
            if channel is not None:
                channel.log(data, log_time=log_time)
                self.sent += 1
                short = topic.rsplit('/', 1)[-1]
                if short == names.JOINT_STATES.short:
                    self.scene.on_state(log_time, data)
                elif short == names.TYRE_FORCE.short:
                    self.scene.on_tyre_force(data)
                elif short == names.ROBOT_DESCRIPTION.short:
                    self.latched[topic] = (data, log_time)
            now = time.monotonic()
            if now - last_time_sent >= TIME_PERIOD_S:
                last_time_sent = now
                self.server.broadcast_time(log_time)

    def _next_due(self):
        """Wait until the next message is due and take it; None once stopped."""
        source = self.source
        with self._cond:
            while not self._stop:
                if source.status != PlaybackStatus.Playing:
                    self._cond.wait(0.1)
                elif source.index >= len(source.rows):
                    source.end()
                    self.server.broadcast_playback_state(source.state())
                else:
                    wait = source.wait_for_next()
                    if wait <= 0:
                        return source.take_next()
                    self._cond.wait(min(wait, 0.1))   # a request may change the plan
            return None

    def resend_latched(self, topic: str) -> None:
        """Log the latched message of ``topic`` again (from a thread: the callback returns)."""
        last = self.latched.get(topic)
        channel = self.channels.get(topic)
        if last is not None and channel is not None:
            log_soon(channel, *last)

    def stop(self) -> None:
        with self._cond:
            self._stop = True
            self._cond.notify_all()
        if self.thread.is_alive():
            self.thread.join(timeout=5)
        if self.server is not None:
            self.server.stop()
