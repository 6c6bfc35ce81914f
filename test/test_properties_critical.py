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
Property tests of ``critical PARAM`` with and without a loop delay (issue 42).

Each crossing listed must be a root of the exact characteristic function on the axis (at
its value of PARAM, j omega singular in ``det(s I - A + lambda e^{-s tau} B c)``, built in
the test); the count of roots right of the axis (an argument-principle sum of the test's)
must change across it the way its direction says; and the crossings must account for every
change of that count between the range's ends (none missed).
"""
from hypothesis import example, given, settings
from hypothesis import strategies as st
from property_support import Loop, params_argv, run, strict_loads, usage_refusal
from test_properties_roots import DEFAULT, rigs

#: each parameter's range searched here (narrower than the table's: the counts stay cheap)
RANGES = {'k': (1e4, 3e5), 'v': (1.0, 50.0), 'sigma': (0.02, 2.0), 'lambda': (1.0, 5000.0)}
#: a crossing's j omega is a root when sigma_min / sigma_max of M is below this
ON_AXIS = 1e-6


def _unstable(rig: dict, name: str, value: float, lam: float, tau: float) -> int:
    if name == 'lambda':
        return Loop(rig, value, tau).count(0.0)
    return Loop({**rig, name: value}, lam, tau).count(0.0)


@settings(max_examples=max(3, settings().max_examples // 2))
@given(rigs(), st.sampled_from(sorted(RANGES)), st.floats(50.0, 3000.0),
       st.one_of(st.just(0.0), st.floats(0.001, 0.2)))
@example(DEFAULT, 'k', 573.9, 0.05)          # the delay ignored: 33835.89, not ~40042
@example(DEFAULT, 'lambda', 573.9, 0.05)     # 114.776, not 199.64 and 3713.79
def test_critical_crossings_are_roots_on_the_axis_and_none_is_missed(rig, name, lam, tau):
    """Each crossing is a root on the axis, goes its way, and together they are every one."""
    lo, hi = RANGES[name]
    argv = ['critical', name, '--min', repr(lo), '--max', repr(hi), '--lambda', f'{lam:.6g}',
            '--loop-delay', f'{tau:.6g}', '--json'] + params_argv(rig)
    rc, out, err = run('analyze', *argv)
    if rc == 2:   # a parameter the tyre does not use, or a delay without its check: refused
        assert usage_refusal(rc, err), err
        return
    assert rc == 0, err
    lam = float(f'{lam:.6g}')
    tau = float(f'{tau:.6g}')
    crossings = strict_loads(out)['crossings']
    change = 0
    for c in crossings:
        x, w = c['value'], c['omega']
        loop = Loop(rig if name == 'lambda' else {**rig, name: x},
                    x if name == 'lambda' else lam, tau)
        assert loop.singularity(complex(0.0, w)) < ON_AXIS, \
            f'{name} = {x}: j {w} is not a root of the delayed loop (tau {tau})'
        eps = 1e-4 * abs(x)
        before, after = (_unstable(rig, name, x - eps, lam, tau),
                         _unstable(rig, name, x + eps, lam, tau))
        going = 'destabilising' if after > before else 'stabilising'
        assert after != before and c['direction'] == going, \
            f'{name} = {x}: says {c["direction"]}; {before} -> {after} roots right of the axis'
        change += after - before
    ends = _unstable(rig, name, hi, lam, tau) - _unstable(rig, name, lo, lam, tau)
    assert change == ends, f'the crossings change the unstable count by {change}, the ' \
        f"range's ends by {ends}: a crossing is missed"
