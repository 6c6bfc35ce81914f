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
What the tests that start processes share: the command, and a process as a user runs it.

:class:`Proc` starts a command, collects its output as it comes (so a chatty process never
blocks on a full pipe), waits for a line, and stops it as a terminal's Ctrl-C does, with the
package's own :func:`shimmy_ros.nodes.children.interrupt_and_wait`: a process that does not
end within the timeout is killed, and the test that stopped it fails saying so. The Foxglove
tests' clients are in ``foxglove_clients.py``.
"""
import os
import re
import signal
import subprocess
import sys
import threading
import time

from shimmy_ros.nodes.children import interrupt_and_wait

#: `shimmy ...` as the tests run it (the installed entry point, without relying on PATH)
SHIMMY = [sys.executable, '-m', 'shimmy_ros.cli.main']


class Proc:
    """
    A process and its output (stdout and stderr in one stream), line by line.

    ``group``: it gets a process group of its own, and a stop signals the whole group, as a
    terminal's Ctrl-C does (``ros2 launch`` and its children).
    """

    def __init__(self, cmd, env=None, group: bool = False):
        self.cmd, self.group = list(cmd), group
        self.proc = subprocess.Popen(self.cmd, env=env, stdin=subprocess.DEVNULL,
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, start_new_session=group)
        self.lines = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line)

    @property
    def output(self) -> str:
        return ''.join(self.lines)

    @property
    def returncode(self):
        return self.proc.returncode

    def alive(self) -> bool:
        return self.proc.poll() is None

    def wait_for(self, pattern: str, timeout: float = 30.0):
        """Return the match of the first output line that has ``pattern``; fail if none comes."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for line in list(self.lines):
                m = re.search(pattern, line)
                if m:
                    return m
            assert self.alive(), f'{self.cmd} ended:\n{self.output}'
            time.sleep(0.05)
        raise AssertionError(f'no {pattern!r} in {timeout} s:\n' + self.output)

    def signal(self, sig=signal.SIGINT) -> None:
        """Send ``sig`` (to the group, for a group) without waiting."""
        if self.alive():
            if self.group:
                os.killpg(self.proc.pid, sig)
            else:
                self.proc.send_signal(sig)

    def wait(self, timeout: float = 60.0) -> str:
        """Wait for it to end by itself; its output. Fail (killing it) if it does not."""
        try:
            self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            interrupt_and_wait(self.proc, 0.0, group=self.group)
            raise AssertionError(f'{self.cmd} did not end in {timeout} s:\n{self.output}')
        self._reader.join(5)
        return self.output

    def stop(self, timeout: float = 30.0, already_signalled: bool = False) -> str:
        """
        End it as Ctrl-C does (SIGINT); its output. Fail if it does not end within ``timeout``.

        ``already_signalled``: a SIGINT was sent (to several at once): wait for that one first.
        """
        own = timeout if already_signalled else 0.0
        ended = interrupt_and_wait(self.proc, 1.0 if already_signalled else timeout, own,
                                   group=self.group)
        self._reader.join(5)
        assert ended, f'no clean end within {timeout:g} s of SIGINT: {self.cmd}\n{self.output}'
        return self.output


def shimmy(*args, env=None, group: bool = False) -> Proc:
    """``shimmy ARGS...`` as a running process."""
    return Proc(SHIMMY + list(args), env=env, group=group)


def stop_all(procs, timeout: float = 30.0) -> list:
    """
    SIGINT every process at once (as one Ctrl-C reaches a whole launch), then wait for each.

    Returns their outputs; fails naming those that had to be killed (after all are ended, so a
    hang fails this test alone and does not load the machine for every test after it).
    """
    for p in procs:
        p.signal(signal.SIGINT)
    outs, hung = [], []
    for p in procs:
        ended = interrupt_and_wait(p.proc, 1.0, timeout, group=p.group)
        p._reader.join(5)
        outs.append(p.output)
        if not ended:
            hung.append(p.cmd)
    assert not hung, f'no clean end within {timeout:g} s of SIGINT: {hung}'
    return outs


def assert_the_loop_kept_up(log: str) -> None:
    """
    Check a real-time rig's control loop by the summary it printed, as test_loop does in-process.

    A state goes unanswered only when the machine stalled the loop past its slots (the plant
    then catches up without waiting): never more misses than late steps (the exact count the
    timing line prints), and most answered.
    How many are answered on a quiet machine is a speed figure: ``bench/bench_loop.py``
    prints it beside a bare baseline (99.8% alone here; 91.9% on a busy CI machine).
    """
    loop = re.search(r'control loop: (\d+) of (\d+) states answered \([\d.]+%\), (\d+) missed',
                     log)
    timing = re.search(r'timing: [\d.]+% of steps within 1 ms of their slot \((\d+) late\)',
                       log)
    assert loop and timing, log[-2000:]
    answered, decided, missed = (int(g) for g in loop.groups())
    assert missed <= int(timing[1]), (missed, timing[0], log[-2000:])
    assert answered > 0.85 * decided, log[-2000:]
