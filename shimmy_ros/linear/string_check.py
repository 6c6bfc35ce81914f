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
How we know no root of the string tyre's equation is missed: two checks of the roots listed.

The roots of a model twice as fine, and the argument principle on the exact determinant
(:mod:`shimmy_ros.linear.root_count`) in a box as high as no root can lie. Neither shares
anything with the first answer (:mod:`shimmy_ros.linear.string_roots`).
"""
from __future__ import annotations

import math

import numpy as np
from shimmy_ros.linear.root_count import count_zeros, CountFailed, strip_bound
from shimmy_ros.linear.string_delay import (characteristic_matrix, delay_system, DelaySystem,
                                            kernels, pick)
from shimmy_ros.linear.string_roots import eigenvalues, ROOTS, solve
from shimmy_ros.model.equations import DELTA_DOT
from shimmy_ros.model.parameters import ShimmyParams


#: two models' roots agree when |difference| / (1 + |s|) is below this
AGREE = 1e-8


#: the boxes the argument principle tries, each one root's real part further right
COUNT_TRIES = 4


def convergence(p: ShimmyParams, lam: float = 0.0) -> dict:
    """
    How we know no root is missed, by two methods that share nothing with the first answer.

    1. The roots from the model of n nodes (the one :func:`eigenvalues` took) and from one of
       2n, each settled on the exact equation, compared: ``agree`` is the largest
       |difference| / (1 + |s|) over every root listed (inf when the lists differ), and
       ``agreed`` how many of them, from the rightmost, agree to :data:`AGREE`.
    2. The argument principle on the exact ``det M(s)`` (:mod:`.root_count`): its zeros in
       the box from just left of the last root listed (``checked_above``) to the right, as
       high as no root can lie (:func:`strip_bound`), must be exactly the roots listed
       (``counted`` against ``roots_checked``; ``none_missed``).

    ``residual``: the largest smallest singular value of the exact M(s), relative to its
    largest, at the roots listed (0 at an exact root).
    """
    sys = delay_system(p)
    coarse_all, n_used = solve(p, lam)
    n = int(n_used)
    coarse = coarse_all[np.isfinite(coarse_all)]
    fine_all = eigenvalues(p, lam, 2 * n, ROOTS + 4)
    fine = fine_all[np.isfinite(fine_all)]
    same = fine[:len(coarse)]
    m = len(same)
    diff = np.abs(coarse[:m] - same) / (1.0 + np.abs(same))
    agree = float(np.max(diff, initial=0.0)) if m == len(coarse) else math.inf
    # how many of the list, from its right, the two models give alike
    agreed = int(np.argmax(diff > AGREE)) if np.any(diff > AGREE) else m
    sv = np.linalg.svd(characteristic_matrix(coarse, sys, lam), compute_uv=False)
    residual = float(np.max(sv[..., -1] / sv[..., 0], initial=0.0))
    out = {'nodes': n, 'nodes_fine': 2 * n, 'roots_checked': len(coarse), 'agree': agree,
           'agreed': agreed, 'residual': residual}
    out.update(_count_check(sys, lam, coarse, fine[len(coarse):]))
    return out


def _count_check(sys: DelaySystem, lam: float, listed: np.ndarray, beyond: np.ndarray) -> dict:
    """
    Count the zeros right of the roots ``listed`` by the argument principle; the verdict.

    The box's left edge goes midway between the last root listed and the next one (from
    ``beyond``); where the count there is not the number listed (or cannot be made), it moves
    right past one root's real part at a time (at most :data:`COUNT_TRIES` boxes), so the
    answer says how far down the list is complete: ``checked_above`` and ``counted``.
    """
    levels = np.unique(np.round(listed.real, 9))[::-1]      # distinct real parts, rightmost first
    if not len(levels):
        return {'checked_above': None, 'counted': None, 'none_missed': False,
                'complete_to': 0, 'count_note': 'no root settled'}
    further = beyond.real[beyond.real < levels[-1] - 1e-9]
    below = np.append(levels[1:], float(np.max(further)) if len(further) else levels[-1] - 1.0)
    note = ''
    for k in range(len(levels) - 1, max(len(levels) - 1 - COUNT_TRIES, -1), -1):
        left = float(levels[k] + below[k]) / 2
        expected = int(np.sum(listed.real > left))
        top = strip_bound(_K_bound(sys, lam, left)) + 1.0
        right = max(top, float(levels[0]) + 1.0)
        try:
            count = count_zeros(lambda z: np.linalg.det(characteristic_matrix(z, sys, lam)),
                                left, right, top, float(sys.tau))
        except CountFailed as exc:
            note = note or str(exc)
            continue
        if count.zeros == expected:
            return {'checked_above': left, 'counted': count.zeros, 'box_top': top,
                    'none_missed': expected == len(listed), 'complete_to': expected,
                    'count_note': count.says()}
        note = note or (f'{count.says()}, where {expected} are listed')
    return {'checked_above': None, 'counted': None, 'none_missed': False, 'complete_to': 0,
            'count_note': note}


def _K_bound(sys: DelaySystem, lam: float, left: float) -> np.ndarray:
    """
    Entrywise bound on |K(s)| for Re s >= ``left``, where M(s) = s I - K(s) (one system).

    Over that half plane |E0(s)| <= E0(left), |E1(s)| <= a E0(left) (|a - v theta| <= a on
    the patch) and |exp(-s tau)| <= exp(-left tau).
    """
    E0, _, ez = kernels(np.asarray(left, dtype=complex), sys.tau, sys.a, sys.v)
    E0, ez = abs(complex(E0)), abs(complex(ez))
    cp = np.abs(sys.cp)
    e1 = np.zeros(5)
    e1[4] = 1.0
    R = np.stack([sys.v * E0 * cp + np.abs(sys.pose0), sys.v * sys.a * E0 * cp +
                  np.abs(sys.pose1), e1, ez * cp + np.abs(sys.rear)])
    rY, rM = np.abs(sys.kY) @ R, np.abs(sys.kM) @ R
    A = sys.A - lam * sys.B[:, None] * pick(DELTA_DOT)[None, :]
    return np.abs(A) + np.abs(sys.bY)[:, None] * rY[None, :] + \
        np.abs(sys.bM)[:, None] * rM[None, :]
