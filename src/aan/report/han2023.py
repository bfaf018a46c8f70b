"""Han 2023's report sections: ``han2023/case1``–``case3`` (:func:`case_section`) and ``han2023/subjects``
(:func:`subjects_section`), with their figures."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import MaxNLocator

from ..metrics.han import han_trial_metrics, subject_statistics
from .figures import save_figure


def _finish(fig, ax, title):
    """Every panel gridded with integer operation ticks, and the figure's title."""
    for a in ax:
        a.grid(alpha=0.3)
        a.xaxis.set_major_locator(MaxNLocator(integer=True))
    fig.suptitle(title)
    return fig


def _per_op(m, key, j=None, scale=1.0):
    """One value per operation (NaN for a failed operation), for plotting."""
    out = []
    for r in m:
        v = r.get(key)
        v = v if j is None or v is None else v[j]
        out.append(np.nan if v is None else float(v) * scale)
    return np.array(out)


def _cell(m, fmt, key, j=None, pick=None):
    """A table cell from per-operation rows: ``pick`` (a reducer over the rows, default the only row) of
    ``key``; a failed operation's status instead of a number."""
    bad = next((r for r in m if r.get("status", "ok") != "ok" or r.get(key) is None), None)
    if bad is not None:
        return str(bad.get("status") or "failed").upper().replace("_", " ") + f" (operation {bad['trial']})"
    vals = [r[key] if j is None else r[key][j] for r in m]
    return format((pick or (lambda v: v[0]))(vals), fmt)


def case_figure(m, bounds, title):
    """Figure of one Han case: (a) Cartesian error, (b) robust gain L, (c) forgetting factor γ, (d) the
    interaction evaluation, per operation; dotted lines are the derived bounds."""
    ops = np.arange(1, len(m) + 1)
    fig, axs = plt.subplots(2, 2, figsize=(12, 7.5), constrained_layout=True, sharex=True)
    ax = axs.ravel()
    ax[0].plot(ops, _per_op(m, "cartesian_error_mean", scale=1e3), "o-", label="mean distance, eq. (52)")
    ax[0].plot(ops, _per_op(m, "cartesian_rms", scale=1e3), "s--", label="true RMS")
    ax[0].set(title="(a) Cartesian error per operation", ylabel="Cartesian error ‖p − p_d‖ [mm]")
    ax[0].legend()
    ax[1].plot(ops, _per_op(m, "L", 0), "o-", color="C0", label="L₁ (joint 1)")
    ax[1].plot(ops, _per_op(m, "L", 1), "^:", color="C2", label="L₂ (joint 2)")
    ax[1].axhline(bounds["L_bounds"][1], color="C0", ls=":", lw=0.8, label="derived upper bound")
    ax[1].set(title="(b) robust gain L_i", ylabel="robust gain L_i [N m s/rad]")
    ax[1].legend()
    ax[2].plot(ops, _per_op(m, "gamma"), "s-", color="C1", label="γ_i")
    ax[2].axhline(bounds["gamma_bounds"][0], color="C1", ls=":", lw=0.8, label="derived lower bound")
    ax[2].set(title="(c) forgetting factor γ_i", xlabel="operation", ylabel="forgetting factor γ_i [-]")
    ax[2].legend()
    ax[3].plot(ops, _per_op(m, "r_tangential"), "o-", label="r_i (tangential)")
    ax[3].plot(ops, _per_op(m, "r_vertical"), "s-", label="r_i^vertical")
    ax[3].set(title="(d) interaction evaluation, eqs. (26)–(27)", xlabel="operation",
              ylabel="evaluation factor r_i [N]")
    ax[3].legend()
    return _finish(fig, ax, title)


def case_section(sc, vlabel, results, expected, folder, root) -> list[str]:
    """The markdown of a Han case (the :attr:`aan.scenarios.Scenario.report` hook): its figure
    (``folder/figure.png``), ours beside the paper's ``expected["han"]``, and the derived bounds."""
    (run, res, m), = results
    bounds = run.info["bounds"]
    first, last = m[:4], m[-4:]
    fig = case_figure(m, bounds, " — ".join(x for x in (sc.id, run.label, vlabel) if x))
    b = bounds  # short name for the f-strings below
    paper = expected.get("han", {})
    mean = np.mean
    lines = [save_figure(fig, folder / "figure.png", root, f"han2023 {vlabel}", dpi=110), "",
             "| | ours | paper |", "|---|---|---|",
             f"| mean Cartesian error, first 4 operations [mm] | "
             f"{_cell(first, '.2f', 'cartesian_error_mean', pick=lambda v: mean(v) * 1e3)} | "
             f"{paper.get('first4', '–')} |",
             f"| mean Cartesian error, last 4 operations [mm] | "
             f"{_cell(last, '.2f', 'cartesian_error_mean', pick=lambda v: mean(v) * 1e3)} | "
             f"{paper.get('last4', '–')} |",
             f"| L₁: first → min → last | {_cell(m[:1], '.2f', 'L', 0)} → {_cell(m, '.2f', 'L', 0, min)} → "
             f"{_cell(m[-1:], '.2f', 'L', 0)} | {paper.get('L', '–')} |",
             f"| γ: first → last | {_cell(m[:1], '.2f', 'gamma')} → {_cell(m[-1:], '.2f', 'gamma')} | "
             f"{paper.get('gamma', '–')} |",
             f"| energy per operation, eq. (53), applied command: first 4 / last 4 [N² m² s] | "
             f"{_cell(first, '.2f', 'energy', pick=mean)} / {_cell(last, '.2f', 'energy', pick=mean)} | "
             f"{paper.get('energy', '–')} |",
             f"| clamps (L, γ) | {_cell(m[-1:], 'd', 'clamps_L')}, {_cell(m[-1:], 'd', 'clamps_gamma')} | – |",
             f"| safety events / diverged operations | {int(res.counters.sum())} / {int(res.diverged.sum())} | – |",
             "",
             f"Derived bounds (linearized loop at mid-path, margin {b['margin']} 1/s): effective gain ≤ "
             f"{b['L_eff_max']:.2f}, so L ∈ [{b['L_bounds'][0]:.2f}, {b['L_bounds'][1]:.2f}] with "
             f"γ ∈ [{b['gamma_bounds'][0]:.2f}, {b['gamma_bounds'][1]:.2f}].", ""]
    pick = [0, 1, 2, 4, 8, 16, 40, 80, 120, 160, 200, 239]
    lines += ["| L | " + " | ".join(f"{b['L_grid'][i]:.2f}" for i in pick) + " |",
              "|---|" + "---|" * len(pick),
              "| max Re λ [1/s] | " + " | ".join(f"{b['max_real'][i]:.2f}" for i in pick) + " |", ""]
    return lines


def subjects_figure(per_subject, title):
    """(a) Cartesian error and (b) robot effort per operation, one line per subject (NaN where it failed)."""
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.4), constrained_layout=True)
    for b, m in enumerate(per_subject):
        ops = np.arange(1, len(m) + 1)
        ax[0].plot(ops, _per_op(m, "cartesian_error_mean", scale=1e3), label=f"S{b + 1}")
        ax[1].plot(ops, _per_op(m, "energy"), label=f"S{b + 1}")
    ax[0].set(title="(a) Cartesian error, eq. (52)", xlabel="operation", ylabel="Cartesian error ‖p − p_d‖ [mm]")
    ax[1].set(title="(b) robot effort, eq. (53)", xlabel="operation", ylabel="robot effort J_i [N² m² s]")
    for a in ax:
        a.legend(fontsize=7, ncol=2)
    return _finish(fig, ax, title)


def subjects_section(sc, vlabel, results, expected, folder, root) -> list[str]:
    """The markdown of ``han2023/subjects`` (the :attr:`aan.scenarios.Scenario.report` hook): the cohort's
    figure (``folder/figure.png``), each subject's statistics and the bounds."""
    (run, res, _), = results
    bounds = run.info["bounds"]
    stats_rows = subject_statistics(res)
    fig = subjects_figure([han_trial_metrics(res, robot=b) for b in range(res.batch_size)],
                          f"{sc.id}: {res.batch_size} braced subjects, Cartesian error and robot effort per operation")
    lines = [save_figure(fig, folder / "figure.png", root, "han2023 subjects", dpi=110), "",
             "| subject | error first 4 → last 4 [mm] | p (ANOVA / Tukey) | effort first 4 → last 4 | p (ANOVA / Tukey) "
             "| holds | diverged |", "|---|---|---|---|---|---|---|"]
    for r in stats_rows:
        if r.get("status", "ok") != "ok" or r.get("error_first4") is None:
            st = str(r.get("status") or "failed").upper().replace("_", " ")
            lines.append(f"| {r['subject']} | {st} | – | {st} | – | {r.get('holds', '–')} | "
                         f"{r.get('diverged', '–')} |")
            continue
        lines.append(f"| {r['subject']} | {r['error_first4'] * 1e3:.2f} → {r['error_last4'] * 1e3:.2f} | "
                     f"{r['error_p_anova']:.3g} / {r['error_p_tukey']:.3g} | {r['effort_first4']:.2f} → "
                     f"{r['effort_last4']:.2f} | {r['effort_p_anova']:.3g} / {r['effort_p_tukey']:.3g} | "
                     f"{r['holds']} | {r['diverged']} |")
    lines += ["", f"Bounds (tightest over the subjects): L ∈ [{bounds['L_bounds'][0]:.2f}, "
              f"{bounds['L_bounds'][1]:.2f}], γ ∈ [{bounds['gamma_bounds'][0]:.2f}, "
              f"{bounds['gamma_bounds'][1]:.2f}].", ""]
    return lines
