"""Xu 2023 scenarios: fast subsets of each (the full reproductions are marked slow)."""

import numpy as np
import pytest

from aan.scenarios import get


def execute(sid, **overrides):
    sc = get(sid)
    out = []
    for run in sc.runs(overrides):
        res = run.execute()
        out.append((run, res, sc.trial_metrics(res)))
    return out


@pytest.fixture(scope="module")
def subject1():
    # every sample recorded: the metrics' oracle below re-evaluates them from the traces
    return execute("xu2023/subject1", participation="[0.5, 0.5]", cycles=2, record_every=1)


def test_subject_run_is_stable_and_tracks_within_e_star(subject1):
    """The per-task metrics against an independent evaluation of the recorded traces.

    * EPUD, eq. (24): Σ_j |τ_h(t_j) Φ(t_j)| / Σ_j |Φ(t_j)| per joint, Φ = q_d − q_d* the deformation, from the
      recorded subject torque τ_h and deformation Φ over every step: matched to 1e-9 (summation order only);
    * DSJ, eq. (23): :func:`aan.metrics.xu.dimensionless_squared_jerk` of the recorded *desired* trajectory q_d
      (q_d = q_d* + Φ, checked against the reference here), at the recorded sample spacing;
    * mean |q − q_d| ≤ e* at both joints, recomputed from the recorded q and q_d.
    """
    from aan.metrics.xu import dimensionless_squared_jerk

    run, res, metrics = subject1[0]
    assert not res.diverged.any() and res.counters.sum() == 0
    assert run.options.record_every == 1 and len(res.time) == run.options.steps_per_trial + 1
    t = res.time
    q_ref = run.reference.joint(t)[0].T  # q_d*, (joints, samples)
    for i, m in enumerate(metrics):
        assert m["status"] == "ok"
        tau = np.stack([res.signal(f"tau_h{j}", i) for j in (1, 2)])
        phi = np.stack([res.signal(f"phi{j}", i) for j in (1, 2)])
        qd = np.stack([res.signal(f"qd_des{j}", i) for j in (1, 2)])
        q = np.stack([res.signal(f"q{j}", i) for j in (1, 2)])
        np.testing.assert_allclose(qd - phi, q_ref, rtol=0, atol=1e-12)  # q_d = q_d* + Φ
        assert np.all(np.abs(phi).sum(axis=1) > 0)  # the task was deformed at both joints: EPUD is a ratio
        epud = np.abs(tau * phi).sum(axis=1) / np.abs(phi).sum(axis=1)
        np.testing.assert_allclose(m["epud"], epud, rtol=1e-9)
        # EPUD is not a plain mean of |τ_h| (it weights by the deformation): the check can tell them apart
        assert np.all(np.abs(epud - np.abs(tau).mean(axis=1)) > 0.01 * epud)
        dsj = dimensionless_squared_jerk(qd, res.options.dt * res.options.record_every)
        np.testing.assert_allclose(m["dsj"], dsj, rtol=1e-12)
        # the desired trajectory's DSJ, not the reference's or the measured one's
        for other in (q_ref, q):
            assert np.all(np.abs(dimensionless_squared_jerk(other, res.options.dt) / dsj - 1) > 1e-3)
        err = np.abs(q - qd).mean(axis=1)
        np.testing.assert_allclose(m["error_mean"], err, rtol=1e-9)
        assert np.all(err <= run.meta["e_star"])


def test_emg_estimate_follows_the_subjects_torque(subject1):
    """τ̂_h (calibrated EMG model, causal chain) against the subject's true muscle torque τ_h.

    Oracle: the subject's own torque, which the controller does not measure. τ_h includes the passive joint
    moment, which the model knows exactly (the subject's own, as measured by moving the relaxed leg); the
    error below is therefore the muscles' part alone. Over both joints it stays within 30 % of τ_h (the
    calibration's own error is ~10 %; the causal chain adds ~40 ms of lag). The hip torque is followed
    closely. The knee torque is small (~1 N m RMS) and comes largely from biarticular muscles (rectus
    femoris, hamstrings) whose forces differ from the model's by up to ±15 % each, which the single α cannot
    correct, so its correlation is lower (~0.67).
    """
    run, res, _ = subject1[0]
    cal = run.meta["calibration"]
    assert cal["rel_error"] < 0.3
    th = np.stack([res.signal(f"tau_h{j}", 1) for j in (1, 2)])
    est = np.stack([res.signal(f"tau_hat{j}", 1) for j in (1, 2)])
    assert np.sqrt(np.mean((est - th) ** 2)) < 0.3 * np.sqrt(np.mean(th ** 2))
    assert np.corrcoef(th[0], est[0])[0, 1] > 0.9
    assert np.corrcoef(th[1], est[1])[0, 1] > 0.5


def test_deformation_happens_and_returns_to_the_reference(subject1):
    run, res, _ = subject1[0]
    phi = np.stack([res.signal("phi1", 1), res.signal("phi2", 1)])
    assert np.max(np.abs(phi)) > 1e-3           # the subject's torque deforms the task
    assert np.max(np.abs(phi[:, -5:])) < 1e-9   # and the task ends on the reference (straddling window undeformed)


def test_gain_adaptation_lowers_KD_after_a_rise_and_raises_it_after_a_fall():
    (run, res, metrics), = execute("xu2023/gain-adaptation", participation="[0.3, 0.6, 0.3, 0.3]")
    KD = np.array([[m["KD1"], m["KD2"]] for m in metrics])
    assert np.all(KD[2] < KD[1])        # effort rose in task 2 → K_D of task 3 falls
    assert np.all(KD[3] > KD[2])        # effort fell in task 3 → K_D of task 4 rises
    assert np.all(KD > 0)
    for m in metrics:
        assert all(e <= run.meta["e_star"] for e in m["error_mean"])


@pytest.mark.slow  # ~90 s (three EMG calibrations and two more kernel compiles); the registry test runs table1 fast
def test_table1_json_contract_and_orderings():
    """`aan run xu2023/table1 --json` (one task per subject, one repetition): the methods object,
    finite values, and the orderings the report states (smoothness and compliance)."""
    import json

    from typer.testing import CliRunner

    from aan.cli import app

    res = CliRunner().invoke(app, ["run", "xu2023/table1", "--json", "--set", "repetitions=1",
                                   "--set", "participation=[0.5]", "--set", "cycles=2"])
    assert res.exit_code == 0, res.output
    payload = json.loads(res.stdout)
    methods = payload["methods"]
    for meth in ("proposed", "admittance"):
        for key in ("dsj", "epud", "rmse", "normalized_emg"):
            v = methods[meth][key]
            assert len(v) == 2 and all(np.isfinite(v))
    p, a = methods["proposed"], methods["admittance"]
    assert all(p["dsj"][j] < a["dsj"][j] for j in range(2))
    assert all(p["epud"][j] < a["epud"][j] for j in range(2))
    # the subject's drive is prescribed: its EMG is the same under both controllers
    np.testing.assert_allclose(p["normalized_emg"], a["normalized_emg"], rtol=1e-12)


@pytest.mark.slow
def test_table1_full_orderings_as_reported():
    """The full Table 1 (3 subjects × 3 repetitions): what the report states.

    Default (model 20 % heavy) and exact model: the proposed controller is smoother (DSJ), more compliant
    (EPUD) and tracks better (RMSE) at both joints, Table 1's orderings. With a model 20 % light it is still
    more compliant at both joints and smoother at the hip (the knee's DSJ is within ~1 % of admittance's),
    but admittance tracks better.
    """
    from aan.metrics.xu import table1_summary

    def summary(**overrides):
        return table1_summary({run.name: (run, res, m) for run, res, m in execute("xu2023/table1", **overrides)})

    def wins(d, k):
        return [d["proposed"][k][j] < d["admittance"][k][j] for j in range(2)]

    for me in (None, 0.0):
        e = summary(**({} if me is None else {"model_error": me}))["methods"]
        for k in ("dsj", "epud", "rmse"):
            assert wins(e, k) == [True, True], (me, k)
    d = summary(model_error=0.2)["methods"]
    assert wins(d, "dsj")[0] and wins(d, "epud") == [True, True]
    assert d["admittance"]["dsj"][1] < d["proposed"]["dsj"][1] < 1.02 * d["admittance"]["dsj"][1]
    assert wins(d, "rmse") == [False, False]


def test_control_setting_reaches_the_loop_and_is_checked():
    from aan._validate import ConfigError

    sc = get("xu2023/subject1")
    assert sc.runs({"participation": "[0.5]", "cycles": 1})[0].options.control == "continuous"
    assert sc.runs({"participation": "[0.5]", "cycles": 1, "control": "zoh"})[0].options.control == "zoh"
    with pytest.raises(ConfigError, match="control"):
        sc.runs({"control": "sampled"})


@pytest.mark.slow  # one more Xu loop to compile (~30 s)
def test_law_at_the_control_rate_tracks_as_the_continuous_law(subject1):
    """control='zoh' (the law and its EMG estimate once per 1 ms step, held) against the continuous law: both
    discretise the same closed loop, so at dt = 1 ms the per-task mean errors and EPUD agree to a few per cent
    (a law held over the wrong interval, or an estimate never refreshed, would not); the deformation still acts."""
    zoh = execute("xu2023/subject1", participation="[0.5, 0.5]", cycles=2, record_every=1, control="zoh")
    (_, res_c, m_c), (_, res_z, m_z) = subject1[0], zoh[0]
    assert not res_z.diverged.any()
    for a, b in zip(m_c, m_z):
        np.testing.assert_allclose(b["error_mean"], a["error_mean"], rtol=0.05)
        np.testing.assert_allclose(b["epud"], a["epud"], rtol=0.05)
    assert not np.array_equal(res_c.signal("tau_hat1", 0), res_z.signal("tau_hat1", 0))
