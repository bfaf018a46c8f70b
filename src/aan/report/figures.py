"""Figures in the style of Cao 2021 Figs. 4–7: (a) s(t), (b) q(t) per trial, (c) mean K per trial.

Several runs share one figure: the first is drawn solid, the second dotted (as
the paper does), colours mark the trial. Up to :data:`LEGEND_TRIALS` trials are named in
the legend; with more, a colour bar gives the trial and the legend only the runs' line styles.
A failed trial (status not ``ok``) is left out of panel (c).
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap, Normalize  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

STYLES = ("-", ":", "--", "-.")
#: up to this many trials each gets a legend entry; beyond it a colour bar
LEGEND_TRIALS = 6
#: trial colours: viridis up to 85 % (the yellow end is hard to see on white)
TRIAL_CMAP = ListedColormap(plt.get_cmap("viridis")(np.linspace(0.0, 0.85, 256)), name="aan_trials")


def _trial_colour(i: int, n: int):
    return TRIAL_CMAP(i / max(n - 1, 1))


def plot_runs(results, *, title: str | None = None, robot: int = 0):
    """One figure with panels (a) s, (b) q, (c) trial-mean K for a list of results."""
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2), constrained_layout=True)
    n_max = max((max(res.n_trials, 1) for res in results), default=1)
    many = n_max > LEGEND_TRIALS
    for r_i, res in enumerate(results):
        style = STYLES[r_i % len(STYLES)]
        label = res.meta.get("label", f"run {r_i + 1}")
        n = max(res.n_trials, 1)
        for i in res.trace_trials:
            col = _trial_colour(i, n_max if many else n)
            axes[0].plot(res.time, res.signal("s1", i, robot), style, color=col, lw=1.2,
                         label=None if many else f"{label}, trial {i + 1}")
            axes[0].plot(res.time, res.signal("s2", i, robot), style, color=col, lw=0.8, alpha=0.6)
            axes[1].plot(res.time, res.signal("q1", i, robot), style, color=col, lw=1.2)
            axes[1].plot(res.time, res.signal("q2", i, robot), style, color=col, lw=0.8, alpha=0.6)
        if all(k in res.names for k in ("K11", "K12", "K21", "K22")):
            trials = np.arange(1, res.n_trials + 1)
            K = res.stat("mean", "K11", "K12", "K21", "K22")[:, robot, :].astype(float)
            valid = getattr(res, "valid", None)
            if valid is not None:
                K[~np.asarray(valid)[:, robot]] = np.nan
            for k, (name, marker) in enumerate(zip(("K11", "K12", "K21", "K22"), "os^v")):
                axes[2].plot(trials, K[:, k], style, marker=marker, markersize=4 if many else 6,
                             label=f"{name} ({label})")
    axes[0].set(title="(a) tracking error s (thick: s1, thin: s2)", xlabel="time in trial [s]", ylabel="s [rad]")
    axes[1].set(title="(b) joint angles (thick: q1, thin: q2)", xlabel="time in trial [s]", ylabel="q [rad]")
    axes[2].set(title="(c) trial-mean stiffness", xlabel="trial", ylabel="mean K [N m/rad]")
    axes[2].xaxis.set_major_locator(MaxNLocator(integer=True))
    if many:
        sm = plt.cm.ScalarMappable(cmap=TRIAL_CMAP, norm=Normalize(vmin=1, vmax=n_max))
        cb = fig.colorbar(sm, ax=list(axes[:2]), location="right", fraction=0.04, pad=0.01)
        cb.set_label("trial")
        cb.locator = MaxNLocator(integer=True)
        cb.update_ticks()
        if len(results) > 1:
            axes[0].legend(handles=[Line2D([], [], color="k", ls=STYLES[r_i % len(STYLES)],
                                           label=res.meta.get("label", f"run {r_i + 1}"))
                                    for r_i, res in enumerate(results)], fontsize=7)
    else:
        axes[0].legend(fontsize=6, ncol=2)
    axes[2].legend(fontsize=6, ncol=2)
    for ax in axes:
        ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    return fig


def save_figure(fig, path, root, alt: str, dpi: int) -> str:
    """Save ``fig`` to ``path`` (a :class:`pathlib.Path` below ``root``) at ``dpi`` dots per inch, release it, and
    return its markdown image link: ``alt`` and the path relative to ``root``."""
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return f"![{alt}]({path.relative_to(root).as_posix()})"


def plot_result(result, *, title: str | None = None, robot: int = 0):
    """The figure of a single :class:`aan.sim.SimulationResult` (Cao 2021 Figs. 4–7 style: s(t), q(t) per trial
    and mean K per trial)."""
    return plot_runs([result], title=title, robot=robot)
