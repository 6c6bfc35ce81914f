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
The plant's recording of itself in lockstep (:class:`PlantRecording`, a part of PlantNode).

The bytes the plant sends and the torques it receives go straight into an MCAP file stamped
with simulated time (:mod:`shimmy_ros.recording.lockstep`), with the parameters in force at
the start, every /parameter_events message as it arrives and the loop's counts: what a
recorder process would have written, with no process and no lost message.
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

from rcl_interfaces.msg import ParameterEvent
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from shimmy_ros import names
from shimmy_ros.nodes.descriptors import parameter_values
from shimmy_ros.nodes.qos import PUBLISHED
from shimmy_ros.nodes.topics import offered_qos, subscription
from shimmy_ros.recording.lockstep import LockstepRecording, RUN_KEYS
from shimmy_ros.recording.run_data import parameter_event


class PlantRecording:
    """The plant's own lockstep recording: made by :meth:`record_to`, ended by close_recording."""

    def record_to(self, path: Path, snapshots: Optional[dict] = None) -> LockstepRecording:
        """
        Record this lockstep run in this process, to ``path`` (refused in real time).

        ``snapshots``: {node full name: {parameter: value}} of other nodes in force at the
        start (the controller's), beside the plant's own. Closed by :meth:`close_recording`.
        """
        if not self.lockstep:
            raise ValueError('the plant records itself in lockstep only: in real time the '
                             'recorder process records the run')
        control = offered_qos(PUBLISHED['control'])
        topics = {pub.topic_name: (names.BY_SHORT[pub.topic_name.rsplit('/', 1)[-1]].type,
                                   [offered_qos(pub.qos_profile)])
                  for pub in (self.pub_joint_states, self.pub_fork_rate, self.pub_tyre_force,
                              self.pub_robot_description)}
        topics[self.sub_steer_torque.topic_name] = (names.STEER_TORQUE.type, [control])
        for topic in (names.PARAMETER_EVENTS, names.DIAGNOSTICS):
            profile = PUBLISHED[topic.qos]   # 'default': a depth, as rclpy takes it
            topics[topic.name] = (topic.type, [offered_qos(
                QoSProfile(depth=profile) if isinstance(profile, int) else profile)])
        self.recording = LockstepRecording(path, topics)
        own = parameter_values(self)
        for node, values in {self.get_fully_qualified_name(): own, **(snapshots or {})}.items():
            self.recording.snapshot(node, values, self.stamp_ns())
        self.sub_parameter_events = subscription(self, names.PARAMETER_EVENTS,
                                                 self._on_parameter_event, raw=True)
        self.publish_robot_description()   # in the file from its start
        return self.recording

    def _on_parameter_event(self, data: bytes) -> None:
        if self.recording is None:
            return
        stamp = self.stamp_ns()
        self.recording.parameter_event(stamp, data)
        try:
            event = parameter_event(deserialize_message(data, ParameterEvent))
        except Exception as exc:  # noqa: BLE001 - a bad message is said, the run goes on
            self.get_logger().warning(f'unreadable /parameter_events message: {exc}')
            return
        event.stamp_ns = stamp
        self.parameter_changes.append(event)

    def _record_diagnostics(self) -> None:
        d = self.diagnostics()
        self.recording.diagnostics(self.stamp_ns(), self.get_name(),
                                   {k: d[k] for k in RUN_KEYS}, self.loop_problems(d))

    def close_recording(self) -> Optional[Path]:
        """Finish the plant's own recording (its last counts, summary, indexes); its path."""
        if self.recording is None:
            return None
        self._record_diagnostics()
        rec, self.recording = self.recording, None
        rec.close()
        return rec.path
