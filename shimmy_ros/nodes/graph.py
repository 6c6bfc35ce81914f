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

from rclpy.clock import Clock, ClockType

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
