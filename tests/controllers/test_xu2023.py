"""Xu 2023 controller and admittance baseline: closed forms of the tracking loop and the gain law."""

import numpy as np
import pytest

from aan.controllers import admittance as adm
from aan.controllers import tracking, xu2023
from aan.controllers.admittance import AdmittanceController, AdmittanceGains
from aan.controllers.xu2023 import TabulatedEstimate, XuController, XuGains, gain_change_rate, task_windows
from aan.patients import ConstantTorque
from aan.robots.hipknee import HipKneeRobot
from aan.sim import SimOptions, TrialSummary, simulate
from aan.trajectories.deformation import DeformationShape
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


# ---------------------------------------------------------------------------
# every term of the tracking law (eqs. (16)–(17), Slotine–Li form) at one hand-computed point
# ---------------------------------------------------------------------------
# hand-chosen model terms, hip–knee layout [M11, M12, M22, C11, C12, C21, C22, G1, G2, f1, f2]
D_HAND = np.array([2.0, 0.3, 1.0, 0.1, -0.2, 0.4, 0.05, 1.5, -0.7, 0.25, -0.125])
X_HAND = np.array([0.3, 0.6, 1.0, -0.5])
#: τ at X_HAND for q_d = (0.25, 0.7), q̇_d = (0.8, −0.2), q̈_d = (1.5, 2.0), Λ = diag(5, 4), K_D = diag(20, 15):
#: q̃ = (0.05, −0.1), q̃̇ = (0.2, −0.3), e = q̃̇ + Λq̃ = (0.45, −0.7); q̇_r = q̇_d − Λq̃ = (0.55, 0.2),
#: q̈_r = q̈_d − Λq̃̇ = (0.5, 3.2); M q̈_r = (1.96, 3.35), C q̇_r = (0.055 − 0.04, 0.22 + 0.01) = (0.015, 0.23),
#: G + f = (1.75, −0.825), −K_D e = (−9.0, 10.5): τ = (−5.275, 13.255).
TAU_HAND = np.array([-5.275, 13.255])


def test_slotine_li_tracking_torque_hand_value():
    out = np.full(6, np.nan)
    tracking.slotine_li(5.0, 4.0, 20.0, 15.0, D_HAND, X_HAND, 0.25, 0.7, 0.8, -0.2, 1.5, 2.0, out)
    np.testing.assert_allclose(out, np.r_[TAU_HAND, 0.05, -0.1, 0.45, -0.7], rtol=0, atol=1e-13)


@pytest.mark.parametrize("comp", [1.0, 0.5])
def test_xu_law_subtracts_the_weighted_estimate_eq17(comp):
    """Deformation off: q_d = q_d*; τ_act = τ_track − comp·τ̂_h with τ̂_h = (2, −1) from a constant table."""
    robot = HipKneeRobot()
    est = TabulatedEstimate(1.0, np.tile([2.0, -1.0], (10, 1)))
    g = XuGains(lam=(5.0, 4.0), KD0=(20.0, 15.0), compensation=comp, deformation=False, adapt=False)
    ctrl = XuController(model=robot, reference=Sinusoid(period=2.0), required_torque=zero_required, estimate=est,
                        gains=g)
    law, _ = ctrl.kernels
    pc = ctrl.base_params()
    u = np.full(2, np.nan)
    sig = np.full(len(xu2023.SIGNALS), np.nan)
    tau_h = np.array([3.0, -4.0])
    law(pc, ctrl.static_packed(), 0.3, 0.0, X_HAND, 4, np.array([0.25, 0.7, 0.8, -0.2, 1.5, 2.0]), tau_h,
        np.zeros(1), D_HAND, u, sig, np.zeros(1), np.zeros(xu2023.SCRATCH.size))
    expected = TAU_HAND - comp * np.array([2.0, -1.0])
    np.testing.assert_allclose(u, expected, rtol=0, atol=1e-13)
    s = dict(zip(xu2023.SIGNALS, sig))
    np.testing.assert_allclose([s["qd_des1"], s["qd_des2"], s["phi1"], s["phi2"]], [0.25, 0.7, 0.0, 0.0], atol=0)
    np.testing.assert_allclose([s["qt1"], s["qt2"], s["e1"], s["e2"]], [0.05, -0.1, 0.45, -0.7], atol=1e-15)
    np.testing.assert_allclose([s["tau_hat1"], s["tau_hat2"], s["abs_tau_h1"], s["abs_tau_h2"]], [2.0, -1.0, 3.0, 4.0])
    assert s["u_sq"] == pytest.approx(expected @ expected, rel=1e-13)
    np.testing.assert_allclose([s["abs_qt1"], s["abs_qt2"]], [0.05, 0.1], rtol=1e-14)


# ---------------------------------------------------------------------------
# the deformation kernel: windowed μ (clip, floor, previous window), latch c = gain·μ·τ_h(t_i), eq. (10)
# ---------------------------------------------------------------------------
SHAPE = DeformationShape(0.1, 0.01)   # 11 waypoints, p = 0.1 s


def _deform_pc(windows, mode="window", gain=0.5, floor=1.0):
    """Parameter row and static block for deformation_update: windows [(joint, t_start, mean|τ_req|)], all of
    shape SHAPE."""
    n = SHAPE.n
    pc = np.zeros(xu2023.N_PC)
    pst = np.zeros(xu2023.S_SHAPES + 3 * n)
    pst[xu2023.S_SHAPES:] = SHAPE.packed()
    pc[xu2023.O_NWIN] = len(windows)
    pc[xu2023.O_DELTA] = SHAPE.delta
    pc[xu2023.O_MU_MODE] = xu2023.MU_MODES[mode]
    pc[xu2023.O_FLOOR] = floor
    pc[xu2023.O_GAIN] = gain
    for k, (j, t0, req) in enumerate(windows):
        o = xu2023.S_WIN + k * xu2023.WIN_W
        pst[o + xu2023.WF_JOINT] = j
        pst[o + xu2023.WF_T0] = t0
        pst[o + xu2023.WF_N] = n
        pst[o + xu2023.WF_SHAPE] = xu2023.S_SHAPES
        pst[o + xu2023.WF_REQ] = req
    return pc, pst


def _drive(pcs, tau, tau_hat=(0.0, 0.0), t_end=0.25):
    """Call deformation_update at t = k/200 s (one sample each); returns t, Φ (n, 6) and μ (n, 2)."""
    pc, pst = pcs
    w = np.zeros(xu2023.SCRATCH.size)
    t = np.arange(int(round(t_end * 200))) / 200.0
    phi = np.zeros((t.size, 6))
    mu = np.zeros((t.size, 2))
    out = np.empty(6)
    for k, tk in enumerate(t):
        xu2023.deformation_update(pc, pst, tk, np.asarray(tau(k, tk), float), np.asarray(tau_hat, float), w, out)
        phi[k] = out
        mu[k] = w[xu2023.W_MU:xu2023.W_MU + 2]
    return t, phi, mu


def _shape_rows(s):
    h, hd, hdd = SHAPE.evaluate(s)
    return np.stack([h, hd, hdd], axis=-1)


def test_windowed_mu_is_clipped_at_one():
    """Joint 1: τ_h ≡ −6 N m, windows [0, 0.1) (mean|τ_req| = 4) and [0.1, 0.2) (mean|τ_req| = 100).
    First window: no previous window, μ = 0, Φ = 0. Second: μ = min(6/4, 1) = 1 (the *previous* window's
    τ_req; the current one's would give 0.06), c = 0.5·1·(−6) = −3, Φ = −3 h(t − 0.1). Joint 2 has no window:
    Φ₂ ≡ 0. After 0.2 s no window: Φ₁ = 0."""
    pc = _deform_pc([(0, 0.0, 4.0), (0, 0.1, 100.0)])
    t, phi, mu = _drive(pc, lambda k, t: (-6.0, 5.0))
    first, second, after = t < 0.1, (t >= 0.1) & (t < 0.2), t >= 0.2
    assert np.all(phi[first] == 0.0) and np.all(mu[first, 0] == 0.0)
    np.testing.assert_allclose(mu[second, 0], 1.0, rtol=0, atol=0)
    np.testing.assert_allclose(phi[second][:, [0, 2, 4]], -3.0 * _shape_rows(t[second] - 0.1),
                               rtol=0, atol=1e-10 * np.abs(SHAPE.h_ddot).max())
    assert np.abs(phi[second, 0]).max() > 0.01
    assert np.all(phi[after] == 0.0)
    assert np.all(phi[:, [1, 3, 5]] == 0.0)


@pytest.mark.parametrize("scale, req, mu_expect", [(1.0, 5.0, 0.8), (0.1, 0.25, 0.4)])
def test_windowed_mu_is_the_mean_absolute_torque_over_the_floored_requirement(scale, req, mu_expect):
    """Joint 1's first window [0, 0.1) has the samples k = 0…20 (t = k/200, k = 20 is t_i of the next window):
    τ_h = +4, then +2, −6 alternating for k = 1…18, then −4 at k = 19 and at k = 20 (×scale). mean|τ_h| = 4·scale
    over k = 0…19, k = 1…20 or k = 0…20 alike (so the test does not depend on which window the boundary samples
    count in); the signed mean is negative (μ would be 0). μ = 4·scale / max(req, floor = 1): 4/5 = 0.8;
    0.4/max(0.25, 1) = 0.4 (without the floor 1.6 → clipped to 1). c = gain·μ·τ_h(t_i) = 0.5·μ·(−4·scale) is
    latched: later torques (+10) do not change Φ."""
    pc = _deform_pc([(0, 0.0, req), (0, 0.1, 1e3)])

    def tau(k, t):
        if k == 0:
            return (4.0 * scale, 0.0)
        if k in (19, 20):
            return (-4.0 * scale, 0.0)
        if k < 19:
            return (scale * (2.0 if k % 2 == 1 else -6.0), 0.0)
        return (10.0 * scale, 0.0)

    t, phi, mu = _drive(pc, tau)
    second = (t >= 0.1) & (t < 0.2)
    np.testing.assert_allclose(mu[second, 0], mu_expect, rtol=1e-14)
    c = 0.5 * mu_expect * (-4.0 * scale)
    np.testing.assert_allclose(phi[second][:, [0, 2, 4]], c * _shape_rows(t[second] - 0.1), rtol=0,
                               atol=1e-10 * abs(c) * np.abs(SHAPE.h_ddot).max())


def test_windows_of_the_two_joints_are_independent():
    """Joint 2 (index 1): windows at 0.05 (τ_req 8) and 0.15 (τ_req 1000), τ_h ≡ 2: μ = 2/8 = 0.25 in the second,
    c = 0.5·0.25·2 = 0.25; joint 1 (τ_h ≡ −6, windows at 0 and 0.1, τ_req 4) as in the clip test."""
    pc = _deform_pc([(0, 0.0, 4.0), (1, 0.05, 8.0), (0, 0.1, 100.0), (1, 0.15, 1e3)])
    t, phi, mu = _drive(pc, lambda k, t: (-6.0, 2.0))
    j2 = (t >= 0.15) & (t < 0.25)
    np.testing.assert_allclose(mu[j2, 1], 0.25, rtol=1e-14)
    np.testing.assert_allclose(phi[j2][:, [1, 3, 5]], 0.25 * _shape_rows(t[j2] - 0.15), rtol=0, atol=1e-9)
    assert np.all(phi[t < 0.15][:, 1] == 0.0)
    j1 = (t >= 0.1) & (t < 0.2)
    np.testing.assert_allclose(phi[j1][:, 0], -3.0 * SHAPE.evaluate(t[j1] - 0.1)[0], rtol=0, atol=1e-12)


@pytest.mark.parametrize("mode, c_expect", [("pointwise", 0.5 * (3.0 / -2.0) * 3.0), ("one", 0.5 * 3.0)])
def test_pointwise_and_unit_mu_modes(mode, c_expect):
    """Pointwise (paper-literal) μ = τ_h(t_i)/τ̂_h(t_i) = 3/(−2) = −1.5, c = 0.5·(−1.5)·3 = −2.25, already in the
    first window (no previous window needed, and no clip: the sign of τ̂_h wins); μ ≡ 1: c = 0.5·3 = 1.5."""
    pc = _deform_pc([(0, 0.0, 4.0), (0, 0.1, 4.0)], mode=mode)
    t, phi, mu = _drive(pc, lambda k, t: (3.0, 0.0), tau_hat=(-2.0, 7.0), t_end=0.2)
    for t0 in (0.0, 0.1):
        inside = (t >= t0) & (t < t0 + 0.1)
        np.testing.assert_allclose(phi[inside, 0], c_expect * SHAPE.evaluate(t[inside] - t0)[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(mu[:, 0], c_expect / (0.5 * 3.0), rtol=1e-14)


# ---------------------------------------------------------------------------
# the gain law between tasks, eqs. (21)–(22), in the adapter
# ---------------------------------------------------------------------------
def _xu_summary(i, abs_tau):
    """Summary whose mean |τ_h| per joint is ``abs_tau``; rms and final hold decoys."""
    names = xu2023.SIGNALS
    mean = np.zeros((1, len(names)))
    mean[0, names.index("abs_tau_h1")], mean[0, names.index("abs_tau_h2")] = abs_tau
    return TrialSummary(i, names, mean, np.full_like(mean, 7.0), np.full_like(mean, 9.0), np.zeros((1, 4)))


def test_adapter_applies_eq21_eq22_per_joint_with_participation_from_the_previous_tasks():
    """τ_req ≡ (4, 10) N m, so u = mean|τ_h| / (4, 10). K_D,0 = (20, 10), τ_exp = 0.1, ω_nom = 0.5.

    Task 2 (one previous task): no update. Task 3: u = (0.2, 0.5) → (0.5, 0.2): ω = −0.3/0.1·(0.5/0.2)^{−1}·0.5 =
    −0.6 and +0.3/0.1·(0.2/0.5)·0.5 = +0.6: K_D = (8, 16). Task 4: u = (0.5, 0.2) → (0.5, 0.08): ω = (0,
    0.12/0.1·0.4·0.5 = 0.24): K_D = (8, 19.84). Task 5: u₁ 0.5 → 1.0: ω = −5·0.5·0.5 = −1.25, clamped to −0.9:
    K_D,1 = 0.8 → floored at K_D,min = 1 (both clamps counted once)."""
    g = XuGains(KD0=(20.0, 10.0), deformation=False, KD_min=1.0)
    ctrl = XuController(model=HipKneeRobot(), reference=Sinusoid(period=2.0),
                        required_torque=lambda t: np.tile([4.0, 10.0], (np.size(t), 1)), gains=g)
    ad = ctrl.adapter(1)
    abs_tau = [(0.8, 5.0), (2.0, 2.0), (2.0, 0.8), (4.0, 0.8)]
    expected_KD = [(20.0, 10.0), (20.0, 10.0), (8.0, 16.0), (8.0, 19.84), (1.0, 19.84)]
    expected_omega = [(0.0, 0.0), (0.0, 0.0), (-0.6, 0.6), (0.0, 0.24), (-0.9, 0.0)]
    hist = []
    for i in range(5):
        pc, rec = ad.before_trial(i, hist)
        np.testing.assert_allclose(pc[0, xu2023.O_KD:xu2023.O_KD + 2], expected_KD[i], rtol=1e-13)
        np.testing.assert_allclose([rec["KD1"][0], rec["KD2"][0]], expected_KD[i], rtol=1e-13)
        np.testing.assert_allclose([rec["omega1"][0], rec["omega2"][0]], expected_omega[i], rtol=1e-13, atol=1e-15)
        if i:
            np.testing.assert_allclose([rec["u1_prev"][0], rec["u2_prev"][0]],
                                       np.array(abs_tau[i - 1]) / [4.0, 10.0], rtol=1e-14)
        if i < 4:
            hist.append(_xu_summary(i, abs_tau[i]))
    assert rec["clamps"][0] == 1


# ---------------------------------------------------------------------------
# admittance baseline: M_d ẍ_a + D_d ẋ_a + K_d x_a = τ_h, q_d = q_d* + x_a
# ---------------------------------------------------------------------------
def _adm_pc():
    g = AdmittanceGains(lam=(5.0, 4.0), KD=(20.0, 15.0), Md=(2.0, 1.0), Dd=(10.0, 8.0), Kd=(100.0, 50.0))
    return AdmittanceController(model=HipKneeRobot(), gains=g).base_params()


def test_admittance_law_and_state_derivative_hand_values():
    """x_a = (0.02, −0.01), ẋ_a = (0.1, 0.2), τ_h = (4, −2): ẍ_a = ((4 − 1 − 2)/2, (−2 − 1.6 + 0.5)/1) = (0.5, −3.1).
    With q_d* = (0.23, 0.71), q̇_d* = (0.7, −0.4), q̈_d* = (1.0, 5.1) the tracked trajectory is q_d = (0.25, 0.7),
    q̇_d = (0.8, −0.2), q̈_d = (1.5, 2.0): the point of the tracking-law test, so τ = (−5.275, 13.255) (no −τ̂_h)."""
    pc = _adm_pc()
    x = np.r_[X_HAND, 0.02, -0.01, 0.1, 0.2]
    u = np.full(2, np.nan)
    sig = np.full(len(adm.SIGNALS), np.nan)
    w = np.zeros(adm.SCRATCH.size)
    adm.admittance_law(pc, np.zeros(1), 0.0, 0.0, x, 4, np.array([0.23, 0.71, 0.7, -0.4, 1.0, 5.1]),
                       np.array([4.0, -2.0]), np.zeros(1), D_HAND, u, sig, np.zeros(1), w)
    np.testing.assert_allclose(u, TAU_HAND, rtol=0, atol=1e-12)
    s = dict(zip(adm.SIGNALS, sig))
    np.testing.assert_allclose([s["qd_des1"], s["qd_des2"], s["phi1"], s["phi2"]], [0.25, 0.7, 0.02, -0.01],
                               rtol=1e-14)
    np.testing.assert_allclose([s["epud_num1"], s["epud_num2"]], [4.0 * 0.02, 2.0 * 0.01], rtol=1e-14)
    dx = np.full(8, np.nan)
    adm.admittance_zdot(pc, np.zeros(1), x, 4, u, D_HAND, dx, w)
    np.testing.assert_allclose(dx[4:], [0.1, 0.2, 0.5, -3.1], rtol=0, atol=1e-14)
    assert np.isnan(dx[:4]).all()


def test_admittance_adapter_scales_damping_and_stiffness_by_the_previous_tasks_emg():
    """scale = clip(1 − κ ā_{i−1}, min_scale, 1) with κ = 0.5, min 0.2: ā₀ = (0.4, 2.0) → (0.8, 0.2 (floored from 0));
    ā₁ = (0.5, 2.0) → (0.75, 0.2). D_d and K_d scale, M_d does not; task 1 is unscaled."""
    g = AdmittanceGains(Md=(2.0, 1.0), Dd=(10.0, 8.0), Kd=(100.0, 50.0), emg_gain=0.5, min_scale=0.2)
    ctrl = AdmittanceController(model=HipKneeRobot(), gains=g,
                                activation_level=lambda i: np.array([[0.4 + 0.1 * i, 2.0]]))
    ad = ctrl.adapter(1)
    for i, scale in enumerate([(1.0, 1.0), (0.8, 0.2), (0.75, 0.2)]):
        pc, rec = ad.before_trial(i, [])
        sc = np.array(scale)
        np.testing.assert_allclose(pc[0, adm.O_MD:adm.O_MD + 2], [2.0, 1.0], rtol=0)
        np.testing.assert_allclose(pc[0, adm.O_DD:adm.O_DD + 2], sc * [10.0, 8.0], rtol=1e-14)
        np.testing.assert_allclose(pc[0, adm.O_KDD:adm.O_KDD + 2], sc * [100.0, 50.0], rtol=1e-14)
        np.testing.assert_allclose([rec["admittance_scale1"][0], rec["admittance_scale2"][0]], sc, rtol=1e-14)


def test_window_table_holds_each_joints_mean_required_torque_over_its_waypoints():
    """τ_req(t) = (t, −2t) [N m]: over a window's waypoints t₀ + kδ, k < N, mean|τ_req| = t₀ + (N − 1)δ/2 for the
    hip and twice that for the knee (a joint index swapped would give the other joint's value); the task
    (2 cycles, 8 s) mean of |τ_req| is 4 and 8."""
    from aan.trajectories.gait import GaitReference

    ref = GaitReference(period=4.0)
    ctrl = XuController(model=HipKneeRobot(), reference=ref, required_torque=lambda t: np.c_[t, -2.0 * t],
                        gains=XuGains(adapt=False), cycles=2)
    pc = ctrl.base_params()
    pst = ctrl.static_packed()
    wins = ctrl.windows()
    assert len(wins) == int(pc[xu2023.O_NWIN]) >= 4 and {w[0] for w in wins} == {0, 1}
    for k, (j, t0, p) in enumerate(wins):
        row = pst[xu2023.S_WIN + k * xu2023.WIN_W:xu2023.S_WIN + (k + 1) * xu2023.WIN_W]
        n = int(round(p / 0.01)) + 1
        assert (row[xu2023.WF_JOINT], row[xu2023.WF_T0], row[xu2023.WF_N]) == (j, pytest.approx(t0, abs=1e-12), n)
        assert row[xu2023.WF_REQ] == pytest.approx((1.0 + j) * (t0 + (n - 1) * 0.01 / 2), rel=1e-12)
    np.testing.assert_allclose(ctrl.mean_required(), [4.0, 8.0], rtol=1e-12)


def test_tables_live_in_the_static_block_not_in_each_robots_row():
    """A 1000-robot batch with a 20 000-sample estimate table: the per-robot rows stay N_PC wide (the table
    is in the static block once), and the law reads the table from there at the offset the row names."""
    n = 20_000
    est = TabulatedEstimate(1e-3, np.c_[np.linspace(0.0, 1.0, n), np.linspace(0.0, -2.0, n)])
    ctrl = XuController(model=HipKneeRobot(), reference=Sinusoid(period=2.0), required_torque=zero_required,
                        estimate=est, gains=XuGains(deformation=False, adapt=False))
    pc, _ = ctrl.adapter(1000).before_trial(0, [])
    assert pc.shape == (1000, xu2023.N_PC)
    pst = ctrl.static_packed()
    off = int(pc[0, xu2023.O_EST])
    np.testing.assert_array_equal(pst[off:], est.packed())
    law, _ = ctrl.kernels
    u, sig = np.zeros(2), np.zeros(len(xu2023.SIGNALS))
    law(pc[0], pst, 10.0, 0.0, X_HAND, 4, np.array([0.25, 0.7, 0.8, -0.2, 1.5, 2.0]), np.zeros(2), np.zeros(1),
        D_HAND, u, sig, np.zeros(1), np.zeros(xu2023.SCRATCH.size))
    # τ̂_h at t = 10 s is row 10 000 of the table: (10000/19999, −2·10000/19999)
    s = dict(zip(xu2023.SIGNALS, sig))
    np.testing.assert_allclose([s["tau_hat1"], s["tau_hat2"]], [1e4 / 19999, -2e4 / 19999], rtol=1e-12)


def test_static_block_and_mean_required_are_kept_until_their_inputs_change():
    """What ``static_packed`` and ``mean_required`` keep equals a fresh computation, and is recomputed when the
    estimator's block, the required torque or dt changes; a pickled controller carries neither."""
    import pickle

    class KeptBlock(TabulatedEstimate):  # hands back the same block every call, as MuscleEstimate does
        def packed(self):
            if not hasattr(self, "_block"):
                self._block = super().packed()
            return self._block

    tau = np.array([6.0, -3.0])
    est = KeptBlock(1.0, np.tile(tau, (10, 1)))
    ref = Sinusoid(period=2.0)
    ctrl = XuController(model=HipKneeRobot(), reference=ref, required_torque=lambda t: np.tile([4.0, 10.0],
                        (np.size(t), 1)), estimate=est, gains=XuGains(deformation=True))
    st = ctrl.static_packed()
    np.testing.assert_array_equal(st, np.concatenate([ctrl._windows, est.packed()]))
    assert ctrl.static_packed() is st
    np.testing.assert_array_equal(ctrl.mean_required(), [4.0, 10.0])
    got = ctrl.mean_required()
    got[:] = -1.0  # a copy: the kept value is not the caller's
    np.testing.assert_array_equal(ctrl.mean_required(), [4.0, 10.0])
    ctrl.required_torque = lambda t: np.tile([1.0, -2.0], (np.size(t), 1))
    np.testing.assert_array_equal(ctrl.mean_required(), [1.0, 2.0])
    ctrl.required_torque = lambda t: np.column_stack([np.asarray(t, float), np.zeros(np.size(t))])
    np.testing.assert_allclose(ctrl.mean_required(dt=0.5), [np.mean([0.0, 0.5, 1.0, 1.5, 2.0]), 0.0])
    np.testing.assert_allclose(ctrl.mean_required(dt=1.0), [1.0, 0.0])
    other = TabulatedEstimate(1.0, np.tile(2 * tau, (10, 1)))  # a new block every call: never kept stale
    ctrl.estimate = other
    np.testing.assert_array_equal(ctrl.static_packed(), np.concatenate([ctrl._windows, other.packed()]))
    assert not np.array_equal(ctrl.static_packed(), st)
    ctrl.mean_required()
    assert "_static_kept" in ctrl.__dict__ and "_required_kept" in ctrl.__dict__
    state = ctrl.__getstate__()  # what pickle stores (this controller's lambdas themselves cannot be pickled)
    assert "_static_kept" not in state and "_required_kept" not in state and "estimate" in state
    ctrl.required_torque = zero_required
    back = pickle.loads(pickle.dumps(ctrl))
    np.testing.assert_array_equal(back.static_packed(), ctrl.static_packed())
