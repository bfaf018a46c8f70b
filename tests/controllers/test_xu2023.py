"""Xu 2023 controller and admittance baseline: closed forms of the tracking loop and the gain law."""

import numpy as np
import pytest

from aan.controllers.admittance import AdmittanceController, AdmittanceGains
from aan.controllers.xu2023 import TabulatedEstimate, XuController, XuGains, gain_change_rate, task_windows
from aan.patients import ConstantTorque
from aan.robots.hipknee import HipKneeRobot
from aan.sim import SimOptions, simulate
from support import Sinusoid


def zero_required(t):
    return np.ones((np.size(t), 2))


def run(controller, reference, patient, trials=1, period=None, q0=None):
    robot = HipKneeRobot()
    T = reference.period if period is None else period
    q, qd, _ = reference.joint([0.0])
    opts = SimOptions(dt=1e-3, trial_period=T, trials=trials, reset=False, record_every=10)
    return simulate(robot, patient, reference, controller, q0=q[0] if q0 is None else q0, qd0=qd[0], options=opts)


def test_exact_model_tracks_the_reference_exactly_without_a_human():
    robot = HipKneeRobot()
    ref = Sinusoid(period=2.0)
    ctrl = XuController(model=robot, reference=ref, required_torque=zero_required,
                        gains=XuGains(deformation=False, adapt=False))
    res = run(ctrl, ref, ConstantTorque((0.0, 0.0)))
    # e = 0 is invariant when the model is exact and the state starts on the reference
    assert np.max(np.abs(res.signal("qt1", 0))) < 1e-8
    assert np.max(np.abs(res.signal("qt2", 0))) < 1e-8


@pytest.mark.parametrize("comp", [0.0, 1.0])
def test_human_torque_offset_is_tau_over_KD_lambda_or_cancelled(comp):
    """Set-point, constant τ_h: M ė + (C + K_D) e = τ_h − comp·τ̂_h ⇒ q̃ → (1 − comp) τ_h / (K_D Λ)."""
    robot = HipKneeRobot()
    ref = Sinusoid(period=4.0, amp=(0.0, 0.0), offset=(0.3, 0.6))
    tau = np.array([6.0, -3.0])
    est = TabulatedEstimate(1.0, np.tile(tau, (10, 1)))
    g = XuGains(deformation=False, adapt=False, compensation=comp, KD0=(20.0, 15.0), lam=(5.0, 4.0))
    ctrl = XuController(model=robot, reference=ref, required_torque=zero_required, estimate=est, gains=g)
    res = run(ctrl, ref, ConstantTorque(tau))
    qt_end = res.summaries[-1].get("final", "qt1", "qt2")[0]
    expect = (1.0 - comp) * tau / (np.array(g.KD0) * np.array(g.lam))
    np.testing.assert_allclose(qt_end, expect, atol=2e-4)


def test_gain_change_rate_matches_the_fig7_reading():
    """τ_exp = 0.1, ω_nom = 0.5: participation 0.2 → 0.5 gives ω = −0.6; 0.5 → 0.2 gives +0.6 (eq. (22))."""
    kw = dict(tau_exp=0.1, omega_nom=0.5, u_floor=0.02, omega_max=0.9)
    w_up, _ = gain_change_rate(0.2, 0.5, **kw)
    w_down, _ = gain_change_rate(0.5, 0.2, **kw)
    assert w_up == pytest.approx(-0.3 / 0.1 * (0.5 / 0.2) ** -1 * 0.5)
    assert w_down == pytest.approx(0.3 / 0.1 * (0.2 / 0.5) * 0.5)
    assert w_up < 0 < w_down
    same, _ = gain_change_rate(0.4, 0.4, **kw)
    assert same == 0.0
    # a previous effort of 0 is floored instead of dividing by zero
    w0, _ = gain_change_rate(0.0, 0.9, **kw)
    assert w0 == pytest.approx((0.02 - 0.9) / 0.1 * (0.02 / 0.9) * 0.5)
    # a large rise is clamped inside (−1, 1): 0.5 → 1.0 gives −1.25 unclamped
    w1, clamped = gain_change_rate(0.5, 1.0, **kw)
    assert w1 == -0.9 and clamped


def test_admittance_settles_at_tau_over_Kd_plus_the_loop_offset():
    """Set-point, constant τ_h: x_a → τ/K_d; the loop (no −τ̂_h) adds τ/(K_D Λ) ⇒ q → q* + τ/K_d + τ/(K_D Λ)."""
    robot = HipKneeRobot()
    ref = Sinusoid(period=6.0, amp=(0.0, 0.0), offset=(0.3, 0.6))
    tau = np.array([5.0, 2.0])
    g = AdmittanceGains(Kd=(100.0, 80.0), Dd=(30.0, 30.0))
    res = run(AdmittanceController(model=robot, gains=g), ref, ConstantTorque(tau))
    s = res.summaries[-1]
    xa = s.get("final", "phi1", "phi2")[0]
    np.testing.assert_allclose(xa, tau / np.array(g.Kd), rtol=1e-3)
    q = s.get("final", "q1", "q2")[0]
    np.testing.assert_allclose(q - ref.offset, tau / np.array(g.Kd) + tau / (np.array(g.KD) * np.array(g.lam)),
                               atol=3e-4)


def test_task_windows_tile_each_joint_and_skip_the_straddling_one():
    ref = Sinusoid(period=4.0, amp=(0.3, 0.4), offset=(0.2, 0.5), phase=(0.3, 1.0))
    wins = task_windows(ref, 3, 0.01)
    for j in range(2):
        w = [(t0, p) for jj, t0, p in wins if jj == j]
        # two phases per cycle; the one crossing the task's end is dropped
        assert len(w) in (5, 6)
        for (a, pa), (b, _) in zip(w, w[1:]):
            assert a + pa == pytest.approx(b, abs=1e-9)   # consecutive phases meet
        assert all(t0 >= 0 and t0 + p <= 12.0 + 1e-9 for t0, p in w)
        assert sum(p for _, p in w[:2]) == pytest.approx(4.0, abs=1e-9)


def test_bad_gains_name_the_field():
    with pytest.raises(ValueError, match="omega_max"):
        XuGains(omega_max=1.0)
    with pytest.raises(ValueError, match="norm"):
        XuGains(norm="nuclear")
    with pytest.raises(ValueError, match="estimate table"):
        TabulatedEstimate(0.01, np.zeros((5, 3)))


@pytest.mark.parametrize("mu_mode,req,mu_expect,cycles", [("one", 1.0, 1.0, 1), ("window", 4.0, 0.5, 2)])
def test_closed_loop_deformation_is_c_times_the_window_shape(mu_mode, req, mu_expect, cycles):
    """Constant τ_h, exact model and estimate: q follows q_d* + Φ exactly, Φ = gain·μ·τ_h·h(t − t_i).

    Windowed μ: τ_h = 2 N m over a required torque of 4 N m gives μ = 0.5 from each joint's
    second window on (the first has no previous window: μ = 0).
    """
    from aan.trajectories.deformation import DeformationShape
    from aan.trajectories.gait import GaitReference

    robot = HipKneeRobot()
    ref = GaitReference(period=4.0)
    tau = np.array([2.0, 2.0])
    g = XuGains(adapt=False, mu_mode=mu_mode, compliance_gain=0.5)
    ctrl = XuController(model=robot, reference=ref, required_torque=lambda t: np.full((np.size(t), 2), req),
                        estimate=TabulatedEstimate(1.0, np.tile(tau, (10, 1))), gains=g, cycles=cycles)
    res = run(ctrl, ref, ConstantTorque(tau), period=ctrl.task_period)
    t = res.time
    wins = ctrl.windows()
    for j in range(2):
        phi = res.signal(f"phi{j + 1}", 0)
        expect = np.zeros_like(t)
        first = True
        for jj, t0, p in wins:
            if jj != j:
                continue
            mu = mu_expect if (mu_mode == "one" or not first) else 0.0
            first = False
            h, _, _ = DeformationShape(p, 0.01).evaluate(t - t0)
            inside = (t >= t0) & (t < t0 + p)
            expect[inside] = (0.5 * mu * tau[j] * h)[inside]
        np.testing.assert_allclose(phi, expect, atol=1e-9)
        assert np.max(np.abs(expect)) > 1e-3
        q = res.signal(f"q{j + 1}", 0)
        qdes = res.signal(f"qd_des{j + 1}", 0)
        assert np.max(np.abs(q - qdes)) < 1e-7
