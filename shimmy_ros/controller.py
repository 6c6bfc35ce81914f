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
Controller node: the damping law T = -lambda * delta_dot of the seed's section 10.

Subscribes ``fork_rate`` [rad/s] and publishes ``steer_torque`` [N m] from within the
subscription callback (lowest latency: one hop per sample). Parameters ``lambda``
[N m s/rad], ``torque_limit`` [N m] (saturation), ``enabled``; all live.
"""
from __future__ import annotations

import math
import sys

from rclpy.node import Node
from std_msgs.msg import Float64

from .graph import warn_of_same_name
from .qos import CONTROL_QOS
from .ros_params import declare_from_table


def damping_torque(delta_dot: float, lam: float, torque_limit: float) -> float:
    """T = -lam * delta_dot, saturated to +/- torque_limit [N m]."""
    T = -lam * delta_dot
    return min(max(T, -torque_limit), torque_limit)


class ControllerNode(Node):
    def __init__(self, node_name: str = 'controller', **kwargs):
        super().__init__(node_name, **kwargs)
        self.values = declare_from_table(self, 'controller', self.values_changed)
        self.pub = self.create_publisher(Float64, 'steer_torque', CONTROL_QOS)
        self.rate_sub = self.create_subscription(Float64, 'fork_rate', self._on_rate,
                                                 CONTROL_QOS)
        self.bad_msgs = 0
        warn_of_same_name(self)
        self.handled = 0
        self.get_logger().info(f'controller running: lambda={self.values["lambda"]:g} N m s/rad')

    def values_changed(self, changed: dict) -> None:
        self.values.update(changed)
        self.get_logger().info('controller: ' + ', '.join(f'{k}={v}' for k, v in changed.items()))

    def _on_rate(self, msg: Float64) -> None:
        if not math.isfinite(msg.data):
            self.bad_msgs += 1
            self.get_logger().warning(f'ignoring non-finite fork_rate {msg.data!r}',
                                      throttle_duration_sec=1.0)
            return
        v = self.values
        T = damping_torque(msg.data, v['lambda'], v['torque_limit']) if v['enabled'] else 0.0
        self.pub.publish(Float64(data=T))
        self.handled += 1


def main(args=None) -> int:
    from .spin import run_nodes
    return run_nodes(lambda: [ControllerNode()], args)


if __name__ == '__main__':
    sys.exit(main())
