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

"""The model against the seed's numbers, all computed from the nonlinear equations."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq
from shimmy_ros.linear.linearise import eigenvalues, linearise, shimmy_eigenvalue
from shimmy_ros.linear.modes import measure_shimmy
from shimmy_ros.model.equations import DELTA, DELTA_DOT, forward_force, relaxed_derivatives
from shimmy_ros.model.parameters import ShimmyParams, TYRE_MODELS
from shimmy_ros.model.simulator import simulate, Simulator
from shimmy_ros.table import BY_NAME

P = ShimmyParams()


def _sorted(ev):
    return sorted(np.round(ev, 4), key=lambda z: (z.real, z.imag))


def test_table1_defaults():
    assert (P.m, P.Izz, P.e, P.f, P.C) == (200.0, 150.0, 1.0, 0.6, 40000.0)
    assert (P.k, P.v, P.sigma) == (60000.0, 10.0, 0.2)


def test_open_loop_eigenvalues_at_k60000_match_seed():
    ev = eigenvalues(P)
    seed = [0.3462 + 17.0988j, 0.3462 - 17.0988j, -17.2014 + 23.3163j, -17.2014 - 23.3163j,
            -16.2896 + 0j]
    assert len(ev) == 5  # no spurious rigid-body zero modes
    for z in seed:
        assert np.min(np.abs(ev - z)) < 1e-3, (z, ev)


def test_periods_at_k30000_and_k100000_from_eigenvalues():
    lam = shimmy_eigenvalue(P.with_(k=np.array([30000.0, 100000.0])))
    assert lam[0].real > 0 and lam[1].real < 0           # Figs. 8 and 9: unstable, stable
    assert abs(lam[0].imag - 12.77) < 0.01 and abs(lam[1].imag - 21.82) < 0.01
    periods = 2 * np.pi / lam.imag
    assert periods == pytest.approx([0.49, 0.29], abs=0.005)


@pytest.mark.parametrize('k, period', [(30000.0, 0.49), (100000.0, 0.29)])
def test_periods_from_nonlinear_response(k, period):
    # the seed reads them off the 4 s responses with z_initial = 0.01 (Figs. 8, 9)
    t, x = simulate(P.with_(k=k), 1.5, dt=1e-3, delta0=0.01)
    mode = measure_shimmy(t, x[:, DELTA])
    assert mode.period == pytest.approx(period, abs=0.005)


def test_instability_below_about_65000():
    re = lambda k: shimmy_eigenvalue(P.with_(k=k)).real  # noqa: E731
    k_crit = brentq(re, 30000.0, 100000.0, xtol=1e-6)
    assert 63000 < k_crit < 67000
    assert re(5000.0) > 0 and re(60000.0) > 0 and re(70000.0) < 0


def test_damping_gain_114_78_puts_poles_on_the_imaginary_axis():
    lin = linearise(P)
    lam_c = brentq(lambda lam: np.max(np.linalg.eigvals(lin.closed_loop(lam)).real),
                   0.0, 1000.0, xtol=1e-9)
    assert lam_c == pytest.approx(114.7755, abs=0.01)
    closed = eigenvalues(P, lam=lam_c)
    seed = [17.1309j, -17.1309j, -17.2945 + 23.3132j, -17.2945 - 23.3132j, -16.1761]
    for z in seed:
        assert np.min(np.abs(closed - z)) < 1e-3, (z, closed)
    # 5 x lambda (Fig. 19) damps it
    assert shimmy_eigenvalue(P, 5 * 114.78).real < -1.0


def test_sigma_limit_about_0_74_at_k100000():
    re = lambda s: shimmy_eigenvalue(P.with_(k=100000.0, sigma=s)).real  # noqa: E731
    s_crit = brentq(re, 0.3, 1.0, xtol=1e-9)
    assert s_crit == pytest.approx(0.74, abs=0.01)
    assert re(1.0) > 0  # Fig. 13: unstable at sigma = 1 m


def test_stable_for_every_speed_at_k100000():
    v = np.arange(1.0, 51.0)
    assert np.all(eigenvalues(P.with_(k=100000.0, v=v)).real < 0)


def test_batch_linearisation_equals_single():
    ks = np.array([30000.0, 60000.0, 100000.0])
    batch = eigenvalues(P.with_(k=ks))
    for i, k in enumerate(ks):
        assert _sorted(batch[i]) == _sorted(eigenvalues(P.with_(k=k)))


def test_input_enters_the_fork_equation_with_its_reaction_on_y():
    lin = linearise(P)
    # T/Izz on delta_ddot, and f*T/Izz on y_ddot through the coupling of eq. (24)
    assert lin.B == pytest.approx([0, P.f / P.Izz, 0, 1 / P.Izz, 0], abs=1e-9)


def test_forward_force_eq28_is_zero_on_the_straight_run():
    assert forward_force([0, 0, 0, 0, 0], 0.0, P) == 0.0
    x = [0.01, 0.1, 0.05, 0.3, 200.0]
    d = relaxed_derivatives(x, 0.0, P)
    expected = P.m * P.f * (d[3] * math.sin(0.05) + 0.3 ** 2 * math.cos(0.05)) \
        + 200.0 * math.sin(0.05)
    assert forward_force(x, 0.0, P) == pytest.approx(expected)


# ---------------------------------------------------------------- non-holonomic variant

def test_nonholonomic_constraint_holds_along_a_trajectory():
    pn = P.with_(tyre_model='nonholonomic')
    sim = Simulator(pn, dt=1e-3, delta0=0.05)
    for _ in range(500):
        y, y_dot, delta, delta_dot, Y = sim.step(0.0)
        v_lat = -pn.v * math.sin(delta) - pn.e * delta_dot + y_dot * math.cos(delta)
        assert abs(v_lat) < 1e-9
    assert len(eigenvalues(pn)) == 3  # states y, delta, delta_dot


def test_relaxed_tends_to_nonholonomic_as_C_grows_and_sigma_shrinks():
    target = shimmy_eigenvalue(P.with_(tyre_model='nonholonomic'))
    errors = []
    for scale in (1, 10, 100, 1000):
        pr = P.with_(C=P.C * scale, sigma=P.sigma / scale)
        errors.append(abs(shimmy_eigenvalue(pr) - target))
    assert all(b < a for a, b in zip(errors, errors[1:]))
    assert errors[-1] < 1e-2 * abs(target)
    # and the trajectories over 1 s, both started on the constraint (same full state)
    pn = P.with_(tyre_model='nonholonomic')
    pr = P.with_(C=P.C * 1000, sigma=P.sigma / 1000)
    sim_n = Simulator(pn, dt=1e-3, delta0=0.01)
    sim_r = Simulator(pr, dt=1e-3, delta0=0.01)
    sim_r.state = sim_n.state.copy()
    xn, xr = [], []
    for _ in range(1000):
        xn.append(sim_n.step(0.0))
        xr.append(sim_r.step(0.0))
    xn, xr = np.array(xn), np.array(xr)
    assert np.max(np.abs(xr[:, DELTA] - xn[:, DELTA])) < 0.01 * np.max(np.abs(xn[:, DELTA]))
    # the side force of the stiff relaxed tyre approaches the constraint force
    assert np.max(np.abs(xr[:, 4] - xn[:, 4])) < 0.02 * np.max(np.abs(xn[:, 4]))


# ---------------------------------------------------------------- integrator

def _reference(p, t_end, x0, lam=0.0):
    fun = lambda t, x: relaxed_derivatives(x, -lam * x[DELTA_DOT], p)  # noqa: E731
    return solve_ivp(fun, (0, t_end), x0, method='Radau', rtol=1e-10, atol=1e-12,
                     dense_output=True)


def test_integrator_matches_a_tight_tolerance_reference_in_the_nonlinear_range():
    p = P.with_(k=30000.0)  # grows to large angles: the nonlinear terms matter
    t, x = simulate(p, 3.0, dt=1e-3, delta0=0.01)
    assert np.max(np.abs(x[:, DELTA])) > 0.3
    ref = _reference(p, 3.0, x[0]).sol(t).T
    err = np.max(np.abs(x[:, DELTA] - ref[:, DELTA]))
    assert err < 1e-3 * np.max(np.abs(ref[:, DELTA]))


def test_integrator_is_exact_for_the_linear_part_at_any_step():
    # growth rate measured from a coarse 100 Hz simulation equals the eigenvalue
    t, x = simulate(P, 3.0, dt=1e-2, delta0=1e-4)
    mode = measure_shimmy(t, x[:, DELTA])
    lam = shimmy_eigenvalue(P)
    assert mode.growth == pytest.approx(lam.real, abs=2e-3)
    assert mode.omega == pytest.approx(lam.imag, abs=2e-3)


CORNERS = [{'v': BY_NAME['v'].max, 'sigma': BY_NAME['sigma'].min},
           {'v': BY_NAME['v'].min, 'sigma': BY_NAME['sigma'].max},
           {'C': BY_NAME['C'].max, 'sigma': BY_NAME['sigma'].min, 'k': BY_NAME['k'].max},
           {'C': BY_NAME['C'].min, 'k': BY_NAME['k'].min, 'm': BY_NAME['m'].min},
           {'Izz': BY_NAME['Izz'].min, 'm': BY_NAME['m'].max, 'v': BY_NAME['v'].max}]


@pytest.mark.parametrize('corner', CORNERS)
@pytest.mark.parametrize('rate_hz', [BY_NAME['rate_hz'].min, 1000.0])
def test_integrator_stable_and_accurate_at_the_corners_of_the_allowed_parameters(corner, rate_hz):
    p = P.with_(**corner)
    dt = 1.0 / rate_hz
    lam_max = np.max(eigenvalues(p).real)
    duration = 0.5
    t, x = simulate(p, duration, dt=dt, delta0=1e-6)
    assert np.all(np.isfinite(x))
    # the linear solution bound: |x| cannot grow faster than the fastest eigenvalue
    bound = 1e-6 * 50 * math.exp(max(lam_max, 0.0) * duration) + 1e-12
    assert np.max(np.abs(x[:, DELTA])) < bound
    # and the step reproduces the exact linear flow: compare with the matrix exponential
    from scipy.linalg import expm
    A = linearise(p).A
    x_exact = expm(A * t[-1]) @ x[0]
    assert np.allclose(x[-1], x_exact, rtol=1e-4, atol=1e-9 * (1 + np.max(np.abs(x_exact))))


def test_the_mode_fit_drops_a_pole_whose_powers_overflow_instead_of_hanging(monkeypatch):
    """A spurious pole far outside the unit circle: z^489 is inf, LAPACK hung on it in CI."""
    from shimmy_ros.linear import modes
    t = np.arange(490) * 0.005
    x = 0.02 * np.exp(-1.37 * t) * np.sin(17.0 * t)
    true_eigvals = np.linalg.eigvals
    monkeypatch.setattr(np.linalg, 'eigvals',
                        lambda a: np.append(true_eigvals(a), [1e3, np.nan]))
    s, a = modes.matrix_pencil(x, 0.005)
    assert np.all(np.isfinite(s)) and np.all(np.isfinite(a)) and len(s) == len(a)
    best = s[np.argmax(np.abs(a))]
    assert best.real == pytest.approx(-1.37, abs=1e-6) and \
        abs(best.imag) == pytest.approx(17.0, abs=1e-6)


@pytest.mark.parametrize('tyre_model', TYRE_MODELS)
def test_a_blown_up_step_advances_time_and_resets_finite_for_every_tyre(tyre_model):
    """Issue 45: the no-slip tyre's step at 1e300 N m raised and left time where it was."""
    sim = Simulator(ShimmyParams(tyre_model=tyre_model), 1e-3)
    state = sim.step(1e300)
    assert sim.steps == 1 and sim.time == pytest.approx(1e-3)
    assert not all(np.isfinite(state))
    sim.reset()
    assert sim.steps == 1 and np.all(np.isfinite(sim.state))
    assert np.all(np.isfinite(sim.step(0.0))) and sim.steps == 2
