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
The linearisation of any tyre about the straight run, and its eigenvalues (no ROS).

The relaxed, Magic Formula and no-slip tyres: the numerical Jacobian of the plant's own
equations (:func:`shimmy_ros.model.equations.straight_run_jacobian`); the stretched string:
the pseudospectral model of its delay equations, its roots settled on the exact equation
(:mod:`shimmy_ros.linear.string_roots`).
"""
from __future__ import annotations

from typing import Any

import numpy as np
from shimmy_ros.linear import string_roots
from shimmy_ros.linear.state_space import LinearModel
from shimmy_ros.model.arrays import Real
from shimmy_ros.model.equations import (DELTA_DOT, DYNAMIC_STATES, STATE_NAMES,
                                        straight_run_jacobian)
from shimmy_ros.model.parameters import ShimmyParams, STRING_TYRES


def linearise(p: ShimmyParams) -> LinearModel:
    """
    Linear model about the straight run (all states zero, T = 0) of ``p.tyre_model``.

    Parameters in ``p`` may be arrays: A then has shape (N, n, n). The string tyre's is the
    pseudospectral model of its delay equations (:mod:`shimmy_ros.linear.string_roots`).
    """
    if p.tyre_model in STRING_TYRES:
        return string_roots.linearise(p)
    idx = DYNAMIC_STATES[p.tyre_model]
    A, B = straight_run_jacobian(p)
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
        return string_roots.eigenvalues(p, lam)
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
