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
A venv with this package pip-installed into it as a user installs it, made once a run.

Two tests use it: ``test_packaging`` (what the install holds; a computing test, at idle
priority) and ``test_testing`` (the guide's test file run with it; a real-time test, one
of the real-time group's chain). Whichever comes first makes it, under a lock beside the
xdist workers' own folders, and the other waits for it or finds it made: its 20 s of pip
are then off the real-time tests' chain.
"""
import fcntl
import os
from pathlib import Path
import subprocess
import venv

ROOT = Path(__file__).resolve().parents[1]


def _run_root(tmp_path_factory) -> Path:
    """Return the folder every worker of this run shares (above their own under xdist)."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get('PYTEST_XDIST_WORKER') else base


def clean_venv(tmp_path_factory) -> Path:
    """Return the Python of a new venv with ``pip install .[ros] pytest`` done (once a run)."""
    folder = _run_root(tmp_path_factory) / 'clean-venv'
    made = folder / 'made'
    with open(_run_root(tmp_path_factory) / 'clean-venv.lock', 'w') as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)   # released when the file closes
        if not made.exists():
            venv.EnvBuilder(with_pip=True, clear=True).create(folder)
            # --no-compile: byte-compiling every installed module is 30 of the install's
            # 80 s, and not what is tested (the modules a test imports are compiled as
            # they are imported)
            subprocess.run([str(folder / 'bin' / 'python'), '-m', 'pip', 'install', '-q',
                            '--no-compile', f'{ROOT}[ros]', 'pytest'],
                           check=True, timeout=900, capture_output=True)
            made.touch()
    return folder / 'bin' / 'python'
