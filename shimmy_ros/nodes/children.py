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
The rig's child processes (recorder, Foxglove bridge), and how any child process is stopped.

:func:`interrupt_and_wait` ends a child as a terminal's Ctrl-C would: SIGINT, a bounded wait
for its clean end (a recorder writes its summary then), SIGKILL after that. The rig uses it
for its children, and the tests for every process they start.
"""
from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
from typing import Optional

from shimmy_ros.nodes.recorder import READY_LINE, STOPPED_LINE
from shimmy_ros.nodes.spin import child_environment, pass_signals_to, split_ros_args

#: after a signal, how long a child may take to stop on its own before it is told [s]
OWN_STOP_S = 3.0


def interrupt_and_wait(proc: subprocess.Popen, timeout: float, own_stop_s: float = 0.0,
                       group: bool = False) -> bool:
    """
    SIGINT a child process and wait for it to end; kill it after ``timeout`` seconds.

    Returns True if it ended by itself, False if it had to be killed. ``own_stop_s``: first
    wait that long for it to end on a Ctrl-C that reached it too (a terminal signals the
    whole process group), since a second SIGINT in the middle of its clean-up would only
    race it. ``group``: signal its whole process group (a child started with
    ``start_new_session``, and its own children), as a terminal's Ctrl-C does.
    """
    if own_stop_s:
        try:
            proc.wait(timeout=own_stop_s)
        except subprocess.TimeoutExpired:
            pass
    if proc.poll() is None:
        _signal(proc, signal.SIGINT, group)
    try:
        proc.wait(timeout=timeout)
        return True
    except subprocess.TimeoutExpired:
        _signal(proc, signal.SIGKILL, group)
        proc.wait()
        return False


def _signal(proc: subprocess.Popen, sig: int, group: bool) -> None:
    try:
        if group:
            os.killpg(proc.pid, sig)
        else:
            proc.send_signal(sig)
    except ProcessLookupError:
        pass   # it ended meanwhile


def ros_args_for_child(args: list) -> list:
    """Return the rig's own ``--ros-args ...`` (remappings, parameters) for a child node."""
    return split_ros_args(args)[1] or ['--ros-args']


class RecorderProcess:
    """The recorder process beside the rig: started, watched for readiness and failure."""

    def __init__(self, path: Path, args: list, use_sim_time: bool = False):
        self.path = path
        self.failure = None   #: the recorder's words when its recording stopped early
        cmd = [sys.executable, '-m', 'shimmy_ros.nodes.recorder'] + ros_args_for_child(args) + \
            ['-p', f'output:={self.path}'] + (['-p', 'use_sim_time:=true'] if use_sim_time else [])
        # it ends with the rig, even one killed with SIGKILL (spin.watch_parent)
        self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                     text=True, env=child_environment())
        pass_signals_to(self.proc)   # a SIGTERM to the rig alone ends its recording at once
        self.ready = threading.Event()
        threading.Thread(target=self._watch, daemon=True).start()

    def _watch(self) -> None:
        for line in self.proc.stdout:
            if line.startswith(READY_LINE):
                self.ready.set()
            elif line.startswith(STOPPED_LINE):
                self.failure = line[len(STOPPED_LINE):].strip()
            else:
                sys.stdout.write(line)

    def problem(self) -> Optional[str]:
        """Say why the recording is not going on (None while it is)."""
        if self.failure:
            return self.failure
        if not self.alive():
            return (f'recording stopped: the recorder exited with code {self.proc.returncode} '
                    f'(its messages are above); {self.path} holds what it had flushed')
        return None

    def alive(self) -> bool:
        return self.proc.poll() is None

    def finish(self, timeout: float = 30.0, signalled: bool = False) -> bool:
        """
        SIGINT the recorder and wait for it to close the file cleanly; True if the file is there.

        ``signalled``: the rig was stopped by a signal, which a Ctrl-C in a terminal also
        sent to the recorder (same process group); it gets a moment to end on that one first.
        """
        interrupt_and_wait(self.proc, timeout, OWN_STOP_S if signalled else 0.0)
        return self.path.exists()


class BridgeProcess:
    """The Foxglove bridge beside the rig (``foxglove:=true``), in a process of its own."""

    def __init__(self, args: list):
        cmd = [sys.executable, '-m', 'shimmy_ros.nodes.foxglove_bridge'] + \
            ros_args_for_child(args)
        self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, env=child_environment())
        pass_signals_to(self.proc)

    def finish(self, timeout: float = 10.0, signalled: bool = False) -> None:
        """SIGINT the bridge and wait for it (as :meth:`RecorderProcess.finish`)."""
        interrupt_and_wait(self.proc, timeout, OWN_STOP_S if signalled else 0.0)
