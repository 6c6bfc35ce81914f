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
The rig as a distributed ROS system.

Plant and controller in two network namespaces joined by a veth pair (as two hosts would be), over
DDS (UDP, no shared memory). And private by default: with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST a
node in the other namespace neither sees nor drives the rig.
"""
import os
import shutil
import subprocess
import sys
import time

from conftest import report_json
import pytest
from shimmy_ros.linear.linearise import shimmy_eigenvalue
from shimmy_ros.model.parameters import ShimmyParams
from support import Proc, SHIMMY, stop_all

LAM = 573.9
TAG = f'shm{os.getpid() % 100000}'
NS = (f'{TAG}a', f'{TAG}b')
ADDR = ('10.231.7.1', '10.231.7.2')


def _ip(*args):
    return subprocess.run(['ip', *args], capture_output=True, text=True)


@pytest.fixture(scope='module')
def two_hosts():
    if os.geteuid() != 0 or shutil.which('ip') is None or \
            _ip('netns', 'add', NS[0]).returncode != 0:
        pytest.skip('ip netns is not permitted here (needs root and CAP_SYS_ADMIN)')
    try:
        assert _ip('netns', 'add', NS[1]).returncode == 0
        veth = (f'{TAG}x', f'{TAG}y')
        assert _ip('link', 'add', veth[0], 'type', 'veth', 'peer', 'name', veth[1]).returncode == 0
        for ns, dev, addr in zip(NS, veth, ADDR):
            assert _ip('link', 'set', dev, 'netns', ns).returncode == 0
            for cmd in (['addr', 'add', f'{addr}/24', 'dev', dev], ['link', 'set', dev, 'up'],
                        ['link', 'set', 'lo', 'up'],
                        ['route', 'add', '224.0.0.0/4', 'dev', dev]):   # DDS discovery
                r = _ip('-n', ns, *cmd)
                assert r.returncode == 0, (cmd, r.stderr)
        yield NS
    finally:
        for ns in NS:
            _ip('netns', 'del', ns)


def _env(discovery):
    # as between two hosts: no shared memory
    return dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE=discovery,
                FASTDDS_BUILTIN_TRANSPORTS='UDPv4')


def _in(ns, args, discovery):
    return Proc(['ip', 'netns', 'exec', ns] + SHIMMY + args, env=_env(discovery))


def test_plant_and_controller_on_two_hosts_close_the_loop(two_hosts, tmp_path):
    out = tmp_path / 'two_hosts.mcap'
    rec = _in(two_hosts[0], ['recorder', '--ros-args', '-p', f'output:={out}'], 'SUBNET')
    ctl = _in(two_hosts[1], ['controller', '--ros-args', '-p', f'lambda:={LAM}'], 'SUBNET')
    time.sleep(2.0)
    plant = _in(two_hosts[0], ['plant', '--ros-args', '-p', 'delta0:=0.05'], 'SUBNET')
    plant.wait_for('plant running', timeout=60)   # (its start-up is slow on a loaded machine)
    time.sleep(10.0)
    outs = stop_all([plant, ctl, rec])
    assert all(p.returncode == 0 for p in (plant, ctl, rec)), outs
    data = report_json(out)
    closed = [s for s in data['segments'] if s['parameters']['lambda'] == LAM and
              s['measured'] and s['measured']['ok'] and s['t_end'] - s['t_start'] > 3.0]
    assert closed, data['segments']
    model = shimmy_eigenvalue(ShimmyParams(), LAM)
    assert closed[0]['measured']['growth'] == pytest.approx(model.real, rel=0.05)
    assert closed[0]['predicted']['re'] == pytest.approx(model.real, abs=1e-9)
    loop = data['control_loop']   # (the counts include the start, before discovery across)
    assert loop['answered'] > 0.5 * (loop['answered'] + loop['missed'])


PROBE = r"""
import sys, time, rclpy
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
rclpy.init(); n = Node('probe_' + sys.argv[1])
efforts = []
if sys.argv[1] == 'drive':   # on the other host: try to drive the plant
    pub = n.create_publisher(Float64, 'steer_torque', 10)
else:                        # beside the plant: what torque does it apply?
    n.create_subscription(JointState, 'joint_states', lambda m: efforts.append(m.effort[1]), 100)
end = time.monotonic() + 7.0
while time.monotonic() < end:
    if sys.argv[1] == 'drive':
        pub.publish(Float64(data=123.0))
    rclpy.spin_once(n, timeout_sec=0.02)
print('NODES', sorted(n.get_node_names()))
print('EFFORT', max(efforts, default=0.0))
"""


def _probe(ns, path, mode, discovery):
    return Proc(['ip', 'netns', 'exec', ns, sys.executable, str(path), mode], env=_env(discovery))


@pytest.mark.parametrize('discovery, reachable', [('LOCALHOST', False), ('SUBNET', True)])
def test_the_rig_is_private_to_its_host_unless_opened(two_hosts, tmp_path, discovery,
                                                      reachable):
    path = tmp_path / 'probe.py'
    path.write_text(PROBE)
    plant = _in(two_hosts[0], ['plant', '--ros-args', '-p', 'torque_timeout:=0.0'], discovery)
    time.sleep(1.0)
    watch = _probe(two_hosts[0], path, 'watch', discovery)   # same host as the plant
    drive = _probe(two_hosts[1], path, 'drive', discovery)   # the other host
    drive_out = drive.wait(timeout=60)
    watch_out = watch.wait(timeout=60)
    stop_all([plant])
    sees_plant = 'plant' in drive_out.split('NODES', 1)[1].split('\n')[0]
    applied = float(watch_out.split('EFFORT', 1)[1].split()[0])
    assert sees_plant == reachable, drive_out
    assert (applied == 123.0) == reachable, watch_out   # driven only when opened
    assert "'plant'" in watch_out   # the same host always sees it
