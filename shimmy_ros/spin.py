"""Process entry helper shared by the executables: init, spin, clean shutdown on Ctrl-C."""
from __future__ import annotations

import signal
import sys

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor


def split_ros_args(argv: list) -> tuple[list, list]:
    """(arguments before ``--ros-args``, ``--ros-args`` and what follows it)."""
    if '--ros-args' not in argv:
        return list(argv), []
    i = argv.index('--ros-args')
    return list(argv[:i]), list(argv[i:])


def run_nodes(make_nodes, args=None, until=None, on_exit=None) -> int:
    """rclpy.init(args), spin the nodes ``make_nodes()`` returns, shut down cleanly.

    ``until(executor)``, if given, is called between spins and ends the run when true;
    ``on_exit(nodes)`` runs after the last spin, before the nodes are destroyed (also on
    Ctrl-C), and its return value (an exit code) is returned.
    """
    rc = 0
    rclpy.init(args=sys.argv if args is None else args)
    nodes = []
    executor = SingleThreadedExecutor()
    try:
        nodes = make_nodes()
        for node in nodes:
            executor.add_node(node)
        while rclpy.ok() and not (until and until(executor)):
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except SystemExit as exc:  # a node refused its start-up input: say why, exit 2
        if isinstance(exc.code, str):
            print(exc.code, file=sys.stderr)
            rc = 2
        else:
            raise
    except Exception:
        # SIGINT/SIGTERM shut the context down under a running callback (e.g. "publisher's
        # context is invalid"): that is a normal end of the run, not a crash
        if rclpy.ok():
            raise
    finally:
        # a second Ctrl-C (or the rig's SIGINT after the terminal's) must not abort the
        # clean-up: that is where a recording gets its summary and indexes
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        if on_exit is not None and nodes:
            rc = on_exit(nodes) or 0
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        if rclpy.ok():
            rclpy.try_shutdown()
    return rc
