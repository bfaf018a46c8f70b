"""Report figures: named axes with units, integer trial/task ticks, readable with many trials."""

import re

import matplotlib.pyplot as plt
import numpy as np
import pytest

from aan.report.figures import LEGEND_TRIALS, plot_runs
from aan.scenarios import get
from aan.report.han2023 import case_figure, subjects_figure
from aan.report.xu2023 import gain_figure

#: a quantity then its unit in brackets, e.g. "Cartesian error ‖p − p_d‖ [mm]" (not just "[mm]")
NAMED = re.compile(r"^\w.*\S \[[^\]]+\]$")


def _visible_ticks(ax, axis="x"):
    ax.figure.canvas.draw()
    lo, hi = sorted(ax.get_xlim() if axis == "x" else ax.get_ylim())
    ticks = ax.get_xticks() if axis == "x" else ax.get_yticks()
    return [t for t in ticks if lo <= t <= hi]


@pytest.fixture(scope="module")
def short_runs():
    """cao2021/3.1 with many short trials, and two runs (w = 0.4 and 0.6) with few."""
    sc = get("cao2021/3.1")
    many, = [r.execute() for r in sc.runs({"trials": 9, "trial_period": 0.5})]
    two = [r.execute() for w in (0.4, 0.6) for r in sc.runs({"trials": 3, "trial_period": 0.5,
                                                             "interaction_factor": w})]
    return many, two


def _trial_labels(ax):
    leg = ax.get_legend()
    return [] if leg is None else [t.get_text() for t in leg.get_texts()]


def test_many_trials_get_a_colour_bar_instead_of_a_legend_entry_each(short_runs):
    many, two = short_runs
    assert many.n_trials > LEGEND_TRIALS
    fig = plot_runs([many], title="many")
    try:
        assert len(fig.axes) == 4, "three panels and a colour bar"
        cbar = fig.axes[3]
        assert cbar.get_ylabel() == "trial"
        ticks = _visible_ticks(cbar, "y")
        assert ticks and all(t == round(t) for t in ticks) and min(ticks) >= 1 and max(ticks) <= many.n_trials
        assert not any("trial" in t for t in _trial_labels(fig.axes[0]))
    finally:
        plt.close(fig)


def test_few_trials_keep_one_legend_entry_per_trial(short_runs):
    _, two = short_runs
    fig = plot_runs(two, title="few")
    try:
        assert len(fig.axes) == 3
        labels = _trial_labels(fig.axes[0])
        assert len(labels) == 2 * 3 and all("trial" in t for t in labels)
    finally:
        plt.close(fig)


def test_many_trials_of_two_runs_name_the_runs_by_line_style(short_runs):
    many, _ = short_runs
    fig = plot_runs([many, many], title="two")
    try:
        assert len(_trial_labels(fig.axes[0])) == 2
    finally:
        plt.close(fig)


def _han_rows(n):
    return [{"trial": i + 1, "status": "ok" if i != 3 else "diverged",
             "cartesian_error_mean": None if i == 3 else 0.03 - 0.0005 * i, "cartesian_rms": None if i == 3 else 0.035,
             "L": None if i == 3 else [2.0 + 0.1 * i, 2.0 + 0.1 * i], "gamma": None if i == 3 else -0.02 * i,
             "r_tangential": None if i == 3 else -1.0, "r_vertical": None if i == 3 else 1.5,
             "energy": None if i == 3 else 20.0} for i in range(n)]


def test_han_case_figure_names_each_quantity_and_separates_L_and_gamma():
    fig = case_figure(_han_rows(12), {"L_bounds": (0.5, 4.18), "gamma_bounds": (-0.5, 0.99)}, "han2023/case1 — x")
    try:
        axes = fig.axes
        assert fig._suptitle is not None and "han2023/case1" in fig._suptitle.get_text()
        for ax in axes:
            assert NAMED.match(ax.get_ylabel()), ax.get_ylabel()
        which = {ln.get_label(): ax for ax in axes for ln in ax.get_lines()}
        L_ax = next(ax for lab, ax in which.items() if lab.startswith("L₁"))
        g_ax = next(ax for lab, ax in which.items() if lab.startswith("γ"))
        assert L_ax is not g_ax
        assert "[N m s/rad]" in L_ax.get_ylabel() and "γ" in g_ax.get_ylabel()
        # the failed operation is a gap, not a crash or a zero
        err = next(ln for ln in axes[0].get_lines() if "eq. (52)" in ln.get_label()).get_ydata()
        assert np.isnan(err[3]) and np.isfinite(err[2])
        assert all(t == round(t) for t in _visible_ticks(axes[2]))
    finally:
        plt.close(fig)


def test_han_subjects_figure_has_a_title_and_named_axes():
    fig = subjects_figure([_han_rows(8), _han_rows(8)], "han2023/subjects: 2 braced subjects")
    try:
        assert fig._suptitle.get_text().startswith("han2023/subjects")
        for ax in fig.axes:
            assert NAMED.match(ax.get_ylabel()), ax.get_ylabel()
    finally:
        plt.close(fig)


def test_xu_gain_figure_has_integer_task_ticks_and_the_scenario_id():
    metrics = [{"trial": i + 1, "interaction_mean": [1.0 + i, 0.5], "KD1": 20.0 - i, "KD2": 19.0,
                "error_mean": [0.05, 0.02]} for i in range(5)]
    metrics[2] = {"trial": 3, "status": "diverged", "interaction_mean": None, "KD1": None, "KD2": None,
                  "error_mean": None}
    fig = gain_figure(metrics, "xu2023/gain-adaptation")
    try:
        assert "xu2023/gain-adaptation" in fig._suptitle.get_text()
        ticks = _visible_ticks(fig.axes[2])
        assert ticks and all(t == round(t) for t in ticks)
        for ax in fig.axes:
            assert NAMED.match(ax.get_ylabel()), ax.get_ylabel()
    finally:
        plt.close(fig)
