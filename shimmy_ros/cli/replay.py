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

from shimmy_ros import names, table
from shimmy_ros.nodes import replay as replay_node
from shimmy_ros.nodes.spin import split_ros_args
from shimmy_ros.recording.salvage import UnusableFile
from shimmy_ros.views.foxglove_playback import Playback, RecordingSource

#: the replay node's parameters ``shimmy replay`` takes as options (flags: booleans)
OPTIONS = ('rate', 'loop', 'start_offset', 'topics', 'max_gap', 'delay', 'wait_for_subscribers')


def _ros_value(value) -> str:
    """Return a parameter value as ``-p name:=VALUE`` writes it (YAML)."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, list):
        return '[' + ','.join(f'"{v}"' for v in value) + ']'
    return str(value)


def cli_to_ros_args(argv) -> list:
    """
    ``shimmy replay FILE --rate 4 ...`` -> ROS arguments for the replay node.

    Each option is a parameter of the replay node, described (and defaulted) by the table;
    only the options given are passed, so the node's own defaults hold for the rest.
    """
    rows = {p.name: p for p in table.for_node(names.REPLAY)}
    ap = argparse.ArgumentParser(prog='shimmy replay', description='Republish a recording')
    ap.add_argument('file')
    for name in OPTIONS:
        row = rows[name]
        flag = '--' + name.replace('_', '-')
        what = f'{row.description} (default {_ros_value(row.default)})'
        if isinstance(row.default, bool):
            ap.add_argument(flag, action='store_true', default=argparse.SUPPRESS, help=what)
        elif isinstance(row.default, list):
            ap.add_argument(flag, nargs='+', default=argparse.SUPPRESS, metavar='PATTERN',
                            help=what)
        else:
            ap.add_argument(flag, type=type(row.default), default=argparse.SUPPRESS,
                            metavar=row.unit.upper() or 'X', help=what)
    ap.add_argument('--foxglove', action='store_true',
                    help='serve it to Foxglove with its playback controls instead of '
                         'republishing (options: shimmy replay FILE --foxglove --help)')
    given = vars(ap.parse_args(argv))
    out = ['--ros-args', '-p', f'file:={given.pop("file")}']
    for name in OPTIONS:
        if name in given:
            out += ['-p', f'{name}:={_ros_value(given[name])}']
    return out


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
