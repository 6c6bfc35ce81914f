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
Process entry helper shared by the executables: init, spin, clean shutdown on Ctrl-C.

The executor is rclpy's ``EventsExecutor`` (``rclpy.experimental``, C++) where the installed
rclpy has it: at 1 kHz it costs a quarter of what ``SingleThreadedExecutor`` does, and a
publish-subscribe-answer round trip between two nodes of one process takes ~30 us against
~300 us. Where it is missing (rclpy before 7.1.4), the standard executor serves and the log
says so. ``SHIMMY_EXECUTOR=single`` forces the standard one (for comparisons).
"""
from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
from typing import Optional

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from shimmy_ros.nodes.discovery import announce_often

#: how often ``until`` is asked whether the run is over [s, steady clock]
UNTIL_PERIOD_S = 0.01
#: set by a process for the children whose run must end with it (the rig's recorder and
#: Foxglove bridge): its pid
PARENT_PID_ENV = 'SHIMMY_PARENT_PID'
#: how often such a child looks whether that process is still its parent [s]
PARENT_POLL_S = 0.2


def child_environment() -> dict:
    """Return the environment for a child that must end when this process does."""
    return {**os.environ, PARENT_PID_ENV: str(os.getpid())}


def watch_parent() -> None:
    """
    End this process's run, as a SIGTERM would, once the process that started it is gone.

    Only where :func:`child_environment` made it (the variable is then removed, so no child
    of this one inherits it). A rig killed with SIGKILL (by the OOM killer, say) runs no
    clean-up of its own; its recorder would record the next rig on the domain into the same
    file. Polled (the parent's death is seen within PARENT_POLL_S), not a parent-death
    signal: that needs ``preexec_fn``, unsafe in a process with DDS threads.
    """
    text = os.environ.pop(PARENT_PID_ENV, '')
    if not text.isdigit():
        return
    parent = int(text)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_POLL_S)
        name = os.path.splitext(os.path.basename(sys.argv[0]))[0]
        print(f'{name}: the process that started this one (pid '
              f'{parent}) is gone: ending as at Ctrl-C', file=sys.stderr, flush=True)
        os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=watch, name='parent-watch', daemon=True).start()


def exit_program(rc) -> None:
    """
    End this process with exit code ``rc`` once its work is done, skipping Python's teardown.

    For the executables, after ``run_nodes`` has returned: files are closed, children waited
    for, rclpy shut down. What is left is the interpreter's finalisation, where Fast DDS's
    static destructors join a thread that sleeps in 100 ms periods: 0.3 s at every exit
    (measured on a 20 s lockstep rig: 1.9 s from command to exit, 1.5 s without it). Python's
    and C's buffered output is flushed first, so no line is lost.
    """
    import ctypes
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    try:
        ctypes.CDLL(None).fflush(None)   # the C stdio buffers (rcutils' log lines)
    except (OSError, AttributeError):
        pass
    os._exit(rc if isinstance(rc, int) else (0 if rc is None else 1))


def split_ros_args(argv: list) -> tuple[list, list]:
    """(arguments before ``--ros-args``, ``--ros-args`` and what follows it)."""
    if '--ros-args' not in argv:
        return list(argv), []
    i = argv.index('--ros-args')
    return list(argv[:i]), list(argv[i:])


def make_executor(logger=None):
    """(executor, name): the EventsExecutor if this rclpy has it, else SingleThreadedExecutor."""
    if os.environ.get('SHIMMY_EXECUTOR', '').lower() != 'single':
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError as exc:
            if logger is not None:
                logger.warning(f'rclpy.experimental.EventsExecutor is not available ({exc}); '
                               'using SingleThreadedExecutor: the 1 kHz loop costs ~4x more CPU '
                               'and its round trip is ~10x slower')
        else:
            return EventsExecutor(), 'EventsExecutor'
    return SingleThreadedExecutor(), 'SingleThreadedExecutor'


def set_realtime_priority(priority: int, logger=None) -> bool:
    """
    Put every thread of this process under SCHED_FIFO at ``priority``; 0 leaves them alone.

    Every thread: DDS's receive threads too, which carry the loop's messages.

    As ros2/demos pendulum_control does: on a busy machine a normal-priority 1 kHz loop is
    late by milliseconds whenever another process holds the core. Child processes (the rig's
    recorder) start back at normal priority (SCHED_RESET_ON_FORK). Refused without root,
    CAP_SYS_NICE or an rtprio limit: then a warning, and the run goes on. A process started
    in the background on purpose (``chrt --idle`` or ``--batch``, as the suite's computing
    tests run) stays there.
    """
    if priority <= 0 or not hasattr(os, 'sched_setscheduler'):
        return False
    background = (getattr(os, 'SCHED_IDLE', None), getattr(os, 'SCHED_BATCH', None))
    if os.sched_getscheduler(0) in background:
        if logger is not None:
            logger.info(f'realtime_priority {priority} not taken: this process was started '
                        'at idle or batch priority, and stays there')
        return False
    policy = os.SCHED_FIFO | getattr(os, 'SCHED_RESET_ON_FORK', 0)
    try:
        for tid in sorted(int(t) for t in os.listdir('/proc/self/task')):
            try:
                os.sched_setscheduler(tid, policy, os.sched_param(priority))
            except ProcessLookupError:
                pass   # a thread that just ended
    except (PermissionError, OSError) as exc:
        if logger is not None:
            logger.warning(f'realtime_priority {priority} refused by the OS ({exc.strerror}; '
                           'needs root, CAP_SYS_NICE or `ulimit -r`): normal scheduling, so '
                           'steps may run late while other processes hold the cores')
        return False
    if logger is not None:
        logger.info(f'SCHED_FIFO priority {priority} for this process')
    return True


#: the signals that end a run cleanly (summary, recording closed): SIGHUP (the terminal
#: closed, a supervisor's stop) as SIGTERM
END_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class _EndRequest:
    """The end of the run a signal asked for: which signal, the spin it ends, who is told."""

    signum: Optional[int] = None
    over: Optional[Future] = None
    #: child processes (subprocess.Popen) the signal is passed on to (the rig's recorder and
    #: bridge)
    children: list = []


_END = _EndRequest()


def pass_signals_to(proc) -> None:
    """
    Pass a signal that ends this run on to the child process ``proc`` (its run ends too).

    A signal sent to this process alone (``kill PID``, a supervisor's stop) reaches no
    child; one that reached the whole group reaches it twice, and our nodes' handler
    ignores the second (:func:`_end_at_signal`). ``proc`` is a ``subprocess.Popen``: one
    that has ended is not signalled (its pid may be another process's by then).
    """
    _END.children.append(proc)


def _end_at_signal(signum, _frame) -> None:
    """
    End the run at the first SIGINT, SIGTERM or SIGHUP, between two callbacks.

    Later SIGINTs are ignored; the first signal is passed on to the children of
    :func:`pass_signals_to`.

    The spin's future is completed, so the executor returns once the callback running now
    (the handler runs inside it) is done. Not an exception: raised inside that callback,
    the executor would log it as a FATAL one with its traceback, at every Ctrl-C. Not
    rclpy's own handler either (rclpy.init is told to install none): it shuts the context
    down at once, and every publish of the callbacks still to run fails. A terminal's
    Ctrl-C and ``ros2 launch`` both signal a child, a moment apart: the second must not
    land in the clean-up the first started (that is where a recording gets its summary and
    indexes).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    first = _END.signum is None
    if first:
        _END.signum = signum
        for proc in _END.children:
            with contextlib.suppress(OSError):
                proc.send_signal(signum)   # not if it has ended (and been reaped)
    if _END.over is not None and not _END.over.done():
        _END.over.set_result(False)


def ended_by_signal() -> bool:
    """Say if a SIGINT, SIGTERM or SIGHUP ended this process's run (:func:`run_nodes`)."""
    return _END.signum is not None


def _ignore_sigint() -> None:
    """SIGINT ignored from now on, even if one lands while this is being set up."""
    while True:
        try:
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            return
        except KeyboardInterrupt:
            continue   # it asked for the end that is already under way


def spin_until(executor, nodes: list, until=None) -> None:
    """
    Spin until ``until(executor)`` is true (asked from a steady timer of the first node).

    Or until a SIGINT or SIGTERM asks for the end (:func:`run_nodes` handles them), or the
    context is shut down.
    """
    over = _END.over = Future()
    if _END.signum is not None:
        return   # signalled while the nodes were being made
    if until is not None and nodes:
        def ask() -> None:
            if not over.done() and until(executor):
                over.set_result(True)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        nodes[0].create_timer(UNTIL_PERIOD_S, ask, clock=steady)
    while rclpy.ok() and not over.done():
        executor.spin_until_future_complete(over, timeout_sec=0.5)


def _init(args: list) -> None:
    """rclpy.init(args) with our signal handling (on the main thread) and discovery profile."""
    options = None   # rclpy's handlers, where signals cannot be handled (not the main thread)
    if threading.current_thread() is threading.main_thread():
        for signum in END_SIGNALS:
            signal.signal(signum, _end_at_signal)
        options = SignalHandlerOptions.NO
    announce_often()   # before the participant is made; the children inherit it
    rclpy.init(args=args, signal_handler_options=options)


def run_nodes(make_nodes, args=None, until=None, on_exit=None) -> int:
    """
    rclpy.init(args), spin the nodes ``make_nodes()`` returns, shut down cleanly.

    ``until(executor)``, if given, is asked every :data:`UNTIL_PERIOD_S` (from a steady-clock
    timer of the first node) and ends the run when true; ``on_exit(nodes)`` runs after the
    last spin, before the nodes are destroyed (also on Ctrl-C), and its return value (an
    exit code) is returned. The executor spins until then in one call, not event by event
    from Python: in lockstep a spin_once per event and the checks around it cost a tenth
    of the loop.
    """
    rc = 0
    _init(sys.argv if args is None else args)
    watch_parent()
    nodes = []
    executor = None
    try:
        nodes = make_nodes()
        executor, name = make_executor(nodes[0].get_logger() if nodes else None)
        if nodes:
            nodes[0].get_logger().debug(f'executor: {name}')
        for node in nodes:
            executor.add_node(node)
        # real time only: in lockstep nothing waits on the wall clock, and a SCHED_FIFO loop
        # running flat out would starve the recorder beside it
        priority = max((getattr(node, 'values', {}).get('realtime_priority', 0)
                        for node in nodes), default=0)
        if priority and not any(getattr(node, 'lockstep', False) for node in nodes):
            set_realtime_priority(priority, nodes[0].get_logger())
        spin_until(executor, nodes, until)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except SystemExit as exc:  # a node refused its start-up input: say why, exit 2
        if isinstance(exc.code, str):
            print(exc.code, file=sys.stderr)
            rc = 2
        else:
            raise
    except Exception:
        # the context shut down under a running callback (e.g. "publisher's context is
        # invalid": rclpy's handlers, off the main thread): a normal end, not a crash
        if rclpy.ok():
            raise
    finally:
        # a second Ctrl-C (or the rig's SIGINT after the terminal's) must not abort the
        # clean-up: that is where a recording gets its summary and indexes
        _ignore_sigint()
        if on_exit is not None and nodes:
            rc = on_exit(nodes) or 0
        if executor is not None:
            executor.shutdown()
        for node in nodes:
            node.destroy_node()
        if rclpy.ok():
            rclpy.try_shutdown()
    return rc
