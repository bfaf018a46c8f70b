"""Mutation-driven tests of aan.metrics.xu (issue 15): hand-computed values and documented contracts."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from aan._validate import ConfigError
from aan.metrics.xu import energy_per_unit_distance, normalized_emg, rmse


def test_one_sample_signals_are_valid():
    # eqs. (24), (25) need no minimum length: one sample is a valid (if short) record
    assert rmse([1.0], [0.5]) == pytest.approx(0.5)
    assert energy_per_unit_distance([2.0], [-0.5]) == pytest.approx(2.0)
    np.testing.assert_allclose(rmse([[1.0], [3.0]], [[0.0], [1.0]]), [1.0, 2.0])


def test_epud_without_deformation_is_zero_without_a_warning():
    # the 0/0 of eq. (24) is defined as 0: no NaN, and no "invalid value" warning on the way
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = energy_per_unit_distance([[3.0, -1.0, 2.0], [1.0, 2.0, 4.0]], [[0.0, 0.0, 0.0], [0.5, 0.0, -0.25]])
    # row 2 by hand: (|1·0.5| + |4·(−0.25)|) / (0.5 + 0.25) = 1.5 / 0.75
    np.testing.assert_array_equal(out[0], 0.0)
    assert out[1] == pytest.approx(2.0, rel=1e-15)


def test_normalized_emg_accepts_a_single_channel_joint():
    env = np.array([[0.2, 0.4], [0.3, 0.5], [1.0, 1.0]])       # trial means 0.3, 0.4, 1.0
    # ratios to MVC: 0.3/0.6 = 0.5, 0.4/0.8 = 0.5, 1.0/4.0 = 0.25
    out = normalized_emg(env, [0.6, 0.8, 4.0], [[2], [0, 1]])
    np.testing.assert_allclose(out, [0.25, 0.5], rtol=1e-14)
    named = normalized_emg(env, [0.6, 0.5, 4.0], {"knee": [1]})
    assert named["knee"] == pytest.approx(0.8)


@pytest.mark.parametrize("bad", [[0.0, 1.0], [0.5], [[0, 1]], np.array([1.0])])
def test_normalized_emg_rejects_non_integer_or_non_vector_indices(bad):
    with pytest.raises(ConfigError, match="integer channel indices"):
        normalized_emg(np.ones((2, 10)), [1.0, 1.0], [bad])


# ---------------------------------------------------------------- xu_trial_metrics / table1_summary
# A stand-in for a run's result with the attributes these two functions read: hand-set summaries
# and traces, so every reported number is known.

class _Summary:
    def __init__(self, values):
        self.values = values          # {(stat, name): value of robot 0}

    def get(self, stat, *names):
        return np.array([[self.values[(stat, n)] for n in names], [np.nan] * len(names)])


class _Options:
    dt = 0.001
    record_every = 10


class _Result:
    def __init__(self, emg=None):
        self.options = _Options()
        self.meta = {} if emg is None else {"normalized_emg": emg}
        t = np.arange(201) * 0.01            # the recorded trace: 2 s at dt · record_every = 10 ms
        s = t / 2.0
        self._qd = {("qd_des1", 0): 0.4 * (10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5),
                    ("qd_des2", 0): 0.3 + 0.2 * np.sin(np.pi * t)}
        v0 = {("rms", "qt1"): 0.02, ("rms", "qt2"): 0.03, ("mean", "abs_qt1"): 0.015,
              ("mean", "abs_qt2"): 0.025, ("mean", "abs_tau_h1"): 1.5, ("mean", "abs_tau_h2"): 2.5,
              ("mean", "epud_num1"): 0.06, ("mean", "epud_num2"): 0.0,
              ("mean", "abs_dd1"): 0.02, ("mean", "abs_dd2"): 0.0}
        v1 = {**v0, ("mean", "epud_num2"): 0.01, ("mean", "abs_dd2"): 0.04}
        self.summaries = [_Summary(v0), _Summary(v1)]
        self.trace_trials = [0]
        self.valid = np.array([[True, False], [True, True]])
        self.records = [{"KD1": np.array([4.5, 0.0]), "omega2": np.array([0.25, 0.0])}, {}]
        self.diverged = np.array([[False, True], [True, False]])
        self.counters = np.array([[2, 1], [0, 0]])
        self.robot_valid = np.array([True])

    def signal(self, name, i):
        return self._qd[(name, i)]


def test_xu_trial_metrics_reports_the_summaries_in_the_papers_terms():
    from aan.metrics.xu import dimensionless_squared_jerk, xu_trial_metrics

    res = _Result(emg=[[0.2, 0.3], [0.4, 0.5]])
    m0, m1 = xu_trial_metrics(res)
    assert m0["trial"] == 1 and m1["trial"] == 2
    assert m0["rmse"] == [0.02, 0.03]
    assert m0["error_mean"] == [0.015, 0.025] and m0["interaction_mean"] == [1.5, 2.5]
    # eq. (24) from task means: 0.06 / 0.02 = 3; no deformation on joint 2 → 0
    assert m0["epud"] == pytest.approx([3.0, 0.0]) and m1["epud"] == pytest.approx([3.0, 0.25])
    # DSJ of the recorded desired trace at 10 ms: joint 1 is a minimum-jerk movement (720 + O(h²))
    qd = np.stack([res.signal("qd_des1", 0), res.signal("qd_des2", 0)])
    assert m0["dsj"] == pytest.approx(dimensionless_squared_jerk(qd, 0.01).tolist(), rel=1e-12)
    assert m0["dsj"][0] == pytest.approx(720.0 + 7200.0 / 200 ** 2, rel=1e-4)
    assert m1["dsj"] is None                              # task 2 not traced
    assert m0["KD1"] == 4.5 and m0["omega2"] == 0.25 and "KD2" not in m0 and "KD1" not in m1
    assert m0["normalized_emg"] == [0.2, 0.3] and m1["normalized_emg"] == [0.4, 0.5]
    assert m0["diverged"] is True and m1["diverged"] is True
    assert m0["safety_events"] == 3 and m1["safety_events"] == 0
    assert xu_trial_metrics(_Result())[0]["normalized_emg"] is None


def test_xu_trial_metrics_has_no_dsj_for_a_failed_traced_task():
    from aan.metrics.xu import xu_trial_metrics

    res = _Result()
    res.valid = np.array([[False, True], [True, True]])
    assert xu_trial_metrics(res)[0]["dsj"] is None


def test_table1_summary_means_over_runs_and_excludes_failed_runs():
    from types import SimpleNamespace

    from aan.metrics.xu import table1_summary

    def run(method):
        return SimpleNamespace(meta={"method": method})

    ok, bad = SimpleNamespace(robot_valid=np.array([True])), SimpleNamespace(robot_valid=np.array([False]))
    m = lambda d, e, r, n: {"dsj": d, "epud": e, "rmse": r, "normalized_emg": n}   # noqa: E731
    results = {
        "a1": (run("aan"), ok, [m([10.0, 20.0], [1.0, 2.0], [0.1, 0.2], None), m([30.0, 40.0], [3.0, 4.0], [0.3, 0.4], None)]),
        "a2": (run("aan"), ok, [m(None, [5.0, 6.0], [0.5, 0.6], [0.2, 0.4])]),
        "a3": (run("aan"), bad, [m([1e6, 1e6], [1e6, 1e6], [1e6, 1e6], [1e6, 1e6])]),
        "b1": (run("fixed"), bad, [m([1.0, 1.0], [1.0, 1.0], [1.0, 1.0], None)]),
    }
    out = table1_summary(results)
    aan = out["methods"]["aan"]
    assert aan["dsj"] == pytest.approx([20.0, 30.0])
    assert aan["epud"] == pytest.approx([3.0, 4.0])
    assert aan["rmse"] == pytest.approx([0.3, 0.4])
    assert aan["normalized_emg"] == pytest.approx([0.2, 0.4])
    assert out["methods"]["fixed"] == {}
    assert out["runs_excluded"] == {"aan": 1, "fixed": 1}


def test_one_dimensional_input_gives_a_python_float():
    # module contract: "one value per leading index (a float for 1-D input)" — a plain float (JSON-ready),
    # not a 0-d array nor a numpy scalar
    import json

    from aan.metrics.xu import dimensionless_squared_jerk

    t = np.linspace(0.0, 1.0, 101)
    values = [energy_per_unit_distance([1.0, -2.0], [0.5, 0.5]), rmse([1.0, 2.0], [0.0, 0.0]),
              dimensionless_squared_jerk(np.sin(3 * t), 0.01),
              normalized_emg(np.ones((2, 5)), [2.0, 4.0], {"hip": [0, 1]})["hip"]]
    assert [type(v) for v in values] == [float] * 4
    assert values[0] == 1.5 and values[1] == pytest.approx(math.sqrt(2.5)) and values[3] == 0.375
    json.dumps(values)
