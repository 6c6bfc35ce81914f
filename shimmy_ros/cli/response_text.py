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
"""What ``shimmy analyze response`` prints: the mode measured, the model's, the domain."""
from __future__ import annotations

import math

from shimmy_ros.nonlinear import response as nl_response


def print_response(a, p, d, r) -> None:
    """Say the run: the mode measured, the model's beside it, the domain."""
    print(f'nonlinear response, {a.duration:g} s from delta0 = {a.delta0:g} rad '
          f'(k={p.k:g} N/m, v={p.v:g} m/s, sigma={p.sigma:g} m, lambda={d.lam:g})')
    m = r.measured
    if m:
        window = '' if r.fit_until_s >= r.t[-1] else \
            f' (fitted up to t = {r.fit_until_s:.2f} s, while |delta| < ' \
            f'{nl_response.SMALL_ANGLE:g} rad' + (' and in the domain)' if r.domain else ')')
        print(f'measured: period {m.period:.4f} s, growth {m.growth:+.4f} '
              f'1/s, omega {m.omega:.4f} rad/s{window}')
    z = r.model
    if z is None:
        print(f'model:    {r.model_note}')
    else:
        print(f'model:    period {2 * math.pi / z.imag:.4f} s, growth {z.real:+.4f} 1/s, '
              f'omega {z.imag:.4f} rad/s ({r.model_note})')
    print(f'max |delta| {r.max_abs_delta:.4g} rad, max |y| {r.max_abs_y:.4g} m' +
          (f' (outside the domain from t = {r.domain.first_s:.3f} s)' if r.domain else ''))
    if d.lam:
        reached = 'reached: saturated there, where no linear model holds' if r.saturated \
            else 'not reached'
        print(f'the damper asks for at most {r.peak_demand:.4g} N m (its limit '
              f'{r.torque_limit:g} N m: {reached})')
    if r.domain:
        print(f'WARNING: {r.domain.text()}')
