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
The report's loop delay: the delay in force and measured, beside the margin it has (no ROS).

For every segment with a gain, the delay margin of its parameters
(:func:`shimmy_ros.linear.loop_delay.delay_margin`) and, with ``loop_delay`` injected, the
delayed loop's shimmy root as the plant steps it (the model column). For the run, the
measured latency and the missed answers beside what the margin leaves
(:func:`delay_lines`), judged against every interval of delay where the loop is stable (a
delay past the margin can be stable again), the rig's sampled loop beside it; and, segment
by segment, the effective delay read from the data itself: the lag of the torque the plant
applied behind the fork rate it answers (:mod:`shimmy_ros.identification.loop_lag`; one
rule, :attr:`LoopLag.explains`, for whether a delay is read at all, here and in
``shimmy identify``).
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np
from shimmy_ros.identification.loop_lag import loop_lag, LoopLag
from shimmy_ros.linear import loop_delay as ld
from shimmy_ros.linear import sampled_loop as sl
from shimmy_ros.model.parameters import ShimmyParams, STRING_TYRES

#: a measured delay within this share of what the margin leaves is said to approach it
NEAR = 0.5


def segment_delay(p: ShimmyParams, damper, rate_hz: float) -> Optional[dict]:
    """
    Return the segment's delay in force, its margin and intervals (None without a gain).

    ``stable_intervals``: [[from, to]] [s] of delay where the continuous loop is stable (to
    None: on past ``tau_max``); ``sampled_stable``: whether the loop as the plant steps it
    (the injected whole steps, the torque held a step) is stable, its roots' largest |z|
    below 1 (None: not made); ``shimmy_re``, ``shimmy_im``: that loop's shimmy root with
    a delay injected (absent where none is made: the string tyre).
    """
    lam = float(damper.linear_gain)
    if not lam > 0:
        return None
    dt = 1.0 / rate_hz
    steps = int(damper.delay_steps(dt))
    out = {'loop_delay': float(damper.delay), 'steps': steps, 'dt': dt,
           'jitter': float(damper.jitter), 'answer_loss': float(damper.loss),
           'delay_margin': None, 'omega': None, 'stable_intervals': None,
           'sampled_stable': None}
    try:
        m = ld.delay_margin(p, lam, tau_max=max(ld.TAU_MAX, 2.0 * (steps + 1) * dt))
        out['tau_max'] = m.tau_max
        out['delay_margin'] = ld.finite_or_none(m.margin) if m.unstable_at_zero == 0 else 0.0
        out['omega'] = ld.finite_or_none(m.omega)
        # an interval cut at tau_max goes on past it: its end is not known (None)
        out['stable_intervals'] = [[a, b if b < m.tau_max else None]
                                   for a, b in m.stable_intervals]
        if p.tyre_model not in STRING_TYRES:
            roots = sl.sampled_roots(p, lam, steps, dt, count=12)
            out['sampled_stable'] = bool(np.max(np.abs(roots.z)) < 1.0)
            if steps:
                z = roots.shimmy
                out['shimmy_re'], out['shimmy_im'] = z.real, z.imag
    except (ValueError, np.linalg.LinAlgError):
        pass
    return out


def model_faults(d: Optional[dict]) -> str:
    """Say the injected faults the model column does not describe ('' where none is)."""
    if not d or not (d['jitter'] or d['answer_loss']):
        return ''
    return ', '.join(
        ([f"the delay's jitter +-{1e3 * d['jitter']:g} ms"] if d['jitter'] else []) +
        ([f"{100 * d['answer_loss']:g}% of the answers lost (the last torque held)"]
         if d['answer_loss'] else []))


def delay_lines(run, segs: list, loop: Optional[dict] = None) -> list:
    """
    Say the loop's delays beside the margin of the parameters in force (none: no gain).

    ``loop``: the plant's control-loop figures (its diagnostics; default the recording's).
    The margin is the last segment's with a gain; the delay from the data each segment's.
    """
    with_gain = [s for s in segs if s.delay is not None]
    if not with_gain:
        return []
    seg = with_gain[-1]
    d = seg.delay
    lines = [_margin_line(seg, d, run.loop if loop is None else loop)]
    if model_faults(d):
        lines.append(f'loop faults injected for the test: {model_faults(d)}: the model column '
                     "is the nominal delay's")
    lines.extend(lag_lines(segs))
    return lines


def lag_lines(segs: list) -> list:
    """Say the loop's delay read from each segment with a gain (one: no segment named)."""
    out = []
    with_gain = [(i, s) for i, s in enumerate(segs) if s.delay is not None]
    for i, s in with_gain:
        read = s.delay.get('from_data')
        if read is None:
            continue
        where = f'segment {i + 1} (injected loop_delay {1e3 * s.delay["loop_delay"]:g} ms): ' \
            if len(with_gain) > 1 else ''
        out.append(f'{where}loop delay from the data: {read["text"]}')
    return out


def _margin_line(seg, d: dict, loop: dict) -> str:
    """Say the margin, what the injected delay and the step's hold leave of it, the latency."""
    lam = seg.parameters['lambda']
    if d['delay_margin'] is None:
        return f'delay margin at lambda {lam:g}: none lost (the loop gain stays below 1)'
    margin = d['delay_margin']
    used = d['steps'] * d['dt'] + 0.5 * d['dt']
    start, end = _interval_of(d, used)
    head = f'delay margin {1e3 * margin:.4g} ms at lambda {lam:g}' if margin > 0 else \
        f'delay margin at lambda {lam:g}: none (the loop is unstable without delay)'
    if margin == 0.0 and start is None and not d.get('sampled_stable'):
        return head   # and no delay makes it stable again
    left = (end if end is not None else math.inf) - used if start is not None else -math.inf
    spent = (f'injected loop_delay {1e3 * d["loop_delay"]:g} ms ({d["steps"]} steps) and the '
             f'step\'s hold ({1e3 * 0.5 * d["dt"]:g} ms)' if d['steps'] else
             f'the step\'s hold ({1e3 * 0.5 * d["dt"]:g} ms)')
    if start is None:
        said = f'{head}; {spent} make {1e3 * used:.5g} ms, {_band_text(d, used)}'
    elif start > 0:
        said = (f'{head}; {spent} make {1e3 * used:.5g} ms, inside the delays where the loop '
                f'is stable again ({1e3 * start:.4g} to {_ms(end)}): {_ms(left)} left to its '
                f'end, {1e3 * (used - start):.4g} ms past its start')
    else:
        said = f'{head}; {spent} {"leave" if d["steps"] else "leaves"} {_ms(left)}'
    if d.get('sampled_stable') is not None and d['sampled_stable'] != (start is not None):
        return (f"{said}: verdict unknown: the rig's sampled loop ({d['steps']} whole steps) is "
                f"{'stable' if d['sampled_stable'] else 'unstable'} there, the continuous "
                "loop's intervals (the hold as half a step) say otherwise: the delay lies "
                'at the edge of an interval')
    if start is None:
        return f"WARNING: {said}: the loop's delay is past its margin"
    return _latency_text(said, left, loop)


def _interval_of(d: dict, used: float) -> tuple:
    """Return (from, to) of the stable interval of delay holding ``used`` [s] (None, None)."""
    for a, b in d.get('stable_intervals') or [[0.0, d['delay_margin']]]:
        if a <= used and (b is None or used < b):
            return a, b
    return None, None


def _band_text(d: dict, used: float) -> str:
    """Say the band of unstable delays ``used`` lies in, between two stable intervals."""
    ends = [b for _, b in d.get('stable_intervals') or [] if b is not None and b <= used]
    starts = [a for a, _ in d.get('stable_intervals') or [] if a > used]
    upper = f'{1e3 * min(starts):.4g} ms' if starts else \
        f"{1e3 * d.get('tau_max', ld.TAU_MAX):.5g} ms, the longest delay looked at"
    return (f'where the loop is unstable (from {1e3 * max(ends or [0.0]):.4g} ms to {upper}; '
            'the stable intervals are those of analyze margin)')


def _ms(x: Optional[float]) -> str:
    return 'on' if x is None or math.isinf(x) else f'{1e3 * x:.4g} ms'


def _latency_text(said: str, left: float, loop: dict) -> str:
    """Say the run's latency against what is left of the delay's interval."""
    if 'answered' not in loop:   # no report of the loop: neither lockstep nor real time known
        return f"{said}; this run's latency is unknown: the plant reported no loop"
    if 'latency_p99_ms' not in loop or loop.get('real_time_factor', 1.0) != 1.0:
        missed = loop.get('missed', 0)
        return (f"{said}; this run's loop is lockstep: its latency is the machine's, not the "
                f"loop's" + (f'; {missed} answers missed (the torque held)' if missed else ''))
    p99, worst = loop['latency_p99_ms'] * 1e-3, loop['latency_max_ms'] * 1e-3
    if not (math.isfinite(p99) and math.isfinite(worst)):   # nothing answered by the report
        return (f"{said}; this run's latency is unknown: no state was answered by the "
                "plant's last report")
    times = left / worst if worst > 0 else math.inf
    missed = loop.get('missed', 0)
    text = (f"{said}; this run's loop: p99 {1e3 * p99:.3g} ms, max {1e3 * worst:.3g} ms, "
            f'{times:.0f}x inside what is left' + (f'; {missed} answers missed' if missed else ''))
    if worst >= left:
        return f'WARNING: {text}: the measured delay passes the margin'
    if worst >= NEAR * left:
        return f'WARNING: {text}: the measured delay approaches the margin'
    return text


def recorded_lag(run, parts: Optional[list] = None) -> Optional[LoopLag]:
    """
    Return the lag of the applied torque behind the fork rate in the recording, or None.

    ``parts``: [(t0, t1)] [s], the stretches read (default the whole run), each a piece of
    its own (its own gain; a sample is paired only within its piece).
    """
    rate, effort = getattr(run, 'delta_dot', None), getattr(run, 'effort', None)
    if rate is None or effort is None or len(rate) != len(run.t) or len(effort) != len(run.t):
        return None
    label = np.full(len(run.t), -1)
    for i, (t0, t1) in enumerate(parts or [(-math.inf, math.inf)]):
        label[(run.t >= t0) & (run.t <= t1)] = i
    sel = label >= 0
    rate, effort = rate[sel], effort[sel]
    if not np.any(np.isfinite(rate)) or not np.any(np.abs(np.nan_to_num(effort)) > 0):
        return None
    return loop_lag(run.t[sel], rate, effort, pieces=label[sel])


def delay_read(lag: Optional[LoopLag], step: float) -> Optional[dict]:
    """
    Return the loop's delay read from ``lag`` for a report or identify (None: no lag at all).

    ``step``: the plant's step [s] (each answer is applied a step later). Where the lag
    explains the torque (:attr:`LoopLag.explains`) ``loop_delay`` and ``interval`` [s];
    where it does not, both None and ``reason`` says why; ``text`` says it in words.
    """
    if lag is None:
        return None
    out = {'loop_delay': None, 'interval': None, 'clipped': False, 'reason': lag.why_not(),
           'lag': lag.as_dict()}
    if not lag.explains:
        out['text'] = f'not read: {lag.why_not()}'
        return out
    d = lag.delay(step)
    out.update(loop_delay=d.value, interval=[d.low, d.high], clipped=d.clipped)
    out['text'] = (f'{lag.text()}: the plant applies each answer a step later, so '
                   f'{d.text()}')
    return out
