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
Where the suite's CPU goes: the README's test command, each test's CPU seconds recorded.

    .venv/bin/python bench/suite_cpu.py [--top 30] [--rows FILE] [pytest arguments ...]

Runs pytest with the README's test command's arguments (or the ones given), this file a plugin:
each test's CPU seconds, its worker's own and those of the processes it started and waited
for (the executables a test runs), from before its set-up to after its tear-down (a module
fixture counts where it is made). Prints them summed by test file, the most costly tests,
the total beside the run's wall time times the machine's cores (the most CPU the run could
have had, which it nearly uses when the suite is bound by CPU), and each xdist worker's
tests' summed wall time (the real-time tests are one group, on one worker, one at a time).
Processes a test leaves running (the ROS daemon) are not counted.
"""
import argparse
import os
from pathlib import Path
import resource
import shlex
import subprocess
import sys
import tempfile
import time

import pytest

#: the file each worker appends its tests' rows to (set by the run for its workers)
OUT = 'SHIMMY_SUITE_CPU_OUT'
#: the xdist worker a test runs on (gw0, gw1, ...), set by pytest-xdist
WORKER = 'PYTEST_XDIST_WORKER'
README = Path(__file__).resolve().parents[1] / 'README.md'


def readme_pytest_args() -> list:
    """Return the arguments the README's test command gives pytest (it is the one measured)."""
    for line in README.read_text().splitlines():
        if ' -m pytest ' in line:
            return shlex.split(line.split(' -m pytest ', 1)[1])
    raise SystemExit(f'no pytest command in {README}')


def _cpu() -> tuple:
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime, children.ru_utime + children.ru_stime


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """Append (test, own CPU s, children's CPU s, wall s, worker) of the test just run."""
    own0, children0 = _cpu()
    t0 = time.monotonic()
    yield
    own1, children1 = _cpu()
    if os.environ.get(OUT):
        with open(os.environ[OUT], 'a') as f:
            f.write(f'{item.nodeid}\t{own1 - own0:.2f}\t{children1 - children0:.2f}\t'
                    f'{time.monotonic() - t0:.2f}\t{os.environ.get(WORKER, "-")}\n')


def read_rows(path: Path) -> list:
    """Return (test, own, children, wall, worker) of every test, a rerun's rows summed in."""
    rows: dict = {}
    for line in path.read_text().splitlines():
        test, own, children, wall, worker = line.split('\t')
        old = rows.get(test, (0.0, 0.0, 0.0, worker))
        rows[test] = (old[0] + float(own), old[1] + float(children), old[2] + float(wall),
                      worker)
    return [(t, *v) for t, v in rows.items()]


def report(rows: list, wall: float, top: int) -> str:
    """Say the CPU by file and the costliest tests, beside the wall time's CPU bound."""
    total = sum(r[1] + r[2] for r in rows)
    by_file: dict = {}
    for test, own, children, *_ in rows:
        name = test.split('::')[0]
        by_file[name] = by_file.get(name, 0.0) + own + children
    cores = os.cpu_count() or 1
    lines = [f'{len(rows)} tests: {total:.0f} CPU-s (workers {sum(r[1] for r in rows):.0f}, '
             f'the processes they ran {sum(r[2] for r in rows):.0f}) in {wall:.0f} s; '
             f'{cores} cores x {wall:.0f} s = {cores * wall:.0f} CPU-s available', '',
             'CPU-s by file:']
    lines += [f'{s:8.1f}  {name}' for name, s in sorted(by_file.items(), key=lambda i: -i[1])]
    lines += ['', 'by worker (its tests one after another: the longest is the least wall time):']
    lines += [f'{w:>8}  {n} tests, {b:.0f} s of tests, {c:.0f} CPU-s'
              for w, (n, b, c) in sorted(by_worker(rows).items())]
    lines += ['', f'the {top} costliest tests (CPU-s, wall s):']
    costliest = sorted(rows, key=lambda r: -(r[1] + r[2]))[:top]
    lines += [f'{own + children:8.1f} {wall_s:7.1f}  {test}'
              for test, own, children, wall_s, _ in costliest]
    return '\n'.join(lines)


def by_worker(rows: list) -> dict:
    """Return each worker's (tests, summed wall s, summed CPU s)."""
    workers: dict = {}
    for _, own, children, wall_s, worker in rows:
        n, busy, cpu = workers.get(worker, (0, 0.0, 0.0))
        workers[worker] = (n + 1, busy + wall_s, cpu + own + children)
    return workers


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument('--top', type=int, default=30, help='how many tests to list')
    ap.add_argument('--rows', type=Path, help='keep the rows of the tests (TSV) in this file')
    a, pytest_args = ap.parse_known_args()
    pytest_args = pytest_args or readme_pytest_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / 'cpu.tsv'
        env = {**os.environ, OUT: str(out),
               'PYTHONPATH': os.pathsep.join(filter(None, [str(Path(__file__).parent),
                                                           os.environ.get('PYTHONPATH')]))}
        t0 = time.monotonic()
        rc = subprocess.call([sys.executable, '-m', 'pytest', '-p', 'suite_cpu', *pytest_args],
                             env=env)
        wall = time.monotonic() - t0
        print(report(read_rows(out) if out.exists() else [], wall, a.top))
        if a.rows and out.exists():
            a.rows.write_text(out.read_text())
    return rc


if __name__ == '__main__':
    sys.exit(main())
