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
The wheel-shimmy model: equations of motion, both tyre models, linearisation, integrator.

Pure Python/numpy/scipy; no ROS import. This is the single source of truth for the physics:
the real-time plant integrates :func:`dynamic_derivatives`, and every eigenvalue, transfer
function and gain margin elsewhere comes from :func:`linearise`, the numerical Jacobian of
that same function. The equations are never typed a second time.

Coordinates (seed, section 1): the king pin moves forward at ``x_dot = v`` (held by F_x,
eq. 28) and laterally by ``y`` against a spring ``k``; the fork turns by ``delta`` about the
king pin; its centre of mass is ``f`` behind the king pin, the tyre contact point ``e`` behind
it; ``Y`` is the tyre side force (along e_theta) and ``T`` a torque on the fork about the king
pin (the damping torque of section 10, positive in the sense of delta).

State vector (always this full order, SI units)::

    y [m], y_dot [m/s], delta [rad], delta_dot [rad/s], Y [N]

* ``relaxed`` tyre (eq. 26): ``Y`` is a state with first-order lag, relaxation length sigma.
* ``magic_formula`` tyre: the same lag, towards Pacejka's Magic Formula of the slip (the force
  saturates at the friction limit; :mod:`shimmy_ros.physics.tyre`).
* ``stretched_string`` tyre: a contact patch of length 2a whose points stay where they were
  laid on the road (:mod:`shimmy_ros.physics.string_tyre`); the dynamic state is
  (y, y_dot, delta, delta_dot, eta1, x): the leading edge's deflection and the king pin's
  travel, and the patch's road points are memory beside it (the equations carry a delay).
* ``nonholonomic`` tyre (section 3): no side slip, v_lat = 0 (eq. 29). Eq. (30) taken
  literally would make Y decay and never enforce the constraint; here Y is the constraint
  force (a Lagrange multiplier), so the dynamic state is (y, delta, delta_dot) and
  ``y_dot`` and ``Y`` follow algebraically from it.

All functions accept numpy arrays for parameters and states (broadcasting), so a sweep of
10,000 parameter sets is one vectorised call, not a Python loop.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Callable, Sequence

import numpy as np
from shimmy_ros.physics.arrays import ArrayModule, Real, Vector
# the model's parameters (their one table) are ShimmyParams' fields, in physics.parameters
from shimmy_ros.physics.control import Damper
from shimmy_ros.physics.control import DEFAULT as DEFAULT_DAMPER
from shimmy_ros.physics.parameters import (NUMERIC, RELAXED_TYRES, ShimmyParams, STEP,
                                           STRING_TYRES, TYRE_MODELS)
from shimmy_ros.physics.string_tyre import leading_edge_rate, Patch
from shimmy_ros.physics.tyre import side_force_rate

#: indices into the full state vector
Y_POS, Y_DOT, DELTA, DELTA_DOT, Y_FORCE = range(5)
STATE_NAMES = ('y', 'y_dot', 'delta', 'delta_dot', 'Y')
#: the string tyre's dynamic states beyond the full state: the leading edge's deflection
#: eta1 [m] and the king pin's travel x [m] (indices past the full state's five)
ETA1, TRAVEL = 5, 6
DYNAMIC_NAMES = STATE_NAMES + ('eta1', 'x')
#: the dynamic (integrated) components of each tyre model, as indices into the full state
DYNAMIC_STATES = {
    'relaxed': (Y_POS, Y_DOT, DELTA, DELTA_DOT, Y_FORCE),
    'magic_formula': (Y_POS, Y_DOT, DELTA, DELTA_DOT, Y_FORCE),
    'nonholonomic': (Y_POS, DELTA, DELTA_DOT),
    'stretched_string': (Y_POS, Y_DOT, DELTA, DELTA_DOT, ETA1, TRAVEL),
}
#: typical magnitudes of the state components, for finite-difference step sizes
STATE_SCALE = {Y_POS: 1e-2, Y_DOT: 1e-1, DELTA: 1e-2, DELTA_DOT: 1e-1, Y_FORCE: 1e2,
               ETA1: 1e-3, TRAVEL: 1.0}


def _xp(*values):
    """Pick numpy for array arguments, math for plain floats (10x faster in the real-time loop)."""
    return np if any(isinstance(v, np.ndarray) for v in values) else math


# --------------------------------------------------------------------------------------------
# Equations of motion
# --------------------------------------------------------------------------------------------

def _fork_terms(y, delta, delta_dot, T, p: ShimmyParams, xp):
    """
    Compute the common pieces of eqs. (24), (25) with F_x from eq. (28) substituted.

    With x_ddot = 0, eq. (28) gives F_x = m (f delta_ddot sin + f delta_dot^2 cos) + Y sin.
    Putting it in (25) moves m f^2 sin^2 delta_ddot to the left:

        (Izz + m f^2 sin^2) delta_ddot = -f k y cos - m f^2 delta_dot^2 sin cos
                                          - (f sin^2 + e - f) Y + T
        m y_ddot - m f cos delta_ddot  = Y cos - k y - m f delta_dot^2 sin          (24)

    Returns (s, c, inertia, torque_without_Y, Y_lever, lateral_without_Y).
    """
    s = xp.sin(delta)
    c = xp.cos(delta)
    s2 = s * s
    mf = p.m * p.f
    # the lateral force of the spring and of the fork's swing, whose moment is f cos times it
    lateral_without_Y = -p.k * y - mf * (delta_dot * delta_dot) * s
    inertia = p.Izz + (mf * p.f) * s2
    torque_without_Y = p.f * c * lateral_without_Y + T
    Y_lever = p.f * s2 + (p.e - p.f)
    return s, c, inertia, torque_without_Y, Y_lever, lateral_without_Y


def relaxed_derivatives(x: Vector, T: Real, p: ShimmyParams,
                        xp: ArrayModule | None = None) -> tuple:
    """
    Time derivative of the full state for a relaxed tyre (eqs. 23-26, 28).

    Tyre (eq. 26): sigma / |v_long| * Y_dot + Y = F(s), the linear ``-C v_lat / |v_long|``
    (``relaxed``) or the Magic Formula of the slip (``magic_formula``:
    :func:`shimmy_ros.physics.tyre.side_force_rate`), with
    v_lat = -v sin(delta) - e delta_dot + y_dot cos(delta) (eq. 20) and
    v_long = v cos(delta) + y_dot sin(delta) (eq. 21).
    """
    y, y_dot, delta, delta_dot, Y = x
    xp = xp or _xp(y, y_dot, delta, delta_dot, Y, T, *(getattr(p, n) for n in NUMERIC))
    y_ddot, delta_ddot, v_lat, v_long = fork_motion(y, y_dot, delta, delta_dot, Y, T, p, xp)
    Y_dot = side_force_rate(v_lat, v_long, Y, p, xp)
    return (y_dot, y_ddot, delta_dot, delta_ddot, Y_dot)


def fork_motion(y: Real, y_dot: Real, delta: Real, delta_dot: Real, Y: Real, T: Real,
                p: ShimmyParams, xp: ArrayModule) -> tuple:
    """
    (y_ddot, delta_ddot, v_lat, v_long) of the fork under side force Y [N] and torque T [N m].

    v_lat = -v sin(delta) - e delta_dot + y_dot cos(delta) (eq. 20) and v_long = v cos(delta) +
    y_dot sin(delta) (eq. 21) are the contact point's velocity along e_theta and e_r.
    """
    s, c, inertia, torque0, lever, lateral0 = _fork_terms(y, delta, delta_dot, T, p, xp)
    delta_ddot = (torque0 - lever * Y) / inertia
    y_ddot = (lateral0 + Y * c + p.m * p.f * c * delta_ddot) / p.m
    v_lat = -p.v * s - p.e * delta_dot + y_dot * c
    v_long = p.v * c + y_dot * s
    return y_ddot, delta_ddot, v_lat, v_long


def string_fork_derivatives(u: Vector, T: Real, Y: Real, Mz: Real, p: ShimmyParams,
                            xp: ArrayModule = np) -> tuple:
    """
    d/dt of (y, y_dot, delta, delta_dot, eta1) of the string tyre, its forces (Y, M_z) given.

    The aligning moment M_z [N m] turns the fork as the damper's torque T does.
    """
    y, y_dot, delta, delta_dot, eta1 = u
    y_ddot, delta_ddot, v_lat, v_long = fork_motion(y, y_dot, delta, delta_dot, Y, T + Mz, p, xp)
    return (y_dot, y_ddot, delta_dot, delta_ddot,
            leading_edge_rate(v_lat, v_long, delta_dot, eta1, p))


def string_derivatives(x: Vector, T: Real, p: ShimmyParams, patch: Patch,
                       xp: ArrayModule = np) -> tuple:
    """
    Time derivative of the string tyre's dynamic state (y, y_dot, delta, delta_dot, eta1, x).

    The patch's road points are held as they are (they change only as points are laid,
    between steps): the side force and aligning moment come from them and the pose.
    """
    y, y_dot, delta, delta_dot, eta1, travel = x
    Y, Mz = patch.forces(travel, y, delta, eta1, p)
    if xp is math:
        Y, Mz = float(Y), float(Mz)
    d = string_fork_derivatives((y, y_dot, delta, delta_dot, eta1), T, Y, Mz, p, xp)
    return d + (p.v + 0.0 * travel,)


def nonholonomic_solution(y: Real, delta: Real, delta_dot: Real, T: Real, p: ShimmyParams,
                          xp: ArrayModule | None = None) -> tuple:
    """
    No side slip (eq. 29): returns (y_dot, y_ddot, delta_ddot, Y) for the given state.

    The constraint v_lat = y_dot cos - v sin - e delta_dot = 0 fixes y_dot; its time
    derivative, cos y_ddot - e delta_ddot = y_dot sin delta_dot + v cos delta_dot, closes
    the three equations (24), (25)+(28) and the constraint for y_ddot, delta_ddot and the
    constraint force Y, solved here in closed form.
    """
    xp = xp or _xp(y, delta, delta_dot, T, *(getattr(p, n) for n in NUMERIC))
    s, c, inertia, torque0, lever, lateral0 = _fork_terms(y, delta, delta_dot, T, p, xp)
    y_dot = (p.v * s + p.e * delta_dot) / c
    r3 = (y_dot * s + p.v * c) * delta_dot
    # y_ddot = (r3 + e delta_ddot) / c ; Y = Y0 + Y1 delta_ddot from eq. (24)
    Y0 = (p.m * r3 / c - lateral0) / c
    Y1 = p.m * (p.e / c - p.f * c) / c
    delta_ddot = (torque0 - lever * Y0) / (inertia + lever * Y1)
    y_ddot = (r3 + p.e * delta_ddot) / c
    Y = Y0 + Y1 * delta_ddot
    return y_dot, y_ddot, delta_ddot, Y


def nonholonomic_derivatives(x: Vector, T: Real, p: ShimmyParams,
                             xp: ArrayModule | None = None) -> tuple:
    """Time derivative of the dynamic state (y, delta, delta_dot) of the no-slip model."""
    y, delta, delta_dot = x
    y_dot, _, delta_ddot, _ = nonholonomic_solution(y, delta, delta_dot, T, p, xp)
    return (y_dot, delta_dot, delta_ddot)


def dynamic_derivatives(x: Vector, T: Real, p: ShimmyParams,
                        xp: ArrayModule | None = None, patch: Patch | None = None) -> tuple:
    """
    Return the derivative of the dynamic state of ``p.tyre_model`` (5, 3 or 6 components).

    ``xp``: ``math`` or ``np`` when the caller knows which (saves telling them apart).
    ``patch``: the string tyre's road points (that tyre only; it has no derivative without).
    """
    if p.tyre_model in RELAXED_TYRES:
        return relaxed_derivatives(x, T, p, xp)
    if p.tyre_model == 'nonholonomic':
        return nonholonomic_derivatives(x, T, p, xp)
    if p.tyre_model in STRING_TYRES:
        if patch is None:
            raise ValueError('the stretched_string tyre needs its patch of road points')
        return string_derivatives(x, T, p, patch, xp or np)
    raise ValueError(f'unknown tyre_model {p.tyre_model!r}; expected one of {TYRE_MODELS}')


def to_dynamic(full: Vector, tyre_model: str) -> np.ndarray:
    """
    Return the dynamic components of a full state vector.

    The string tyre's eta1 and travel are not in it: 0 (an undeformed patch, at the start).
    """
    return np.asarray([full[i] if i < len(STATE_NAMES) else 0.0
                       for i in DYNAMIC_STATES[tyre_model]], dtype=float)


def to_full(dyn: Vector, T: Real, p: ShimmyParams, xp: ArrayModule | None = None) -> np.ndarray:
    """
    Full state (y, y_dot, delta, delta_dot, Y) from the dynamic state of ``p.tyre_model``.

    ``xp=math`` when ``dyn`` holds plain floats: skips the array check.
    """
    if p.tyre_model in RELAXED_TYRES:
        return np.asarray(dyn, dtype=float)
    if p.tyre_model in STRING_TYRES:
        if any(dyn[4:5]):
            raise ValueError("the string tyre's side force needs its patch: "
                             'Simulator.full has it')
        return np.array([*dyn[:4], 0.0], dtype=float)   # an undeformed patch: no force
    y, delta, delta_dot = dyn
    y_dot, _, _, Y = nonholonomic_solution(y, delta, delta_dot, T, p, xp)
    return np.array([y, y_dot, delta, delta_dot, Y], dtype=float)


def fork_steer_accel(full: Vector, T: Real, p: ShimmyParams, Mz: Real = 0.0) -> float:
    """
    delta_ddot [rad/s^2] at a full state (for :func:`forward_force`).

    ``Mz`` [N m]: the string tyre's aligning moment (its side force is the state's Y).
    """
    if p.tyre_model in STRING_TYRES:
        y, y_dot, delta, delta_dot, Y = full
        return float(fork_motion(y, y_dot, delta, delta_dot, Y, T + Mz, p, math)[1])
    dyn = to_dynamic(full, p.tyre_model)
    d = dynamic_derivatives(dyn, T, p)
    return float(d[DYNAMIC_STATES[p.tyre_model].index(DELTA_DOT)])


def forward_force(full: Vector, T: Real, p: ShimmyParams, Mz: Real = 0.0) -> float:
    """F_x [N] that holds the forward speed at v (eq. 28)."""
    y, y_dot, delta, delta_dot, Y = full
    dd = fork_steer_accel(full, T, p, Mz)
    return (p.m * p.f * (dd * math.sin(delta) + delta_dot ** 2 * math.cos(delta))
            + Y * math.sin(delta))


# --------------------------------------------------------------------------------------------
# Linearisation (numerical Jacobian of the very functions above)
# --------------------------------------------------------------------------------------------

@dataclass
class LinearModel:
    """
    x_dot = A x + B T, delta_dot = c x, about the straight run, for ``p.tyre_model``.

    ``A`` has shape (..., n, n), ``B`` (..., n), ``c`` (n,) picks delta_dot; the leading
    dimensions are those of a batch of parameters.
    """

    A: np.ndarray
    B: np.ndarray
    c: np.ndarray
    state_names: tuple

    def closed_loop(self, lam: Real) -> np.ndarray:
        """Return A of the loop closed by T = -lam delta_dot (lam [N m s/rad], scalar or batch)."""
        lam = np.asarray(lam, dtype=float)[..., None, None]
        return self.A - lam * self.B[..., :, None] * self.c[None, :]


def jacobian(fun: Callable[..., Any], x0: Vector, T0: float = 0.0,
             scales: Sequence | None = None) -> tuple:
    """
    Central-difference Jacobian of ``fun(x, T) -> tuple`` at (x0, T0).

    Returns (A, B): dfun/dx with shape (..., n, n) and dfun/dT with shape (..., n).
    Works for batched outputs (parameters as arrays).
    """
    n = len(x0)
    scales = scales if scales is not None else [1.0] * n
    cols = []
    for j in range(n):
        h = 1e-6 * (scales[j] + abs(float(np.max(np.abs(x0[j])))))
        xp = list(x0)
        xm = list(x0)
        xp[j] = x0[j] + h
        xm[j] = x0[j] - h
        fp = np.broadcast_arrays(*fun(xp, T0))
        fm = np.broadcast_arrays(*fun(xm, T0))
        cols.append((np.stack(fp, -1) - np.stack(fm, -1)) / (2 * h))
    A = np.stack(cols, -1)
    hT = 1e-3 * (1.0 + abs(T0))
    fp = np.broadcast_arrays(*fun(list(x0), T0 + hT))
    fm = np.broadcast_arrays(*fun(list(x0), T0 - hT))
    B = (np.stack(fp, -1) - np.stack(fm, -1)) / (2 * hT)
    return A, B


def linearise(p: ShimmyParams) -> LinearModel:
    """
    Linear model about the straight run (all states zero, T = 0) of ``p.tyre_model``.

    Parameters in ``p`` may be arrays: A then has shape (N, n, n). The string tyre's is the
    pseudospectral model of its delay equations (:mod:`shimmy_ros.physics.string_linear`).
    """
    if p.tyre_model in STRING_TYRES:
        from shimmy_ros.physics import string_linear  # it builds on this module
        return string_linear.linearise(p)
    idx = DYNAMIC_STATES[p.tyre_model]
    x0 = [0.0] * len(idx)
    scales = [STATE_SCALE[i] for i in idx]
    A, B = jacobian(lambda x, T: dynamic_derivatives(x, T, p), x0, 0.0, scales)
    shape = np.broadcast_shapes(*(np.shape(getattr(p, n)) for n in NUMERIC))
    A = np.broadcast_to(A, shape + A.shape[-2:]).copy()
    B = np.broadcast_to(B, shape + B.shape[-1:]).copy()
    c = np.zeros(len(idx))
    c[idx.index(DELTA_DOT)] = 1.0
    return LinearModel(A=A, B=B, c=c, state_names=tuple(STATE_NAMES[i] for i in idx))


def eigenvalues(p: ShimmyParams, lam: Real = 0.0) -> np.ndarray:
    """
    Eigenvalues [1/s] of the linearised model, loop closed by T = -lam delta_dot.

    Sorted by descending real part (of a conjugate pair, +Im first); batch shape (..., n)
    when parameters or ``lam`` are arrays. The string tyre's are the rightmost roots of its
    characteristic equation, refined on the exact characteristic matrix.
    """
    if p.tyre_model in STRING_TYRES:
        from shimmy_ros.physics import string_linear  # it builds on this module
        return string_linear.eigenvalues(p, lam)
    lin = linearise(p)
    ev = np.linalg.eigvals(lin.closed_loop(lam))
    order = np.argsort(-ev.real - 1e-9 * ev.imag, axis=-1)
    return np.take_along_axis(ev, order, -1)


def shimmy_eigenvalue(p: ShimmyParams, lam: Real = 0.0) -> Any:
    """Return the least-damped oscillatory eigenvalue (Im > 0) [1/s]: the shimmy mode."""
    ev = eigenvalues(p, lam)
    osc = np.where(ev.imag > 1e-6, ev.real, -np.inf)
    i = np.argmax(osc, axis=-1)
    return np.take_along_axis(ev, np.asarray(i)[..., None], -1)[..., 0]


# --------------------------------------------------------------------------------------------
# Integrator
# --------------------------------------------------------------------------------------------

def integration_matrix(p: ShimmyParams) -> np.ndarray:
    """
    Return the linear part A the exponential integrator splits off (the straight run's Jacobian).

    For the string tyre, of its derivative with the patch's road points held (an undeformed
    patch): what changes within a step; the patch's memory is the rest.
    """
    if p.tyre_model not in STRING_TYRES:
        return linearise(p).A
    idx = DYNAMIC_STATES[p.tyre_model]
    batch = np.broadcast_shapes(*(np.shape(getattr(p, n)) for n in NUMERIC))
    patch = Patch(p, 0.0, 0.0, 0.0, batch)
    A, _ = jacobian(lambda x, T: string_derivatives(x, T, p, patch, np), [0.0] * len(idx),
                    0.0, [STATE_SCALE[i] for i in idx])
    return A


class Integrator:
    """
    Fixed-step exponential integrator (ETD2RK, Cox & Matthews 2002) for the dynamic state.

    The derivative is split as f(x, T) = A x + g(x, T), with ``A`` the linearisation about
    the straight run (:func:`linearise`, the numerical Jacobian of the same derivative
    function) and g the rest (the torque and every nonlinear term). With E = e^{hA} and
    h phi1(hA), h phi2(hA) from one matrix exponential per parameter set, one step of h is::

        a  = x + h phi1 f(x)                    (exponential Euler)
        x+ = a + h phi2 (g(a) - g(x))           = x + G1 f(x) + G2 f(a)

    with G1 = h phi1 - h phi2 E and G2 = h phi2. It is exact for linear dynamics (the
    eigenvalues of the linearisation are reproduced whatever the step), stable for any
    stiffness of the linear part (the tyre pole v/sigma reaches 1e5 1/s within the allowed
    parameters), and second order in the nonlinear terms. T is held over the step (ZOH).

    A step is two derivative evaluations and three small matrix-vector products on plain
    floats: no numpy call and no matrix exponential in the real-time loop (the matrices
    are recomputed only when the parameters change).
    """

    def __init__(self, p: ShimmyParams, h: float, patch: Patch | None = None):
        self.p = p
        self.h = float(h)
        A = integration_matrix(p)
        n = A.shape[0]
        # exp([[hA, I, 0], [0, 0, I], [0, 0, 0]]) = [[E, phi1, phi2], [0, I, I], [0, 0, I]]
        block = np.zeros((3 * n, 3 * n))
        block[:n, :n] = self.h * A
        block[:n, n:2 * n] = np.eye(n)
        block[n:2 * n, 2 * n:] = np.eye(n)
        # scipy here, not at the top: the controller, recorder and replay import this module
        # (for the parameters' table) and never step it; scipy.linalg is half their start-up
        from scipy.linalg import expm
        ex = expm(block)
        E, phi1, phi2 = ex[:n, :n], ex[:n, n:2 * n], ex[:n, 2 * n:]
        # the matrices as tuples of row tuples: the step is pure Python float arithmetic
        rows = lambda M: tuple(tuple(float(v) for v in r) for r in M)  # noqa: E731
        self.M1 = rows(self.h * phi1)
        G1, G2 = rows(self.h * phi1 - self.h * phi2 @ E), rows(self.h * phi2)
        self.G = tuple(r1 + r2 for r1, r2 in zip(G1, G2))  # [G1 G2] row by row
        self.n = n
        self._affine = _affine_map(n)
        self._affine2 = _affine_map(2 * n)
        #: the string tyre's road points (None for the other tyres): laid after each step
        self.patch: Any = patch
        self._last: list = []
        self.last_forces = (0.0, 0.0)   #: the string tyre's (Y, M_z) after the last step
        if p.tyre_model in RELAXED_TYRES:
            self._f = lambda x, T: relaxed_derivatives(x, T, p, math)  # floats only here
        elif p.tyre_model in STRING_TYRES:
            # its steps are _string_step's: the forces at a step's start kept from the last
            self.patch = patch if patch is not None else Patch(p, 0.0, 0.0, 0.0)
        else:
            self._f = lambda x, T: nonholonomic_derivatives(x, T, p, math)

    def step(self, dyn: Vector, T: float) -> list:
        """
        One step of h from the dynamic state ``dyn`` with torque T [N m] held.

        The string tyre's patch then takes the road points its touchdown point passed.
        """
        if self.patch is not None:
            return self._string_step(dyn, T)
        f = self._f
        fx = f(dyn, T)
        fa = f(self._affine(dyn, self.M1, fx), T)
        return self._affine2(dyn, self.G, fx + fa)

    def _string_step(self, dyn: Vector, T: float) -> list:
        """Step the string tyre, its forces at the step's start kept from the last step."""
        p, f = self.p, self._string_f
        start = self.last_forces if list(dyn) == self._last else self.forces(dyn)
        fx = f(dyn, T, start)
        a = self._affine(dyn, self.M1, fx)
        fa = f(a, T, self.forces(a))
        new = self._affine2(dyn, self.G, fx + fa)
        y, _, delta, _, eta1, travel = new
        self.patch.lay(travel, y, delta, eta1, p)
        self._last, self.last_forces = new, self.forces(new)
        return new

    def _string_f(self, x: Vector, T: float, forces: tuple) -> tuple:
        Y, Mz = forces
        return string_fork_derivatives(x[:5], T, Y, Mz, self.p, math) + (self.p.v,)

    def forces(self, dyn: Vector) -> tuple:
        """Return the string tyre's (Y [N], M_z [N m]) at its dynamic state ``dyn``."""
        y, _, delta, _, eta1, travel = dyn
        Y, Mz = self.patch.forces(travel, y, delta, eta1, self.p)
        return float(Y), float(Mz)


def _affine_map(n: int):
    """
    ``(x, M, v) -> [x_i + sum_j M[i][j] v[j]]`` for a vector v of length n, unrolled.

    Written out term by term (``r0*v0 + r1*v1 + ...``) it is 2-3x faster on plain floats
    than ``sum(map(mul, row, v))`` or a numpy call, which is what the step budget needs.
    """
    vs = ', '.join(f'v{j}' for j in range(n))
    rs = ', '.join(f'r{j}' for j in range(n))
    terms = ' + '.join(f'r{j} * v{j}' for j in range(n))
    code = (f'def affine(x, M, v):\n    {vs}, = v\n'
            f'    return [xi + {terms} for xi, ({rs},) in zip(x, M)]\n')
    namespace: dict = {}
    exec(code, namespace)  # noqa: S102 - generated from n only
    return namespace['affine']


def simulate(p: ShimmyParams, duration: float, dt: float = STEP, delta0: float = 0.01,
             y0: float = 0.0, damper: Damper = DEFAULT_DAMPER,
             delta_dot0: float = 0.0) -> tuple:
    """
    Offline nonlinear simulation with the damper's torque, as fast as possible.

    The damper is the controller's by default (no gain; its torque limit, 2000 N m), as
    the rig runs it.

    The plant's own :class:`Simulator` and its integrator, stepped on the dynamic state as
    plain floats (what :meth:`Simulator.step` does, less its full state a step: the full
    states are built once at the end, as arrays). ``delta_dot0`` [rad/s]: a kick with a
    rate as well (the studies' kick). Returns (t [s], states (N, 5)).
    """
    sim = Simulator(p, dt=dt, delta0=delta0, y0=y0, delta_dot0=delta_dot0)
    n = int(round(duration / dt))
    if p.tyre_model in STRING_TYRES:   # the patch's force is not a state: the plant's steps
        torque = damper.torque
        rows, torques = [list(sim.full)], [0.0]
        for _ in range(n):
            T = torque(sim.full[DELTA_DOT]) if damper.lam != 0.0 else 0.0
            rows.append(list(sim.step(T)))
            torques.append(T)
        return np.arange(n + 1) * sim.dt, np.array(rows)
    comps = DYNAMIC_STATES[p.tyre_model]
    rate = comps.index(DELTA_DOT)
    step = sim.integrator.step
    dyn = [sim.full[i] for i in comps]
    rows, torques = [dyn], [0.0]
    if damper.lam == 0.0:   # no gain: T = 0 throughout (the law's value, without calling it)
        for _ in range(n):
            dyn = step(dyn, 0.0)
            rows.append(dyn)
        torques = [0.0] * (n + 1)
    else:
        torque = damper.torque
        for _ in range(n):
            T = torque(dyn[rate])
            dyn = step(dyn, T)
            rows.append(dyn)
            torques.append(T)
    return np.arange(n + 1) * sim.dt, full_states(np.array(rows), np.array(torques), p)


def full_states(dyn: np.ndarray, T: np.ndarray, p: ShimmyParams) -> np.ndarray:
    """:func:`to_full` of many dynamic states at once: rows of ``dyn``, torques ``T`` [N m]."""
    if p.tyre_model in RELAXED_TYRES:
        return np.array(dyn, dtype=float)
    y, delta, delta_dot = dyn.T
    y_dot, _, _, Y = nonholonomic_solution(y, delta, delta_dot, T, p, np)
    return np.column_stack([y, y_dot, delta, delta_dot, Y])


class Simulator:
    """
    The plant's physics, stepped one fixed step at a time; no notion of wall clock.

    ``state`` is always the full state (y, y_dot, delta, delta_dot, Y). Parameters may be
    changed between steps (:meth:`set_params`): the state carries over unchanged, except
    that switching to the no-slip tyre puts y_dot and Y on the constraint (they are no longer
    free there).
    """

    def __init__(self, p: ShimmyParams, dt: float, delta0: float = 0.01, y0: float = 0.0,
                 delta_dot0: float = 0.0):
        self.dt = float(dt)
        self._use(p)
        self.delta0 = float(delta0)
        self.y0 = float(y0)
        self.delta_dot0 = float(delta_dot0)   #: the rate of the start state [rad/s]
        self.steps = 0
        self.torque = 0.0
        self.full: list = []   #: the full state (y, y_dot, delta, delta_dot, Y) as floats
        #: the string tyre's leading-edge deflection [m], king pin travel [m], aligning moment
        #: [N m] (0 for the other tyres)
        self.eta1 = self.travel = self.Mz = 0.0
        self.reset()

    @property
    def time(self) -> float:
        """Return the simulated time since start [s] (exact multiple of dt)."""
        return self.steps * self.dt

    @property
    def state(self) -> np.ndarray:
        """Return a copy of the full state as an array: y, y_dot, delta, delta_dot, Y."""
        return np.array(self.full)

    @state.setter
    def state(self, value: Vector) -> None:
        """Set the full state; the string tyre's patch starts undeformed at its pose."""
        self.full = [float(v) for v in value]
        if self.p.tyre_model in STRING_TYRES:
            self._lay_new_patch()

    def _lay_new_patch(self) -> None:
        y, _, delta = self.full[:3]
        self.integrator.patch = Patch(self.p, self.travel, y, delta)
        self.eta1 = self.Mz = self.full[Y_FORCE] = 0.0

    @property
    def dynamic(self) -> list:
        """Return the dynamic state as floats (the string tyre's: with eta1 and the travel)."""
        if self.p.tyre_model in STRING_TYRES:
            return self.full[:4] + [self.eta1, self.travel]
        return [self.full[i] for i in self._dynamic]

    def initial_state(self) -> np.ndarray:
        full = np.array([self.y0, 0.0, self.delta0, self.delta_dot0, 0.0])
        return to_full(to_dynamic(full, self.p.tyre_model), 0.0, self.p)

    def reset(self) -> None:
        """
        Back to (y0, delta0) at rest (with delta_dot0, 0 in the plant); time goes on.

        Every part of the state is finite after it, for every tyre: the string tyre's
        travel, which a blown-up step can leave non-finite, starts again at 0 (the patch is
        laid anew at it; the road has no origin the physics depends on).
        """
        if not math.isfinite(self.travel):
            self.travel = 0.0
        self.state = self.initial_state()

    def _use(self, p: ShimmyParams) -> None:
        """Take the parameters ``p``: their integrator and which states are dynamic."""
        self.p = p
        self.integrator = Integrator(p, self.dt)
        self._relaxed = p.tyre_model in RELAXED_TYRES
        self._dynamic = DYNAMIC_STATES[p.tyre_model]

    def set_params(self, p: ShimmyParams) -> None:
        """
        Take new parameters between steps; the state goes on.

        The string tyre keeps its patch and leading edge through changes of its parameters
        (a new ``a`` lays at the new spacing from now on); it starts undeformed when the
        tyre model changes to it.
        """
        was_string = self.p.tyre_model in STRING_TYRES
        patch = self.integrator.patch
        self._use(p)
        if p.tyre_model in STRING_TYRES and was_string:
            self.integrator.patch = patch
            self.full[Y_FORCE], self.Mz = self.integrator.forces(self.dynamic)
            return
        self.state = to_full(to_dynamic(self.state, p.tyre_model), self.torque, p)

    def step(self, T: float = 0.0) -> list:
        """
        Advance one step of dt with torque T [N m] held; returns the new full state.

        As a list of floats (``full``; :attr:`state` is the same as an array): the real-time
        loop reads it a step at a time, where an array costs more than the physics.
        """
        self.torque = T = float(T)
        if self._relaxed:   # the dynamic state is the full state
            self.full = self.integrator.step(self.full, T)
        elif self.integrator.patch is not None:
            new = self.integrator.step(self.full[:4] + [self.eta1, self.travel], T)
            self.eta1, self.travel = new[4], new[5]
            Y, self.Mz = self.integrator.last_forces
            self.full = new[:4] + [Y]
        else:
            full = self.full
            y, delta, delta_dot = self.integrator.step([full[i] for i in self._dynamic], T)
            y_dot, _, _, Y = nonholonomic_solution(y, delta, delta_dot, T, self.p, math)
            self.full = [y, y_dot, delta, delta_dot, Y]
        self.steps += 1
        return self.full
