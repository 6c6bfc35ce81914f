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

"""Figures (matplotlib, imported only here and only when a plot is asked for: extra `plot`)."""
from __future__ import annotations

import re

import numpy as np
from shimmy_ros import table


def pyplot():
    try:
        import matplotlib
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise SystemExit("plotting needs matplotlib: pip install -e '.[plot]'") from exc
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def save(fig, path, dpi: int = 120) -> None:
    """
    Write a figure to ``path`` whole or not at all: into a temporary file beside it, renamed.

    A full disk leaves no half-written figure behind (the error goes up as OSError).
    """
    import os
    from pathlib import Path

    import matplotlib.pyplot as plt
    path = Path(path)
    tmp = path.with_name(f'.{path.name}.{os.getpid()}.tmp')
    try:
        fig.savefig(tmp, dpi=dpi, format=path.suffix.lstrip('.').lower() or 'png')
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        tmp.unlink(missing_ok=True)


def plot_run(run, segs, path) -> None:
    """Two panels, y and delta against time, with the segments of the report marked."""
    plt = pyplot()
    fig, (ax_y, ax_d) = plt.subplots(2, 1, sharex=True, figsize=(10, 6), constrained_layout=True)
    ax_y.plot(run.t, run.y, color='tab:red', lw=0.9)
    ax_d.plot(run.t, run.delta, color='tab:blue', lw=0.9)
    ax_y.set_ylabel('king-pin displacement y [m]')
    ax_d.set_ylabel('fork angle $\\delta$ [rad]')
    ax_d.set_xlabel('time from the start of the recording [s]')
    for i, s in enumerate(segs):
        for ax in (ax_y, ax_d):
            if i:
                ax.axvline(s.t_start, color='0.3', ls='--', lw=0.8)
            if i % 2:
                ax.axvspan(s.t_start, s.t_end, color='0.93', zorder=0)
        me = s.measured
        text = (f'k={s.parameters["k"]:g}, $\\lambda$={s.parameters["lambda"]:g}\n'
                + (f'growth {me["growth"]:+.3f} 1/s\n' if me else '')
                + f'model {s.predicted["re"]:+.3f} 1/s')
        ax_d.text(s.t_start + 0.01 * (run.t[-1] - run.t[0] + 1e-9), 0.97, text,
                  transform=ax_d.get_xaxis_transform(), va='top', fontsize=8,
                  bbox={'boxstyle': 'round', 'fc': 'white', 'ec': '0.7', 'alpha': 0.9})
    for ax in (ax_y, ax_d):
        ax.grid(True, alpha=0.3)
    ax_y.set_title('Recorded run: segments split at parameter changes')
    save(fig, path, 120)


#: axis names in mathtext where the parameter table's description is too long for an axis
LABELS = {'k': 'stiffness k', 'v': 'forward speed v', 'sigma': 'relaxation length $\\sigma$',
          'lambda': 'damping gain $\\lambda$', 'm': 'mass m', 'Izz': 'inertia $I_{zz}$',
          'e': 'caster e', 'f': 'offset f', 'C': 'cornering stiffness C'}


def _name(name: str) -> str:
    """Return what an axis calls a parameter: its short label, else the table's description."""
    row = table.BY_NAME.get(name)
    return LABELS.get(name) or (f'{row.description} {name}' if row else name)


def _label(name: str) -> str:
    """Return an axis label: the parameter's name and its unit from the table (mathtext)."""
    row = table.BY_NAME.get(name)
    unit = re.sub(r'\^(\d)', r'$^\1$', row.unit) if row else ''
    return f'{_name(name)} [{unit}]'


def plot_eig(rows, path, subtitle) -> None:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 5), constrained_layout=True)
    re = [r['re'] for r in rows]
    im = [r['im'] for r in rows]
    ax.scatter(re, im, s=50, c=['tab:red' if r > 0 else 'tab:blue' for r in re], zorder=3)
    for r in rows:
        if r['im'] > 0:
            label = f"{r['re']:+.4f}{r['im']:+.4f}i\n{r['freq_hz']:.3f} Hz"
            ax.annotate(label, (r['re'], r['im']), textcoords='offset points', xytext=(6, 4),
                        fontsize=8)
    ax.axvline(0, color='k', lw=0.8)
    ax.axhline(0, color='0.6', lw=0.5)
    ax.set_xlabel('real part [1/s]')
    ax.set_ylabel('imaginary part [rad/s]')
    ax.set_title(f'Eigenvalues of the linearised model\n{subtitle}', fontsize=10)
    ax.grid(True, alpha=0.3)
    save(fig, path, 120)


def plot_sweep(param, values, ev, crossings, path) -> None:
    """Root-locus scatter coloured by the parameter (seed Figs. 7, 11, 12)."""
    import numpy as np
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 5.5), constrained_layout=True)
    colour = np.repeat(values, ev.shape[1])
    z = ev.ravel()
    upper = z.imag >= -1e-9
    sc = ax.scatter(z.real[upper], z.imag[upper], c=colour[upper], cmap='jet', s=14)
    cb = fig.colorbar(sc, ax=ax)
    cb.set_label(_label(param))
    ax.axvline(0, color='k', lw=1.0, label='stability boundary (Re = 0)')
    for c in crossings:
        ax.plot([0], [c.omega], 'k*', ms=12, zorder=4)
        ax.annotate(f'{param} = {c.value:.6g}\n$\\omega$ = {c.omega:.4g} rad/s', (0, c.omega),
                    textcoords='offset points', xytext=(8, -14), fontsize=8)
    ax.set_xlabel('real part [1/s]')
    ax.set_ylabel('imaginary part [rad/s]')
    ax.set_ylim(bottom=0)
    ax.set_title(f'Eigenvalues for various {_name(param)}')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='lower left', fontsize=8)
    save(fig, path, 120)


def plot_compare_tyres(cmp, labels: dict, path, title: str) -> None:
    """Draw the string tyre's growth beside the relaxed tyre's over speed, disagreements shaded."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.8), constrained_layout=True)
    brush = 'brush' in cmp.growth   # the string then beside it, not first
    styles = {'stretched_string': ('tab:green', '-.') if brush else ('k', '-'),
              'relaxed_sigma': ('tab:red', '--'), 'relaxed_sigma_plus_a': ('tab:blue', ':'),
              'brush': ('k', '-'), 'relaxed_a': ('tab:red', '--')}
    for name, growth in cmp.growth.items():
        colour, line = styles.get(name, ('tab:grey', '-'))
        ax.plot(cmp.speeds, growth, color=colour, ls=line, lw=1.6, label=labels[name])
    for i, (lo, hi, _) in enumerate(cmp.disagree):
        ax.axvspan(lo, hi, color='gold', alpha=0.35, lw=0,
                   label='they disagree on stability' if i == 0 else None)
    ax.axhline(0, color='k', lw=0.8)
    ax.set_xlabel('forward speed v [m/s]')
    ax.set_ylabel('growth rate of the rightmost root [1/s]')
    first = 'Brush tyre' if 'brush' in cmp.growth else 'Stretched string'
    ax.set_title(f'{first} against the relaxed tyre ({title})', fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    save(fig, path, 120)


def plot_critical(param, grid, growth, crossings, path) -> None:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5), constrained_layout=True)
    ax.plot(grid, growth, color='tab:blue')
    ax.axhline(0, color='k', lw=0.8)
    for c in crossings:
        ax.axvline(c.value, color='tab:red', ls='--', lw=0.9)
        ax.annotate(f'{c.value:.6g} ({c.direction})', (c.value, 0), textcoords='offset points',
                    xytext=(5, 8), fontsize=8, color='tab:red')
    if grid[0] > 0 and grid[-1] / grid[0] > 20:
        ax.set_xscale('log')
    ax.set_xlabel(_label(param))
    ax.set_ylabel('growth rate of the least-damped mode [1/s]')
    ax.set_title(f'Stability crossings in {_name(param)}')
    ax.grid(True, alpha=0.3)
    save(fig, path, 120)


def plot_nyquist(p, m, path) -> None:
    """Nyquist of T -> delta_dot with the critical point and the crossing (Figs. 16-17)."""
    import numpy as np
    from shimmy_ros.linear.stability import open_loop_response
    plt = pyplot()
    w = np.unique(np.concatenate([np.geomspace(1e-2, 1e4, 20000),
                                  np.linspace(0.5, 2, 4001) * m.omega_crossover]))
    G = open_loop_response(p, w)
    fig, (ax, zoom) = plt.subplots(1, 2, figsize=(12, 5), constrained_layout=True)
    a = m.real_axis_crossing
    for axis in (ax, zoom):
        axis.plot(G.real, G.imag, color='tab:blue', label='$\\omega > 0$')
        axis.plot(G.real, -G.imag, color='tab:blue', ls='--', lw=0.8, label='$\\omega < 0$')
        axis.plot([a], [0], 'o', color='tab:red', ms=7,
                  label=f'crossing a = {a:.5f} at $\\omega$ = {m.omega_crossover:.4f} rad/s')
        axis.plot([-1.0 / m.lambda_critical], [0], 'kx', ms=10,
                  label=f'-1/$\\lambda_c$, $\\lambda_c$ = {m.lambda_critical:.4f} N m s/rad')
        axis.axhline(0, color='0.6', lw=0.5)
        axis.axvline(0, color='0.6', lw=0.5)
        axis.set_xlabel('Re G(j$\\omega$) [rad/(N m s)]')
        axis.set_ylabel('Im G(j$\\omega$) [rad/(N m s)]')
        axis.grid(True, alpha=0.3)
    ax.set_title('Nyquist diagram of the open loop T $\\to$ $\\dot\\delta$')
    span = 0.25 * abs(a)
    zoom.set_xlim(a - span, a + span)
    zoom.set_ylim(-span, span)
    zoom.set_title('zoom: where the locus crosses the negative real axis')
    from matplotlib.ticker import MaxNLocator
    zoom.xaxis.set_major_locator(MaxNLocator(5))
    zoom.legend(fontsize=8, loc='upper left')
    save(fig, path, 120)


def plot_chart(xn, xv, yn, yv, growth, boundary, path) -> None:
    from matplotlib.colors import TwoSlopeNorm
    import numpy as np
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 6), constrained_layout=True)
    lim = max(abs(float(np.min(growth))), abs(float(np.max(growth))), 1e-9)
    norm = TwoSlopeNorm(vmin=-lim, vcenter=0.0, vmax=lim)
    mesh = ax.pcolormesh(xv, yv, growth, cmap='RdBu_r', norm=norm, shading='nearest')
    cb = fig.colorbar(mesh, ax=ax)
    cb.set_label('growth rate of the least-damped mode [1/s] (red: unstable)')
    if boundary:
        bx, by = zip(*boundary)
        ax.plot(bx, by, 'k.', ms=3, label='exact stability boundary (root finding)')
        ax.legend(loc='upper right', fontsize=8)
    ax.set_xlabel(_label(xn))
    ax.set_ylabel(_label(yn))
    ax.set_title('Stability chart')
    save(fig, path, 120)


def plot_response(t, x, p, lam, path) -> None:
    """Draw the seed's two panels: king-pin displacement y and fork angle delta (Figs. 8-19)."""
    plt = pyplot()
    fig, (ax_y, ax_d) = plt.subplots(2, 1, sharex=True, figsize=(9, 6), constrained_layout=True)
    label = f'k = {p.k:g} N/m, v = {p.v:g} m/s, $\\sigma$ = {p.sigma:g} m, $\\lambda$ = {lam:g}'
    ax_y.plot(t, x[:, 0], color='tab:red', label=label)
    ax_d.plot(t, x[:, 2], color='tab:blue', label=label)
    ax_y.set_ylabel('lateral displacement y [m]')
    ax_d.set_ylabel('fork rotation $\\delta$ [rad]')
    ax_d.set_xlabel('time [s]')
    ax_y.set_title('Lateral displacement y vs. time')
    ax_d.set_title('Fork rotation $\\delta$ vs. time')
    for ax in (ax_y, ax_d):
        ax.grid(True, alpha=0.3)
        ax.legend(loc='upper left', fontsize=8)
    save(fig, path, 120)


def plot_identification(fits, path) -> None:
    """Measured and fitted delta(t) and y(t), and their residuals, for each fitted stretch."""
    plt = pyplot()
    fig, axes = plt.subplots(4, 1, sharex=True, figsize=(10, 9), constrained_layout=True)
    ax_d, ax_rd, ax_y, ax_ry = axes
    for i, f in enumerate(fits):
        label = ', '.join(f'{n}={e.value:.4g}' for n, e in f.estimates.items())
        ax_d.plot(f.t, f.measured_delta, '.', color='tab:blue', ms=2,
                  label='measured' if i == 0 else None)
        ax_d.plot(f.t, f.fitted_delta, color='k', lw=0.9, label=f'fit: {label}')
        ax_rd.plot(f.t, f.measured_delta - f.fitted_delta, color='tab:blue', lw=0.6)
        ax_y.plot(f.t, f.measured_y, '.', color='tab:red', ms=2)
        ax_y.plot(f.t, f.fitted_y, color='k', lw=0.9)
        ax_ry.plot(f.t, f.measured_y - f.fitted_y, color='tab:red', lw=0.6)
    ax_d.set_ylabel('fork angle $\\delta$ [rad]')
    ax_rd.set_ylabel('$\\delta$ residual [rad]')
    ax_y.set_ylabel('king-pin displacement y [m]')
    ax_ry.set_ylabel('y residual [m]')
    ax_ry.set_xlabel('time from the start of the recording [s]')
    ax_d.legend(fontsize=8, loc='upper right')
    for ax in axes:
        ax.grid(True, alpha=0.3)
    ax_d.set_title('shimmy identify: the recording and the identified model')
    save(fig, path, 120)


def plot_fold_curves(curves: list, x_name: str, y_name: str, path, subtitle: str) -> None:
    """Draw the fold-of-cycles curves in the (X, Y) plane, each end marked with why it ended."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 5), constrained_layout=True)
    for i, c in enumerate(curves):
        x = [pt.x for pt in c.points]
        y = [pt.y for pt in c.points]
        ax.plot(x, y, '-o', color=f'C{i}', ms=3, lw=1.8, label=f'curve {i + 1}: ends {c.end}')
    ax.set_xlabel(_label(x_name))
    ax.set_ylabel(_label(y_name))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f'Folds of cycles: where a stable and an unstable orbit meet\n{subtitle}',
                 fontsize=10)
    save(fig, path)


def plot_design(d, path, subtitle: str) -> None:
    """Draw the torque limit a damper needs against speed, for a few gains, and the design."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 5), constrained_layout=True)
    for gain, needed in sorted(d.curves.items()):
        mark = ' : the design' if gain == d.lam else ''
        ax.plot(d.speeds, needed, '-o', ms=3, lw=1.6,
                label=f'lambda = {gain:.4g} (nominal rig){mark}')
    if len(d.needed) > 1:
        ax.plot(d.speeds, np.nanmax(d.needed, axis=0), 'k--', lw=1.2,
                label=f'worst of {len(d.needed)} rigs at lambda = {d.lam:.4g}')
    ax.axhline(d.torque_limit, color='tab:red', lw=1.2,
               label=f'designed torque_limit {d.torque_limit:.4g} N m')
    ax.plot(d.worst_speed, d.worst_fold, 'x', color='tab:red', ms=9)
    ax.set_xlabel(_label('v'))
    ax.set_ylabel('torque limit needed (the fold of cycles) [N m]')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f'The torque limit a damper needs, against speed\n{subtitle}', fontsize=10)
    save(fig, path)


def plot_regions(r, path, subtitle: str) -> None:
    """Draw the (X, Y) plane's regions, the Hopf curve, the fold curves and a few thresholds."""
    plt = pyplot()
    from matplotlib.colors import ListedColormap
    kinds = ('safe', 'bistable', 'unstable', 'isolated', 'outside', 'unsearched')
    colours = ('#c7e9c0', '#fdd49e', '#fcae91', '#9e9ac8', '#bdbdbd', '#f7f7f7')
    codes = np.array([[kinds.index(k) for k in row] for row in r.region])
    fig, ax = plt.subplots(figsize=(8, 5.5), constrained_layout=True)
    ax.pcolormesh(r.x, r.y, codes, cmap=ListedColormap(list(colours)),
                  vmin=-0.5, vmax=len(kinds) - 0.5, shading='nearest')
    if r.hopf:
        hx, hy = zip(*sorted(r.hopf))
        ax.plot(hx, hy, 'k-', lw=1.8, label='Hopf curve (straight run loses stability)')
    for i, c in enumerate(r.fold_curves):
        ax.plot([pt.x for pt in c.points], [pt.y for pt in c.points], '--', color='tab:purple',
                lw=1.8, label='fold of cycles (a big orbit is born)' if i == 0 else None)
    for x, y, kick in r.thresholds:
        ax.plot(x, y, 'kx')
        ax.annotate(f'kick {kick:.3g} rad', (x, y), textcoords='offset points', xytext=(4, 4),
                    fontsize=8)
    present = {k for row in r.region for k in row}
    for k, colour in zip(kinds, colours):
        if k in present or k in kinds[:3]:
            ax.plot([], [], 's', color=colour, ms=10, label=k)
    ax.set_xlabel(_label(r.x_name))
    ax.set_ylabel(_label(r.y_name))
    ax.legend(fontsize=8, loc='best')
    scope = 'the search box' if r.search is not None else 'the Hopf branch (not searched)'
    ax.set_title(f'Where the rig is safe: every start of {scope} dies away\n{subtitle}',
                 fontsize=10)
    save(fig, path)


def plot_bifurcation(d, path, subtitle: str) -> None:
    """
    Draw the bifurcation diagram: orbit amplitude against the parameter.

    Stable orbits solid, unstable dashed.

    The straight run (amplitude 0) solid where stable and dashed where not; Hopf points and
    folds of cycles marked.
    """
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 5), constrained_layout=True)
    v, g = d.values, d.growth
    for stable, style in ((True, '-'), (False, '--')):
        zero = np.where((g < 0) == stable, 0.0, np.nan)
        ax.plot(v, zero, style, color='k', lw=1.5)
    for i, b in enumerate(d.branches):
        color = f'C{i}'
        if not b.orbits:
            continue
        born = [b.hopf] if b.hopf else []   # drawn from its Hopf point on, amplitude 0
        val = np.array([h.value for h in born] + [o.value for o in b.orbits])
        amp = np.array([0.0 for _ in born] + [o.amplitude_delta for o in b.orbits])
        st = np.array([b.orbits[0].stable for _ in born] + [o.stable for o in b.orbits])
        for stable, style in ((True, '-'), (False, '--')):
            # each run of equal stability, joined to its neighbour so the line is unbroken
            show = st == stable
            show[1:] |= show[:-1] & (st[1:] != stable)
            ax.plot(val, np.where(show, amp, np.nan), style, color=color, lw=1.8,
                    label=f'branch {i + 1} ({b.start})' if stable == bool(st[0]) else None)
    for h in d.hopfs:
        ax.plot(h.value, 0.0, 'o', color='tab:red', ms=8, zorder=5)
        ax.annotate(f'Hopf ({h.kind})', (h.value, 0.0), textcoords='offset points',
                    xytext=(5, 8), fontsize=8)
    for f in d.folds:
        ax.plot(f.value, f.amplitude_delta, 's', color='tab:purple', ms=7, zorder=5)
        ax.annotate('fold', (f.value, f.amplitude_delta), textcoords='offset points',
                    xytext=(5, -12), fontsize=8)
    ax.set_xlim(d.lo, d.hi)
    ax.set_xlabel(_label(d.param))
    ax.set_ylabel('orbit amplitude max |$\\delta$| [rad]')
    ax.set_title(f'Periodic orbits (stable solid, unstable dashed)\n{subtitle}', fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc='best')
    save(fig, path, 120)


def plot_basin(m, path, subtitle: str) -> None:
    """Draw the basin map: each run's final amplitude, the shimmy and linear boundaries."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 6), constrained_layout=True)
    amp = np.where(np.isfinite(m.amplitude), m.amplitude, np.nan)
    mesh = ax.pcolormesh(m.x, m.y, amp, shading='auto', cmap='magma')
    fig.colorbar(mesh, ax=ax).set_label('final max |$\\delta$| [rad] (blank: left the model)')
    if m.shimmy.any() and not m.shimmy.all():
        ax.contour(m.x, m.y, m.shimmy.astype(float), levels=[0.5], colors='cyan',
                   linewidths=1.8)
    if (m.growth > 0).any() and (m.growth < 0).any():
        ax.contour(m.x, m.y, m.growth, levels=[0.0], colors='white', linestyles='--',
                   linewidths=1.2)
    ax.set_xlabel(_axis_label(m.x_name))
    ax.set_ylabel(_axis_label(m.y_name))
    ax.set_title('Where a kick ends in shimmy (cyan: the boundary; white dashed: the straight '
                 f"run's linear stability limit)\n{subtitle}", fontsize=9)
    save(fig, path, 120)


def _kick_label(name: str) -> str:
    return {'delta0': 'initial fork angle $\\delta_0$ [rad]',
            'delta_dot0': 'initial fork rate $\\dot\\delta_0$ [rad/s]'}[name]


def _axis_label(name: str) -> str:
    return _kick_label(name) if name in ('delta0', 'delta_dot0') else _label(name)


def plot_study_line(name, x, amplitude, shimmy, growth, path, subtitle: str) -> None:
    """Draw a 1-D study: each run's final amplitude against the parameter, shimmy marked."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5), constrained_layout=True)
    amp = np.where(np.isfinite(amplitude), amplitude, np.nan)
    ax.plot(x, amp, color='0.5', lw=1)
    ax.plot(x[shimmy], amp[shimmy], 'o', color='tab:red', ms=3, label='ends in shimmy')
    ax.plot(x[~shimmy], amp[~shimmy], 'o', color='tab:blue', ms=3,
            label='ends at the straight run')
    unstable = growth > 0
    if unstable.any():
        ax.fill_between(x, 0, 1, where=unstable, color='tab:red', alpha=0.08,
                        transform=ax.get_xaxis_transform(), label='linearly unstable')
    ax.set_xlabel(_axis_label(name))
    ax.set_ylabel('final max |$\\delta$| [rad]')
    ax.legend(fontsize=8)
    ax.set_title(subtitle, fontsize=9)
    save(fig, path, 120)


def plot_study_samples(cols: dict, names: list, pair, path, subtitle: str) -> None:
    """Draw a random study: histograms of each varied parameter by outcome, the top pair."""
    plt = pyplot()
    panels = len(names) + 2
    ncol = min(3, panels)
    nrow = -(-panels // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4 * ncol, 3.2 * nrow), constrained_layout=True,
                             squeeze=False)
    axes = axes.ravel()
    shimmy = cols['shimmy']
    amp = cols['amplitude_delta']
    finite = np.isfinite(amp)
    axes[0].hist([amp[finite & ~shimmy], amp[finite & shimmy]], bins=50, stacked=True,
                 color=['tab:blue', 'tab:red'], label=['straight run', 'shimmy'])
    axes[0].set_xlabel('final max |$\\delta$| [rad]')
    axes[0].legend(fontsize=8)
    for ax, n in zip(axes[1:], names):
        ax.hist([cols[n][~shimmy], cols[n][shimmy]], bins=40, stacked=True,
                color=['tab:blue', 'tab:red'])
        ax.set_xlabel(_axis_label(n))
    ax = axes[len(names) + 1]
    if pair:
        xn, yn = pair
        step = max(1, len(shimmy) // 20000)   # at most 20k points drawn
        ax.scatter(cols[xn][::step], cols[yn][::step], s=2, c=np.where(shimmy[::step],
                   'tab:red', 'tab:blue'), alpha=0.5, linewidths=0)
        ax.set_xlabel(_axis_label(xn))
        ax.set_ylabel(_axis_label(yn))
        ax.set_title('the two that matter most (red: shimmy)', fontsize=9)
    for extra in axes[len(names) + 2:]:
        extra.axis('off')
    if not pair:
        ax.axis('off')
    fig.suptitle(subtitle, fontsize=9)
    save(fig, path, 110)
