"""Han 2023's per-subject statistics (``subject_statistics``, ``subjects_summary``) on hand-built results
(issue 15).

Oracles: scipy's one-way ANOVA and Tukey HSD on the same first-4 / last-4 operation means, computed here;
the degenerate-data rule (identical or constant groups give p = 1, not NaN); a failed subject excluded with
``None`` statistics and counted; the safety stage's hold counters (sensor and command holds, the first two)
summed over operations.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from aan.metrics.han import subject_statistics, subjects_summary
from aan.sim import SimOptions, TrialSummary
from aan.sim.result import SimulationResult
from aan.sim.safety import COUNTER_NAMES

NAMES = ("cart_err", "u1", "u2", "F_par", "F_perp_abs", "F_perp")
TRIALS = 8
T = 2.0


def _result(err, u1, *, status=None, counters=None):
    """err, u1: (TRIALS, B) per-operation mean Cartesian error and RMS of u1 (u2 = 0)."""
    err, u1 = np.asarray(err, float), np.asarray(u1, float)
    B = err.shape[1]
    summaries = []
    for i in range(TRIALS):
        mean = np.zeros((B, len(NAMES)))
        rms = np.zeros((B, len(NAMES)))
        mean[:, 0] = err[i]
        rms[:, 1] = u1[i]
        summaries.append(TrialSummary(i, NAMES, mean, rms, np.zeros_like(mean), np.zeros((B, 4))))
    rec = {k: np.zeros(B) for k in ("L1", "L2", "gamma", "eta", "clamps_L", "clamps_gamma")}
    opts = SimOptions(dt=0.1, trial_period=T, trials=TRIALS)
    return SimulationResult(names=NAMES, time=np.zeros(0), traces=np.zeros((0, B, 0, len(NAMES))), trace_trials=(),
                            summaries=summaries, records=[rec] * TRIALS,
                            counters=(np.zeros((TRIALS, B, len(COUNTER_NAMES)), dtype=np.int64)
                                      if counters is None else counters),
                            counter_names=COUNTER_NAMES,
                            kernel_status=(np.zeros((TRIALS, B), dtype=np.int64) if status is None else status),
                            samples=np.full((TRIALS, B), opts.steps_per_trial + 1), options=opts)


ERR = np.array([[5.0, 4.0, 4.5, 3.0, 2.0, 1.5, 1.0, 1.25]]).T * 1e-3
U1 = np.array([[2.0, 2.5, 1.0, 3.0, 1.5, 1.0, 0.5, 0.75]]).T


#: a smaller change: the groups differ by less than the last group's values (a relative tolerance would call
#: them the same)
ERR_CLOSE = np.array([[2.0, 2.1, 1.9, 2.05, 1.5, 1.6, 1.4, 1.55]]).T * 1e-3


@pytest.mark.parametrize("err", [ERR, ERR_CLOSE], ids=["large change", "small change"])
def test_first4_last4_means_anova_and_tukey_are_scipys(err):
    row, = subject_statistics(_result(err, U1))
    assert row["subject"] == 1 and row["status"] == "ok"
    for name, x in (("error", err[:, 0]), ("effort", U1[:, 0] ** 2 * T)):
        first, last = x[:4], x[4:]
        assert row[f"{name}_first4"] == pytest.approx(first.mean(), rel=1e-13)
        assert row[f"{name}_last4"] == pytest.approx(last.mean(), rel=1e-13)
        assert row[f"{name}_p_anova"] == pytest.approx(stats.f_oneway(first, last).pvalue, rel=1e-12)
        assert row[f"{name}_p_tukey"] == pytest.approx(stats.tukey_hsd(first, last).pvalue[0, 1], rel=1e-12)
        assert 0.0 < row[f"{name}_p_tukey"] < 0.5   # a real difference, not the degenerate p = 1


def test_first_and_last_groups_are_four_operations_each():
    x = ERR.copy()
    x[3, 0] = 1.0       # only the 4th operation moves: it belongs to the first group (x[:4])
    row, = subject_statistics(_result(x, U1))
    assert row["error_first4"] == pytest.approx(ERR[:3, 0].sum() / 4 + 0.25, rel=1e-12)
    assert row["error_last4"] == pytest.approx(ERR[4:, 0].mean(), rel=1e-12)


@pytest.mark.parametrize("case", ["identical", "both constant", "first constant", "last constant"])
def test_degenerate_groups_give_p_one_only_when_both_are_constant_or_equal(case):
    x = ERR.copy()
    if case == "identical":
        x[4:, 0] = x[:4, 0]
    elif case == "both constant":
        x[:4, 0], x[4:, 0] = 3e-3, 1e-3
    elif case == "first constant":
        x[:4, 0] = 3e-3
    else:
        x[4:, 0] = 1e-3
    row, = subject_statistics(_result(x, U1))
    first, last = x[:4, 0], x[4:, 0]
    if case in ("identical", "both constant"):
        assert row["error_p_anova"] == 1.0 and row["error_p_tukey"] == 1.0
    else:   # one constant group is still a comparison scipy can make
        assert row["error_p_anova"] == pytest.approx(stats.f_oneway(first, last).pvalue, rel=1e-12)
        assert row["error_p_tukey"] == pytest.approx(stats.tukey_hsd(first, last).pvalue[0, 1], rel=1e-12)
        assert row["error_p_tukey"] < 1.0


def test_a_failed_subject_is_excluded_with_null_statistics_and_its_holds_are_counted():
    err = np.c_[ERR, ERR * 2, ERR * 3]
    u1 = np.c_[U1, U1, U1]
    status = np.zeros((TRIALS, 3), dtype=np.int64)
    status[5, 1] = 1                                  # subject 2 diverged in operation 6
    counters = np.zeros((TRIALS, 3, len(COUNTER_NAMES)), dtype=np.int64)
    counters[:, 0, 2:4] = 7                           # subject 1: rate-limit / saturation counts are not holds
    counters[6, 1, 0] = 3                             # subject 2, after its fault: 3 sensor holds
    counters[7, 1, 1] = 2                             # and 2 command holds
    res = _result(err, u1, status=status, counters=counters)
    rows = subject_statistics(res)
    assert [r["subject"] for r in rows] == [1, 2, 3]
    assert rows[0]["status"] == "ok" and rows[0]["holds"] == 0
    bad = rows[1]
    assert bad["status"] == "diverged" and bad["stopped"]["trial"] == 6
    assert all(bad[f"{q}_{k}"] is None for q in ("error", "effort") for k in ("first4", "last4", "p_anova", "p_tukey"))
    assert bad["holds"] == 5 and bad["diverged"] is True
    assert rows[2]["status"] == "ok" and rows[2]["error_first4"] == pytest.approx(3 * ERR[:4, 0].mean())
    summary = subjects_summary({"cohort": (None, res, None)})
    assert summary["subjects_excluded"] == 1 and summary["subjects"] == rows
