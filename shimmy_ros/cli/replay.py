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
``shimmy replay FILE.mcap [--rate R] [--loop] [--start-offset S] [--topics PATTERN ...]``.

Republishes a recording on its topics (the replay node, :mod:`shimmy_ros.nodes.replay`; the
options become its parameters), or with ``--foxglove`` serves it to Foxglove with its
playback controls (:mod:`shimmy_ros.views.foxglove_playback`; no ROS). Also what
``ros2 run shimmy_ros replay`` runs, so both forms work there too: ``replay FILE --rate 4``
and ``replay --ros-args -p file:=FILE``.
"""
from __future__ import annotations

import argparse
import signal
import sys
import time

from shimmy_ros import names
from shimmy_ros.nodes import replay as replay_node
from shimmy_ros.nodes.spin import split_ros_args
from shimmy_ros.recording.bag import UnusableFile
from shimmy_ros.views.foxglove_playback import Playback, RecordingSource


def cli_to_ros_args(argv) -> list:
    """``shimmy replay FILE --rate 4 ...`` -> ROS arguments for the replay node."""
    ap = argparse.ArgumentParser(prog='shimmy replay', description='Republish a recording')
    ap.add_argument('file')
    ap.add_argument('--rate', type=float, default=1.0, help='speed factor (default 1)')
    ap.add_argument('--loop', action='store_true', help='start again at the end')
    ap.add_argument('--start-offset', type=float, default=0.0, metavar='S',
                    help='skip the first S seconds')
    ap.add_argument('--topics', nargs='+', default=['*'], metavar='PATTERN',
                    help='topics to republish (fnmatch patterns; default all)')
    ap.add_argument('--max-gap', type=float, default=10.0, metavar='S',
                    help='cut a silence in the recording longer than S seconds to S '
                         '(default 10; 0 = as recorded)')
    ap.add_argument('--delay', type=float, default=1.0, metavar='S',
                    help='wait S seconds for discovery before the first message (default 1)')
    ap.add_argument('--wait-for-subscribers', action='store_true',
                    help='before the first message, wait until each replayed topic has a '
                         'subscriber (then --delay more), as rosbag play did in ROS 1')
    ap.add_argument('--foxglove', action='store_true',
                    help='serve it to Foxglove with its playback controls instead of '
                         'republishing (options: shimmy replay FILE --foxglove --help)')
    a = ap.parse_args(argv)
    topics = '[' + ','.join(f'"{t}"' for t in a.topics) + ']'
    return ['--ros-args', '-p', f'file:={a.file}', '-p', f'rate:={a.rate}',
            '-p', f'loop:={str(a.loop).lower()}', '-p', f'start_offset:={a.start_offset}',
            '-p', f'topics:={topics}', '-p', f'delay:={a.delay}', '-p', f'max_gap:={a.max_gap}',
            '-p', f'wait_for_subscribers:={str(a.wait_for_subscribers).lower()}']


def foxglove_main(argv) -> int:
    """``shimmy replay FILE --foxglove [--host H] [--port P] [--topics PATTERN ...]``."""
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
    a = ap.parse_args(argv)
    try:
        source = RecordingSource(a.file, a.topics)
    except (UnusableFile, OSError) as exc:
        print(f'shimmy replay: {a.file}: {exc}', file=sys.stderr)
        return 2
    for line in source.damage.lines(source.time_range[0]):
        print(f'shimmy replay: {a.file}: {line}', file=sys.stderr)
    for topic, why in source.unplayable.items():
        print(f'shimmy replay: {a.file}: not serving {topic}: {why}', file=sys.stderr)
    if names.serves_other_machines(a.host):
        print(f'shimmy replay: serving on {a.host}: other machines can connect',
              file=sys.stderr)
    playback = Playback(source)
    try:
        server = playback.serve(a.host, a.port)
    except RuntimeError as exc:
        print(f'shimmy replay: cannot serve on {a.host}:{a.port}: {exc}', file=sys.stderr)
        return 2
    lo, hi = source.time_range
    print(f'serving {len(source.rows)} messages ({(hi - lo) * 1e-9:.1f} s) of {a.file} on '
          f'ws://{a.host}:{server.port} with playback controls; paused at the start; Ctrl-C '
          'ends', flush=True)
    # SIGTERM ends it as Ctrl-C does: the server stopped, the count said, exit 0
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        playback.stop()
        print(f'sent {playback.sent} messages', flush=True)
    return 0


def _interrupt(_signum, _frame):
    raise KeyboardInterrupt


def main(args=None) -> int:
    args = sys.argv if args is None else args
    if '--foxglove' in args[1:]:   # to Foxglove, with its playback controls: no ROS here
        return foxglove_main(args[1:])
    if len(args) > 1 and (not args[1].startswith('-') or args[1] in ('-h', '--help')):
        # shimmy replay FILE [options]
        head, ros_args = split_ros_args(args)
        args = [head[0]] + cli_to_ros_args(head[1:]) + ros_args[1:]
    return replay_node.main(args)


if __name__ == '__main__':
    sys.exit(main())
