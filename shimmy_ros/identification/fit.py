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
Identifying the rig's model parameters from a recorded run (pure numpy/scipy; no ROS).

The model is the plant's own (:mod:`shimmy_ros.identification.models`), the problem its
residuals (:mod:`shimmy_ros.identification.problem`). Starts: the linear model's shimmy
eigenvalue matched to the mode measured in the data over a grid from half to twice the
defaults (a plain start from the defaults can lock onto a wrong frequency), compared with
coarse steps and plain least squares; the best refined with the robust loss, then polished
with the fine steps, weighted by that loss. Uncertainty: the covariance from the Jacobian at
the optimum, scaled by the residual (:mod:`shimmy_ros.identification.intervals` carries it
to derived figures).
"""
from __future__ import annotations

import itertools
import math
from typing import Any, Optional, Sequence

import numpy as np
from shimmy_ros.identification.intervals import derived, Z95
from shimmy_ros.identification.models import (EXACT_STEPS, from_theta, LOGARITHMIC, MAX_STEP,
                                              on_plant_grid)
from shimmy_ros.identification.problem import Estimate, Fit, JointProblem, Problem, Stretch
from shimmy_ros.identification.residuals import covariance, Whiteness
from shimmy_ros.linear.linearise import eigenvalues
from shimmy_ros.linear.modes import measure_shimmy
from shimmy_ros.model import parameters
from shimmy_ros.model.parameters import ShimmyParams


#: the relative standard error above which a parameter counts as not separated
SEPARABLE_RSE = 0.05


#: function evaluations from each start, and to refine the best one
COARSE_NFEV, REFINE_NFEV = 12, 40


#: and of the quick fits that compare tyre models
QUICK_NFEV = 20


#: RK4 step [s] while the starts are compared
COARSE_STEP = 0.01


#: the range searched, relative to each parameter's default (Table 1)
BOUNDS = (0.25, 4.0)


#: mean squared scaled residual below which a fit has found the noise floor, and below
#: which a coarse one (biased by its longer steps) is near the optimum
GOOD_CHI2, COARSE_GOOD_CHI2 = 4.0, 50.0


#: residual (in noise units) beyond which the soft-L1 loss treats it as an outlier
F_SCALE = 3.0


#: searches that end this close (relative, in the fit's coordinates) ended at one minimum
SAME_END = 1e-4


#: a median residual this many times F_SCALE: the robust loss sees only outliers
ALL_OUTLIERS = 10.0


#: relative cost change that ends the polish with the fine steps
POLISH_FTOL = 1e-6


def _starts(prob: Problem, defaults: dict, rec: Stretch, n_best: int = 3,
            lam: float = 0.0) -> list:
    """Parameter values to start from: the linear model's mode matched to the measured one."""
    mode = measure_shimmy(rec.t - rec.t[0], rec.delta)
    factors = np.geomspace(0.5, 2.0, 7)
    combos = list(itertools.product(factors, repeat=len(prob.names)))
    if len(combos) > 400:
        rng = np.random.default_rng(0)
        combos = [tuple(rng.choice(factors, len(prob.names))) for _ in range(400)]
    cands = [{n: defaults[n] * f for n, f in zip(prob.names, c)} for c in combos]
    if mode is None or not prob.names:
        return [dict(defaults)]
    target = complex(mode.growth, mode.omega)
    scored = []
    for c in cands:
        values = {**prob.fixed, **c, 'tyre_model': prob.tyre_model}
        try:
            ev = eigenvalues(ShimmyParams(**values), lam)
        except (ValueError, np.linalg.LinAlgError):
            continue
        osc = [e for e in ev if e.imag > 1.0]
        if not osc:
            continue
        best = min(osc, key=lambda e: abs(e - target))
        scored.append((abs(best - target) / abs(target), c))
    scored.sort(key=lambda s: s[0])
    return [c for _, c in scored[:n_best]] or [dict(defaults)]


class _Solver:
    """Least squares on one problem, the parameters kept within BOUNDS x their defaults."""

    def __init__(self, problem: JointProblem, lo: np.ndarray, hi: np.ndarray):
        self.problem, self.lo, self.hi = problem, lo, hi

    def solve(self, theta0, max_nfev: int, loss: str = 'soft_l1', ftol: float = 1e-8, w=1.0):
        # scipy.optimize here, not at the top: its import is most of a second, and every
        # `shimmy identify` that stops at its input (a missing file, a bad option) paid it
        from scipy.optimize import least_squares
        rj = self.problem.residuals_and_jacobian
        theta0 = np.clip(theta0, self.lo + 1e-9, self.hi - 1e-9)
        with np.errstate(over='ignore', invalid='ignore'):
            return least_squares(lambda th: w * rj(th)[0], theta0,
                                 jac=lambda th: np.atleast_2d(w).T * rj(th)[1],
                                 loss=loss, f_scale=F_SCALE, x_scale='jac', max_nfev=max_nfev,
                                 method='trf', bounds=(self.lo, self.hi), ftol=ftol)

    def gauss_newton(self, theta0, w, steps: int):
        """
        Gauss-Newton from near the optimum, weighted by w: at most ``steps`` steps.

        Each step is one evaluation (residuals and Jacobian together); it stops after a step
        that moved no unknown by more than 1e-9 of its scale. Returns what least_squares
        does (x, cost, fun) at the end.
        """
        from scipy.optimize import OptimizeResult
        theta = np.clip(np.asarray(theta0, dtype=float), self.lo, self.hi)
        for _ in range(steps):
            r, J = self.problem.residuals_and_jacobian(theta)
            r, J = w * r, np.atleast_2d(w).T * J
            step = np.linalg.lstsq(J, -r, rcond=None)[0]
            moved = np.clip(theta + step, self.lo, self.hi)
            small = np.all(np.abs(moved - theta) <= 1e-9 * (1.0 + np.abs(theta)))
            theta = moved
            if small:   # at rounding: the last step's error is its square
                break
        r = w * self.problem.residuals_and_jacobian(theta)[0]
        return OptimizeResult(x=theta, cost=0.5 * float(r @ r), fun=r)

    def robust_weights(self, theta) -> np.ndarray:
        """sqrt(rho'(z)) of the soft-L1 loss at theta: an outlier's weight is small."""
        r0 = self.problem.residuals_and_jacobian(theta)[0]
        return (1.0 + (r0 / F_SCALE) ** 2) ** -0.25


def _bounds(names, defaults: dict, n_theta: int) -> tuple:
    """
    Bounds of the unknowns: each parameter within BOUNDS x its default, the rest free.

    Outside them no rig is meant, and RK4 at these steps stops being stable (sigma -> 0 makes
    the tyre lag stiff).
    """
    lo, hi = np.full(n_theta, -np.inf), np.full(n_theta, np.inf)
    for i, name in enumerate(names):
        if name in LOGARITHMIC:
            lo[i] = math.log(defaults[name] * BOUNDS[0])
            hi[i] = math.log(defaults[name] * BOUNDS[1])
        else:
            lo[i], hi[i] = parameters.INFO[name].min, parameters.INFO[name].max
    return lo, hi


def _search_starts(coarse: _Solver, starts: list) -> list:
    """
    Plain least squares from each start, with the coarse steps: the results, best last found.

    Plain, not robust: far from the optimum a robust loss treats every residual as an outlier
    and crawls. A start that lands near the optimum (only the coarse steps' bias left) ends
    the search.
    """
    tried = []
    for start in starts:
        res = coarse.solve(coarse.problem.theta0(start), COARSE_NFEV, 'linear')
        tried.append(res)
        if 2.0 * res.cost / len(res.fun) < COARSE_GOOD_CHI2:
            break
    return tried


def _refine(tried: list, coarse: _Solver, fine: _Solver, nfev: int = REFINE_NFEV,
            tries: int = 0) -> tuple:
    """
    Refine the best start, converged with the coarse steps and then polished with the fine.

    If its residuals are still far above the noise (a wrong minimum), the others too; the
    lowest is kept. The polish is least squares weighted by the robust loss's weights where it
    starts (one reweighting step: a robust loss itself crawls here, 23 evaluations against
    4); from near the optimum a cost change of 1e-6 is a parameter change of well under a
    tenth of its standard error. ``nfev``: evaluations of each solve; ``tries``: at most
    this many starts refined (0: all). Returns (result, weights).
    """
    best: Optional[tuple] = None
    refined: list = []   # the search's ends already refined: one refinement a minimum
    for res in sorted(tried, key=lambda r: r.cost)[:tries or None]:
        if any(np.all(np.abs(res.x - x) <= SAME_END * (1.0 + np.abs(x))) for x in refined):
            continue
        refined.append(res.x)
        near = res if coarse.problem is fine.problem or _all_outliers(res) else \
            coarse.solve(res.x, nfev)
        w = fine.robust_weights(near.x)
        final = fine.solve(near.x, nfev, 'linear', POLISH_FTOL, w)
        if best is None or final.cost < best[0].cost:
            best = (final, w)
        if 2.0 * best[0].cost / len(best[0].fun) < GOOD_CHI2:
            break
    assert best is not None, 'no start to refine'   # every fit has a start
    return best


def _all_outliers(res) -> bool:
    """
    Say if a converged search's residuals are nearly all far past the robust loss's scale.

    There (a noise-free recording: the noise floor is far below the coarse steps' bias) the
    robust loss takes every residual for an outlier and crawls (40 evaluations, no better
    fit): the coarse robust refinement is skipped; the fine polish still reweights.
    """
    return res.status > 0 and float(np.median(np.abs(res.fun))) > ALL_OUTLIERS * F_SCALE


def _covariance(problem: JointProblem, theta, w) -> tuple:
    """
    (covariance of the unknowns, Whiteness) at the optimum, weighted as the fit was.

    The Jacobian's covariance where the residuals are white, Newey-West's where they are
    not (:func:`shimmy_ros.identification.residuals.covariance`), each stretch's delta and y
    residuals two channels on one time base.
    """
    r, J = problem.residuals_and_jacobian(theta)
    r, J = w * r, np.atleast_2d(w).T * J
    stretches, start = [], 0
    for q in problem.parts:
        nb = len(q.t)
        d, y = slice(start, start + nb), slice(start + nb, start + 2 * nb)
        stretches.append([(r[d], J[d], q.floors[0]), (r[y], J[y], q.floors[1])])
        start += 2 * nb
    try:
        return covariance(stretches, problem.n_p)
    except np.linalg.LinAlgError:
        n = J.shape[1]
        return np.full((n, n), np.nan), Whiteness(math.nan, 0, False, 'none')


def _estimates(names, theta, cp: np.ndarray) -> tuple:
    """({name: Estimate}, warnings, correlation) from the log-parameters and their covariance."""
    sd = np.sqrt(np.maximum(np.diag(cp), 0.0))
    with np.errstate(invalid='ignore', divide='ignore'):
        corr = cp / np.outer(sd, sd)
    estimates, warnings = {}, []
    for i, name in enumerate(names):
        value = float(from_theta(name, theta[i]))
        se = value * sd[i] if name in LOGARITHMIC else sd[i]   # d(exp u) = exp(u) du
        estimates[name] = Estimate(value, se, (value - Z95 * se, value + Z95 * se))
        rse = sd[i] if name in LOGARITHMIC else se / max(abs(value), 1.0)
        if not (rse <= SEPARABLE_RSE):
            warnings.append(f'{name}: relative standard error {100 * rse:.1f}% '
                            f'(> {100 * SEPARABLE_RSE:g}%): the data do not pin it down')
    if warnings and len(names) > 1:
        warnings.append('parameters this correlated are told apart by a second run at '
                        'another speed v (or another k), fitted together')
    return estimates, warnings, corr


def _check_moved(problem: JointProblem, best, starts: list) -> None:
    """
    Refuse a fit that never left its start: its figures would be the start, with no error.

    That is a fit whose residuals do not depend on a parameter at all (its Jacobian column is
    zero: no finite residual moves with it), or that ended exactly at one of ``starts`` (the
    fit's own guesses; not a start given as an earlier fit's estimate).
    """
    r, J = problem.residuals_and_jacobian(best.x)
    n_p = problem.n_p
    dead = [problem.names[i] for i in range(n_p) if not np.any(J[:, i])]
    if dead or not np.all(np.isfinite(r)):
        raise ValueError(f'the fit cannot move from its start: the residuals do not depend on '
                         f'{", ".join(dead) or "the parameters"} (no finite sample to fit?)')
    if n_p and any(np.array_equal(best.x[:n_p], problem.theta0(s)[:n_p]) for s in starts):
        raise ValueError('the fit did not move from its start: no estimate')


def _result(problem: JointProblem, best, w, names, fixed: dict, tyre_model: str,
            derive: bool = True) -> Fit:
    """Make the Fit at the optimum: estimates with their intervals, residuals, what follows."""
    theta = best.x
    cov, whiteness = _covariance(problem, theta, w)
    cp = cov[:problem.n_p, :problem.n_p]
    estimates, warnings, corr = _estimates(names, theta, cp)
    p = problem.params(theta[:, None])
    values: dict[str, Any] = {k: (float(np.ravel(v)[0]) if k != 'tyre_model' else v)
                              for k, v in p.as_dict().items()}
    point = ShimmyParams(**values)
    t_all, my, fy, md, fd = problem.fitted(theta)
    out = Fit(tyre_model=tyre_model, estimates=estimates, fixed=fixed, correlation=corr,
              names=names, rms_residual={'delta': float(np.sqrt(np.mean((fd - md) ** 2))),
                                         'y': float(np.sqrt(np.mean((fy - my) ** 2)))},
              cost=float(best.cost), params=point, n_residuals=len(best.fun),
              n_unknowns=problem.n_theta, x0=list(theta[problem.n_p:problem.n_p + problem.n_dyn]),
              covariance=cp, warnings=warnings, t=t_all, fitted_y=fy,
              fitted_delta=fd, measured_y=my, measured_delta=md)
    out.derived = derived(point, names, cp) if derive else {}
    out.whiteness = whiteness
    return out


def fit(rec: Stretch | Sequence[Stretch], names: Sequence[str], fixed: dict,
        tyre_model: str = 'relaxed',
        starts: Optional[list] = None, lam: float = 0.0,
        plant_dt: Optional[float] = None, derive: bool = True, quick: bool = False) -> Fit:
    """
    Least-squares estimate of ``names`` (the rest from ``fixed``) from a recording.

    ``rec``: a :class:`Stretch`, or a list of them (stretches of one rig, fitted together:
    the parameters shared, each stretch with its own initial state and offsets). ``lam``: the
    damping gain the (first) recorded torque came from (0: open loop), for matching the
    starts' linear model to the measured mode; the fit itself uses the recorded torque.
    ``plant_dt``: the rig's physics step [s] where the recording says it; samples on its
    grid are then fitted last with the plant's own integrator at that step (the model the
    rig ran, to the last digit), not RK4's approximation of it. ``derive``: work out what
    follows from the estimate (eigenvalues, critical gains, with intervals: a second or so).
    ``starts``: [{name: value}] to search from (an earlier fit's estimate; default: the
    fit's own guesses from the measured mode). ``quick``: a fit for comparing models (one
    start refined, QUICK_NFEV evaluations a solve): a model that fits clearly better shows
    it already, and a wrong one costs little.
    """
    recs = [rec] if isinstance(rec, Stretch) else list(rec)
    names = list(names)
    defaults = ShimmyParams().as_dict()
    fixed = {k: v for k, v in {**defaults, **fixed}.items()
             if k not in names and k != 'tyre_model'}
    fine = JointProblem([Problem(r, names, fixed, tyre_model) for r in recs])
    if fine.m < 6 * fine.n_theta:
        raise ValueError(f'{fine.m // 2} samples (at most one per {MAX_STEP * 1e3:g} ms) are '
                         f'too few to fit {fine.n_theta} unknowns')
    # the starts are told apart with coarser steps (a quarter of the cost, a bias of ~2%
    # that the refinement removes)
    coarse = JointProblem([Problem(r, names, fixed, tyre_model, COARSE_STEP) for r in recs])
    if coarse.m < 6 * coarse.n_theta:
        coarse = fine
    string = _at_the_plants_step(recs, names, fixed, tyre_model, plant_dt)
    if string is not None:
        fine = coarse = string
    lo, hi = _bounds(names, defaults, fine.n_theta)
    longest = max(range(len(recs)), key=lambda i: recs[i].t[-1] - recs[i].t[0])
    # a start given is an earlier fit's estimate (identify's auto: the quick fit of the
    # chosen tyre); one that is already the optimum is the answer, not a fit that never moved
    own_starts = not starts
    starts = starts or _starts(fine.parts[longest], {**defaults, **fixed}, recs[longest],
                               lam=lam)
    starts = [{**defaults, **s} for s in starts]
    tried = _search_starts(_Solver(coarse, lo, hi), starts)
    best, w = _refine(tried, _Solver(coarse, lo, hi), _Solver(fine, lo, hi),
                      QUICK_NFEV if quick else REFINE_NFEV, 1 if quick else 0)
    _check_moved(fine, best, starts if own_starts else [])
    if plant_dt and all(on_plant_grid(r.t, plant_dt) for r in recs):
        exact = JointProblem([Problem(r, names, fixed, tyre_model, plant_dt=plant_dt)
                              for r in recs])
        solver = _Solver(exact, lo, hi)
        w = solver.robust_weights(best.x)
        best = solver.gauss_newton(best.x, w, EXACT_STEPS)
        out = _result(exact, best, w, names, fixed, tyre_model, derive)
        out.exact = True
        return out
    return _result(fine, best, w, names, fixed, tyre_model, derive)


def _at_the_plants_step(recs: list, names: list, fixed: dict, tyre_model: str,
                        plant_dt: Optional[float]) -> Optional[JointProblem]:
    """
    Return the string tyre's problem at the plant's step (the recording's, else the default).

    None for the other tyres, or samples off the plant's grid. The patch remembers the road
    a step apart: at the fine problem's 5 ms a run at the true k was 0.026 rad off the
    plant's (3e-5 at its step) and k = 40000 was fitted as 59985, 95% [47680, 72291].
    """
    step = plant_dt or parameters.STEP
    if tyre_model not in parameters.STRING_TYRES or \
            not all(on_plant_grid(r.t, step) for r in recs):
        return None
    return JointProblem([Problem(r, names, fixed, tyre_model, plant_dt=step) for r in recs])


def bic(f: Fit) -> float:
    """Bayesian information criterion of a fit: lower is better, fewer unknowns preferred."""
    return 2.0 * f.cost + f.n_unknowns * math.log(max(2, f.n_residuals))
