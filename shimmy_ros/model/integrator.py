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
The plant's fixed-step integrator: an exponential integrator (ETD2RK) on the model's equations.

:class:`Integrator` steps :func:`shimmy_ros.model.equations.dynamic_derivatives` (the string
tyre's with its patch of road points) by the step of the plant, splitting off the straight
run's Jacobian (:func:`integration_matrix`). numpy/scipy only; no ROS.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from shimmy_ros.model.arrays import Vector
from shimmy_ros.model.equations import (DYNAMIC_STATES, jacobian, nonholonomic_derivatives,
                                        relaxed_derivatives, STATE_SCALE, straight_run_jacobian,
                                        string_derivatives, string_fork_derivatives)
from shimmy_ros.model.parameters import NUMERIC, RELAXED_TYRES, ShimmyParams, STRING_TYRES
from shimmy_ros.model.string_tyre import Patch


def integration_matrix(p: ShimmyParams) -> np.ndarray:
    """
    Return the linear part A the exponential integrator splits off (the straight run's Jacobian).

    For the string tyre, of its derivative with the patch's road points held (an undeformed
    patch): what changes within a step; the patch's memory is the rest.
    """
    if p.tyre_model not in STRING_TYRES:
        return straight_run_jacobian(p)[0]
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
