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
The rig's vocabulary: the names of its nodes, joints, topics and services (no ROS import).

Everything the outside sees by name is named here once: the nodes create their publishers,
subscriptions and services from these entries, the recorder and the Foxglove bridge know the
rig's topics (type and QoS) from them, the readers of a recording look them up, and the
user guide's topic table (``docs/reference.md``) is generated from :data:`TOPICS`
(``python -m shimmy_ros.cli.generate topics``).

Topic names are relative (namespaces and remapping apply) except where ROS fixes them
(``/diagnostics``, ``/clock``, ``/parameter_events``, ``/rosout``). Message types are
``pkg/msg/Type`` strings, as rosbag2 and Foxglove name them.
"""
from __future__ import annotations

from dataclasses import dataclass

# -------------------------------------------------------------------------------- nodes
PLANT, CONTROLLER, RIG, RECORDER, FOXGLOVE, REPLAY = \
    'plant', 'controller', 'rig', 'recorder', 'foxglove', 'replay'
#: every node of the package (the parameter table has rows for each)
NODES = (PLANT, CONTROLLER, RIG, RECORDER, FOXGLOVE, REPLAY)
#: the nodes of the control loop: their parameters are the run's (snapshotted at the start of
#: a recording, followed through /parameter_events, and what a report's segments are cut by)
LOOP_NODES = (PLANT, CONTROLLER)
#: the package's nodes beside the loop: their parameter changes do not cut a run's report
#: (any other node's do: the loop's, a user's controller's)
BESIDE_LOOP = (RIG, RECORDER, FOXGLOVE, REPLAY)

# -------------------------------------------------------------------------------- joints
#: prismatic: the king pin's lateral displacement y [m] against the spring k
LATERAL_JOINT = 'king_pin_lateral'
#: revolute about the vertical king pin: the fork angle delta [rad]
STEER_JOINT = 'fork_steer'
#: the joints of ``joint_states``, in the order the plant sends them
JOINTS = (LATERAL_JOINT, STEER_JOINT)
#: fixed: the wheel (its contact point) ``e`` behind the king pin on the fork
WHEEL_JOINT = 'wheel_mount'

# -------------------------------------------------------------------------------- links
#: the frames of the rig's URDF (shimmy_ros.views.urdf), from the fixed one outwards
BASE_LINK = 'base'           #: fixed: the rail the carriage slides on (x forward, z up)
CARRIAGE_LINK = 'carriage'   #: slides on king_pin_lateral; its origin is the king pin
FORK_LINK = 'fork'           #: swings on fork_steer; x points forward along the fork
WHEEL_LINK = 'wheel'         #: at the tyre's contact point, e behind the king pin
LINKS = (BASE_LINK, CARRIAGE_LINK, FORK_LINK, WHEEL_LINK)
#: (joint, parent, child) of the two joints joint_states carries
JOINT_FRAMES = ((LATERAL_JOINT, BASE_LINK, CARRIAGE_LINK), (STEER_JOINT, CARRIAGE_LINK, FORK_LINK))


# -------------------------------------------------------------------------------- topics
@dataclass(frozen=True)
class Topic:
    name: str          #: relative, or absolute where ROS fixes it
    type: str  # noqa: A003 - the message type 'pkg/msg/Type', as rosbag2 names it
    #: its QoS class (nodes/qos.py): 'control' (best effort, newest only), 'monitor'
    #: (reliable, deep), 'default' (ROS's own), 'clock' (as rclpy's TimeSource takes it),
    #: 'events' (as rclpy publishes parameter events), 'description' (latched, as
    #: robot_state_publisher publishes robot_description), 'latched' (latched, a message
    #: from each of several writers)
    qos: str
    unit: str          #: of its value, for the topic table ('' for a structure)
    description: str
    route: str         #: who publishes it, and to whom

    @property
    def short(self) -> str:
        """Return the last part of the name (how a recording's topic is recognised)."""
        return self.name.rsplit('/', 1)[-1]


JOINT_STATES = Topic(
    'joint_states', 'sensor_msgs/msg/JointState', 'monitor', '',
    f'joints `{LATERAL_JOINT}` (position y [m], velocity y_dot [m/s], effort spring force '
    f'-k y [N]) and `{STEER_JOINT}` (delta [rad], delta_dot [rad/s], effort = applied torque '
    'T [N m])', 'plant →')
KING_PIN_DISPLACEMENT = Topic('king_pin_displacement', 'std_msgs/msg/Float64', 'monitor', 'm',
                              'y', 'plant →')
FORK_ANGLE = Topic('fork_angle', 'std_msgs/msg/Float64', 'monitor', 'rad', 'delta', 'plant →')
FORK_RATE = Topic('fork_rate', 'std_msgs/msg/Float64', 'control', 'rad/s', 'delta_dot',
                  'plant → controller')
TYRE_FORCE = Topic('tyre_force', 'std_msgs/msg/Float64', 'monitor', 'N', 'Y', 'plant →')
STEER_TORQUE = Topic('steer_torque', 'std_msgs/msg/Float64', 'control', 'N m', 'T',
                     'controller → plant')
DIAGNOSTICS = Topic(
    '/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', 'default', '',
    'control loop: answered, missed, latency p50/p99/max, steps on time, slips, step time '
    "(1 Hz); the recorder's state", 'plant, recorder →')
CLOCK = Topic('/clock', 'rosgraph_msgs/msg/Clock', 'clock', '',
              'simulated time, off real time only (`real_time_factor` ≠ 1)',
              'plant → every node with `use_sim_time`')
PARAMETER_EVENTS = Topic('/parameter_events', 'rcl_interfaces/msg/ParameterEvent', 'events',
                         '', 'every parameter change of every node', 'every node →')
ROBOT_DESCRIPTION = Topic(
    'robot_description', 'std_msgs/msg/String', 'description', '',
    "the rig's URDF (shimmy_ros.views.urdf), from the plant's geometry, as "
    'robot_state_publisher publishes it (transient local: late subscribers get it)',
    'plant → robot_state_publisher, RViz, Foxglove')
START_PARAMETERS = Topic(
    'start_parameters', 'rcl_interfaces/msg/ParameterEvent', 'latched', '',
    "every parameter of the node at its start (`new_parameters`; stamp: the node's clock "
    'then), once; transient local, so a recorder that starts later, or one that outlives a '
    "plant and records the next, has each node's start",
    'plant, controller, rig, replay →')
ROSOUT = Topic('/rosout', 'rcl_interfaces/msg/Log', 'default', '', 'log messages',
               'every node →')

#: every topic of the rig, the plant's and controller's first
TOPICS = (JOINT_STATES, KING_PIN_DISPLACEMENT, FORK_ANGLE, FORK_RATE, TYRE_FORCE, STEER_TORQUE,
          ROBOT_DESCRIPTION, START_PARAMETERS, DIAGNOSTICS, CLOCK, PARAMETER_EVENTS, ROSOUT)
#: by the last part of the name
BY_SHORT = {t.short: t for t in TOPICS}
#: what the recorder records by default: the plant's and controller's topics, then the
#: standard ones (parameter changes, logs, diagnostics), and each loop node's parameters at
#: its start (a run's parameters, whenever the recorder started). ``king_pin_displacement`` and
#: ``fork_angle`` are left out: they repeat ``joint_states`` positions exactly, and each
#: extra topic costs the plant and the recorder ~25 us a step; add them to ``topics`` to
#: have them (the plant sends them only while someone subscribes)
RECORDED_TOPICS = (JOINT_STATES, FORK_RATE, TYRE_FORCE, STEER_TORQUE, PARAMETER_EVENTS,
                   ROSOUT, DIAGNOSTICS, ROBOT_DESCRIPTION, START_PARAMETERS)
#: what the Foxglove bridge forwards by default: the recorded ones (but the start
#: parameters: its Parameters panel reads the nodes) and the two readouts
FORWARDED_TOPICS = RECORDED_TOPICS[:4] + (FORK_ANGLE, KING_PIN_DISPLACEMENT) + \
    tuple(t for t in RECORDED_TOPICS[4:] if t is not START_PARAMETERS)
#: topics every node publishes on: their publishers' sequence numbers interleave
SHARED = (PARAMETER_EVENTS, ROSOUT, DIAGNOSTICS)

# -------------------------------------------------------------------------------- services
#: the plant's ``~/reset`` (std_srvs/srv/Trigger): back to (y0, delta0) at rest
RESET = 'reset'
RESET_TYPE = 'std_srvs/srv/Trigger'

# -------------------------------------------------------------------------------- network
#: host names that serve this machine only (anything else: other machines can connect)
LOOPBACK_HOSTS = ('127.0.0.1', 'localhost', '::1')


def serves_other_machines(host: str) -> bool:
    """Say if a server listening on ``host`` can be reached from other machines."""
    return host not in LOOPBACK_HOSTS
