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
Seeing the rig move: its URDF, /robot_description, and animations of any run.

The URDF's kinematics must put the wheel where the equations put it (a URDF library,
yourdfpy, computes them); the plant publishes the URDF latched and records it; an
animation has the frames and duration asked for, and its frames draw the recorded angle.
The Foxglove side (transforms and scene from a real client) is in test_foxglove.py; RViz in
test_ros_tools.py (skipped where RViz is not installed).
"""
import io
import json
import math
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from shimmy_ros import names
from shimmy_ros.cli.generate import default_urdf_text
from shimmy_ros.model.equations import relaxed_derivatives
from shimmy_ros.model.geometry import contact_point, contact_velocity
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.nodes.plant import PlantNode
from shimmy_ros.nodes.qos import DESCRIPTION_QOS
from shimmy_ros.recording.bag_reader import read_messages
from shimmy_ros.views.urdf import urdf_text
from std_msgs.msg import String

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = [(0.0, 0.0), (0.1, 0.3), (-0.25, -1.1), (0.4, 2.5), (-0.05, 0.02)]


@pytest.mark.parametrize('p', [ShimmyParams(), ShimmyParams(e=0.5, f=0.3, m=80.0, Izz=20.0)])
def test_the_urdf_puts_the_wheel_where_the_equations_do(p):
    yourdfpy = pytest.importorskip('yourdfpy')
    robot = yourdfpy.URDF.load(io.StringIO(urdf_text(p)))
    assert set(names.JOINTS) <= set(robot.actuated_joint_names)
    assert robot.joint_map[names.LATERAL_JOINT].type == 'prismatic'
    assert robot.joint_map[names.STEER_JOINT].type == 'revolute'
    for y, delta in SAMPLES:
        robot.update_cfg({names.LATERAL_JOINT: y, names.STEER_JOINT: delta})
        wheel = robot.get_transform(names.WHEEL_LINK, names.BASE_LINK)
        assert np.allclose(wheel[:2, 3], contact_point(y, delta, p.e), atol=1e-12)
        assert wheel[2, 3] == 0.0                             # on the ground
        assert math.isclose(math.atan2(wheel[1, 0], wheel[0, 0]), delta, abs_tol=1e-12)
    inertial = robot.link_map[names.FORK_LINK].inertial
    assert inertial.mass == p.m and inertial.inertia[2, 2] == p.Izz
    assert np.allclose(inertial.origin[:3, 3], [-p.f, 0.0, 0.0])


def test_the_contact_point_moves_as_eq_20_and_21_say():
    """Differentiate the geometry's contact point: the model's slip velocities come out."""
    p = ShimmyParams()
    rng = np.random.default_rng(3)
    for y, y_dot, delta, delta_dot in rng.uniform(-0.5, 0.5, (20, 4)):
        h = 1e-6   # the frame moves on at v: x of the ground point grows by v t
        ahead = np.array(contact_point(y + h * y_dot, delta + h * delta_dot, p.e))
        back = np.array(contact_point(y - h * y_dot, delta - h * delta_dot, p.e))
        vx, vy = (ahead - back) / (2 * h) + [p.v, 0.0]
        heading = np.array([math.cos(delta), math.sin(delta)])
        lateral = np.array([-math.sin(delta), math.cos(delta)])
        v_long, v_lat = contact_velocity(y_dot, delta, delta_dot, p.v, p.e)
        assert math.isclose(v_long, heading @ [vx, vy], abs_tol=1e-6)
        assert math.isclose(v_lat, lateral @ [vx, vy], abs_tol=1e-6)
        # and the tyre equation's own slip: dY/dt = (-C v_lat - |v_long| Y) / sigma
        Y = 100.0
        d = relaxed_derivatives((y, y_dot, delta, delta_dot, Y), 0.0, p)
        assert math.isclose(d[4], (-p.C * v_lat - abs(v_long) * Y) / p.sigma, rel_tol=1e-9)


def test_the_shipped_urdf_is_the_defaults_and_installed():
    assert (ROOT / 'urdf' / 'shimmy_rig.urdf').read_text() == default_urdf_text()
    setup = (ROOT / 'setup.py').read_text()
    assert "'/urdf', glob('urdf/*.urdf')" in setup and 'config/rviz' in setup


def test_robot_description_reaches_a_late_subscriber_and_is_recorded(loop, tmp_path):
    plant = loop.add(PlantNode(autostart=False, parameter_overrides=[
        Parameter('real_time_factor', value=0.0), Parameter('e', value=0.8)]))
    plant.record_to(tmp_path / 'run.mcap')
    loop.spin_for(0.3)
    late = loop.add(Node('late_viewer'))
    got = []
    late.create_subscription(String, names.ROBOT_DESCRIPTION.name, lambda m: got.append(m.data),
                             DESCRIPTION_QOS)
    assert loop.spin_until(lambda: got, 10.0), 'the late subscriber got no robot_description'
    assert got[0] == urdf_text(ShimmyParams(e=0.8))
    plant.set_parameters([Parameter('f', value=0.4)])   # the geometry changes: sent again
    assert loop.spin_until(lambda: len(got) >= 2, 10.0)
    assert 'f=0.4 m' in got[-1]
    plant.close_recording()
    recorded = [m for m in read_messages(tmp_path / 'run.mcap')
                if m.topic == '/robot_description']
    assert len(recorded) == 2 and b'<robot name="shimmy_rig">' in recorded[0].data


@pytest.fixture(scope='module')
def lockstep_file(tmp_path_factory):
    """6 s of a lockstep rig on its limit cycle (Magic Formula tyre, lambda = 0)."""
    out = tmp_path_factory.mktemp('view') / 'run.mcap'
    r = subprocess.run([sys.executable, '-m', 'shimmy_ros.nodes.rig', '--ros-args',
                        '-p', 'duration:=6', '-p', 'real_time_factor:=0.0',
                        '-p', 'tyre_model:=magic_formula', '-p', 'delta0:=0.03',
                        '-p', f'output:={out}'], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return out


def test_animate_has_the_frames_and_duration_asked_and_draws_the_recorded_angle(
        lockstep_file, tmp_path):
    from PIL import Image
    from shimmy_ros.recording.run import load_run
    from shimmy_ros.recording.side_force import side_force_at_states
    from shimmy_ros.views.animation import Drawing, frame_times, Motion
    gif = tmp_path / 'run.gif'
    r = subprocess.run([sys.executable, '-m', 'shimmy_ros.cli.main', 'report',
                        str(lockstep_file), '--animate', str(gif), '--from', '2', '--to', '4',
                        '--speed', '0.5', '--fps', '10', '--json'],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)['segments']   # the report is still there
    with Image.open(gif) as im:
        assert im.n_frames == 40                    # 2 s at half speed, 10 fps: 4 s
        assert im.info['duration'] == 100           # ms a frame
    run = load_run(lockstep_file)
    Y = side_force_at_states(lockstep_file, run)
    assert np.isfinite(Y).all() and np.max(np.abs(Y)) > 100.0
    p = ShimmyParams()
    motion = Motion(run.t, run.y, run.delta, Y, p.e, p.f, p.v)
    times = frame_times(motion, 2.0, 4.0, 0.5, 10)
    drawing = Drawing(motion, times)
    for k in (0, 17, 39):
        g = drawing.update(k)
        i = int(np.searchsorted(run.t, times[k]))
        (x0, x1), (y0, y1) = drawing.fork.get_data()
        assert (x0, y0) == (0.0, run.y[i])                             # the king pin
        assert np.allclose((x1, y1), contact_point(run.y[i], run.delta[i], p.e))
        assert math.isclose(math.atan2(y0 - y1, x0 - x1), run.delta[i], abs_tol=1e-9)
        assert g['Y'] == Y[i]
        assert drawing.cursor.get_xdata()[0] == run.t[i]


def test_analyze_response_animates_and_bad_options_are_one_line(tmp_path):
    from PIL import Image
    gif = tmp_path / 'response.gif'
    shimmy = [sys.executable, '-m', 'shimmy_ros.cli.main', 'analyze', 'response']
    r = subprocess.run(shimmy + ['--duration', '2', '--animate', str(gif), '--speed', '2'],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    with Image.open(gif) as im:
        assert im.n_frames == 20 and im.info['duration'] == 50
    for bad, said in ((['--animate', str(tmp_path / 'x.png')], 'a .gif or an .mp4'),
                      (['--animate', str(gif), '--speed', '0'], '--speed must be in (0, 1000]'),
                      (['--animate', str(gif), '--speed', 'inf'], '--speed must be in (0, 1000]'),
                      (['--animate', str(gif), '--speed', '0.001'], 'frames; at most 3000'),
                      (['--animate', str(gif), '--from', '9'], 'nothing to animate')):
        r = subprocess.run(shimmy + ['--duration', '1'] + bad, capture_output=True, text=True,
                           timeout=60)
        assert r.returncode == 2 and said in r.stderr, r.stderr


def test_a_study_run_is_animated_from_its_own_simulation(tmp_path):
    from PIL import Image
    from shimmy_ros.study import spec as studyspec
    from shimmy_ros.study.runner import one_run
    gif = tmp_path / 'run2.gif'
    study = [sys.executable, '-m', 'shimmy_ros.cli.main', 'study', '--grid',
             'lambda=0:300:100', '--set', 'tyre_model=magic_formula', '--duration', '4']
    r = subprocess.run(study + ['--run', '2', '--animate', str(gif), '--speed', '2'],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    with Image.open(gif) as im:
        assert im.n_frames == 40
    spec = studyspec.build(grid=[('lambda', '0:300:100')],
                           fixed=[('tyre_model', 'magic_formula')], duration=4.0)
    t, x, p, damper = one_run(spec, 2)
    assert damper.lam == 200.0 and p.tyre_model == 'magic_formula' and t[-1] == pytest.approx(4.0)
    r = subprocess.run(study + ['--run', '9', '--animate', str(gif)], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and 'the study has runs 0-3' in r.stderr
