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
``shimmy report FILE.mcap [--json] [--plot FILE.png] [--animate FILE.gif]``, ``shimmy info``.

The report (:mod:`shimmy_ros.recording.report`) splits a recorded run at every parameter
change and compares each piece with the model; info is what ``ros2 bag info`` tells. Exit 0;
1 for a damaged file (what was intact was used, and each skipped part named on stderr);
2 with one line when the file is no recording, or holds no joint states to report.
"""
from __future__ import annotations

import argparse
import sys

from shimmy_ros import names
from shimmy_ros.cli.options import (add_animation_options, animate, animation_problem,
                                    output_problem)
from shimmy_ros.recording.bag_reader import bag_info, info_text
from shimmy_ros.recording.delay_report import delay_lines
from shimmy_ros.recording.report import (assumed_text, domain_lines, lost_text,
                                         recorded_loop_lines, report_dict, segments, table_text)
from shimmy_ros.recording.run import load_run
from shimmy_ros.recording.salvage import UnusableFile
from shimmy_ros.wire import strict_json


def say_damage(command: str, path, damage, first_ns) -> bool:
    """One stderr line per skipped part of a damaged file; True if there was any."""
    if damage is None:
        return False
    for line in damage.lines(first_ns):
        print(f'shimmy {command}: {path}: {line}', file=sys.stderr)
    return damage.damaged


def say_problems(command: str, path, run, several: bool = True) -> bool:
    """
    say_damage, and a line for each thing of the run that could not be read; True if any.

    A run without states says nothing of them here: :func:`no_states` says it in its one line.
    ``several``: say here too that the file holds several runs of the plant (the text
    report says it in its own lines).
    """
    damaged = say_damage(command, path, run.damage, run.first_log_ns)
    if len(run.t):
        for line in run.problems:
            print(f'shimmy {command}: {path}: {line}', file=sys.stderr)
    said = run.plant_runs.text(run.run_number, run.first_log_ns or 0) if several else ''
    if said:
        print(f'shimmy {command}: {path}: {said}', file=sys.stderr)
    return damaged or bool(run.problems)


def no_states(command: str, path, run, what: str, looked_for: str = '') -> None:
    """Say in one line that a run has no joint states to use, and what kept them out."""
    why = '; '.join(run.problems) if run.problems else \
        f'none{" of " + looked_for if looked_for else ""} in this recording'
    print(f'shimmy {command}: {path}: no joint_states to {what}: {why}', file=sys.stderr)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(prog='shimmy report',
                                 description='Segments of a recorded run, measured vs model')
    ap.add_argument('file')
    ap.add_argument('--json', action='store_true', help='machine-readable output on stdout')
    ap.add_argument('--plot', metavar='FILE.png', help='draw y and delta with the segments')
    ap.add_argument('--channel', type=int, metavar='ID',
                    help='the MCAP channel of the states, where several carry joint_states')
    ap.add_argument('--run', type=int, default=1, metavar='N',
                    help='where the file holds several runs of the plant (another rig '
                         'recorded into it), the one to report (default 1)')
    add_animation_options(ap)
    a = ap.parse_args(argv)
    problem = output_problem(a.plot, '--plot') or animation_problem(a)
    if problem:
        print(f'shimmy report: {problem}', file=sys.stderr)
        return 2
    try:
        run = load_run(a.file, channel=a.channel, run_number=a.run)
    except (UnusableFile, OSError, ValueError) as exc:
        print(f'shimmy report: {a.file}: {exc}', file=sys.stderr)
        return 2
    damaged = say_problems('report', a.file, run, several=a.json)
    if len(run.t) == 0:
        no_states('report', a.file, run, 'report')
        return 2
    segs = segments(run)
    if a.json:
        print(strict_json.dumps(report_dict(a.file, run, segs), indent=2))
    else:
        print_report(a.file, run, segs)
    if a.plot:
        from shimmy_ros.views.figures import plot_run
        plot_run(run, segs, a.plot)
        if not a.json:
            print(f'plot written to {a.plot}')
    if a.animate:
        if not animate_recording(a, run):
            return 2
    return 1 if damaged else 0


def animate_recording(a, run) -> bool:
    """Write --animate for a recorded run (its geometry from the recorded parameters)."""
    from shimmy_ros import table
    from shimmy_ros.recording.side_force import side_force_at_states
    from shimmy_ros.recording.run_data import params_at
    from shimmy_ros.views.animation import Motion
    plant = {k: v for (n, k), v in params_at(run.initial, run.changes, 0).items()
             if n == names.PLANT}
    p = table.model_params(plant)
    motion = Motion(run.t, run.y, run.delta, side_force_at_states(a.file, run), p.e, p.f, p.v)
    try:
        said = animate(a, motion, str(a.file).rsplit('/', 1)[-1])
    except (ValueError, OSError) as exc:
        print(f'shimmy report: --animate: {exc}', file=sys.stderr)
        return False
    print(said, file=sys.stderr if a.json else sys.stdout)
    return True


def print_report(path, run, segs) -> None:
    """Print the report as text: a header, the segments' table, the loop, what was lost."""
    note = '' if run.complete else ' (unfinished file: read up to the last complete chunk)'
    print(f'{path}{note}: {len(run.t)} joint states, {len(run.changes)} parameter '
          f'changes, {len(segs)} segments')
    several = run.plant_runs.text(run.run_number, run.first_log_ns or 0)
    if several:
        print(several)
    print(table_text(segs))
    if assumed_text(run):
        print(assumed_text(run))
    print('\n'.join(recorded_loop_lines(run.loop)))
    if lost_text(run.lost, run.states_before_first):
        print(lost_text(run.lost, run.states_before_first))
    for line in domain_lines(run, segs) + delay_lines(run, segs):
        print(line)


def info_main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(prog='shimmy info', description='Like ros2 bag info')
    ap.add_argument('file')
    a = ap.parse_args(argv)
    try:
        info = bag_info(a.file)
        print(info_text(a.file, info))
    except (UnusableFile, OSError, ValueError) as exc:
        print(f'shimmy info: {a.file}: {exc}', file=sys.stderr)
        return 2
    return 1 if say_damage('info', a.file, info['damage'], info['start_ns'] or None) else 0


if __name__ == '__main__':
    sys.exit(main())
