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
``ros2 launch`` signalling its children on Python before 3.13 without reaping them first.

A terminal's Ctrl-C reaches every process of its group: the launched nodes and ``ros2
launch`` alike. Launch then signals each child once more, through asyncio, and on Python
3.12 and older asyncio does that with ``subprocess.Popen.send_signal``, which polls the child
first (``waitpid``). A node that has already ended cleanly is reaped by that poll, and
asyncio's child watcher, whose own ``waitpid`` then finds no child, reports exit code 255:
launch prints "Unknown child process pid ..., will report returncode 255" and "process has
died" for a node that exited with 0. CPython fixed this in 3.13 (gh-87744, PR 121126):
asyncio signals the pid with ``os.kill``. :func:`signal_children_without_reaping` applies
that fix in the launch process that loads this package's launch files (a node's own end does
not change: the earlier the node is clean, the likelier launch reports it wrong).
"""
import asyncio.base_subprocess
import os
import signal
import sys


def _send_signal(transport, sig: int) -> None:
    """Send ``sig`` to the transport's process (CPython 3.13's ``send_signal``)."""
    transport._check_proc()   # asyncio's own check: closed transports refuse
    try:
        os.kill(transport._proc.pid, sig)
    except ProcessLookupError:
        pass   # ended, and reaped by the child watcher: nothing to signal


def _terminate(transport) -> None:
    _send_signal(transport, signal.SIGTERM)


def _kill(transport) -> None:
    _send_signal(transport, signal.SIGKILL)


def signal_children_without_reaping() -> bool:
    """
    Make asyncio's subprocess transports signal with ``os.kill``, as Python 3.13 does.

    Returns True if this Python needed it (before 3.13, POSIX); idempotent.
    """
    if sys.version_info >= (3, 13) or os.name != 'posix':
        return False
    transport = asyncio.base_subprocess.BaseSubprocessTransport
    transport.send_signal = _send_signal
    transport.terminate = _terminate
    transport.kill = _kill
    return True
