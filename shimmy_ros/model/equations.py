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
The wheel-shimmy model's equations of motion, for every tyre, and their numerical Jacobian.

Pure Python/numpy; no ROS import. This is the single source of truth for the physics: the
real-time plant integrates :func:`dynamic_derivatives`, and every eigenvalue, transfer
function and gain margin elsewhere comes from the numerical Jacobian of that same function
(:func:`straight_run_jacobian`; :mod:`shimmy_ros.linear.linearise`). The equations are never
typed a second time.

Coordinates (seed, section 1): the king pin moves forward at ``x_dot = v`` (held by F_x,
eq. 28) and laterally by ``y`` against a spring ``k``; the fork turns by ``delta`` about the
king pin; its centre of mass is ``f`` behind the king pin, the tyre contact point ``e`` behind
it; ``Y`` is the tyre side force (along e_theta) and ``T`` a torque on the fork about the king
pin (the damping torque of section 10, positive in the sense of delta).

State vector (always this full order, SI units)::

    y [m], y_dot [m/s], delta [rad], delta_dot [rad/s], Y [N]

* ``relaxed`` tyre (eq. 26): ``Y`` is a state with first-order lag, relaxation length sigma.
* ``magic_formula`` tyre: the same lag, towards Pacejka's Magic Formula of the slip (the force
  saturates at the friction limit; :mod:`shimmy_ros.model.tyre`).
* ``stretched_string`` tyre: a contact patch of length 2a whose points stay where they were
  laid on the road (:mod:`shimmy_ros.model.string_tyre`); the dynamic state is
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

import math
from typing import Any, Callable, Sequence

import numpy as np
from shimmy_ros.model.arrays import ArrayModule, Real, Vector
# the model's parameters (their one table) are ShimmyParams' fields, in model.parameters
from shimmy_ros.model.parameters import (NUMERIC, RELAXED_TYRES, ShimmyParams, STRING_TYRES,
                                         TYRE_MODELS)
from shimmy_ros.model.string_tyre import leading_edge_rate, Patch
from shimmy_ros.model.tyre import side_force_rate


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
    # the string with sigma -> 0 and a friction limit: the same states, eta1 held at 0
    'brush': (Y_POS, Y_DOT, DELTA, DELTA_DOT, ETA1, TRAVEL),
}


#: typical magnitudes of the state components, for finite-difference step sizes
STATE_SCALE = {Y_POS: 1e-2, Y_DOT: 1e-1, DELTA: 1e-2, DELTA_DOT: 1e-1, Y_FORCE: 1e2,
               ETA1: 1e-3, TRAVEL: 1.0}


def _xp(*values):
    """Pick numpy for array arguments, math for plain floats (10x faster in the real-time loop)."""
    return np if any(isinstance(v, np.ndarray) for v in values) else math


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
    :func:`shimmy_ros.model.tyre.side_force_rate`), with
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


def longitudinal_speed(y_dot: Real, delta: Real, p: ShimmyParams, xp: ArrayModule = np) -> Real:
    """
    v_long [m/s]: the contact point's speed along the wheel (eq. 21), as :func:`fork_motion`.

    ``v cos(delta) + y_dot sin(delta)``; the model's domain is where it is positive
    (:mod:`shimmy_ros.model.domain`).
    """
    return p.v * xp.cos(delta) + y_dot * xp.sin(delta)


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


def full_states(dyn: np.ndarray, T: np.ndarray, p: ShimmyParams) -> np.ndarray:
    """:func:`to_full` of many dynamic states at once: rows of ``dyn``, torques ``T`` [N m]."""
    if p.tyre_model in RELAXED_TYRES:
        return np.array(dyn, dtype=float)
    y, delta, delta_dot = dyn.T
    y_dot, _, _, Y = nonholonomic_solution(y, delta, delta_dot, T, p, np)
    return np.column_stack([y, y_dot, delta, delta_dot, Y])


def straight_run_jacobian(p: ShimmyParams) -> tuple:
    """
    Return (A, B): d/dx and d/dT of :func:`dynamic_derivatives` at the straight run (x = 0).

    Of ``p.tyre_model``'s dynamic state (not the string tyre's: its patch is memory, see
    :mod:`shimmy_ros.linear.string_delay`), broadcast to the batch of ``p``: A (..., n, n),
    B (..., n). The linear model of every analysis and the integrator's linear part.
    """
    idx = DYNAMIC_STATES[p.tyre_model]
    x0 = [0.0] * len(idx)
    scales = [STATE_SCALE[i] for i in idx]
    A, B = jacobian(lambda x, T: dynamic_derivatives(x, T, p), x0, 0.0, scales)
    shape = np.broadcast_shapes(*(np.shape(getattr(p, n)) for n in NUMERIC))
    A = np.broadcast_to(A, shape + A.shape[-2:]).copy()
    B = np.broadcast_to(B, shape + B.shape[-1:]).copy()
    return A, B
