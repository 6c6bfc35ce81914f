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
The package as built and installed, by colcon and by pip.

colcon: an executable run from the install tree; pip into a new venv: what it holds (the
package, its commands, the pytest plugin).
"""
import os
import pathlib
from pathlib import Path
import shutil
import subprocess
import sys
from xml.etree import ElementTree

from clean_install import clean_venv
import pytest
from shimmy_ros.nodes.discovery import announce_often, PROFILE

ROOT = pathlib.Path(__file__).resolve().parents[1]
COLCON = shutil.which('colcon') or str(pathlib.Path(sys.executable).with_name('colcon'))


@pytest.mark.skipif(not os.path.exists(COLCON), reason='colcon-common-extensions not installed')
def test_colcon_build_installs_executables_and_ament_marker(tmp_path):
    env = dict(os.environ, PATH=f'{pathlib.Path(sys.executable).parent}:{os.environ["PATH"]}')
    r = subprocess.run([COLCON, '--log-base', str(tmp_path / 'log'), 'build',
                        '--base-paths', str(ROOT), '--build-base', str(tmp_path / 'build'),
                        '--install-base', str(tmp_path / 'install')],
                       cwd=tmp_path, capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    prefix = tmp_path / 'install' / 'shimmy_ros'
    for exe in ('plant', 'controller', 'rig', 'recorder', 'replay', 'shimmy'):
        assert os.access(prefix / 'lib' / 'shimmy_ros' / exe, os.X_OK), exe
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' /
            'shimmy_ros').exists()
    assert (prefix / 'share' / 'shimmy_ros' / 'config' / 'shimmy.yaml').exists()
    site = next(prefix.glob('lib/python3*/site-packages'))
    run_env = dict(env, PYTHONPATH=f'{site}:{env.get("PYTHONPATH", "")}',
                   AMENT_PREFIX_PATH=str(prefix))
    # what `ros2 run shimmy_ros rig` finds: the ament index, then lib/shimmy_ros/rig
    r = subprocess.run([sys.executable, '-c',
                        'from ament_index_python.packages import get_package_prefix as g;'
                        'print(g("shimmy_ros"))'], capture_output=True, text=True, env=run_env)
    assert r.stdout.strip() == str(prefix), r.stderr
    r = subprocess.run([str(prefix / 'lib' / 'shimmy_ros' / 'rig'), '--ros-args',
                        '-p', 'duration:=1.0'], capture_output=True, text=True, timeout=120,
                       env=run_env)
    assert r.returncode == 0, r.stderr
    assert 'shimmy rig: 1.000 s simulated' in r.stdout


def test_a_clean_pip_install_holds_the_package_its_commands_and_the_pytest_plugin(
        tmp_path_factory):
    """What `pip install .[ros]` into a new venv gives a user (test_testing runs the plugin)."""
    python = clean_venv(tmp_path_factory)
    prefix = python.parents[1]
    elsewhere = tmp_path_factory.mktemp('elsewhere')   # not this checkout's folder
    r = subprocess.run([str(python), '-c', PLUGIN_AND_PACKAGE], capture_output=True,
                       text=True, timeout=120, cwd=elsewhere)
    assert r.returncode == 0, r.stderr
    plugins, where = r.stdout.split()
    assert 'shimmy_ros.testing.plugin' in plugins.split(',')
    assert Path(where).is_relative_to(prefix), where   # installed there, not this checkout
    assert (Path(where).parent / 'nodes' / 'fastdds_profile.xml').exists()   # package data
    assert (prefix / 'share' / 'shimmy_ros' / 'package.xml').exists()
    assert (prefix / 'share' / 'shimmy_ros' / 'config' / 'shimmy.yaml').exists()
    for exe in ('shimmy', 'rig', 'plant', 'controller', 'recorder', 'replay', 'foxglove'):
        assert os.access(prefix / 'bin' / exe, os.X_OK) or \
            os.access(prefix / 'lib' / 'shimmy_ros' / exe, os.X_OK), exe
    r = subprocess.run([str(prefix / 'bin' / 'shimmy'), 'analyze', 'margin'],
                       capture_output=True, text=True, timeout=120, cwd=elsewhere)
    assert r.returncode == 0 and '114.7' in r.stdout, r.stdout + r.stderr


#: the installed pytest11 entry points, and where shimmy_ros is imported from
PLUGIN_AND_PACKAGE = ('import importlib.metadata as m, shimmy_ros; '
                      "print(','.join(e.value for e in m.entry_points(group='pytest11')), "
                      'shimmy_ros.__file__)')


def test_the_fast_dds_profile_is_set_only_where_no_other_rmw_or_profile_is_given():
    env = {}
    assert announce_often(env) and env['FASTRTPS_DEFAULT_PROFILES_FILE'] == str(PROFILE)
    mine = {'FASTRTPS_DEFAULT_PROFILES_FILE': '/my/profiles.xml'}
    assert not announce_often(mine) and mine == {'FASTRTPS_DEFAULT_PROFILES_FILE':
                                                 '/my/profiles.xml'}
    assert not announce_often({'FASTDDS_DEFAULT_PROFILES_FILE': '/my/profiles.xml'})
    cyclone = {'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}
    assert not announce_often(cyclone) and 'FASTRTPS_DEFAULT_PROFILES_FILE' not in cyclone
    assert announce_often({'RMW_IMPLEMENTATION': 'rmw_fastrtps_dynamic_cpp'})
    ns = {'d': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
    period = ElementTree.parse(PROFILE).find('.//d:leaseAnnouncement', ns)
    assert (period.find('d:sec', ns).text, period.find('d:nanosec', ns).text) == \
        ('0', '500000000')
