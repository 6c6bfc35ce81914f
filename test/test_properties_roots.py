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
Property tests of the delayed loop's verdicts (issue 42): eig, margin, critical loop_delay.

Parameters are drawn over the table's ranges (log-uniform), the finite-state tyres, gains
and delays; each verdict the command line prints is checked against what the test computes
itself (:mod:`property_support`): the exact characteristic function as a determinant, its
zeros counted by an argument-principle sum sampled here, a simulation by Heun's method.
The issue's own failing inputs are kept as @example regression cases.
"""
import math
import re

from hypothesis import assume, example, given, settings
from hypothesis import strategies as st
import numpy as np
from property_support import analyze_json, Loop, params_argv, run, simulate_growth
import pytest
from shimmy_ros import table

#: the tyres whose delayed loop eig takes (the Magic Formula's linearisation is the relaxed
#: tyre's: the linear commands refuse it as an option that changes nothing)
TYRES = ('relaxed', 'nonholonomic')
#: a listed root settles on M(s) when sigma_min / sigma_max of M(s) is below this
SETTLED = 1e-7
#: a root this near the axis has no sign to check (relative to its size)
MARGINAL = 1e-6
#: the verdict line: what eig prints last, or the words for no verdict
VERDICT = re.compile(r'^(stable|unstable|marginally stable|verdict unknown)\b', re.M)


def _log_uniform(name: str, lo: float = None, hi: float = None):
    row = table.BY_NAME[name]
    lo = row.min if lo is None else lo
    hi = row.max if hi is None else hi
    return st.floats(math.log(lo), math.log(hi)).map(lambda x: float(f'{math.exp(x):.6g}'))


def _near(name: str, factor: float):
    """Draw a value within ``factor`` of the default, in the table's range, log-uniform."""
    row = table.BY_NAME[name]
    lo, hi = row.default / factor, row.default * factor
    return _log_uniform(name, max(lo, row.min or lo), min(hi, row.max or hi))


@st.composite
def rigs(draw) -> dict:
    """Draw a rig: mostly within 3x of Table 1, a quarter of the time anywhere in the table."""
    wide = draw(st.integers(0, 3)) == 0
    out = {}
    for name in ('k', 'v', 'sigma', 'm', 'Izz', 'e', 'C'):
        out[name] = draw(_log_uniform(name) if wide else _near(name, 3.0))
    out['f'] = draw(st.floats(0.0, 10.0 if wide else 1.5).map(lambda x: float(f'{x:.4g}')))
    out['tyre_model'] = draw(st.sampled_from(TYRES))
    return out


GAINS = st.one_of(st.just(0.0), _log_uniform('lambda', 1e-3, 1e6),
                  _log_uniform('lambda', 50, 5000))
DELAYS = _log_uniform('loop_delay', 1e-3, 1.0)


def verdict_of(text: str):
    """Return the verdict line's first words ('stable', 'unstable', ..., None: no verdict)."""
    found = VERDICT.findall(text)
    return found[-1] if found else None


def _roots(rows) -> np.ndarray:
    return np.array([complex(r['re'], r['im']) for r in rows], dtype=complex)


def _left_edge(loop: Loop, roots: np.ndarray) -> float:
    """
    Return a line Re s = left between two of the listed roots' real parts, for the count.

    The lowest such line whose root bound stays below 4000 rad/s (a longer delay moves the
    bound up exponentially with the line's distance left of the axis).
    """
    re_parts = np.unique(np.round(roots.real, 9))[::-1]
    edges = [0.5 * (a + b) for a, b in zip(re_parts[:-1], re_parts[1:])]
    usable = [x for x in edges if loop.radius(x) < 4000.0]
    return min(usable) if usable else float(re_parts[0]) - 1e-3 * (1 + abs(re_parts[0]))


def check_eig(rig: dict, lam: float, tau: float) -> None:
    """Every property of ``eig --loop-delay`` at one point (the text and the JSON)."""
    argv = ['eig', '--lambda', repr(lam), '--loop-delay', repr(tau)] + params_argv(rig)
    if lam == 0 and tau > 0:             # no torque to delay: refused, never a verdict
        rc, text, err = run('analyze', *argv)
        assert rc == 2 and 'no torque to delay' in err and not text, (rc, err, text)
        return
    out = analyze_json(*argv)
    rc, text, err = run('analyze', *argv)
    assert rc == 0, err
    roots = _roots(out['roots'])
    loop = Loop(rig, lam, tau)
    for z in roots:                      # every listed root settles on the exact function
        assert loop.singularity(z) < SETTLED, f'{z} is not a root: sigma_min/sigma_max ' \
            f'{loop.singularity(z):.2e}'
    unstable = loop.count(0.0)           # right of the axis, counted here
    said = verdict_of(text)
    rightmost = roots.real.max() if len(roots) else math.nan
    if len(roots) and abs(rightmost) < MARGINAL * (1 + abs(roots[0])):
        return                           # on the axis: no sign to check
    if not out['none_missed']:           # a failed check prints no verdict
        assert said in (None, 'verdict unknown'), \
            f'the check failed ({out.get("check")}) and the verdict {said!r} is printed'
        return
    assert said in ('stable', 'unstable'), f'the check passed and no verdict: {text}'
    assert (said == 'unstable') == (unstable > 0), \
        f'says {said}; {unstable} roots right of the axis by the argument principle'
    assert (rightmost > 0) == (unstable > 0), f'rightmost listed {rightmost}, {unstable} unstable'
    assert int(np.sum(roots.real > 0)) == min(unstable, len(roots)), \
        f'{unstable} roots right of the axis; the list of the rightmost has ' \
        f'{int(np.sum(roots.real > 0))} of its {len(roots)} there'
    left = _left_edge(loop, roots)       # the count agrees with the list
    assert loop.count(left) == int(np.sum(roots.real > left)), \
        f'"none missed", but right of Re s = {left:.4g} the list has ' \
        f'{int(np.sum(roots.real > left))} and the exact function {loop.count(left)} zeros'


DEFAULT = {'tyre_model': 'relaxed'}


@settings(max_examples=max(4, settings().max_examples))
@given(rigs(), GAINS, DELAYS)
@example(DEFAULT, 0.0, 0.05)          # the issue: lists only -16.29, "stable"; +0.3462 missed
@example(DEFAULT, 0.001, 0.05)        # "12 MISSED", still "stable"
@example(DEFAULT, 573.9, 0.05)        # the count aliases: 6 of 8, "-2 MISSED"
@example(DEFAULT, 50000.0, 0.004)
@example({'m': 120.0, 'Izz': 90.0, 'e': 0.7, 'f': 0.3, 'C': 25000.0, 'tyre_model': 'relaxed'},
         800.0, 0.05)
@example({'k': 120000.0, 'v': 22.0, 'sigma': 0.15, 'tyre_model': 'relaxed'}, 1200.0, 0.001)
@example(DEFAULT, 573.9, 1.0)         # long delays skip -1.9166 +/- 32.9406i
@example(DEFAULT, 573.9, 0.95)
@example(DEFAULT, 2000.0, 0.9)
@example(DEFAULT, 573.9, 0.075)       # the guide's: unstable at +0.204
def test_eig_with_delay_roots_count_and_verdict(rig, lam, tau):
    """Each root settles on det M(s); the count agrees with the list; the verdict is its sign."""
    check_eig(rig, lam, tau)


def _first_loss(out: dict) -> float:
    """Return the first crossing of critical loop_delay that goes unstable (inf: none)."""
    ups = [c['value'] for c in out['crossings'] if c['direction'] == 'unstable']
    return min(ups) if ups else math.inf


@settings(max_examples=max(3, settings().max_examples // 2))
@given(rigs(), _log_uniform('lambda', 5.0, 20000.0))
@example(DEFAULT, 573.9)
@example({'k': 70000.0, 'v': 8.0, 'sigma': 0.25, 'tyre_model': 'relaxed'}, 250.0)  # exit 1
@example({'k': 120000.0, 'v': 22.0, 'sigma': 0.15, 'tyre_model': 'relaxed'}, 1200.0)  # exit 1
@example({'f': 1.2, 'tyre_model': 'relaxed'}, 900.0)   # stable at every delay
def test_delay_margin_is_the_first_crossing_and_where_eig_crosses(rig, lam):
    """Check: margin's delay margin = critical loop_delay's first loss = eig's crossing."""
    argv = ['--lambda', repr(lam)] + params_argv(rig)
    margin = analyze_json('margin', *argv)['delay_margin']
    first = _first_loss(analyze_json('critical', 'loop_delay', '--max', '1', *argv))
    tau = margin['delay_margin']
    loop = Loop(rig, lam, 0.0)
    if margin['unstable_at_zero_delay']:
        assert tau in (0, 0.0)
        return
    if tau is None:                       # no delay up to 1 s destabilises it
        assert first == math.inf
        loop.tau = 1.0
        assert loop.count(0.0) == 0, 'no delay margin, yet unstable at 1 s by the count'
        return
    assert math.isclose(tau, first, rel_tol=1e-9), f'margin {tau} beside critical {first}'
    assume(2e-3 < tau < 0.95)
    for factor, unstable in ((1 - 1e-3, False), (1 + 1e-3, True)):
        loop.tau = tau * factor           # the exact function's count either side, here
        assert (loop.count(0.0) > 0) == unstable, f'at {factor} x the margin {tau}'
        argv_eig = ['eig', '--loop-delay', repr(loop.tau)] + argv
        out = analyze_json(*argv_eig)
        top = max(r['re'] for r in out['roots'])
        assert (top > 0) == unstable, f"eig's rightmost {top} at {factor} x the margin {tau}"


#: (rig, lambda, tau): rightmost roots well apart from the next (the growth rate shows)
SIMULATED = [(DEFAULT, 1e-6, 0.05), (DEFAULT, 573.9, 0.075), (DEFAULT, 573.9, 0.05),
             (DEFAULT, 573.9, 0.36), ({'k': 30000.0, 'tyre_model': 'relaxed'}, 300.0, 0.02)]


@pytest.mark.parametrize('rig, lam, tau', SIMULATED)
def test_eig_rightmost_root_against_a_simulation(rig, lam, tau):
    """The growth of a run of the linear delayed loop (Heun, a history buffer) = its sign."""
    argv = ['eig', '--lambda', repr(lam), '--loop-delay', repr(tau)] + params_argv(rig)
    rc, text, err = run('analyze', *argv)
    growth = simulate_growth(rig, lam, tau, seconds=24.0, dt=4e-4)
    said = verdict_of(text)
    assert said == ('unstable' if growth > 0 else 'stable'), \
        f'simulated growth {growth:+.4f} 1/s; eig says {said!r}'
    top = max(r['re'] for r in analyze_json(*argv)['roots'])
    assert abs(top - growth) < 0.03 + 0.02 * abs(growth), f'eig {top}, simulated {growth}'


@settings(max_examples=max(3, settings().max_examples // 2))
@given(st.fixed_dictionaries({'k': _near('k', 1.5), 'v': _near('v', 2.0),
                              'tyre_model': st.sampled_from(TYRES[:2])}),
       st.floats(50.0, 2000.0), st.floats(0.0, 0.1))
@example({'tyre_model': 'relaxed'}, 573.9, 0.075)   # the model line said -1.3673: +0.2214
def test_response_growth_is_the_delayed_loops_root(rig, lam, tau):
    """A small response's measured growth (the plant's integrator) = the model it prints."""
    argv = ['response', '--lambda', f'{lam:.6g}', '--loop-delay', f'{tau:.6g}', '--delta0',
            '0.001', '--duration', '6'] + params_argv(rig)
    out = analyze_json(*argv)
    measured, predicted = out['measured'], out['predicted']
    if predicted is None:                  # the model cannot describe the run: says so
        assert out.get('predicted_note'), 'no model and no word why'
        return
    assume(measured is not None and predicted['re'] > -3.0)   # the mode shows in 6 s
    assume(not out.get('saturated'))       # the torque limit reached: no linear model holds
    # the same mode measured (at lambda 1847, tau 78 ms, k 40000, v 7.39 the fit picks the
    # -10.6 + 1.57i mode of a run the +0.52 + 20.3i one takes over: not this property's)
    assume(abs(measured['omega'] - predicted['im']) < 0.2 * predicted['im'])
    # to 0.1 1/s: the fit runs to |delta| 0.05 rad, where the Magic Formula already bends
    # (lambda 50, tau 62.5 ms, v 17.7: +0.772 measured beside +0.837)
    assert abs(measured['growth'] - predicted['re']) < 0.1 + 0.05 * abs(predicted['re']), \
        f"measured growth {measured['growth']:+.4f} beside the model's {predicted['re']:+.4f}"
    assert abs(measured['omega'] - predicted['im']) < 0.01 * predicted['im']
