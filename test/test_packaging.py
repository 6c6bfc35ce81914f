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

"""colcon build of the package, and an installed executable run from the install tree."""
import os
import pathlib
import shutil
import subprocess
import sys

import pytest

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
