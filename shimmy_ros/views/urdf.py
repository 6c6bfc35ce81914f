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
The rig's URDF, made from the parameter table's geometry (no ROS import).

``base`` (fixed) -> ``king_pin_lateral`` (prismatic along y: the carriage, whose origin is
the king pin, against the spring k) -> ``carriage`` -> ``fork_steer`` (revolute about the
vertical king pin: delta) -> ``fork`` -> ``wheel_mount`` (fixed, ``e`` behind the king pin)
-> ``wheel``, whose origin is the tyre's contact point on the ground. The fork's inertial
is the model's: mass ``m`` at ``f`` behind the king pin, ``Izz`` about its vertical axis.
So a URDF library's forward kinematics put the contact point where
:mod:`shimmy_ros.model.geometry` (and the equations) put it: (-e cos delta, y - e sin delta).

The joint names are the ones ``joint_states`` carries (:data:`shimmy_ros.names.JOINTS`);
with the plant's ``/robot_description`` a ROS install's ``robot_state_publisher`` and RViz
show the rig moving with no other work. The shipped ``urdf/shimmy_rig.urdf`` is this text for
the default parameters (``python -m shimmy_ros.table write``); the plant publishes it for
the parameters it runs with.
"""
from __future__ import annotations

from shimmy_ros import names
from shimmy_ros.model.parameters import ShimmyParams

#: drawing sizes [m] (the model has no such dimensions: they only have to look right)
WHEEL_RADIUS = 0.3
WHEEL_WIDTH = 0.12
KING_PIN_HEIGHT = 0.6
RAIL_HALF_LENGTH = 1.0   #: the carriage's travel either way, and the joint's limit [m]
ROBOT_NAME = 'shimmy_rig'


def _f(x: float) -> str:
    return f'{x:.6g}'


def _box(size: tuple, xyz: tuple, rgba: str) -> str:
    return (f'    <visual><origin xyz="{" ".join(map(_f, xyz))}"/><geometry><box size="'
            f'{" ".join(map(_f, size))}"/></geometry><material name="c{rgba.replace(" ", "_")}">'
            f'<color rgba="{rgba}"/></material></visual>\n')


def urdf_text(p: ShimmyParams) -> str:
    """Return the URDF of the rig for the model parameters ``p`` (e, f, m, Izz)."""
    e, f, h, r = p.e, p.f, KING_PIN_HEIGHT, WHEEL_RADIUS
    lat, steer = names.LATERAL_JOINT, names.STEER_JOINT
    base, carriage, fork, wheel = names.LINKS
    fork_len = max(e, f)
    return (
        f'<?xml version="1.0"?>\n'
        f'<!-- The shimmy rig (shimmy_ros.views.urdf), e={_f(e)} m, f={_f(f)} m, '
        f'm={_f(p.m)} kg, Izz={_f(p.Izz)} kg m^2. Generated: do not edit. -->\n'
        f'<robot name="{ROBOT_NAME}">\n'
        f'  <link name="{base}">\n'
        + _box((0.1, 2 * RAIL_HALF_LENGTH, 0.05), (0, 0, h + 0.1), '0.5 0.5 0.5 1') +
        f'  </link>\n'
        f'  <joint name="{lat}" type="prismatic">\n'
        f'    <parent link="{base}"/><child link="{carriage}"/>\n'
        f'    <origin xyz="0 0 0"/><axis xyz="0 1 0"/>\n'
        f'    <limit lower="{_f(-RAIL_HALF_LENGTH)}" upper="{_f(RAIL_HALF_LENGTH)}" '
        f'effort="1e6" velocity="100"/>\n'
        f'  </joint>\n'
        f'  <link name="{carriage}">\n'
        + _box((0.15, 0.15, 0.1), (0, 0, h + 0.05), '0.2 0.4 0.8 1') +
        _box((0.04, 0.04, h), (0, 0, h / 2 + r / 2), '0.2 0.4 0.8 1') +
        f'  </link>\n'
        f'  <joint name="{steer}" type="revolute">\n'
        f'    <parent link="{carriage}"/><child link="{fork}"/>\n'
        f'    <origin xyz="0 0 0"/><axis xyz="0 0 1"/>\n'
        f'    <limit lower="-3.14159" upper="3.14159" effort="1e6" velocity="100"/>\n'
        f'  </joint>\n'
        f'  <link name="{fork}">\n'
        f'    <inertial><origin xyz="{_f(-f)} 0 0"/><mass value="{_f(p.m)}"/>'
        f'<inertia ixx="{_f(p.Izz)}" ixy="0" ixz="0" iyy="{_f(p.Izz)}" iyz="0" '
        f'izz="{_f(p.Izz)}"/></inertial>\n'
        + _box((fork_len, 0.05, 0.05), (-fork_len / 2, 0, r), '0.9 0.6 0.1 1') +
        f'  </link>\n'
        f'  <joint name="{names.WHEEL_JOINT}" type="fixed">\n'
        f'    <parent link="{fork}"/><child link="{wheel}"/>\n'
        f'    <origin xyz="{_f(-e)} 0 0"/>\n'
        f'  </joint>\n'
        f'  <link name="{wheel}">\n'
        f'    <visual><origin xyz="0 0 {_f(r)}" rpy="1.5708 0 0"/><geometry><cylinder '
        f'radius="{_f(r)}" length="{_f(WHEEL_WIDTH)}"/></geometry><material name="tyre">'
        f'<color rgba="0.1 0.1 0.1 1"/></material></visual>\n'
        f'  </link>\n'
        f'</robot>\n')
