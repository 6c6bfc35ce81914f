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
Run report: split a recorded run at every parameter change, measure, compare with the model.

``shimmy report FILE.mcap [--json] [--plot FILE.png]`` and ``shimmy info FILE.mcap``.
No rclpy: messages are decoded with mcap_ros2 from the schemas embedded in the file.

For each segment between parameter changes (of /plant or /controller, from
``/parameter_events``): the parameters in force, the measured growth rate and frequency of the
shimmy mode from the recorded fork angle (:func:`shimmy_ros.physics.modes.measure_shimmy` on the
``joint_states`` samples, stamped with simulated time), and the model's eigenvalue for those
parameters. Times are seconds from the first joint state (its stamp).
"""
from __future__ import annotations

import argparse
from dataclasses import asdict, dataclass, field
import json
import math
import sys
from typing import Optional

import numpy as np
from shimmy_ros import params as table
from shimmy_ros.nodes.wire import float64_value
from shimmy_ros.physics.model import shimmy_eigenvalue
from shimmy_ros.physics.modes import GOOD_FIT, measure_shimmy
from shimmy_ros.recording.bag import (bag_info, BagContents, info_text, read_messages,
                                      SequenceGaps, UnusableFile)
from shimmy_ros.recording.salvage import Damage

#: the parameters a segment reports (the JSON keys of "parameters")
REPORTED = ('k', 'v', 'sigma', 'lambda')
#: the control loop's figures the report's JSON carries over from the plant's diagnostics
LOOP_KEYS = ('answered', 'missed', 'latency_p50_ms', 'latency_p99_ms', 'latency_max_ms')
#: a segment shorter than this after a change is reported but not measured [s]
MIN_SEGMENT_S = 0.5


@dataclass
class Change:
    t: float           #: [s] from the first joint state
    node: str          #: short node name ('plant' | 'controller')
    values: dict       #: {name: new value}


@dataclass
class RunData:
    t0_ns: int = 0
    t: np.ndarray = field(default_factory=lambda: np.zeros(0))       #: [s] from t0
    y: np.ndarray = field(default_factory=lambda: np.zeros(0))       #: [m]
    delta: np.ndarray = field(default_factory=lambda: np.zeros(0))   #: [rad]
    initial: dict = field(default_factory=dict)    #: {(node, name): value} at the start
    changes: list = field(default_factory=list)    #: [Change], in time order
    complete: bool = True
    #: the plant's last control-loop report on /diagnostics ({key: value}; answered, missed,
    #: latency_p99_ms, ...), {} when the recording has none
    loop: dict = field(default_factory=dict)
    #: {topic: messages missing from its publisher's sequence numbers} (lost in transit)
    lost: dict = field(default_factory=dict)
    #: joint_states the plant had sent before the recording's first one (0: none missed)
    states_before_first: int = 0
    #: what the read skipped in a damaged file (shimmy_ros.recording.salvage.Damage)
    damage: Optional[Damage] = None
    first_log_ns: Optional[int] = None
    #: times [s, run time base] at which steer_torque messages arrived; None when the
    #: recording has no steer_torque topic (nothing known about the controller)
    torque_t: Optional[np.ndarray] = None
    torque_seq: Optional[np.ndarray] = None   #: their publication sequence numbers
    torque_value: Optional[np.ndarray] = None   #: their torques [N m]
    #: the steer joint's effort in each state [N m]: the torque the plant applied in the
    #: step that led to it (NaN where a state carries no effort)
    effort: np.ndarray = field(default_factory=lambda: np.zeros(0))
    topic: str = ''                            #: the joint_states topic read


def lost_text(lost: dict, states_before_first: int = 0) -> str:
    """
    Say what the recording lost in transit, '' when nothing was.

    Gaps in the publishers' sequence numbers, and joint states sent before the recording's first
    one.
    """
    lines = []
    if any(lost.values()):
        parts = ', '.join(f'{t} {n}' for t, n in sorted(lost.items()) if n)
        lines.append(f'WARNING: messages lost between publisher and recording (gaps in their '
                     f'sequence numbers): {parts}')
    if states_before_first:
        lines.append("WARNING: the recording starts at the plant's joint state "
                     f'{states_before_first + 1}: the {states_before_first} before it were sent '
                     'before the recorder matched the plant (start the recorder first, or '
                     'use shimmy rig, which waits for it)')
    return '\n'.join(lines)


@dataclass
class Segment:
    t_start: float
    t_end: float
    parameters: dict
    measured: Optional[dict]
    predicted: dict
    all_parameters: dict
    note: str = ''   #: why the loop differs from the parameters (e.g. controller gone)


def _loop_values(key_values) -> dict:
    out = {}
    for kv in key_values:
        for kind in (int, float, str):   # as the plant wrote them: counts, figures, words
            try:
                out[kv.key] = kind(kv.value)
                break
            except ValueError:
                continue
    return out


def loop_text(loop: dict) -> str:
    """One line on the control loop from the plant's last /diagnostics report."""
    if not loop or 'answered' not in loop:
        return 'control loop: no report from the plant in this recording'
    decided = loop['answered'] + loop['missed']
    return (f'control loop (plant /diagnostics at {loop.get("sim_time_s", 0.0):.3f} s): '
            f'{loop["answered"]} of {decided} states answered, {loop["missed"]} missed; '
            f'latency p50 {loop["latency_p50_ms"]:.3f} ms, p99 {loop["latency_p99_ms"]:.3f} ms, '
            f'max {loop["latency_max_ms"]:.3f} ms')


def _value(pv):
    """Python value of a decoded rcl_interfaces/ParameterValue."""
    return {1: pv.bool_value, 2: pv.integer_value, 3: pv.double_value,
            4: pv.string_value}.get(pv.type)


#: the plant's joint names: lateral (y) and steer (delta)
JOINTS = ('king_pin_lateral', 'fork_steer')


def load_run(path, topic: str = 'joint_states', joints=JOINTS) -> RunData:
    """
    Read a recorded run: the states of ``joints`` (lateral, steer) on ``topic``, and more.

    ``topic`` matches the recorded topic's full name or its last part. A state whose names
    are empty is read by position (lateral first); one without the joints is skipped.
    """
    from mcap_ros2.decoder import DecoderFactory
    factory = DecoderFactory()
    decoders = {}
    contents = BagContents()
    run = RunData()
    rows, events = [], []
    torque_log = []
    first_log = None
    gaps = SequenceGaps()
    for m in read_messages(path, contents=contents):
        gaps.add(m)
        first_log = m.log_time if first_log is None else min(first_log, m.log_time)
        name = m.topic.rsplit('/', 1)[-1]
        # a bare name matches that last part in any namespace; a path, only itself
        bare = topic.strip('/')
        if m.topic == topic or ('/' not in bare and name == bare):
            name = 'joint_states'
        elif name == 'joint_states':
            continue   # another joint_states topic than the one asked for
        if name == 'steer_torque':
            try:
                value = float64_value(m.data)
            except ValueError:
                value = math.nan
            torque_log.append((m.log_time, m.sequence, value))
            continue
        if name not in ('joint_states', 'parameter_events', 'diagnostics'):
            continue
        dec = decoders.get(m.channel.id)
        if dec is None:
            dec = decoders[m.channel.id] = factory.decoder_for('cdr', m.schema)
        msg = dec(m.data)
        if name == 'diagnostics':
            for status in msg.status:
                if status.name.endswith('control loop'):
                    run.loop = _loop_values(status.values)
        elif name == 'joint_states':
            names = list(msg.name)
            if names:
                if joints[0] not in names or joints[1] not in names:
                    continue
                i, j = names.index(joints[0]), names.index(joints[1])
            else:
                i, j = 0, 1
            if len(msg.position) > max(i, j):
                effort = msg.effort[j] if len(msg.effort) > j else math.nan
                rows.append((msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
                             msg.position[i], msg.position[j], m.log_time, effort))
        else:
            node = msg.node.rsplit('/', 1)[-1]
            stamp = msg.stamp.sec * 1_000_000_000 + msg.stamp.nanosec
            new = {p.name: _value(p.value) for p in msg.new_parameters}
            changed = {p.name: _value(p.value) for p in msg.changed_parameters}
            events.append((stamp, node, new, changed))
    run.complete = contents.complete
    run.lost = dict(gaps.lost)
    run.states_before_first = next((n for t, n in gaps.before_first.items()
                                    if t.rsplit('/', 1)[-1] == 'joint_states'), 0)
    run.damage, run.first_log_ns = contents.damage, first_log
    # times from the first state: stamps and parameter events share the plants' clock (the
    # wall clock in real time, simulated time from 0 in lockstep); log times are wall
    run.t0_ns = min(r[0] for r in rows) if rows else (first_log or 0)
    # initial values: the recorder's snapshot, then declarations seen in parameter_events
    snapshots = []
    for md in contents.metadata:
        if md.name == 'shimmy_parameters':
            node = md.metadata.get('node', '').rsplit('/', 1)[-1]
            snapshots.append((int(md.metadata.get('time_ns', 0)), node,
                              json.loads(md.metadata.get('values', '{}'))))
    for stamp, node, values in snapshots:
        for k, v in values.items():
            changed_before = any(n == node and k in ch and s < stamp
                                 for s, n, _, ch in events)
            if not changed_before:
                run.initial[(node, k)] = v
    for stamp, node, new, changed in sorted(events, key=lambda e: e[0]):
        for k, v in new.items():
            run.initial[(node, k)] = v
        if changed and node in ('plant', 'controller'):
            run.changes.append(Change((stamp - run.t0_ns) * 1e-9, node, changed))
    if rows:
        arr = np.array(sorted(rows), dtype=float)
        run.t = (arr[:, 0] - run.t0_ns) * 1e-9
        run.y, run.delta, run.effort = arr[:, 1], arr[:, 2], arr[:, 4]
        run.topic = topic
        if any(ch.topic.rsplit('/', 1)[-1] == 'steer_torque'
               for ch in contents.channels.values()):
            # arrival (log) times onto the states' time base, through the states' own log
            # times: the same in real time and in lockstep, where stamps are simulated time
            by_log = np.argsort(arr[:, 3], kind='stable')
            torque_log.sort()
            run.torque_t = np.interp(np.array([t for t, _, _ in torque_log], dtype=float),
                                     arr[by_log, 3], run.t[by_log])
            run.torque_seq = np.array([q for _, q, _ in torque_log], dtype=float)
            run.torque_value = np.array([v for _, _, v in torque_log], dtype=float)
    return run


#: no steer_torque for longer than the plant's torque_timeout (or this, when that is 0 or
#: unknown) means the controller is gone: within it the plant holds the last torque, so a
#: hiccup of a few steps is still the closed loop [s]
TORQUE_GAP_S = 0.5


def torque_events(run: RunData) -> list:
    """
    Find where the torque stops (False) or resumes (True): [(t [s], present)].

    From the arrivals of steer_torque; [] when the recording says nothing about the controller.
    """
    if run.torque_t is None or len(run.t) == 0:
        return []
    tt, t0, t1 = run.torque_t, run.t[0], run.t[-1]
    if len(tt) == 0:
        return [(t0, False)]
    limit = float(run.initial.get(('plant', 'torque_timeout'), 0.0) or 0.0) or TORQUE_GAP_S
    out = [] if tt[0] - t0 <= limit else [(t0, False), (float(tt[0]), True)]
    gaps = np.diff(tt)
    seq = run.torque_seq
    for i in np.nonzero(gaps > limit)[0]:
        # the same controller kept sending and the recording lost them (its sequence
        # numbers went on over the gap): not a controller that went away (a restarted
        # one counts from 1 again; a stopped one sends nothing)
        if seq is not None and seq[i] > 0 and seq[i + 1] > seq[i] + 1:
            continue
        out += [(float(tt[i]), False), (float(tt[i + 1]), True)]
    if t1 - tt[-1] > limit:
        out.append((float(tt[-1]), False))
    return out


def _params_at(initial: dict, changes: list, upto: int, defaults: bool = True) -> dict:
    """
    All parameters {(node, name): value} in force after the first ``upto`` changes.

    With ``defaults`` False, only what the recording itself says (no table defaults).
    """
    out = {key: row.default for key, row in table.BY_NODE.items()
           if key[0] in ('plant', 'controller')} if defaults else {}
    out.update(initial)
    for ch in changes[:upto]:
        for k, v in ch.values.items():
            out[(ch.node, k)] = v
    return out


def segments(run: RunData) -> list:
    """
    Cut the run where a parameter changes and where the controller's torque stops or resumes.

    Each piece measured (with the fit's quality) beside the model's eigenvalue.
    """
    if len(run.t) == 0:
        return []
    t0, t1 = run.t[0], run.t[-1]
    torque = torque_events(run)
    cuts = sorted({c.t for c in run.changes if t0 < c.t < t1} |
                  {t for t, _ in torque if t0 < t < t1})
    bounds = [t0] + cuts + [t1]
    out = []
    for t_start, t_end in zip(bounds[:-1], bounds[1:]):
        values = _params_at(run.initial, run.changes,
                            sum(1 for c in run.changes if c.t <= t_start))
        present = _torque_present(torque, 0.5 * (t_start + t_end))
        plant = {k: v for (n, k), v in values.items() if n == 'plant'}
        ctrl = {k: v for (n, k), v in values.items() if n == 'controller'}
        lam = float(ctrl.get('lambda', 0.0)) if ctrl.get('enabled', True) and present else 0.0
        p = table.model_params(plant)
        pred = complex(shimmy_eigenvalue(p, lam))
        sel = (run.t >= t_start) & (run.t <= t_end)
        mode = measure_shimmy(run.t[sel], run.delta[sel]) \
            if (t_end - t_start) >= MIN_SEGMENT_S else None
        shown = {k: float(plant[k]) for k in ('k', 'v', 'sigma')}
        shown['lambda'] = lam
        measured = None if mode is None else {
            'growth': mode.growth, 'omega': mode.omega, 'quality': mode.quality, 'ok': mode.ok}
        out.append(Segment(
            t_start=float(t_start), t_end=float(t_end), parameters=shown, measured=measured,
            predicted={'re': pred.real, 'im': pred.imag},
            all_parameters={f'{n}/{k}': v for (n, k), v in sorted(values.items())},
            note='' if present else 'no steer_torque: controller gone, open loop'))
    return out


def _torque_present(events: list, t: float) -> bool:
    state = True
    for when, present in events:
        if when <= t:
            state = present
    return state


def report_dict(path, run: RunData, segs: list) -> dict:
    """Build the JSON of ``shimmy report --json``."""
    return {'file': str(path), 'complete': run.complete, 'lost_messages': dict(run.lost),
            'states_before_first': run.states_before_first,
            'control_loop': {k: run.loop[k] for k in LOOP_KEYS if k in run.loop},
            'segments': [{k: v for k, v in asdict(s).items() if k != 'all_parameters'}
                         for s in segs]}


def table_text(segs: list) -> str:
    head = (f'{"segment":>7} {"t_start":>8} {"t_end":>8} {"k":>8} {"v":>6} {"sigma":>6} '
            f'{"lambda":>8} | {"growth":>8} {"omega":>8} | {"model re":>8} {"model im":>8} '
            f'| {"growth err":>10} {"fit":>5}')
    lines = [head, '-' * len(head)]
    notes = []
    for i, s in enumerate(segs):
        p, pr, me = s.parameters, s.predicted, s.measured
        fit = f'{"-":>5}'
        if me is None:
            meas = f'{"-":>8} {"-":>8}'
            err = f'{"-":>10}'
        elif not me['ok']:   # not one mode: no growth printed as if measured
            meas = f'{"(poor":>8} {"fit)":>8}'
            err = f'{"-":>10}'
            fit = f'{me["quality"]:5.2f}'
        else:
            meas = f'{me["growth"]:+8.4f} {me["omega"]:8.3f}'
            err = f'{me["growth"] - pr["re"]:+10.4f}'
            fit = f'{me["quality"]:5.2f}'
        if s.note:
            notes.append(f'segment {i + 1}: {s.note}')
        lines.append(f'{i + 1:7d} {s.t_start:8.3f} {s.t_end:8.3f} {p["k"]:8.0f} {p["v"]:6.2f} '
                     f'{p["sigma"]:6.3f} {p["lambda"]:8.2f} | {meas} | {pr["re"]:+8.4f} '
                     f'{pr["im"]:8.3f} | {err} {fit}')
    lines.append('growth [1/s] and omega [rad/s] measured from the recorded fork angle; '
                 'model = least-damped eigenvalue for the parameters in force; fit = R^2 of '
                 f'that one mode (below {GOOD_FIT} the segment is not one mode: no growth shown)')
    lines.extend(notes)
    return '\n'.join(lines)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(prog='shimmy report',
                                 description='Segments of a recorded run, measured vs model')
    ap.add_argument('file')
    ap.add_argument('--json', action='store_true', help='machine-readable output on stdout')
    ap.add_argument('--plot', metavar='FILE.png', help='draw y and delta with the segments')
    a = ap.parse_args(argv)
    try:
        run = load_run(a.file)
    except (UnusableFile, OSError, ValueError) as exc:
        print(f'shimmy report: {a.file}: {exc}', file=sys.stderr)
        return 2
    damaged = _say_damage('report', a.file, run.damage, run.first_log_ns)
    if len(run.t) == 0:
        print(f'shimmy report: {a.file}: no joint_states in this recording: nothing to '
              'report', file=sys.stderr)
        return 2
    segs = segments(run)
    if a.json:
        print(json.dumps(report_dict(a.file, run, segs), indent=2))
    else:
        note = '' if run.complete else ' (unfinished file: read up to the last complete chunk)'
        print(f'{a.file}{note}: {len(run.t)} joint states, {len(run.changes)} parameter '
              f'changes, {len(segs)} segments')
        print(table_text(segs))
        print(loop_text(run.loop))
        if lost_text(run.lost, run.states_before_first):
            print(lost_text(run.lost, run.states_before_first))
    if a.plot:
        from shimmy_ros.plots import plot_run
        plot_run(run, segs, a.plot)
        if not a.json:
            print(f'plot written to {a.plot}')
    return 1 if damaged else 0


def _say_damage(command: str, path, damage, first_ns) -> bool:
    """One stderr line per skipped part of a damaged file; True if there was any."""
    if damage is None:
        return False
    for line in damage.lines(first_ns):
        print(f'shimmy {command}: {path}: {line}', file=sys.stderr)
    return damage.damaged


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
    return 1 if _say_damage('info', a.file, info['damage'], info['start_ns'] or None) else 0


if __name__ == '__main__':
    sys.exit(main())
