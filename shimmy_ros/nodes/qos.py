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
QoS profiles of the rig's topics (one place, so every node and the recorder agree).

Each topic of :data:`shimmy_ros.names.TOPICS` names its class; :data:`PUBLISHED` gives the
profile its publisher offers and :data:`RECORDING_QOS` the one a recorder (or any reader that
must miss nothing) subscribes with.

* Control loop (``fork_rate``, ``steer_torque``): best effort, keep last 1, volatile, as in
  ros2/demos pendulum_control. Only the newest sample matters to a 1 kHz loop: a
  retransmitted or queued old sample would be applied late, which is worse than a drop.
  Best-effort subscribers (``ros2 topic echo`` adapts to it, a recorder, Foxglove) match it.
* Monitoring (``joint_states``, ``tyre_force`` and the readouts): reliable, keep last 1000,
  volatile.
  Reliable publishers match both reliable subscribers (robot_state_publisher, default
  ``ros2 topic echo``, PlotJuggler) and best-effort ones; the depth (1 s at 1 kHz: a
  writer overwrites what a reader has not acknowledged yet) absorbs a subscriber starved
  for up to a second, so a recorder misses nothing at the full rate (100 lost 132 states
  in a launched rig under load).
"""
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, qos_profile_parameter_events, QoSProfile,
                       ReliabilityPolicy)

CONTROL_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)

MONITOR_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1000,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def record_qos(reliability: ReliabilityPolicy,
               durability: DurabilityPolicy = DurabilityPolicy.VOLATILE) -> QoSProfile:
    """Make a QoS that keeps everything it is sent (1 s at 1 kHz), for recorders and probes."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=reliability,
                      durability=durability)


RECORD_QOS_BEST_EFFORT = record_qos(ReliabilityPolicy.BEST_EFFORT)
RECORD_QOS_RELIABLE = record_qos(ReliabilityPolicy.RELIABLE)

#: /clock as rclpy's TimeSource subscribes it (and rclcpp's ClockQoS): newest only
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE)

#: /robot_description as robot_state_publisher publishes it: reliable, transient local (a
#: subscriber that comes later still gets the one message), keep last 1
DESCRIPTION_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: the loop nodes' parameters at their start (names.START_PARAMETERS): reliable, transient
#: local, keep last 1 per writer. Latched, not on /parameter_events: that topic is volatile
#: (rclpy's profile), so what a node declares before a reader has discovered it is lost to
#: that reader, and a recorder that outlived a plant recorded none of the next plant's
#: parameters. A transient-local writer hands its one message to every reader that matches
#: it later, whichever of the two starts first.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: the profile each QoS class of names.Topic is published with ('default': ROS's own, depth 10)
PUBLISHED = {'control': CONTROL_QOS, 'monitor': MONITOR_QOS, 'default': 10, 'clock': CLOCK_QOS,
             'events': qos_profile_parameter_events, 'description': DESCRIPTION_QOS,
             'latched': LATCHED_QOS}
#: the profile a recorder subscribes to each class with: it matches the publisher's
#: reliability (a reliable reader does not match a best-effort writer) and keeps 1 s of it
RECORDING_QOS = {'control': RECORD_QOS_BEST_EFFORT, 'monitor': RECORD_QOS_RELIABLE,
                 'default': RECORD_QOS_RELIABLE, 'clock': RECORD_QOS_BEST_EFFORT,
                 'events': RECORD_QOS_RELIABLE, 'description': DESCRIPTION_QOS,
                 # several writers (plant, controller): a reader's depth 1 would keep only
                 # the last of theirs to arrive
                 'latched': record_qos(ReliabilityPolicy.RELIABLE,
                                       DurabilityPolicy.TRANSIENT_LOCAL)}
