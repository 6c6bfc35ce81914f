"""Figures (matplotlib, imported only here and only when a plot is asked for: extra `plot`)."""
from __future__ import annotations


def _pyplot():
    try:
        import matplotlib
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise SystemExit("plotting needs matplotlib: pip install -e '.[plot]'") from exc
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def plot_run(run, segs, path) -> None:
    """Two panels, y and delta against time, with the segments of the report marked."""
    plt = _pyplot()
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
                  bbox=dict(boxstyle='round', fc='white', ec='0.7', alpha=0.9))
    for ax in (ax_y, ax_d):
        ax.grid(True, alpha=0.3)
    ax_y.set_title('Recorded run: segments split at parameter changes')
    fig.savefig(path, dpi=120)
    plt.close(fig)
