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
Raw subscriptions served by a thread of their own that drains a wait set.

Used where every message must be taken with its receive time, with no executor in between:
the recorder's subscriptions and the Foxglove bridge's.

Why not the executor: rclpy 7.1.6's ``EventsExecutor`` fails on callbacks that take the
``MessageInfo``, and without it a recorder only has the time its callback ran, which lags
the arrival by milliseconds (tens after a flush) and bunches up messages that came apart.
``SingleThreadedExecutor`` gives the info but costs ~60% of a core at the rig's rate, as it
rebuilds its wait set for every message. Here one persistent wait set over the raw
subscriptions wakes once per batch, and every ready message is taken with its info: the
DDS receive time (log time), the source time (publish time) and the publication sequence
number, as rosbag2 records them, and the publisher's GID (so a recorder can tell two
publishers of a topic apart; :class:`shimmy_ros.nodes.rclpy_internals.GidTaker`). This is
what ``rclpy.wait_for_message`` does for one message, kept open.

The subscriptions are the owner node's own (rcl subscriptions on its handle: its namespace
and remappings apply, and ``ros2 node info`` lists them), but not in the node's list of
entities, so no executor takes their messages; the node keeps its parameters, timers and
services on the executor. ``on_message(topic, data, info)`` runs in the capture thread.
"""
from __future__ import annotations

import threading
import traceback

from rclpy.guard_condition import GuardCondition
from rclpy.node import Node
from rclpy.type_support import check_is_valid_msg_type
from shimmy_ros.nodes import rclpy_internals

#: longest wait before the thread looks at its flags again [ns]
_WAIT_NS = 50_000_000


class Capture:
    def __init__(self, owner: Node, on_message, on_idle=None, name: str = 'capture',
                 ordered: bool = False):
        self.node = owner
        self.on_message = on_message      #: (topic, bytes, info dict) -> None
        self.on_idle = on_idle            #: () -> None, after each batch and each wait
        #: hand each batch over in publication (source time) order across topics, not topic
        #: by topic
        self.ordered = ordered
        self._subs = []                   #: (rcl subscription, message type, topic)
        self._retired = []                #: unsubscribed, destroyed by the thread
        self._lock = threading.Lock()
        self._changed = GuardCondition(None, None, context=owner.context)
        self._stop = False
        #: takes each message with its publisher's GID too (None: rclpy's take, without)
        self._taker = rclpy_internals.gid_taker()
        unchecked = rclpy_internals.unchecked_version()
        if unchecked:
            owner.get_logger().warning(
                f'rclpy {unchecked}: the raw capture uses rclpy internals checked against '
                f'{", ".join(rclpy_internals.CHECKED)} only (shimmy_ros/nodes/rclpy_internals.py)',
                once=True)
        self.thread = threading.Thread(target=self._run, name=name, daemon=True)
        self.thread.start()

    def subscribe(self, topic: str, msg_type, qos):
        """
        Add a raw subscription whose messages go to on_message (callable from any thread).

        Returns the rcl subscription (``get_publisher_count()``, ``get_topic_name()``).
        """
        check_is_valid_msg_type(msg_type)   # imports the type support
        sub = rclpy_internals.raw_subscription(self.node, msg_type, topic, qos)
        with self._lock:
            self._subs = self._subs + [(sub, msg_type, topic)]
        self._changed.trigger()
        return sub

    def unsubscribe(self, sub) -> None:
        """Remove a subscription ``subscribe`` returned (callable from any thread)."""
        with self._lock:
            self._subs = [entry for entry in self._subs if entry[0] is not sub]
            self._retired = self._retired + [sub]
        self._changed.trigger()

    def _run(self) -> None:
        context = self.node.context
        subs, wait_set = None, None
        while not self._stop and context.ok():
            try:
                subs, wait_set = self._take_batch(context, subs, wait_set)
            except Exception:   # noqa: BLE001
                if not context.ok():
                    break   # the context went down under the wait (Ctrl-C)
                # a failing callback must not end the thread (and with it the node's work)
                self.node.get_logger().error(
                    f'{self.thread.name} thread: {traceback.format_exc()}',
                    throttle_duration_sec=1.0)
                subs = None

    def _take_batch(self, context, subs, wait_set):
        """One wait, then every message that is in; returns the (possibly new) wait set."""
        if subs is not self._subs:   # one was added or removed: a wait set of the new size
            if wait_set is not None:
                wait_set.clear_entities()
            with self._lock:
                subs, retired, self._retired = self._subs, self._retired, []
            for sub in retired:   # no wait set holds them any more
                sub.destroy_when_not_in_use()
            wait_set = rclpy_internals.wait_set(len(subs), 1, context)
        wait_set.clear_entities()
        for sub, _, _ in subs:
            wait_set.add_subscription(sub)
        wait_set.add_guard_condition(self._changed.handle)
        wait_set.wait(_WAIT_NS)
        ready = wait_set.get_ready_entities('subscription')
        batch = [] if self.ordered else None
        for sub, msg_type, topic in subs:
            if sub.pointer not in ready:
                continue
            while True:   # the whole batch: one wake for everything that arrived
                taken = self._take(sub, msg_type)
                if taken is None:
                    break
                if batch is None:
                    self.on_message(topic, taken[0], taken[1])
                else:
                    batch.append((taken[1]['source_timestamp'], topic, taken[0], taken[1]))
        if batch:
            batch.sort(key=lambda m: m[0])
            for _, topic, data, info in batch:
                self.on_message(topic, data, info)
        if self.on_idle is not None:
            self.on_idle()
        return subs, wait_set

    def _take(self, sub, msg_type):
        """Return (bytes, info) of the next message (with ``publisher_gid`` where it can)."""
        if self._taker is not None:
            return self._taker.take(sub)
        with sub:
            return sub.take_message(msg_type, True)

    def stop(self) -> None:
        """End the thread (the last batch is handled) and destroy the subscriptions; once."""
        if self._stop:
            return
        self._stop = True
        try:
            self._changed.trigger()
        except Exception:  # noqa: BLE001 - context already shut down: the wait ends by itself
            pass
        self.thread.join(timeout=5)
        for sub in [entry[0] for entry in self._subs] + self._retired:
            sub.destroy_when_not_in_use()
        self._subs, self._retired = [], []
        if self._taker is not None and not self.thread.is_alive():
            self._taker.close()
