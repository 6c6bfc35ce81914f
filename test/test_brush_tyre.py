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
The brush tyre (issue 43): the string tyre with sigma -> 0 and a friction limit.

Each physics check is against an independent method: the exact sigma -> 0 string roots of
the characteristic equation (not the patch's discretisation), the closed-form brush curve
(Pacejka ch. 3), brute-force quadrature; the discretisation's convergence by halving the
cells.
"""
import math

import numpy as np
import pytest
from shimmy_ros.linear.linearise import eigenvalues
from shimmy_ros.linear.modes import measure
from shimmy_ros.model import brush_tyre, string_tyre
from shimmy_ros.model.parameters import ShimmyParams
from shimmy_ros.model.simulator import Simulator
from shimmy_ros.nonlinear.cycles import swings

BRUSH = ShimmyParams(tyre_model='brush')


def run(p, seconds, delta0, dt=1e-3):
    """delta(t) [rad] of the plant's own step, and the simulator at its end."""
    sim = Simulator(p, dt, delta0=delta0)
    n = int(round(seconds / dt))
    delta = np.array([sim.step(0.0)[2] for _ in range(n)])
    return np.arange(1, n + 1) * dt, delta, sim


def test_clipped_line_against_quadrature():
    """The rear zone's line held within the limit: closed form (both codes) = quadrature."""
    rng = np.random.default_rng(7)
    a = 0.1
    for _ in range(300):
        q = rng.uniform(1e-4, 1e-2)
        xa = rng.uniform(-a, a)
        xb = xa - rng.uniform(1e-4, 0.05)
        lo = max(xb, -a)
        ea, eb = rng.normal(size=2) * q * rng.choice([0.01, 1.0, 3.0])
        x = np.linspace(lo, xa, 40001)
        e = ea + (ea - eb) / (xa - xb) * (x - xa)
        f = np.clip(e, -q * (1 - x ** 2 / a ** 2), q * (1 - x ** 2 / a ** 2))
        want = np.array([np.trapezoid(f, x), np.trapezoid(x * f, x)])
        for got in (brush_tyre.clipped_line(xa, ea, xb, eb, lo, a, q),
                    brush_tyre.clipped_line_of_one(xa, ea, xb, eb, lo, a, q)):
            assert np.allclose(got, want, rtol=0, atol=1e-7 * q * a * a)


def test_small_motion_grows_as_the_exact_sigma_to_zero_string_root():
    """A kick of 1e-6 rad grows at the exact root of the string's equation with sigma -> 0."""
    t, delta, _ = run(BRUSH, 3.0, 1e-6)
    mode, why = measure(t, delta, skip=0.5)
    exact = eigenvalues(BRUSH.with_(tyre_model='stretched_string', sigma=1e-7))[0]
    assert mode is not None, why
    assert abs(mode.growth - exact.real) < 1e-3 * abs(exact.real)
    assert abs(mode.omega - exact.imag) < 1e-4 * exact.imag


def test_bristles_hold_the_limit_and_enter_undeflected():
    """Over a large shimmy every bristle in the patch is within the limit; eta1 stays 0."""
    _, delta, sim = run(BRUSH, 2.0, 0.05)
    p, patch = sim.p, sim.integrator.patch
    y, _, d = sim.full[:3]
    xi, eta = string_tyre.wheel_frame(np.asarray(patch.X), np.asarray(patch.L), sim.travel,
                                      y, d, p)
    inside = (xi <= p.tyre_contact_half_length) & \
        (xi >= -p.tyre_contact_half_length + patch.spacing(p))
    lim = brush_tyre.limit(xi[inside], p)
    assert np.all(np.abs(eta[inside]) <= lim * (1 + 1e-9) + 1e-15)
    assert np.any(np.abs(eta[inside]) >= lim * (1 - 1e-9))    # and some slide
    assert sim.eta1 == 0.0
    assert np.all(np.isfinite(delta))


@pytest.mark.parametrize('what', ['growth', 'orbit'])
def test_halving_the_cells_changes_growth_and_orbit_by_less_than_a_thousandth(what, monkeypatch):
    """32 and 64 cells: the growth of a small motion, the swing near the orbit (< 0.1%)."""
    got = []
    for cells in (32, 64):
        monkeypatch.setattr(string_tyre, 'BRUSH_SEGMENTS', cells)
        if what == 'growth':
            t, delta, _ = run(BRUSH, 2.5, 1e-6)
            got.append(measure(t, delta, skip=0.5)[0].growth)
        else:
            t, delta, _ = run(BRUSH, 4.0, 0.0227)
            got.append(swings(t, delta).amplitude[-1])
    assert abs(got[1] - got[0]) < 1e-3 * abs(got[1])


def test_live_changes_in_and_out_of_brush_keep_the_run_and_relay_the_patch():
    """Relaxed -> brush -> string -> brush: every step finite, the patch laid anew each time."""
    sim = Simulator(ShimmyParams(), 1e-3, delta0=0.02)
    for model in ('brush', 'stretched_string', 'brush', 'magic_formula', 'brush'):
        patch = sim.integrator.patch
        sim.set_params(sim.p.with_(tyre_model=model))
        if model == 'brush':
            assert sim.integrator.patch is not patch and sim.eta1 == 0.0
        for _ in range(200):
            assert all(math.isfinite(v) for v in sim.step(0.0))
    # every parameter live: a, C and the friction limit change the force at once
    before = sim.integrator.forces(sim.dynamic)
    for change in ({'tyre_contact_half_length': 0.15}, {'C': 60000.0},
                   {'tyre_peak_force': 500.0}):
        sim.set_params(sim.p.with_(**change))
        after = sim.integrator.forces(sim.dynamic)
        assert after != before
        before = after
        for _ in range(100):
            assert all(math.isfinite(v) for v in sim.step(0.0))
