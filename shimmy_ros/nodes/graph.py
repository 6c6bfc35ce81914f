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

"""Checks on the ROS graph a node joins (what else is running in its domain)."""
from __future__ import annotations

import os
import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.executors import SingleThreadedExecutor
from shimmy_ros import names
from shimmy_ros.nodes.qos import RECORDING_QOS
from shimmy_ros.nodes.topics import message_type

#: how long a rig looks for another one in its domain before it makes its plant [s]: a new
#: participant is found by the others, and their nodes by it, within 0.01 to 0.45 s on
#: loopback with the package's discovery profile (:mod:`.discovery`); every rig's start
#: waits this long
RIG_LOOK_S = 0.5
#: how long it then listens for a sign of life of the other rig [s], only where it saw one:
#: its latched start message, once the two have matched their endpoints (1.65 s measured
#: on this loaded machine), or its plant's loop report (once a second); a rig killed
#: (SIGKILL) stays in the graph until its lease ends (20 s), silent
RIG_LISTEN_S = 3.0

#: when, after start-up, a node looks for another node of its own name [s]: discovery of
#: the others takes a moment
CHECK_AFTER_S = (1.0, 3.0)


def same_name_count(node) -> int:
    """How many nodes in the domain have this node's name and namespace (itself included)."""
    me = (node.get_name(), node.get_namespace())
    return sum(1 for n in node.get_node_names_and_namespaces() if n == me)


def warn_of_same_name(node) -> None:
    """
    Say (once, as an error) if another node with this name and namespace is running in the domain.

    Their topics, services and parameters collide, and ``ros2 param`` or the rig's controller would
    reach either of them.
    """
    steady = Clock(clock_type=ClockType.STEADY_TIME)
    state = {'told': False, 'timers': []}

    def check():
        if state['told']:
            return
        if same_name_count(node) > 1:
            state['told'] = True
            domain = os.environ.get('ROS_DOMAIN_ID', '0')
            node.get_logger().error(
                f'another node named {node.get_fully_qualified_name()} is running in ROS '
                f'domain {domain}: their topics and parameters collide. Give one a namespace '
                '(--ros-args -r __ns:=/rig2) or another ROS_DOMAIN_ID')

    for i, delay in enumerate(CHECK_AFTER_S):
        def once(i=i):
            state['timers'][i].cancel()   # one-shot
            check()
        state['timers'].append(node.create_timer(delay, once, clock=steady))


def rig_nodes_present(node) -> list:
    """Return the full names of another rig's nodes (rig, plant, controller) in this namespace."""
    ns = node.get_namespace()
    mine = (node.get_name(), ns)
    found = [(n, n_ns) for n, n_ns in node.get_node_names_and_namespaces()
             if n_ns == ns and n in (names.RIG, names.PLANT, names.CONTROLLER)]
    if mine in found:   # itself, once
        found.remove(mine)
    return sorted(f'{n_ns.rstrip("/")}/{n}' for n, n_ns in found)


def _rig_is_live(node, own, wait_s: float) -> bool:
    """
    Listen up to ``wait_s`` for another rig's sign of life: True if one comes.

    A plant's loop report, or the latched start message (``start_parameters``) of
    another rig's node in this namespace: a rig starting at the same moment has no plant
    yet, but its own node's message reaches every reader that matches it. A killed process
    sends nothing. ``own``: this rig's own start message (its node has the other's name).
    Of two rigs that start at once, only the one that started first counts: the later one
    gives way to it, so one of them runs (each heard the other, and both were refused).
    """
    heard = []
    ns = node.get_namespace().rstrip('/')
    rig_nodes = {f'{ns}/{n}' for n in (names.RIG, names.PLANT, names.CONTROLLER)}
    mine = _stamp_ns(own.stamp)

    def started(msg):
        if msg.node in rig_nodes and _stamp_ns(msg.stamp) < mine:   # not itself, not later
            heard.append(msg)

    # not the plant's topics: a subscriber of them would count, for the other rig, as its
    # recorder matched (it starts its plant once its topics have subscribers)
    subs = [node.create_subscription(DiagnosticArray, names.DIAGNOSTICS.name,
                                     lambda m: heard.extend(
                                         s for s in m.status if s.name.endswith('control loop')),
                                     10),
            node.create_subscription(message_type(names.START_PARAMETERS),
                                     names.START_PARAMETERS.name, started,
                                     RECORDING_QOS[names.START_PARAMETERS.qos])]
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        end = time.monotonic() + wait_s
        while not heard and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.remove_node(node)
        executor.shutdown()
        for sub in subs:
            node.destroy_subscription(sub)
    return bool(heard)


def _stamp_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def refuse_second_rig(node, own, look_s: float = RIG_LOOK_S,
                      listen_s: float = RIG_LISTEN_S) -> None:
    """
    Refuse to start (SystemExit: one line, exit 2) where another rig runs in this domain.

    ``node``: the rig's own node, made first, before its plant and controller; ``own``: the
    start message it published (``start_parameters``). Two rigs in one
    domain take each other's torques and states (each plant answered by both controllers, a
    recorder writing both plants' states as one run). A rig's nodes left in the graph by a
    process that was killed, and send nothing, do not count.
    """
    end = time.monotonic() + look_s
    found = rig_nodes_present(node)
    while not found and time.monotonic() < end:
        time.sleep(0.02)
        found = rig_nodes_present(node)
    if not found or not _rig_is_live(node, own, listen_s):
        return
    domain = os.environ.get('ROS_DOMAIN_ID', '0')
    other = int(domain) + 1 if domain.isdigit() else 1
    raise SystemExit(
        f'shimmy rig: another rig is running in ROS domain {domain} ({", ".join(found)}): '
        "refused, as two rigs in one domain take each other's torques and states; run this "
        f'one with another ROS_DOMAIN_ID (ROS_DOMAIN_ID={other} shimmy rig ...) or in a '
        'namespace of its own (--ros-args -r __ns:=/rig2)')
