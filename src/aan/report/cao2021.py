"""Cao 2021's report section (every ``cao2021/*`` scenario): the Figs. 4–7-style figure and, per run, its
per-trial table beside the paper's values, with the safety stage's events when there were any."""

from __future__ import annotations

from .cells import status_text
from .figures import plot_runs, save_figure


def _fmt_vec(v, nd=3):
    return "–" if v is None else "[" + ", ".join("–" if x is None else f"{x:.{nd}f}" for x in v) + "]"


def _fmt_mat(m, nd=3):
    return "–" if m is None else "[" + "; ".join(", ".join(f"{x:.{nd}f}" for x in row) for row in m) + "]"


def _table(metrics, expected):
    """Per trial: s(T) [rad], mean K [N m/rad], mean τ_i [N m] and w, ours beside the paper's ``expected``
    (``error_end`` per trial, ``stiffness_mean_last`` for the last trial)."""
    lines = ["| trial | s(T) ours | s(T) paper | mean K ours | mean K paper | mean τ_i ours | w |",
             "|---|---|---|---|---|---|---|"]
    n = len(metrics)
    for i, m in enumerate(metrics):
        pe = expected.get("error_end") if expected else None
        paper_e = _fmt_vec(pe[i]) if pe and i < len(pe) else "–"
        pk = expected.get("stiffness_mean_last") if expected else None
        paper_k = _fmt_mat(pk) if (pk and i == n - 1) else "–"
        if m.get("status", "ok") != "ok" or m.get("error_end") is None:
            lines.append(f"| {i + 1} | {status_text(m)} | {paper_e} | – | {paper_k} | – | – |")
            continue
        K = _fmt_mat(m["stiffness_mean"]) if m.get("stiffness_mean") is not None else "–"
        w = "–" if m.get("w") is None else f"{m['w']:.4f}"
        lines.append(f"| {i + 1} | {_fmt_vec(m['error_end'])} | {paper_e} | {K} | {paper_k} | "
                     f"{_fmt_vec(m['interaction_mean'])} | {w} |")
    return "\n".join(lines)


def _safety_line(res) -> str | None:
    """The safety stage's events, diverged trials and failed robots of a run, or ``None`` if there were none."""
    events = res.counters.sum(axis=(0, 1))
    failed = {k: v for k, v in res.summary_counts().items() if k not in ("robots", "ok") and v}
    if events.any() or res.diverged.any() or failed:
        text = (f"Safety stage: {dict(zip(res.counter_names, events.tolist()))}, "
                f"diverged trials: {int(res.diverged.sum())}")
        if failed:
            text += ", failed robots: " + ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in failed.items())
        return text + "."
    return None


def section(sc, vlabel, results, expected, folder, root) -> list[str]:
    """The markdown of one variant (the :attr:`aan.scenarios.Scenario.report` hook); the figure goes to
    ``folder/figure.png``."""
    fig = plot_runs([r for _, r, _ in results], title=f"{sc.id} — {vlabel}")
    lines = [save_figure(fig, folder / "figure.png", root, f"{sc.id} {vlabel}", dpi=110), ""]
    for run, res, metrics in results:
        lines += [f"**{run.label}** (`{run.name}`)", "", _table(metrics, expected.get(run.name, {})), ""]
        safety = _safety_line(res)
        if safety:
            lines += [safety, ""]
    return lines
