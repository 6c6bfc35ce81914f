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
The rclpy internals this package leans on, in one place; checked against rclpy 7.1.6.

rclpy 7.1.6 is Jazzy's, from PyPI (``ros-jazzy-rclpy``; its egg-info says 7.1.5). What is used,
and why the public API does not serve:

* :func:`raw_subscription` and :func:`wait_set`: rcl subscriptions on a node's handle that are
  not in the node's entity list (so no executor takes their messages), drained by a thread of
  their own through a persistent wait set (:mod:`shimmy_ros.nodes.capture`). The public
  ``create_subscription`` puts them on the executor, whose EventsExecutor cannot hand over the
  message info (receive time, source time, sequence number) in 7.1.6. This is what
  ``rclpy.wait_for_message`` does for one message, kept open.
* :func:`raw_publish`: the C publisher's ``publish_raw`` of a publisher, for the two
  publishes of the control loop (fork_rate, steer_torque). ``Publisher.publish`` checks the
  message's type and enters the handle's context each time: 1.5 us of a lockstep step's 45.
* :func:`startup_overrides`: the node's ``-p``/``--params-file`` values before they are
  declared (``Node._parameter_overrides``), so bad ones are refused with the name and
  reason of each (:mod:`shimmy_ros.nodes.descriptors`) instead of the first failing declare.

* :class:`GidTaker`: a raw take that also gives the publisher's GID of each message
  (``rcl_take_serialized_message`` by ctypes on the subscription's ``pointer``). rclpy's
  ``take_message`` hands over the message info without it, and a recorder needs it to
  write each publisher of a topic to a channel of its own (two plants in one domain, a
  plant restarted beside a recorder that stayed). The structures are rmw's and rcutils'
  of Jazzy (``RMW_GID_STORAGE_SIZE`` 16); where the libraries or symbols are not there,
  :func:`gid_taker` gives None and the capture takes the rclpy way, without GIDs.

A newer rclpy may move them: :func:`unchecked_version` says when the running one is not one
of :data:`CHECKED`, and the suite's tests of the capture and of start-up refusals fail where
one of them no longer works.
"""
from __future__ import annotations

import ctypes
from importlib import metadata
from typing import Optional

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

#: the rclpy versions these internals were checked against
CHECKED = ('7.1.6',)


def rclpy_version() -> str:
    """Return the running rclpy's version ('' when no distribution says it)."""
    for dist in ('ros-jazzy-rclpy', 'rclpy'):
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            continue
    return ''


def unchecked_version() -> Optional[str]:
    """Say which rclpy runs when it is not one these internals were checked against."""
    version = rclpy_version()
    return None if version in CHECKED else (version or 'of unknown version')


def raw_subscription(node, msg_type, topic: str, qos):
    """
    Make an rcl subscription on ``node``'s handle, outside its entity list.

    Its namespace and remappings apply and ``ros2 node info`` lists it, but no executor takes
    its messages: ``take_message(msg_type, True)`` gives (bytes, info dict).
    """
    with node.handle:
        return _rclpy.Subscription(node.handle, msg_type, topic, qos.get_c_qos_profile())


def wait_set(subscriptions: int, guard_conditions: int, context):
    """Make an rcl wait set for that many subscriptions and guard conditions."""
    return _rclpy.WaitSet(subscriptions, guard_conditions, 0, 0, 0, 0, context.handle)


def raw_publish(publisher):
    """Return ``publish(data: bytes)`` straight to the C publisher (else ``publisher.publish``)."""
    inner = getattr(publisher, '_Publisher__publisher', None)
    return getattr(inner, 'publish_raw', None) or publisher.publish


def startup_overrides(node) -> dict:
    """Return the node's start-up parameter overrides {name: Parameter} (editable in place)."""
    return node._parameter_overrides


class _Allocator(ctypes.Structure):
    _fields_ = [('allocate', ctypes.c_void_p), ('deallocate', ctypes.c_void_p),
                ('reallocate', ctypes.c_void_p), ('zero_allocate', ctypes.c_void_p),
                ('state', ctypes.c_void_p)]


class _Uint8Array(ctypes.Structure):   # rcutils_uint8_array_t = rcl_serialized_message_t
    _fields_ = [('buffer', ctypes.POINTER(ctypes.c_uint8)), ('buffer_length', ctypes.c_size_t),
                ('buffer_capacity', ctypes.c_size_t), ('allocator', _Allocator)]


class _Gid(ctypes.Structure):
    _fields_ = [('implementation_identifier', ctypes.c_char_p), ('data', ctypes.c_uint8 * 16)]


class _MessageInfo(ctypes.Structure):
    _fields_ = [('source_timestamp', ctypes.c_int64), ('received_timestamp', ctypes.c_int64),
                ('publication_sequence_number', ctypes.c_uint64),
                ('reception_sequence_number', ctypes.c_uint64), ('publisher_gid', _Gid),
                ('from_intra_process', ctypes.c_bool)]


#: rcl's return codes the take tells apart
_RCL_RET_OK, _RCL_RET_TAKE_FAILED = 0, 401


class GidTaker:
    """Take serialized messages with their info and the publisher's GID (one thread's)."""

    def __init__(self, rcl, rcutils, capacity: int = 4096):
        self._take = rcl.rcl_take_serialized_message
        self._take.argtypes = [ctypes.c_void_p, ctypes.POINTER(_Uint8Array),
                               ctypes.POINTER(_MessageInfo), ctypes.c_void_p]
        self._take.restype = ctypes.c_int
        rcutils.rcutils_get_default_allocator.restype = _Allocator
        self._fini = rcutils.rcutils_uint8_array_fini
        self._fini.argtypes = [ctypes.POINTER(_Uint8Array)]
        init = rcutils.rcutils_uint8_array_init
        init.argtypes = [ctypes.POINTER(_Uint8Array), ctypes.c_size_t, ctypes.POINTER(_Allocator)]
        self._allocator = rcutils.rcutils_get_default_allocator()
        self._buffer = _Uint8Array()
        if init(ctypes.byref(self._buffer), capacity, ctypes.byref(self._allocator)) != 0:
            raise OSError('rcutils_uint8_array_init failed')
        self._info = _MessageInfo()

    def take(self, sub):
        """Return (bytes, info dict with ``publisher_gid``) of the next message, else None."""
        with sub:
            ret = self._take(sub.pointer, ctypes.byref(self._buffer), ctypes.byref(self._info),
                             None)
        if ret == _RCL_RET_TAKE_FAILED:
            return None
        if ret != _RCL_RET_OK:
            raise RuntimeError(f'rcl_take_serialized_message: {ret}')
        info = self._info
        data = ctypes.string_at(self._buffer.buffer, self._buffer.buffer_length)
        return data, {'source_timestamp': info.source_timestamp,
                      'received_timestamp': info.received_timestamp,
                      'publication_sequence_number': info.publication_sequence_number,
                      'publisher_gid': bytes(info.publisher_gid.data)}

    def close(self) -> None:
        if self._buffer.buffer:
            self._fini(ctypes.byref(self._buffer))


def gid_taker() -> Optional[GidTaker]:
    """Return a :class:`GidTaker` where rcl and rcutils are loaded and known, else None."""
    if unchecked_version():
        return None
    try:
        return GidTaker(ctypes.CDLL('librcl.so'), ctypes.CDLL('librcutils.so'))
    except (OSError, AttributeError):
        return None
