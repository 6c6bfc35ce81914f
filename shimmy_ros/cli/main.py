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
``shimmy``: one command whose subcommands start each executable of the package.

``shimmy plant --ros-args -p k:=30000`` does exactly what
``ros2 run shimmy_ros plant --ros-args -p k:=30000`` does on a ROS install: both call the
same ``main`` with the same arguments.
"""
from __future__ import annotations

import importlib
import os
import signal
import sys

from shimmy_ros import names

#: subcommand -> (module, help); the ROS executables are the same names in setup.py
COMMANDS = {
    'plant': ('shimmy_ros.nodes.plant', 'real-time shimmy plant node'),
    'controller': ('shimmy_ros.nodes.controller', 'damping controller node T = -lambda delta_dot'),
    'rig': ('shimmy_ros.nodes.rig', 'plant + controller in one process; prints a summary'),
    'recorder': ('shimmy_ros.nodes.recorder',
                 'record the rig topics to one rosbag2-compatible MCAP'),
    'foxglove': ('shimmy_ros.nodes.foxglove_bridge', 'serve the rig to Foxglove (WebSocket, port '
                 '8765): topics, parameters, /plant/reset'),
    'replay': ('shimmy_ros.cli.replay', 'republish a recording: FILE [--rate R] [--loop] ...'),
    'report': ('shimmy_ros.cli.report', 'segments of a run, measured vs model: FILE [--json] '
               '[--plot PNG]'),
    'info': ('shimmy_ros.cli.report:info_main', 'like ros2 bag info: FILE'),
    'identify': ('shimmy_ros.cli.identify', 'model parameters with confidence from a recording: '
                 'FILE [--params k,sigma,C] [--json]'),
    'analyze': ('shimmy_ros.cli.analyze', 'eig|sweep|critical|margin|chart|response|tune|'
                'orbits|basin|folds|regions'),
    'design': ('shimmy_ros.cli.design', 'the damper safe over a box of starts and a speed range, '
               'with tolerances, checked by simulation: --speeds 4:20:2 [--vary ...]'),
    'study': ('shimmy_ros.cli.study', 'many nonlinear runs: --grid/--vary/--set, one table '
              'and a summary [--workers N | --scheduler ADDR]'),
    'param': ('shimmy_ros.cli.param', 'list|get|set|describe parameters, as ros2 param'),
}
#: plain command-line tools (argv without the program name); the rest are ROS executables
TOOLS = {'param', 'report', 'info', 'analyze', 'identify', 'study', 'design'}
#: the ROS executables whose --help lists their nodes' parameters (replay has options of its
#: own), and the nodes each one runs
NODES_OF = {names.PLANT: (names.PLANT,), names.CONTROLLER: (names.CONTROLLER,),
            names.RIG: (names.RIG, names.PLANT, names.CONTROLLER),
            names.RECORDER: (names.RECORDER,), names.FOXGLOVE: (names.FOXGLOVE,)}


def usage() -> str:
    rows = '\n'.join(f'  {name:<12}{help_}' for name, (_, help_) in COMMANDS.items())
    return f'usage: shimmy COMMAND [args] [--ros-args ...]\n\ncommands:\n{rows}\n'


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] in ('-h', '--help', 'help'):
        sys.stdout.write(usage())
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        sys.stderr.write(f"shimmy: unknown command '{name}'\n" + usage())
        return 2
    if answered_help(name, rest):
        return 0
    return guarded(name, lambda: _loaded(name)(rest if name in TOOLS else
                                               [f'shimmy {name}'] + rest))


def answered_help(name: str, args: list) -> bool:
    """
    Print a ROS executable's help if its arguments (before ``--ros-args``) ask for it.

    Returns True if it did (the command then runs nothing).
    """
    if name not in NODES_OF:
        return False
    head = args[:args.index('--ros-args')] if '--ros-args' in args else args
    if not any(a in ('-h', '--help') for a in head):
        return False
    sys.stdout.write(executable_help(name))
    return True


def executable_help(name: str) -> str:
    """
    Return the help of the ROS executable ``name``: what it runs and its nodes' parameters.

    A node takes no options but ROS arguments; without this, ``shimmy rig --help`` would run
    a rig for its default 10 s and record it.
    """
    from shimmy_ros import table  # the table (numpy, the model) only when asked
    lines = [f'usage: shimmy {name} [--ros-args -p NAME:=VALUE ... | --params-file FILE]',
             f'       ros2 run shimmy_ros {name} [the same]', '', COMMANDS[name][1], '',
             'parameters (-p NAME:=VALUE at start; live: shimmy param set / ros2 param set):']
    for node in NODES_OF[name]:
        lines.append(f'  {node}:')
        for row in table.for_node(node):
            limits = row.constraint_text()
            lines.append(f'    {row.name:<26} {row.default!r:<12} {row.full_description()}'
                         + (f'; {limits}' if limits else ''))
    return '\n'.join(lines) + '\n'


def guarded(name: str, run) -> int:
    """
    Run a command's ``main`` (``run()``): its exit code, and one line for what ends it early.

    Ctrl-C (start-up included) is 'interrupted', exit 130; an output that cannot be written
    (``--json > /dev/full``, a full disk) is one line, exit 1; a reader that left (``| head``)
    is no error. Never a traceback for these.
    """
    try:
        rc = run()
        sys.stdout.flush()
        return rc
    except BrokenPipeError:  # `shimmy ... | head`: the reader left, not an error of ours
        _quiet_stdout()
        return 0
    except KeyboardInterrupt:
        sys.stderr.write(f'shimmy {name}: interrupted\n')
        return 130
    except OSError as exc:
        _quiet_stdout()
        where = f' ({exc.filename})' if exc.filename else ' (the output)'
        sys.stderr.write(f'shimmy {name}: cannot write{where}: {exc.strerror or exc}\n')
        return 1


def _quiet_stdout() -> None:
    """Send what is left of stdout to /dev/null (Python would fail again at exit)."""
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


def _loaded(name: str):
    """
    Import the command's module, a Ctrl-C meanwhile ending the process at once (exit 130).

    An import that a KeyboardInterrupt cuts short leaves its modules half made, and the
    next import of them fails with a confusing traceback; nothing has started yet, so there
    is nothing to stop cleanly.
    """
    def interrupted(_signum, _frame):
        os.write(2, f'shimmy {name}: interrupted\n'.encode())
        os._exit(130)
    previous = signal.signal(signal.SIGINT, interrupted)
    try:
        return _entry(name)
    finally:
        signal.signal(signal.SIGINT, previous)


def _entry(name: str):
    """Return the function that runs the command ``name`` (its module's ``main`` by default)."""
    module_name, _, func = COMMANDS[name][0].partition(':')
    return getattr(importlib.import_module(module_name), func or 'main')


def program() -> None:
    """Run the shimmy command as the program of this process (quick exit for ROS executables)."""
    argv = sys.argv[1:]
    rc = main(argv)
    if argv and argv[0] in COMMANDS and argv[0] not in TOOLS:
        from shimmy_ros.nodes.spin import exit_program
        exit_program(rc)
    sys.exit(rc)


def _executable(name: str):
    """Return the console script of the ROS executable ``name`` (``ros2 run shimmy_ros NAME``)."""
    def run() -> None:
        if answered_help(name, sys.argv[1:]):
            sys.exit(0)
        rc = guarded(name, lambda: _loaded(name)())   # as a console script: main() reads argv
        from shimmy_ros.nodes.spin import exit_program
        exit_program(rc)
    run.__name__ = name
    return run


plant, controller, rig, recorder, foxglove, replay = (
    _executable(n) for n in ('plant', 'controller', 'rig', 'recorder', 'foxglove', 'replay'))


if __name__ == '__main__':
    program()
