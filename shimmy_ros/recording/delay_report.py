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
(:func:`delay_lines`), and the effective delay read from the data itself: the lag of the
torque the plant applied behind the fork rate it answers
(:mod:`shimmy_ros.identification.loop_lag`).
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np
from shimmy_ros.identification.loop_lag import loop_lag
from shimmy_ros.linear import loop_delay as ld
from shimmy_ros.linear import sampled_loop as sl
from shimmy_ros.model.parameters import ShimmyParams, STRING_TYRES

#: a measured delay within this share of what the margin leaves is said to approach it
NEAR = 0.5


def segment_delay(p: ShimmyParams, damper, rate_hz: float) -> Optional[dict]:
    """Return the segment's delay in force and its margin (None without a gain)."""
    lam = float(damper.linear_gain)
    if not lam > 0:
        return None
    dt = 1.0 / rate_hz
    steps = int(damper.delay_steps(dt))
    out = {'loop_delay': float(damper.delay), 'steps': steps, 'dt': dt,
           'jitter': float(damper.jitter), 'answer_loss': float(damper.loss),
           'delay_margin': None, 'omega': None}
    try:
        m = ld.delay_margin(p, lam)
        out['delay_margin'] = ld.finite_or_none(m.margin) if m.unstable_at_zero == 0 else 0.0
        out['omega'] = ld.finite_or_none(m.omega)
        if steps and p.tyre_model not in STRING_TYRES:
            z = sl.sampled_roots(p, lam, steps, dt, count=12).shimmy
            out['shimmy_re'], out['shimmy_im'] = z.real, z.imag
    except (ValueError, np.linalg.LinAlgError):
        pass
    return out


def delay_lines(run, segs: list, loop: Optional[dict] = None) -> list:
    """
    Say the loop's delays beside the margin of the parameters in force (none: no gain).

    ``loop``: the plant's control-loop figures (its diagnostics; default the recording's).
    """
    with_gain = [s for s in segs if s.delay is not None]
    if not with_gain:
        return []
    seg = with_gain[-1]
    d = seg.delay
    lines = [_margin_line(seg, d, run.loop if loop is None else loop)]
    if d['jitter'] or d['answer_loss']:
        lines.append('loop faults injected for the test: ' + ', '.join(
            ([f"the delay's jitter +-{1e3 * d['jitter']:g} ms"] if d['jitter'] else []) +
            ([f"{100 * d['answer_loss']:g}% of the answers lost (the last torque held)"]
             if d['answer_loss'] else [])) + ": the model column is the nominal delay's")
    lag = recorded_lag(run)
    if lag is not None:
        injected = lag.lag - d['dt']
        lines.append(f'loop delay from the data: {lag.text()}: the plant applies each answer '
                     f'a step later, so a loop delay of {1e3 * injected:.3f} ms '
                     f'(95% {1e3 * (lag.low - d["dt"]):.3f} to {1e3 * (lag.high - d["dt"]):.3f}'
                     ' ms)')
    return lines


def _margin_line(seg, d: dict, loop: dict) -> str:
    """Say the margin, what the injected delay and the step's hold leave of it, the latency."""
    lam = seg.parameters['lambda']
    if d['delay_margin'] is None:
        return f'delay margin at lambda {lam:g}: none lost (the loop gain stays below 1)'
    margin = d['delay_margin']
    if margin == 0.0:
        return f'delay margin at lambda {lam:g}: none (the loop is unstable without delay)'
    head = f'delay margin {1e3 * margin:.4g} ms at lambda {lam:g}'
    used = d['steps'] * d['dt'] + 0.5 * d['dt']
    left = margin - used
    said = (f'{head}; injected loop_delay {1e3 * d["loop_delay"]:g} ms ({d["steps"]} steps) '
            f'and the step\'s hold ({1e3 * 0.5 * d["dt"]:g} ms) leave {1e3 * left:.4g} ms'
            if d['steps'] else f'{head}; the step\'s hold ({1e3 * 0.5 * d["dt"]:g} ms) leaves '
            f'{1e3 * left:.4g} ms')
    if left <= 0:
        return f"WARNING: {said}: the loop's delay is past its margin"
    if 'latency_p99_ms' not in loop or loop.get('real_time_factor', 1.0) != 1.0:
        missed = loop.get('missed', 0)
        return (f"{said}; this run's loop is lockstep: its latency is the machine's, not the "
                f"loop's" + (f'; {missed} answers missed (the torque held)' if missed else ''))
    p99, worst = loop['latency_p99_ms'] * 1e-3, loop['latency_max_ms'] * 1e-3
    times = left / worst if worst > 0 else math.inf
    missed = loop.get('missed', 0)
    text = (f"{said}; this run's loop: p99 {1e3 * p99:.3g} ms, max {1e3 * worst:.3g} ms, "
            f'{times:.0f}x inside what is left' + (f'; {missed} answers missed' if missed else ''))
    if worst >= left:
        return f'WARNING: {text}: the measured delay passes the margin'
    if worst >= NEAR * left:
        return f'WARNING: {text}: the measured delay approaches the margin'
    return text


def recorded_lag(run):
    """Return the lag of the applied torque behind the fork rate in the recording, or None."""
    rate, effort = getattr(run, 'delta_dot', None), getattr(run, 'effort', None)
    if rate is None or effort is None or len(rate) != len(run.t) or len(effort) != len(run.t):
        return None
    if not np.any(np.isfinite(rate)) or not np.any(np.abs(np.nan_to_num(effort)) > 0):
        return None
    return loop_lag(run.t, rate, effort)
