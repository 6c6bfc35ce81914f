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
The straight run's linear model, x_dot = A x + B T (:class:`LinearModel`), from the equations.

A is the numerical Jacobian of the very function the plant integrates
(:func:`shimmy_ros.model.equations.straight_run_jacobian`): never typed a second time.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from shimmy_ros.model.arrays import Real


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
