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
The README (a front page) and the user guide (docs/, Sphinx with MyST): built, linked, run.

The guide is built as a reader builds it, with warnings as errors. Every command example in a
``bash`` block of the README or the guide is run here as printed (in a folder of its own,
with the recordings it reads made first: by the examples that make them, once, or by the
rig), or is named below with the test that
runs it instead (a rig until Ctrl-C, the ROS command line, a recording of another rig; an
example whose numbers a test checks, which that test runs as printed with ``--json``).
"""
import re
import shlex
import subprocess
import sys

from guide_examples import DOCS, examples, PAGES, ROOT
import pytest

MAX_README_LINES = 400

#: examples not run here as printed, each with where it is run (regex on the command line)
ELSEWHERE = {
    r'^shimmy rig --ros-args -p duration:=0\b': 'until Ctrl-C: test_cli, test_foxglove',
    r'^shimmy rig --ros-args -p duration:=10$': 'the README set-up command: test_ros_tools',
    r'^shimmy param ': 'beside a running rig: test_cli (param set, get, describe)',
    r'^shimmy foxglove': 'beside a running rig: test_foxglove',
    r'^shimmy replay \S+ --foxglove': 'until Ctrl-C: test_foxglove (replay seek and play)',
    r'^shimmy identify other\.mcap': "another rig's recording: test_identify (topics and joints)",
    r'^shimmy identify string\.mcap': 'the string tyre, 45 s: test_string_tyre (it finds a)',
    r'^ros2 ': 'the ROS command line on the colcon build: test_ros_tools',
    r'^colcon ': 'test_packaging, test_ros_tools',
    r'^python3? -m venv': 'the set-up commands: .ci/run',
    r'^sphinx-build ': 'test_the_guide_builds_with_warnings_as_errors',
    r'^xdg-open ': 'opens a browser',
    r'^pip install ': 'the set-up commands: .ci/run',
    r'^(\.\./shared/|source |mkdir |cd |git clone )': 'workspaces: test_packaging, test_ros_tools',
    r'^python -m pytest ': 'test_testing (the fixture example, -n 2)',
    # run as printed with --json, by the tests that check their numbers
    r'^shimmy analyze basin --tyre-model magic_formula --lambda 300 --torque-limit 10$':
        'test_nonlinear (each side of the threshold in a long run)',
    r'^shimmy analyze folds lambda 150:1000:50 ': "test_folds (the fold at 400 is AUTO-07p's)",
    r'^shimmy analyze regions ': 'test_folds (each region in a long simulation)',
    r'^shimmy analyze orbits torque_limit 30:60:1 ': 'test_safe (the isolated branch outside '
                                                     'the domain, against DOP853)',
}
#: the recordings the examples read; each one the guide makes (``output:=NAME``) is made by
#: that example, run as printed once; the others by the rig in lockstep (seconds)
RECORDINGS = {
    'run.mcap': ['-p', 'duration:=5'],
    'mf.mcap': None,
    'string.mcap': None,
    'delay.mcap': None,
}


def run_here(line: str) -> bool:
    return not any(re.search(pattern, line) for pattern in ELSEWHERE)


RUN_HERE = [line for line in examples() if run_here(line)]
#: the example that makes each recording the guide makes
MAKES = {name: next(line for line in RUN_HERE if line.endswith(f' -p output:={name}'))
         for name, args in RECORDINGS.items() if args is None}


def test_readme_is_a_front_page_and_links_every_chapter():
    readme = (ROOT / 'README.md').read_text()
    assert len(readme.splitlines()) <= MAX_README_LINES
    index = (DOCS / 'index.md').read_text()
    for page in PAGES:
        if page.name != 'index.md':
            assert f'](docs/{page.name})' in readme, page.name
            assert f'\n{page.stem}\n' in index, page.name   # in the guide's table of contents
    for target in re.findall(r'\]\((docs/[^)#]+)', readme):
        assert (ROOT / target).exists(), target


def test_the_guide_builds_with_warnings_as_errors(tmp_path):
    r = subprocess.run([sys.executable, '-m', 'sphinx', '-W', '-q', '-b', 'html', str(DOCS),
                        str(tmp_path / 'html')], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert (tmp_path / 'html' / 'analysis.html').exists()


def test_every_example_is_run_here_or_named_with_where_it_is_run():
    """What is not run here is named, and every name still stands for an example."""
    assert len(RUN_HERE) >= 10 and all(line.startswith('shimmy ') for line in RUN_HERE), RUN_HERE
    for pattern in ELSEWHERE:
        assert any(re.search(pattern, line) for line in examples()), f'stale: {pattern}'


@pytest.fixture(scope='module')
def workdir(tmp_path_factory):
    """Make a folder with the recordings the examples read, by the rig in lockstep."""
    work = tmp_path_factory.mktemp('examples')
    (work / 'docs').mkdir()
    (work / 'runs').mkdir()
    for name, args in RECORDINGS.items():
        command = shlex.split(MAKES[name])[1:] if args is None else \
            ['rig', '--ros-args', '-p', 'real_time_factor:=0', '-p', f'output:={name}', *args]
        r = subprocess.run([sys.executable, '-m', 'shimmy_ros.cli.main', *command],
                           cwd=work, capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stdout + r.stderr
        assert (work / name).stat().st_size > 0, name
    return work


@pytest.mark.parametrize('line', RUN_HERE)
def test_example_runs_as_printed(workdir, line):
    if line in MAKES.values():   # run as printed by workdir, which checked its file
        return
    args = shlex.split(line)[1:]
    if args[0] == 'rig':   # a recording of its own, beside none of the others
        workdir = workdir / f'rig{RUN_HERE.index(line)}'
        workdir.mkdir()
    r = subprocess.run([sys.executable, '-m', 'shimmy_ros.cli.main', *args], cwd=workdir,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, f'{line}\n{r.stdout}\n{r.stderr}'
    for option in ('--plot', '--animate', '--out'):
        if option in args:
            assert (workdir / args[args.index(option) + 1]).stat().st_size > 0, option


def test_a_parameter_the_guide_calls_read_only_is_read_only_in_the_table():
    """Issue 36: docs/testing.md called tyre_model and answer_timeout read-only; they are live."""
    from shimmy_ros import table
    said = []
    for page in PAGES:
        text = ' '.join(page.read_text().split())
        for m in re.finditer(r'read-only ones too: ((?:`\w+`[,;]? ?)+)', text):
            said += [(page.name, n) for n in re.findall(r'`(\w+)`', m.group(1))]
    assert said                          # the check reads the sentence it guards
    live = [(page, n) for page, n in said
            if not any(row.read_only for row in table.TABLE if row.name == n)]
    assert live == []
