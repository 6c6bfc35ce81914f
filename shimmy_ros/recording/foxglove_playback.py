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

``shimmy replay FILE.mcap --foxglove [--host H] [--port P] [--topics PATTERN ...]``. The
recorded messages go out on a Foxglove WebSocket server as recorded (CDR bytes, the file's
``ros2msg`` schemas), paced by their log time, with the PlaybackControl capability: play,
pause, seek and speed from Foxglove's playback bar. It starts paused at the first message.
The server's time follows the playback.
"""
from __future__ import annotations

import argparse
import bisect
import fnmatch
import math
import sys
import threading
import time

import foxglove
from foxglove import Channel, Schema
from foxglove.websocket import Capability, PlaybackCommand, PlaybackState, PlaybackStatus
from shimmy_ros.recording.bag import BagContents, read_messages, UnusableFile

MIN_SPEED, MAX_SPEED = 0.01, 100.0
TIME_PERIOD_S = 1 / 60      #: the server's time is sent this often while playing [s]


def clamp_speed(speed: float) -> float:
    if math.isnan(speed) or speed < MIN_SPEED:
        return MIN_SPEED
    return min(speed, MAX_SPEED)


class Player:
    """
    The messages of one recording, played to a server from a thread of its own.

    Kept in memory in log-time order, so a seek is a bisection and never waits for a chunk.
    """

    def __init__(self, path: str, topics=('*',)):
        contents = BagContents()
        rows = [(m.log_time, m.topic, m.data) for m in read_messages(path, contents=contents)
                if any(fnmatch.fnmatchcase(m.topic, p) for p in topics)]
        if not rows:
            raise UnusableFile('no messages to play')
        rows.sort(key=lambda r: r[0])   # stable: the file's order among equal times
        self.path = path
        self.rows = rows                     #: (log time [ns], topic, CDR bytes)
        self.damage = contents.damage
        self.context = foxglove.Context()
        self.channels = {}
        played = {r[1] for r in rows}
        for ch in contents.channels.values():
            if ch.topic in self.channels or ch.topic not in played:
                continue
            sch = contents.schemas.get(ch.schema_id)
            schema = Schema(name=sch.name, encoding=sch.encoding, data=sch.data) if sch else None
            self.channels[ch.topic] = Channel(ch.topic, message_encoding=ch.message_encoding,
                                              schema=schema, context=self.context)
        self.index = 0                       #: the next message to send
        self.current = rows[0][0]            #: playback time [ns]
        self.speed = 1.0
        self.status = PlaybackStatus.Paused
        self.sent = 0
        self._anchor = (time.monotonic(), self.current)   # (wall s, log ns) of the last change
        self._cond = threading.Condition()
        self._stop = False
        self.server = None
        self.thread = threading.Thread(target=self._run, name='playback', daemon=True)

    @property
    def time_range(self) -> tuple:
        return self.rows[0][0], self.rows[-1][0]

    def serve(self, host: str = '127.0.0.1', port: int = 8765):
        self.server = foxglove.start_server(
            name=f'shimmy_ros replay {self.path}', host=host, port=port,
            capabilities=[Capability.PlaybackControl, Capability.Time],
            playback_time_range=self.time_range, server_listener=self, context=self.context)
        self.thread.start()
        return self.server

    # ------------------------------------------------------------ requests (server thread)
    def _state(self, did_seek: bool = False, request_id=None) -> PlaybackState:
        return PlaybackState(status=self.status, current_time=self.current,
                             playback_speed=self.speed, did_seek=did_seek,
                             request_id=request_id)

    def _reanchor(self) -> None:
        self._anchor = (time.monotonic(), self.current)

    def on_playback_control_request(self, request) -> PlaybackState:
        with self._cond:
            self._advance_clock()
            did_seek = request.seek_time is not None
            if did_seek:
                lo, hi = self.time_range
                self.current = max(lo, min(int(request.seek_time), hi))
                self.index = bisect.bisect_left(self.rows, self.current, key=lambda r: r[0])
                if self.status == PlaybackStatus.Ended:
                    self.status = PlaybackStatus.Paused
            self.speed = clamp_speed(float(request.playback_speed))
            if request.playback_command == PlaybackCommand.Play:
                if self.status != PlaybackStatus.Ended:
                    self.status = PlaybackStatus.Playing
            elif self.status != PlaybackStatus.Ended:
                self.status = PlaybackStatus.Paused
            self._reanchor()
            self._cond.notify_all()
            return self._state(did_seek, request.request_id)

    def _advance_clock(self) -> None:
        """While playing, the playback time runs with the wall clock (times the speed)."""
        if self.status == PlaybackStatus.Playing:
            wall0, log0 = self._anchor
            upto = self.rows[self.index][0] if self.index < len(self.rows) else self.time_range[1]
            self.current = min(log0 + int((time.monotonic() - wall0) * self.speed * 1e9), upto)

    # ------------------------------------------------------------ the playing thread
    def _run(self) -> None:
        last_time_sent = 0.0
        while True:
            with self._cond:
                if self._stop:
                    return
                if self.status != PlaybackStatus.Playing:
                    self._cond.wait(0.1)
                    continue
                if self.index >= len(self.rows):
                    self.status = PlaybackStatus.Ended
                    self.current = self.time_range[1]
                    self.server.broadcast_playback_state(self._state())
                    continue
                log_time, topic, data = self.rows[self.index]
                wall0, log0 = self._anchor
                wait = wall0 + (log_time - log0) * 1e-9 / self.speed - time.monotonic()
                if wait > 0:
                    self._cond.wait(min(wait, 0.1))   # a request may change the plan
                    continue
                self.index += 1
                self.current = log_time
                channel = self.channels.get(topic)
            if channel is not None:
                channel.log(data, log_time=log_time)
                self.sent += 1
            now = time.monotonic()
            if now - last_time_sent >= TIME_PERIOD_S:
                last_time_sent = now
                self.server.broadcast_time(log_time)

    def stop(self) -> None:
        with self._cond:
            self._stop = True
            self._cond.notify_all()
        if self.thread.is_alive():
            self.thread.join(timeout=5)
        if self.server is not None:
            self.server.stop()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog='shimmy replay FILE --foxglove',
        description='Serve a recording to Foxglove, with its playback controls')
    ap.add_argument('file')
    ap.add_argument('--foxglove', action='store_true', help='(this mode)')
    ap.add_argument('--host', default='127.0.0.1', help='address to listen on (default '
                    '127.0.0.1; anything else serves other machines)')
    ap.add_argument('--port', type=int, default=8765, help='TCP port (default 8765; 0 = any)')
    ap.add_argument('--topics', nargs='+', default=['*'], metavar='PATTERN',
                    help='topics to serve (fnmatch patterns; default all)')
    a = ap.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        player = Player(a.file, a.topics)
    except (UnusableFile, OSError) as exc:
        print(f'shimmy replay: {a.file}: {exc}', file=sys.stderr)
        return 2
    for line in player.damage.lines(player.time_range[0]):
        print(f'shimmy replay: {a.file}: {line}', file=sys.stderr)
    if a.host not in ('127.0.0.1', 'localhost', '::1'):
        print(f'shimmy replay: serving on {a.host}: other machines can connect',
              file=sys.stderr)
    try:
        server = player.serve(a.host, a.port)
    except RuntimeError as exc:
        print(f'shimmy replay: cannot serve on {a.host}:{a.port}: {exc}', file=sys.stderr)
        return 2
    lo, hi = player.time_range
    print(f'serving {len(player.rows)} messages ({(hi - lo) * 1e-9:.1f} s) of {a.file} on '
          f'ws://{a.host}:{server.port} with playback controls; paused at the start; Ctrl-C '
          'ends', flush=True)
    try:
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        player.stop()
        print(f'sent {player.sent} messages', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
