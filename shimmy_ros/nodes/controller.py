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

The damper itself, its law with its saturation, is :class:`shimmy_ros.model.control.Damper`:
the analysis closes the loop with the same object.

Subscribes ``fork_rate`` [rad/s] and publishes ``steer_torque`` [N m] as each sample
arrives (lowest latency: one hop per sample), from the executor, taking the samples raw
(no deserialisation). Answering from a wait-set thread of its own was measured cheaper
(9.7% against 11.4% of a core for a bare answering node) and dropped: beside the plant in
one process it must win the GIL from the plant for every sample (p50 latency 0.07 ->
0.20 ms), and under ros2 launch its closed-loop decay came out 10-25% short in some runs.
Parameters ``lambda`` [N m s/rad], ``torque_limit`` [N m] (saturation), ``enabled``; all
live. Its parameters at the start go out once on the latched ``start_parameters``.
"""
from __future__ import annotations

import math

from rclpy.node import Node
from shimmy_ros import names
from shimmy_ros.model.control import Damper
from shimmy_ros.nodes.descriptors import declare_from_table
from shimmy_ros.nodes.graph import warn_of_same_name
from shimmy_ros.nodes.rclpy_internals import raw_publish
from shimmy_ros.nodes.start_parameters import publish_start_parameters
from shimmy_ros.nodes.topics import publisher, subscription
from shimmy_ros.wire import cdr


class ControllerNode(Node):
    def __init__(self, node_name: str = names.CONTROLLER, **kwargs):
        super().__init__(node_name, **kwargs)
        self.values = declare_from_table(self, names.CONTROLLER, self._on_params_changed)
        #: the damper the parameters in force make (``enabled`` false: no torque at all)
        self.damper = Damper.of(self.values)
        self.pub_steer_torque = publisher(self, names.STEER_TORQUE)
        self.publish_steer_torque = raw_publish(self.pub_steer_torque)   # bytes only
        self.bad_msgs = 0
        self.sub_fork_rate = subscription(self, names.FORK_RATE, self._on_rate_raw, raw=True)
        #: this start's parameters, latched (``start_parameters``)
        self.pub_start_parameters, _ = publish_start_parameters(self)
        warn_of_same_name(self)
        self.get_logger().info(f'controller running: lambda={self.values["lambda"]:g} N m s/rad')

    def _on_params_changed(self, changed: dict) -> None:
        self.values.update(changed)
        self.damper = Damper.of(self.values)
        self.get_logger().info('controller: ' + ', '.join(f'{k}={v}' for k, v in changed.items()))

    def _on_rate_raw(self, data: bytes) -> None:
        """Answer one serialized fork_rate sample."""
        try:
            delta_dot = cdr.float64_value(data)
        except ValueError as exc:
            self._bad(f'ignoring a malformed fork_rate: {exc}')
            return
        self.answer(delta_dot)

    def answer(self, delta_dot: float) -> None:
        """Publish the torque for one fork_rate sample [rad/s]; non-finite ones are ignored."""
        if not math.isfinite(delta_dot):
            self._bad(f'ignoring non-finite fork_rate {delta_dot!r}')
            return
        T = self.damper.torque(delta_dot) if self.values['enabled'] else 0.0
        self.publish_steer_torque(cdr.float64(T))

    def _bad(self, text: str) -> None:
        self.bad_msgs += 1
        self.get_logger().warning(text, throttle_duration_sec=1.0)


def main(args=None) -> int:
    from shimmy_ros.nodes.spin import run_nodes
    return run_nodes(lambda: [ControllerNode()], args)


if __name__ == '__main__':
    from shimmy_ros.nodes.spin import exit_program
    exit_program(main())
