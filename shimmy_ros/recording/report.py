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

What ``shimmy report FILE.mcap`` prints (:mod:`shimmy_ros.cli.report`), and the rig's summary.
For each segment between parameter changes (of /plant or /controller, from
``/parameter_events``) and the controller's comings and goings: the parameters in force, the
measured growth rate and frequency of the shimmy mode from the recorded fork angle
(:func:`shimmy_ros.linear.modes.measure_shimmy` on the ``joint_states`` samples, stamped with
simulated time), and the model's eigenvalue for those parameters. Times are seconds from the
first joint state (its stamp). No rclpy.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Optional

import numpy as np
from shimmy_ros import names, table
from shimmy_ros.linear.linearise import shimmy_eigenvalue
from shimmy_ros.linear.modes import GOOD_FIT
from shimmy_ros.model import control
from shimmy_ros.model import parameters as model_parameters
from shimmy_ros.model.control import Damper, value_of
from shimmy_ros.model.domain import domain_exit, DomainExit
from shimmy_ros.model.equations import longitudinal_speed
from shimmy_ros.model.parameters import RATE_HZ
from shimmy_ros.nonlinear.behaviour import Behaviour, classify
from shimmy_ros.recording.delay_report import delay_read, recorded_lag, segment_delay
from shimmy_ros.recording.run_data import changes_until, params_at, RunData

#: the parameters a segment's table row shows: the plant's first, then the damping gain in
#: force (0 where the torque is absent); its JSON "parameters" add torque_limit and tyre_model
REPORTED = ('k', 'v', 'sigma') + control.LINEAR
#: the control loop's figures the report's JSON carries over from the plant's diagnostics
LOOP_KEYS = ('answered', 'missed', 'latency_p50_ms', 'latency_p99_ms', 'latency_max_ms')
#: a segment shorter than this after a change is reported but not measured [s]
MIN_SEGMENT_S = 0.5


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
    behaviour: str = 'mode'    #: 'mode' | 'orbit' | 'transition' | 'unmeasured'
    orbit: Optional[dict] = None        #: a settled orbit: measured, the model's, the errors
    transition: Optional[dict] = None   #: a transition: its first and last swing, the trend
    behaviour_note: str = ''   #: what an orbit or transition does, in words (also in note)
    #: every parameter whose value differs from the segment before's: {node/name: [old, new]}
    changed: dict = field(default_factory=dict)
    #: how its states left the model's domain (DomainExit.as_dict; None: they did not)
    domain: Optional[dict] = None
    #: the loop's delay in force and the delay margin of its parameters
    #: (:func:`shimmy_ros.recording.delay_report.segment_delay`; None: no gain, no loop)
    delay: Optional[dict] = None


def loop_lines(d: dict, source: str = '') -> list:
    """
    Say the control loop's counts and latency, and its timing, from the plant's diagnostics.

    ``d``: :meth:`PlantNode.diagnostics` live (the rig), or the plant's last /diagnostics
    report read from a recording (``source`` then says where it came from).
    """
    where = f' ({source})' if source else ''
    if 'answered' not in d:
        return [f'control loop: no report from the plant{where}']
    decided = d['answered'] + d['missed']
    if not decided:
        return [f'control loop{where}: no state answered or missed yet at its report'] + \
            reset_lines(d)
    pct = f' ({100.0 * d["answered"] / decided:.2f}%)'
    head = f'control loop{where}: {d["answered"]} of {decided} states answered{pct}, ' \
        f'{d["missed"]} missed'
    if 'latency_p50_ms' not in d:   # a lockstep recording by the plant: counts only
        return [f'{head} (latency and timing are not recorded in lockstep: they measure the '
                'machine, not the run)'] + reset_lines(d)
    lines = [f'{head}; latency state -> torque p50 {d["latency_p50_ms"]:.3f} ms, '
             f'p99 {d["latency_p99_ms"]:.3f} ms, max {d["latency_max_ms"]:.3f} ms']
    lines.extend(reset_lines(d))
    if 'mean_step_us' not in d:   # a report older than the timing figures
        return lines
    if d['real_time_factor'] == 1.0:
        late = f' ({d["steps_late"]} late)' if 'steps_late' in d else ''
        lines.append(f'timing: {d["on_time_pct"]:.2f}% of steps within 1 ms of their slot{late}; '
                     f'mean lateness {d["mean_lateness_ms"]:.3f} ms, max '
                     f'{d["max_lateness_ms"]:.1f} ms; {d["slips"]} slips; mean step + publish '
                     f'{d["mean_step_us"]:.0f} us')
    else:
        lines.append(f'timing: lockstep, real_time_factor {d["real_time_factor"]:g}: '
                     f'{d["sim_time_s"]:.3f} s simulated in {d["wall_s"]:.3f} s '
                     f'({d["speed"]:.1f}x real time); mean step + publish '
                     f'{d["mean_step_us"]:.0f} us')
    return lines


def reset_lines(d: dict) -> list:
    """Count the plant's resets of a state that became non-finite (none: no line)."""
    if not d.get('state_resets'):
        return []
    return [f'state: reset to the initial state {d["state_resets"]} times, each time it became '
            'non-finite (the run went on from each reset; the log says when)']


def recorded_loop_lines(loop: dict) -> list:
    """:func:`loop_lines` of the plant's last /diagnostics report in a recording."""
    if 'answered' not in loop:
        return ['control loop: no report from the plant in this recording']
    return loop_lines(loop, f'plant /diagnostics at {loop.get("sim_time_s", 0.0):.3f} s')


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
    timeout = run.initial.get((names.PLANT, 'torque_timeout'), 0.0)
    limit = float(timeout or 0.0) or TORQUE_GAP_S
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


def segments(run: RunData) -> list:
    """
    Cut the run where a parameter changes and where the controller's torque stops or resumes.

    Each piece measured (one mode with the fit's quality, a periodic orbit, or a transition)
    beside the model's eigenvalue and, for an orbit, the model's stable orbit.
    """
    if len(run.t) == 0:
        return []
    t0, t1 = run.t[0], run.t[-1]
    torque = torque_events(run)
    cuts = sorted({c.t for c in run.changes if t0 < c.t < t1} |
                  {t for t, _ in torque if t0 < t < t1})
    bounds = [t0] + cuts + [t1]
    segs = [_segment(run, float(a), float(b), *_torque_state(run, torque, float(a), float(b)))
            for a, b in zip(bounds[:-1], bounds[1:])]
    previous = [s.all_parameters for s in segs[:-1]]
    if run.before is not None and segs:   # a part of a longer run: what changed at its start
        previous.insert(0, _shown_parameters(params_at(run.before, [], 0)))
    else:
        segs = segs or []
        previous.insert(0, segs[0].all_parameters if segs else {})
    for before, seg in zip(previous, segs):
        seg.changed = {k: [before.get(k), v] for k, v in seg.all_parameters.items()
                       if before.get(k) != v}
    return segs


def _shown_parameters(values: dict) -> dict:
    """Return {(node, name): value} as a segment's all_parameters holds them: node/name keys."""
    return {f'{n}/{k}': v for (n, k), v in sorted(values.items())}


def cut_text(seg: Segment) -> str:
    """Say what changed where a segment starts ('' where nothing of the parameters did)."""
    return ', '.join(f'{name} {_said(old)} -> {_said(new)}'
                     for name, (old, new) in sorted(seg.changed.items()))


def _said(value) -> str:
    return f'{value:g}' if isinstance(value, float) else str(value)


#: the note of a segment without the controller's torque, by why
GONE = 'no steer_torque: controller gone, open loop'
NOT_APPLIED = ('steer_torque recorded, but the plant applied none (its steer effort is 0 N m '
               'in every state: the answers did not reach it): open loop')


def _torque_state(run: RunData, torque: list, t_start: float, t_end: float) -> tuple:
    """Return (torque on the fork, the note where not) of [t_start, t_end] [s]."""
    if not _torque_present(torque, 0.5 * (t_start + t_end)):
        return False, GONE
    if torque_not_applied(run, t_start, t_end):
        return False, NOT_APPLIED
    return True, ''


def torque_not_applied(run: RunData, t_start: float, t_end: float) -> bool:
    """
    Say if torques were recorded in [t_start, t_end] [s] that the plant did not apply.

    The plant's states carry the torque it applied (the steer joint's effort): where every
    one is exactly 0 N m while the recorded answers are not, the loop was open (a
    controller whose answers reach the recorder but not the plant), whatever was sent.
    """
    if run.torque_t is None or run.torque_value is None or len(run.effort) != len(run.t):
        return False
    effort = run.effort[(run.t >= t_start) & (run.t <= t_end)]
    if not len(effort) or not np.all(np.isfinite(effort)) or np.any(effort != 0.0):
        return False
    sent = run.torque_value[(run.torque_t >= t_start) & (run.torque_t <= t_end)]
    return bool(np.any(np.isfinite(sent) & (sent != 0.0)))


def _segment(run: RunData, t_start: float, t_end: float, present: bool,
             absent: str = GONE) -> Segment:
    """Measure one piece of the run with the parameters in force over it."""
    values = params_at(run.initial, run.changes, changes_until(run.changes, t_start))
    plant = {k: v for (n, k), v in values.items() if n == names.PLANT}
    ctrl = {k: v for (n, k), v in values.items() if n == names.CONTROLLER}
    damper = Damper.of(ctrl).with_(delay=float(plant.get('loop_delay', 0.0)),
                                   jitter=float(plant.get('loop_delay_jitter', 0.0)),
                                   loss=float(plant.get('answer_loss', 0.0)))
    if not (ctrl.get('enabled', True) and present):   # no torque on the fork: no damper
        damper = damper.with_(lam=0.0)
    limit = float(damper.torque_limit)
    p = table.model_params(plant)
    delay = segment_delay(p, damper, float(plant.get('rate_hz', RATE_HZ)))
    pred, unmodelled = model_root(p, damper, delay)
    if delay is not None:
        delay['from_data'] = delay_read(recorded_lag(run, [(t_start, t_end)]), delay['dt'])
    sel = (run.t >= t_start) & (run.t <= t_end)
    if t_end - t_start >= MIN_SEGMENT_S:
        b = classify(run.t[sel], run.delta[sel], run.y[sel], p, damper)
    else:
        b = Behaviour('unmeasured',
                      why=f'{t_end - t_start:.3f} s is under the {MIN_SEGMENT_S:g} s measured')
    shown = {k: float(value_of(p, damper, k)) for k in REPORTED}
    shown.update(torque_limit=limit, tyre_model=str(plant.get('tyre_model', p.tyre_model)),
                 loop_delay=float(damper.delay))
    if shown['tyre_model'] in model_parameters.STRING_TYRES:
        shown['tyre_contact_half_length'] = float(p.tyre_contact_half_length)
    mode = b.mode if b.kind == 'mode' else None
    measured = None if mode is None else {
        'growth': mode.growth, 'omega': mode.omega, 'quality': mode.quality, 'ok': mode.ok}
    notes = [] if present else [absent]
    notes += [unmodelled] if unmodelled else []
    said = b.note()
    if said:
        notes.append(said)
    if mode is not None and mode.dropped:
        notes.append(f'{mode.dropped} non-finite samples of delta left out')
    left = segment_domain(run, sel, p)
    if left is not None:
        notes.append(left.text())
    return Segment(t_start=t_start, t_end=t_end, parameters=shown, measured=measured,
                   predicted={'re': pred.real, 'im': pred.imag,
                              **({'reason': unmodelled} if unmodelled else {})},
                   all_parameters=_shown_parameters(values),
                   note='; '.join(notes), behaviour=b.kind, orbit=b.orbit_dict(),
                   transition=b.transition_dict(),
                   behaviour_note=said if b.kind in ('orbit', 'transition') else '',
                   domain=left.as_dict() if left is not None else None, delay=delay)


def model_root(p, damper, delay: Optional[dict]) -> tuple:
    """
    Return (the model's shimmy root [1/s], why there is none ('' where there is one)).

    The loop as the plant steps it where a delay of whole steps is injected (the sampled
    loop's root, :func:`shimmy_ros.recording.delay_report.segment_delay`), else the
    eigenvalue without delay; NaN where the delayed loop's root is not made (the string tyre).
    """
    if delay is None or not delay['steps']:
        return complex(shimmy_eigenvalue(p, damper.linear_gain)), ''
    if 'shimmy_re' in delay:
        return complex(delay['shimmy_re'], delay['shimmy_im']), ''
    return complex(np.nan, np.nan), (f'no model root: the loop of the {p.tyre_model} tyre with '
                                     'a delay is not stepped here (its delay margin is)')


def model_cells(pr: dict) -> str:
    """Return the table's model re and im cells ('-' where the model has no root)."""
    if not np.isfinite(pr['re']):
        return f'{"-":>8} {"-":>8}'
    return f'{pr["re"]:+8.4f} {pr["im"]:8.3f}'


def segment_domain(run: RunData, sel: np.ndarray, p) -> Optional[DomainExit]:
    """Return how the states ``sel`` of ``run`` left the model's domain (None: they did not)."""
    if len(run.y_dot) != len(run.t) or not np.any(np.isfinite(run.y_dot[sel])):
        return None
    with np.errstate(invalid='ignore'):   # a wild file's inf angle: NaN, not a warning
        v_long = longitudinal_speed(run.y_dot[sel], run.delta[sel], p)
    return domain_exit(run.t[sel], v_long)


def _run_domain(segs: list) -> Optional[dict]:
    """Sum the run's exits from the domain over its segments, for the JSON (None: it stayed)."""
    out = [s.domain for s in segs if s.domain]
    if not out:
        return None
    return DomainExit(min(d['first_s'] for d in out), sum(d['total_s'] for d in out),
                      sum(d['times'] for d in out), min(d['least_v_long'] for d in out)).as_dict()


def domain_lines(run: RunData, segs: list) -> list:
    """Say whether the run stayed in the tyre model's domain (the contact point rolling on)."""
    if len(run.t) and (len(run.y_dot) != len(run.t) or not np.any(np.isfinite(run.y_dot))):
        return ["domain: not checked (the states carry no lateral velocity: the contact point's "
                'longitudinal speed is not known)']
    out = [s for s in segs if s.domain]
    if not out:
        return []
    first = min(s.domain['first_s'] for s in out)
    total = sum(s.domain['total_s'] for s in out)
    least = min(s.domain['least_v_long'] for s in out)
    times = sum(s.domain['times'] for s in out)
    return ['WARNING: ' + DomainExit(first, total, times, least).text()]


def _torque_present(events: list, t: float) -> bool:
    state = True
    for when, present in events:
        if when <= t:
            state = present
    return state


def assumed_text(run: RunData) -> str:
    """Say which model and loop parameters the recording lacks ('' when it has them all)."""
    assumed = [name for name in run.assumed() if name.split('/')[1] in _SHOWN]
    if not assumed:
        return ''
    said = f'{run.parameters_note}: ' if run.parameters_note else ''
    return (f"{said}parameters not in the recording, the table's defaults assumed: " +
            ', '.join(assumed))


#: the parameters whose absence from a recording the report names (those its model uses)
_SHOWN = set(model_parameters.NAMES) | set(control.LINEAR) | {'enabled'}


def report_dict(path, run: RunData, segs: list) -> dict:
    """Build the JSON of ``shimmy report --json``."""
    return {'file': str(path), 'complete': run.complete, 'lost_messages': dict(run.lost),
            'states_before_first': run.states_before_first,
            'assumed_parameters': [n for n in run.assumed() if n.split('/')[1] in _SHOWN],
            'parameters_unknown': run.parameters_note or None,
            'problems': list(run.problems),
            'domain': _run_domain(segs),
            'plant_runs': max(1, len(run.plant_runs)), 'run': run.run_number,
            'control_loop': {k: run.loop[k] for k in LOOP_KEYS if k in run.loop},
            'segments': [{k: v for k, v in asdict(s).items() if k not in _NOT_IN_JSON}
                         for s in segs]}


#: a segment's fields the JSON leaves out: every parameter (it has those shown), and the
#: words already in its note
_NOT_IN_JSON = ('all_parameters', 'behaviour_note')


def table_text(segs: list) -> str:
    head = (f'{"segment":>7} {"t_start":>8} {"t_end":>8} {"k":>8} {"v":>6} {"sigma":>6} '
            f'{"lambda":>8} | {"growth":>8} {"omega":>8} | {"model re":>8} {"model im":>8} '
            f'| {"growth err":>10} {"fit":>5}')
    lines = [head, '-' * len(head)]
    notes = []
    for i, s in enumerate(segs):
        p, pr, me = s.parameters, s.predicted, s.measured
        fit = f'{"-":>5}'
        if s.behaviour == 'orbit':
            meas = f'{"orbit":>8} {2 * np.pi / s.orbit["measured"]["period"]:8.3f}'
            err = f'{"-":>10}'
        elif s.behaviour == 'transition':
            meas = f'{"moving":>8} {"-":>8}'
            err = f'{"-":>10}'
        elif me is None:
            meas = f'{"-":>8} {"-":>8}'
            err = f'{"-":>10}'
        elif not me['ok']:   # not one mode: no growth printed as if measured
            meas = f'{"(poor":>8} {"fit)":>8}'
            err = f'{"-":>10}'
            fit = f'{me["quality"]:5.2f}'
        else:
            meas = f'{me["growth"]:+8.4f} {me["omega"]:8.3f}'
            err = f'{me["growth"] - pr["re"]:+10.4f}' if np.isfinite(pr['re']) else f'{"-":>10}'
            fit = f'{me["quality"]:5.2f}'
        if cut_text(s):
            notes.append(f'segment {i + 1} starts where {cut_text(s)}')
        if s.note:
            notes.append(f'segment {i + 1}: {s.note}')
        lines.append(f'{i + 1:7d} {s.t_start:8.3f} {s.t_end:8.3f} {p["k"]:8.0f} {p["v"]:6.2f} '
                     f'{p["sigma"]:6.3f} {p["lambda"]:8.2f} | {meas} | {model_cells(pr)} '
                     f'| {err} {fit}')
    lines.append('growth [1/s] and omega [rad/s] measured from the recorded fork angle; '
                 'model = least-damped eigenvalue for the parameters in force; fit = R^2 of '
                 f'that one mode (below {GOOD_FIT} the segment is not one mode: no growth shown)')
    if any(s.delay and s.delay['steps'] for s in segs):
        lines.append("with a loop_delay the model is the delayed loop's root as the plant steps "
                     'it (the delay in whole steps, the torque held a step); jitter and lost '
                     'answers are not in it')
    if any(s.behaviour in ('orbit', 'transition') for s in segs):
        lines.append('"orbit": the segment ends on a periodic orbit (omega: its frequency; its '
                     "note sets it beside the model's stable orbit); \"moving\": between the "
                     'straight run and an orbit, not fitted')
    lines.extend(notes)
    return '\n'.join(lines)
