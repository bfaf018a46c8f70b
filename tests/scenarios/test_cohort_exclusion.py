"""Cohort statistics exclude robots that failed and count them (trustworthy runs).

Oracle: the robots of a batch are independent, so the statistics of the others are the same as in
the run where none failed, to the last bit; the failed one has no numbers.
"""

from types import SimpleNamespace

import numpy as np

from aan.controllers import CaoController, FixedFactor
from aan.patients import ConstantTorque
from aan.robots import Arm2
from aan.scenarios import get
from aan.sim import SafetyConfig, SimOptions, simulate
from aan.trajectories import Setpoint


def test_han_subjects_exclude_a_failed_subject():
    from aan.metrics.han import subject_statistics, subjects_summary

    sc = get("han2023/subjects")
    run, = sc.runs({"operations": 8})
    clean = subject_statistics(run.execute())
    q0 = np.array(run.q0, dtype=float).copy()
    q0[2] = [1e308, 1e308]  # subject 3 starts far outside the workspace
    run.q0 = q0
    res = run.execute()
    rows = subject_statistics(res)
    assert rows[2]["status"] in ("diverged", "out_of_workspace") and rows[2]["stopped"]["trial"] == 1
    assert all(rows[2][k] is None for k in ("error_first4", "error_last4", "effort_p_anova", "error_p_tukey"))
    for i in (0, 1, 3, 4, 5, 6, 7):
        assert rows[i] == clean[i]
    summary = subjects_summary({"subjects": (run, res, [])})
    assert summary["subjects_excluded"] == 1


def test_xu_table1_means_skip_a_failed_run():
    """table1_summary averages per declared method over runs; a failed run (here a real one that ran away) is
    left out of the means and counted."""
    from aan.metrics.xu import table1_summary

    opt = SimOptions(trial_period=1.0, trials=1)
    args = (Arm2(), ConstantTorque([10.0, 0.0]), Setpoint([1.0, 0.0]), CaoController(factor=FixedFactor(0.4)))
    good = simulate(*args, q0=[3.0, 2.0], qd0=[1.0, 0.0], options=opt, safety=SafetyConfig())
    bad = simulate(*args, q0=[1e308, 1e308], qd0=[1.0, 0.0], options=opt, safety=SafetyConfig())
    assert good.robot_valid.all() and not bad.robot_valid.any()

    def m(x):
        return [{"trial": 1, "rmse": [x, 2 * x], "dsj": [x, x], "epud": [x, x], "normalized_emg": [x, x]}]

    # the method is what each run declares (run.meta["method"]), not read from its name
    proposed, admittance = (SimpleNamespace(meta={"method": k}) for k in ("proposed", "admittance"))
    results = {"a": (proposed, good, m(1.0)), "b": (proposed, good, m(3.0)),
               "c": (proposed, bad, m(1000.0)), "d": (admittance, good, m(5.0))}
    s = table1_summary(results)
    assert s["methods"]["proposed"]["rmse"] == [2.0, 4.0]  # mean of 1 and 3; the failed 1000 is out
    assert s["methods"]["admittance"]["rmse"] == [5.0, 10.0]
    assert s["runs_excluded"] == {"proposed": 1, "admittance": 0}
