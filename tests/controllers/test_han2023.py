"""Han 2023 robot-level controller: exact implicit learning, adaptation tables, force projections."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from aan.controllers import han2023
from aan.controllers.han2023 import HanController, HanGains, _learn, eta_rate, zeta_rate
from aan.robots import HAN_LINKS, SEAArm2
from aan.robots.arm2 import planar_kinematics
from aan.robots.sea import sea_dynamics
from aan.sim.layout import D_KIN, D_KIN_REF, N_DYN
from aan.sim import TrialSummary
from aan.trajectories import planar_jacobian

finite = st.floats(-1e3, 1e3, allow_nan=False)


@given(prev=finite, q=st.floats(1e-3, 100.0), g=st.floats(-0.99, 0.99), target=finite)
def test_implicit_update_is_the_fixed_point_of_eq30(prev, q, g, target):
    """X(t) − X(t−T) = Q (target − (1+γ) X(t)) holds for the returned X (eq. (30) with X on both sides)."""
    x = _learn(prev, q, g, target)
    assert x - prev == pytest.approx(q * (target - (1 + g) * x), rel=1e-9, abs=1e-9)


def test_explicit_reading_would_diverge():
    """With K(t−T) on the right instead, the memory factor is 1 − Q(1+γ) = −49 (Q = 50, γ = 0)."""
    q, g = 50.0, 0.0
    x_imp, x_exp = 1.0, 1.0
    for _ in range(5):
        x_imp = _learn(x_imp, q, g, 0.0)
        x_exp = x_exp + q * (0.0 - (1 + g) * x_exp)
    assert abs(x_imp) < 1e-8 and abs(x_exp) == pytest.approx(49.0**5)


def test_eta_and_zeta_tables_eq50_eq51():
    r = np.array([-5.0, -3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0, 3.5])
    np.testing.assert_array_equal(eta_rate(r), [2.0, 0.2, 0.2, 0.0, 0.0, 0.0, -0.2, -0.2, 2.0])
    rv = np.array([0.0, 0.05, 0.1, 0.3, 0.5, 0.6, -0.7, -0.05])
    np.testing.assert_array_equal(zeta_rate(rv), [0.2, 0.2, 0.0, 0.0, 0.0, -0.2, -0.2, 0.2])


def _summary(i, F_par, F_perp_abs, F_perp=0.0):
    names = han2023.SIGNALS
    mean = np.zeros((len(F_par), len(names)))
    mean[:, names.index("F_par")] = F_par
    mean[:, names.index("F_perp_abs")] = F_perp_abs
    mean[:, names.index("F_perp")] = F_perp
    # rms and final hold decoys (|r| > 3, |r_v| > 0.5): the adapter must read the trial means of eqs. (26)–(27)
    return TrialSummary(i, names, mean, np.full_like(mean, 50.0), np.full_like(mean, -50.0), np.zeros((len(F_par), 8)))


def test_adaptation_follows_eq28_eq32_with_clamps():
    gains = HanGains(L_bounds=(0.5, 3.0), gamma_bounds=(-0.5, 0.99))
    ad = HanController(gains=gains).adapter(2)
    pc, rec = ad.before_trial(0, [])
    assert pc[0, han2023.O_LEARN] == 0.0  # eq. (31): no learning in the first period
    np.testing.assert_array_equal(rec["L1"], [2.0, 2.0])
    hist = []
    # robot 0: passive (r = −2 → η = +0.2), |r_v| large (ζ = −0.2); robot 1: leading (r = 2), |r_v| tiny
    seq = [(-2.0, 0.8, 2.0, 0.01)] * 4
    L0, L1, g0, g1 = 2.0, 2.0, 0.0, 0.0
    for i, (rt0, rv0, rt1, rv1) in enumerate(seq, start=1):
        hist.append(_summary(i - 1, np.array([rt0, rt1]), np.array([rv0, rv1])))
        pc, rec = ad.before_trial(i, hist)
        L0, L1 = min(L0 * 1.2, 3.0), max(L1 * 0.8, 0.5)
        g0, g1 = max(0.8 * (1 + g0) - 1, -0.5), min(1.2 * (1 + g1) - 1, 0.99)
        assert pc[0, han2023.O_LEARN] == 1.0
        np.testing.assert_allclose(rec["L1"], [L0, L1])
        np.testing.assert_allclose(rec["gamma"], [g0, g1])
        np.testing.assert_allclose(pc[:, han2023.O_GAMMA], [g0, g1])
    # clamps counted: L of robot 0 in operations 3 and 4 (2 · 1.2³ > 3); γ of robot 0 in operation 4
    # (0.8⁴ − 1 < −0.5) and of robot 1 in operation 4 (1.2⁴ − 1 > 0.99); L of robot 1 never (2 · 0.8⁴ > 0.5)
    np.testing.assert_array_equal(rec["clamps_L"], [2, 0])
    np.testing.assert_array_equal(rec["clamps_gamma"], [1, 1])


def _with_kinematics(d, x, r, links=HAN_LINKS):
    """The dynamics cache as the engine hands it to a law that needs kinematics: d, then the links'
    planar kinematics at q and at q_d (aan.sim.layout.DYN)."""
    full = np.zeros(N_DYN)
    full[:len(d)] = d
    planar_kinematics(links.packed(), x[0], x[1], full, D_KIN)
    planar_kinematics(links.packed(), r[0], r[1], full, D_KIN_REF)
    return full


def _call_law(pc, x, r, tau_h, kprev=None):
    arm = SEAArm2()
    d = np.zeros(N_DYN)
    sea_dynamics(arm.packed(), x, d)
    d = _with_kinematics(d, x, r)
    u = np.empty(2)
    sig = np.empty(len(han2023.SIGNALS))
    pout = np.empty(han2023.N_PROFILE)
    w = np.zeros(han2023.SCRATCH.size)
    han2023.han_law(pc, np.zeros(1), 0.0, 0.0, x, 8, r, np.asarray(tau_h, float),
                    np.zeros(han2023.N_PROFILE) if kprev is None else kprev, d, u, sig, pout, w)
    return u, sig, pout, d


def test_force_projections_match_analytic_cases():
    """τ_h = Jᵀ F for a known handle force F; the reference moves along +x: F_∥ = F_x, F_⊥ = F_y."""
    q = np.array([1.2, -1.4])
    J = planar_jacobian(q, HAN_LINKS.l1, HAN_LINKS.l2)
    qdot_d = np.linalg.solve(J, [0.1, 0.0])  # reference Cartesian velocity (0.1, 0) m/s
    r = np.r_[q, qdot_d, 0.0, 0.0]
    x = np.r_[q, qdot_d, q, qdot_d]
    pc = HanController().base_params()
    names = han2023.SIGNALS
    for F in ([3.0, 0.0], [0.0, -2.0], [1.5, 4.0]):
        _, sig, _, _ = _call_law(pc, x, r, J.T @ np.array(F))
        assert sig[names.index("F_par")] == pytest.approx(F[0], abs=1e-12)
        assert sig[names.index("F_perp")] == pytest.approx(F[1], abs=1e-12)
        assert sig[names.index("F_perp_abs")] == pytest.approx(abs(F[1]), abs=1e-12)
        assert sig[names.index("cart_err")] == pytest.approx(0.0, abs=1e-15)


def test_first_period_law_is_reference_plus_robust_term(rng):
    """No learning (eq. (31)): u = (M+J) q̈_ref + C q̇_ref + G + L ε, with Han's e = q_d − q."""
    ctrl = HanController()
    pc = ctrl.base_params()
    q, qd = rng.uniform(-1, 1, 2), rng.normal(0, 1, 2)
    r = np.r_[q + rng.normal(0, 0.1, 2), rng.normal(0, 1, 2), rng.normal(0, 1, 2)]
    x = np.r_[q, qd, q, qd]
    u, sig, pout, d = _call_law(pc, x, r, [0.0, 0.0], kprev=rng.normal(0, 5, han2023.N_PROFILE))
    lam, J = ctrl.gains.lam, ctrl.J
    e, ed = r[:2] - q, r[2:4] - qd
    eps = ed + lam * e
    M = np.array([[d[0] + J, d[1]], [d[1], d[2] + J]])
    C = np.array([[d[3], d[4]], [d[5], d[6]]])
    expected = M @ (r[4:6] + lam * ed) + C @ (r[2:4] + lam * e) + d[7:9] + np.array(ctrl.gains.L0) * eps
    np.testing.assert_allclose(u, expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(pout, 0.0)
    np.testing.assert_allclose(sig[:4], np.r_[e, eps], rtol=1e-14)


def test_bad_gains_name_the_field():
    from aan._validate import ConfigError

    with pytest.raises(ConfigError, match="Q_K"):
        HanGains(Q_K=(50.0,))
    with pytest.raises(ConfigError, match="gamma_bounds"):
        HanGains(gamma_bounds=(-1.5, 0.5))
    with pytest.raises(ConfigError, match="L_bounds"):
        HanGains(L_bounds=(0.0, 3.0))


def test_paper_fast_loop_gain_is_unstable_without_learning():
    """k_fast = 0.2 (Han 2023 §IV): ζ = 0.047, and the loop diverges within the first operation with
    learning off (eq. (31)); the oscillation of the spring deflection grows by an order of magnitude."""
    from aan.patients import ConstantTorque
    from aan.robots import SEAParams
    from aan.robots.sea import K_FAST_PAPER
    from aan.sim import SafetyConfig, SimOptions, simulate
    from aan.trajectories import RoundTripReaching

    ref = RoundTripReaching()
    q0, qd0, _ = ref.joint([0.0])
    res = simulate(SEAArm2(sea=SEAParams(k_fast=K_FAST_PAPER)), ConstantTorque([0.0, 0.0]), ref, HanController(),
                   q0=q0[0], qd0=qd0[0], options=SimOptions(trial_period=4.0, trials=1, record_every=10),
                   safety=SafetyConfig(torque_limit=(1e3, 1e3)))
    # the runaway leaves the robot's workspace and the engine stops the trial there (NaN afterwards)
    assert res.status_name(0) == "out_of_workspace"
    defl = np.abs(res.signal("th1", 0) - res.signal("q1", 0))
    ran = np.isfinite(defl)
    assert ran.sum() > 40 and np.all(ran[:ran.sum()])  # it ran for a while, then stopped
    defl = defl[ran]
    n = len(defl) // 4
    assert defl[-n:].max() > 5 * defl[:n].max()
    assert res.signal("cart_err", 0)[ran][-n:].max() > 0.1  # > 10 cm off the path before the stop


# ---------------------------------------------------------------------------
# learning rates: the memory factor 1/(1 + (1+γ)Q) of the exact update
# ---------------------------------------------------------------------------
@given(prev=finite, q=st.floats(1e-3, 100.0), g=st.floats(-0.99, 0.99), target=finite)
def test_exact_update_splits_into_memory_and_current_instant(prev, q, g, target):
    """X = m X(t−T) + m Q target with m = 1/(1 + (1+γ)Q) (the closed form of eq. (30) solved exactly)."""
    m = float(han2023.memory_factor(g, q))
    assert m == pytest.approx(1.0 / (1.0 + (1.0 + g) * q), rel=1e-15)
    assert _learn(prev, q, g, target) == pytest.approx(m * prev + m * q * target, rel=1e-9, abs=1e-9)


def test_paper_rates_are_an_instantaneous_gain_and_the_memory_preset_carries_over():
    """Q = 50/10/20 (γ = 0): the previous operation keeps 2.0 / 9.1 / 4.8 % and the current instant 98 / 91 / 95 %;
    the memory preset (the paper's / 100) keeps 67 / 91 / 83 %."""
    paper, memory = han2023.LEARNING_RATES["paper"], han2023.LEARNING_RATES["memory"]
    m_paper = [float(han2023.memory_factor(0.0, paper[k][0])) for k in ("Q_K", "Q_D", "Q_tau")]
    m_mem = [float(han2023.memory_factor(0.0, memory[k][0])) for k in ("Q_K", "Q_D", "Q_tau")]
    np.testing.assert_allclose(m_paper, [1 / 51, 1 / 11, 1 / 21], rtol=1e-14)
    np.testing.assert_allclose(m_mem, [1 / 1.5, 1 / 1.1, 1 / 1.2], rtol=1e-14)
    assert 1 - m_paper[0] == pytest.approx(0.980, abs=1e-3)
    assert all(0.05 <= memory[k][0] <= 1.0 for k in memory)
    g = HanGains.with_rates("memory", lam=5.0)
    assert (g.Q_K, g.Q_D, g.Q_tau, g.lam) == ((0.5, 0.5), (0.1, 0.1), (0.2, 0.2), 5.0)
    assert HanGains.with_rates("paper") == HanGains()


def test_named_rates_and_explicit_rates_exclude_each_other():
    from aan._validate import ConfigError

    with pytest.raises(ConfigError, match="Q_tau"):
        HanGains.with_rates("memory", Q_tau=(1.0, 1.0))
    with pytest.raises(ConfigError, match="learning_rates"):
        HanGains.with_rates("fast")


@pytest.mark.parametrize("rates", ["paper", "memory"])
def test_learned_profile_carries_over_with_the_predicted_weight(rates):
    """In a simulated Case I, each sample of τ(t) in operation i is m·τ_{i−1}(t) + m·Q_τ·ε_i(t), m = 1/(1+(1+γ_i)Q_τ),
    exactly (the engine's learned-profile mechanism and eq. (30)), and likewise K_jj with Q_K and εⱼeⱼ and D_jj with
    Q_D and εⱼėⱼ (the rates differ: Q_K = 5 Q_D, so a rate swapped fails); with the memory preset the carried part
    m·τ_{i−1} is about half of τ and growing, with the paper's rates a few per cent."""
    from aan.scenarios import get

    sc = get("han2023/case1")
    run, = sc.runs({"operations": 4, "record_every": 1, "learning_rates": rates})
    res = run.execute()
    gam = res.record("gamma")[:, 0]
    Q = run.controller.gains.Q_tau
    g = run.controller.gains
    carried = []
    for i in range(2, 4):  # operation 1 learns nothing (eq. (31)); 2 carries zero; 3 and 4 carry
        for j in (1, 2):
            tau, tau_prev = res.signal(f"tau{j}", i), res.signal(f"tau{j}", i - 1)
            eps = res.signal(f"eps{j}", i)
            m = float(han2023.memory_factor(gam[i], Q[j - 1]))
            np.testing.assert_allclose(tau, m * tau_prev + m * Q[j - 1] * eps, rtol=1e-10, atol=1e-12)
            carried.append(np.abs(m * tau_prev).sum() / np.abs(tau).sum())
            # the diagonal stiffness and damping, each with its own rate: K_jj ← ε_j e_j (Q_K), D_jj ← ε_j ė_j (Q_D),
            # ė_j = ε_j − λ e_j (Han's e = q_d − q)
            e = res.signal(f"e{j}", i)
            ed = eps - g.lam * e
            for name, Qx, target in ((f"K{j}{j}", g.Q_K[j - 1], eps * e), (f"D{j}{j}", g.Q_D[j - 1], eps * ed)):
                X, X_prev = res.signal(name, i), res.signal(name, i - 1)
                mx = float(han2023.memory_factor(gam[i], Qx))
                np.testing.assert_allclose(X, mx * X_prev + mx * Qx * target, rtol=1e-9,
                                           atol=1e-12 * np.abs(X).max(), err_msg=f"{name}, operation {i + 1}")
    if rates == "memory":
        assert min(carried) > 0.4  # 0.48 in operation 3, 0.64 in operation 4
    else:
        assert max(carried) < 0.1  # 0.065 and 0.083


# ---------------------------------------------------------------------------
# every term of eqs. (21)–(22) and (30) at one hand-computed point, learning on
# ---------------------------------------------------------------------------
# hand-chosen model terms in the mcg layout [M11, M12, M22, C11, C12, C21, C22, G1, G2]
D_HAND = np.array([2.0, 0.3, 1.0, 0.1, -0.2, 0.4, 0.05, 1.5, -0.7])


def _hand_pc(learn, gamma=0.25):
    """λ = 2, J = 0.5, L = diag(2, 3), Q_K = diag(50, 5), Q_D = diag(10, 2), Q_τ = diag(20, 4): every rate
    distinct, so a rate or row swapped changes the answer."""
    g = HanGains(lam=2.0, L0=(2.0, 3.0), Q_K=(50.0, 5.0), Q_D=(10.0, 2.0), Q_tau=(20.0, 4.0))
    pc = HanController(gains=g, J=0.5).base_params()
    pc[han2023.O_LEARN] = 1.0 if learn else 0.0
    pc[han2023.O_GAMMA] = gamma
    return pc


def _hand_call(pc, prof_prev, x=None, r=None, tau_h=(0.0, 0.0), w=None):
    x = np.r_[0.3, 0.5, 1.0, -0.5, 0.0, 0.0, 0.0, 0.0] if x is None else x
    r = np.r_[0.4, 0.3, 1.3, 0.0, 0.2, -0.1] if r is None else r
    u = np.full(2, np.nan)
    sig = np.full(len(han2023.SIGNALS), np.nan)
    pout = np.full(han2023.N_PROFILE, np.nan)
    w = np.zeros(han2023.SCRATCH.size) if w is None else w
    x, r = np.asarray(x, float), np.asarray(r, float)
    han2023.han_law(pc, np.zeros(1), 0.0, 0.0, x, 8, r, np.asarray(tau_h, float),
                    np.asarray(prof_prev, float), _with_kinematics(D_HAND, x, r), u, sig, pout, w)
    return u, sig, pout


#: previous operation's profile at this phase: K(t−T) = [[1, 2], [3, 4]], D(t−T) = [[0.5, −1], [1, 2]],
#: τ(t−T) = (0.2, −0.1)
PROF_PREV = np.array([1.0, 2.0, 3.0, 4.0, 0.5, -1.0, 1.0, 2.0, 0.2, -0.1])


def test_learning_law_eq30_hand_values_with_distinct_rates():
    """Han's e = q_d − q = (0.4 − 0.3, 0.3 − 0.5) = (0.1, −0.2), ė = (1.3 − 1.0, 0 + 0.5) = (0.3, 0.5),
    ε = ė + λe = (0.5, 0.1); γ = 0.25, so 1 + γ = 1.25.

    Eq. (30) with Q on the left (Q ε eᵀ scales row i by Q_i), solved for X(t):
    X = (X(t−T) + Q_i·target)/(1 + 1.25 Q_i), denominators 63.5 / 7.25 (Q_K), 13.5 / 3.5 (Q_D), 26 / 6 (Q_τ).

    * K: ε eᵀ = [[0.05, −0.1], [0.01, −0.02]] → K = [[3.5, −3], [3.05, 3.9]] / [63.5; 7.25];
    * D: ε ėᵀ = [[0.15, 0.25], [0.03, 0.05]] → D = [[2.0, 1.5], [1.06, 2.1]] / [13.5; 3.5];
    * τ: ε → τ = (10.2/26, 0.3/6).
    """
    pc = _hand_pc(learn=True)
    u, sig, pout = _hand_call(pc, PROF_PREV)
    K = np.array([[3.5 / 63.5, -3.0 / 63.5], [3.05 / 7.25, 3.9 / 7.25]])
    D = np.array([[2.0 / 13.5, 1.5 / 13.5], [1.06 / 3.5, 2.1 / 3.5]])
    tau = np.array([10.2 / 26.0, 0.3 / 6.0])
    np.testing.assert_allclose(pout, np.r_[K.ravel(), D.ravel(), tau], rtol=1e-13, atol=1e-15)
    names = han2023.SIGNALS
    for name, v in (("K11", K[0, 0]), ("K22", K[1, 1]), ("D11", D[0, 0]), ("D22", D[1, 1]),
                    ("tau1", tau[0]), ("tau2", tau[1])):
        assert sig[names.index(name)] == pytest.approx(v, rel=1e-13)
    # the printed eq. (30) holds for every element with its own rate: X − X(t−T) = Q (target − (1+γ) X)
    e, ed = np.array([0.1, -0.2]), np.array([0.3, 0.5])
    eps = ed + 2.0 * e
    for X, Xp, Q, target in ((K, PROF_PREV[:4].reshape(2, 2), [50.0, 5.0], np.outer(eps, e)),
                             (D, PROF_PREV[4:8].reshape(2, 2), [10.0, 2.0], np.outer(eps, ed)),
                             (tau, PROF_PREV[8:], [20.0, 4.0], eps)):
        Qm = np.diag(Q)
        np.testing.assert_allclose(X - Xp, Qm @ (target - 1.25 * X), rtol=1e-12, atol=1e-14)


def test_control_law_eq21_hand_value_learning_on_and_off():
    """q̈_ref = q̈_d + λė = (0.2 + 0.6, −0.1 + 1.0) = (0.8, 0.9), q̇_ref = q̇_d + λe = (1.5, −0.4);
    (M + J) q̈_ref = ([2.5, 0.3; 0.3, 1.5]·(0.8, 0.9)) = (2.27, 1.59); C q̇_ref = (0.15 + 0.08, 0.6 − 0.02)
    = (0.23, 0.58); u_ref = (2.27 + 0.23 + 1.5, 1.59 + 0.58 − 0.7) = (4.0, 1.47); L ε = (2·0.5, 3·0.1) = (1.0, 0.3).

    Learning off (eq. (31)): u = u_ref + Lε = (5.0, 1.77). Learning on: + K e + D ė + τ with the learned values
    of the previous test (K, D not symmetric, so a transposed product changes the answer).
    """
    u_off, _, pout_off = _hand_call(_hand_pc(learn=False), PROF_PREV)
    np.testing.assert_allclose(u_off, [5.0, 1.77], rtol=0, atol=1e-13)
    np.testing.assert_array_equal(pout_off, 0.0)
    u_on, sig, _ = _hand_call(_hand_pc(learn=True), PROF_PREV)
    K = np.array([[3.5 / 63.5, -3.0 / 63.5], [3.05 / 7.25, 3.9 / 7.25]])
    D = np.array([[2.0 / 13.5, 1.5 / 13.5], [1.06 / 3.5, 2.1 / 3.5]])
    tau = np.array([10.2 / 26.0, 0.3 / 6.0])
    e, ed = np.array([0.1, -0.2]), np.array([0.3, 0.5])
    expected = np.array([5.0, 1.77]) + K @ e + D @ ed + tau
    np.testing.assert_allclose(u_on, expected, rtol=0, atol=1e-13)
    assert sig[han2023.SIGNALS.index("u_sq")] == pytest.approx(expected @ expected, rel=1e-13)
    np.testing.assert_allclose(sig[:4], [0.1, -0.2, 0.5, 0.1], rtol=1e-14)


def test_forgetting_factor_enters_every_learned_term():
    """γ = −0.5 halves (1 + γ): denominators 1 + 0.5·Q: K11 = 3.5/26, D11 = 2.0/6, τ1 = 10.2/11."""
    _, _, pout = _hand_call(_hand_pc(learn=True, gamma=-0.5), PROF_PREV)
    np.testing.assert_allclose(pout[[0, 4, 8]], [3.5 / 26.0, 2.0 / 6.0, 10.2 / 11.0], rtol=1e-13)


def _fk(q, l1, l2):
    """Planar forward kinematics: p = (l1 cos q1 + l2 cos(q1+q2), l1 sin q1 + l2 sin(q1+q2))."""
    return np.array([l1 * np.cos(q[0]) + l2 * np.cos(q[0] + q[1]), l1 * np.sin(q[0]) + l2 * np.sin(q[0] + q[1])])


def test_force_projection_uses_the_actual_jacobian_and_the_reference_direction():
    """F = J(q)^{-T} τ_h at the *actual* q, projected on the direction of J(q_d) q̇_d (eqs. (24)–(25)).

    q = (1.2, −1.4) ≠ q_d = (1.0, −1.2); q̇_d with J(q_d) q̇_d = (0.3, 0.4): direction t = (0.6, 0.8),
    normal (−t_y, t_x) = (−0.8, 0.6). With F = (1, 2): F_∥ = 0.6 + 1.6 = 2.2, F_⊥ = −0.8 + 1.2 = 0.4;
    with F = (−1, −2): F_⊥ = −0.4, |F_⊥| = 0.4. Where q̇_d = 0 the last direction is kept.
    """
    l1, l2 = HAN_LINKS.l1, HAN_LINKS.l2
    q, q_d = np.array([1.2, -1.4]), np.array([1.0, -1.2])
    qdot_d = np.linalg.solve(planar_jacobian(q_d, l1, l2), [0.3, 0.4])
    Jq = planar_jacobian(q, l1, l2)
    pc = HanController().base_params()
    names = han2023.SIGNALS
    x = np.r_[q, 0.0, 0.0, q, 0.0, 0.0]
    w = np.zeros(han2023.SCRATCH.size)
    for F, par, perp in (([1.0, 2.0], 2.2, 0.4), ([-1.0, -2.0], -2.2, -0.4)):
        _, sig, _ = _hand_call(pc, np.zeros(han2023.N_PROFILE), x=x, r=np.r_[q_d, qdot_d, 0.0, 0.0],
                               tau_h=Jq.T @ np.array(F), w=w)
        assert sig[names.index("F_par")] == pytest.approx(par, abs=1e-12)
        assert sig[names.index("F_perp")] == pytest.approx(perp, abs=1e-12)
        assert sig[names.index("F_perp_abs")] == pytest.approx(abs(perp), abs=1e-12)
        assert sig[names.index("cart_err")] == pytest.approx(np.linalg.norm(_fk(q, l1, l2) - _fk(q_d, l1, l2)),
                                                             rel=1e-12)
    # at rest on the reference (a target): the direction of the previous call is kept
    _, sig, _ = _hand_call(pc, np.zeros(han2023.N_PROFILE), x=x, r=np.r_[q_d, 0.0, 0.0, 0.0, 0.0],
                           tau_h=Jq.T @ np.array([1.0, 2.0]), w=w)
    assert sig[names.index("F_par")] == pytest.approx(2.2, abs=1e-12)
    assert sig[names.index("F_perp")] == pytest.approx(0.4, abs=1e-12)


def _summary_stats(i, F_par, F_perp_abs, F_perp):
    """Trial summary with the named means; rms and final hold decoys (reading them changes the answer)."""
    names = han2023.SIGNALS
    B = len(F_par)
    mean = np.zeros((B, len(names)))
    mean[:, names.index("F_par")] = F_par
    mean[:, names.index("F_perp_abs")] = F_perp_abs
    mean[:, names.index("F_perp")] = F_perp
    return TrialSummary(i, names, mean, np.full_like(mean, 5.0), np.full_like(mean, -5.0), np.zeros((B, 8)))


@pytest.mark.parametrize("vertical, zeta", [("abs", 0.2), ("signed", -0.2)])
def test_adapter_reads_the_trial_mean_of_the_configured_vertical_signal(vertical, zeta):
    """Mean F_⊥ = −0.8 (|·| > 0.5 → ζ = −0.2, eq. (51)) but mean |F_⊥| = 0.05 (< 0.1 → ζ = +0.2): the
    reading decides γ₂ = (1 + ζ)(1 + 0) − 1 = ζ. F_∥ mean = 2 → η = −0.2 (eq. (50)), L₂ = 0.8 L₀ = (1.6, 2.4);
    the rms/final decoys (5, −5) would give η = 2 (|r| > 3) and ζ = −0.2."""
    g = HanGains(L0=(2.0, 3.0), vertical=vertical, L_bounds=(0.5, 10.0))
    ad = HanController(gains=g).adapter(1)
    ad.before_trial(0, [])
    pc, rec = ad.before_trial(1, [_summary_stats(0, [2.0], [0.05], [-0.8])])
    assert rec["gamma"][0] == pytest.approx(zeta, abs=1e-15)
    assert pc[0, han2023.O_GAMMA] == pytest.approx(zeta, abs=1e-15)
    np.testing.assert_allclose(pc[0, han2023.O_L:han2023.O_L + 2], [1.6, 2.4], rtol=1e-14)
    np.testing.assert_allclose([rec["L1"][0], rec["L2"][0]], [1.6, 2.4], rtol=1e-14)
    assert rec["r_tangential_prev"][0] == 2.0
    assert rec["r_vertical_prev"][0] == (0.05 if vertical == "abs" else -0.8)


def test_adapter_eta_is_the_cumulative_eq28_rate():
    """Eq. (28): L_i = (1 + η_i) L₀ with η_i = (1 + η)(1 + η_{i−1}) − 1. r = −2 (η = 0.2), then r = −2, then
    r = 0.5 (η = 0): η₁ = 0.2, η₂ = 1.2² − 1 = 0.44, η₃ = 0.44; with the upper bound 2.5 on L = 2(1 + η₂) = 2.88
    the clamp gives L = 2.5 and η₂ = 0.25."""
    for hi, etas in ((10.0, [0.2, 0.44, 0.44]), (2.5, [0.2, 0.25, 0.25])):
        ad = HanController(gains=HanGains(L_bounds=(0.5, hi))).adapter(1)
        ad.before_trial(0, [])
        hist = []
        for i, r in enumerate([-2.0, -2.0, 0.5], start=1):
            hist.append(_summary_stats(i - 1, [r], [0.3], [0.3]))
            _, rec = ad.before_trial(i, hist)
            assert rec["eta"][0] == pytest.approx(etas[i - 1], rel=1e-14)
            assert rec["L1"][0] == pytest.approx(2.0 * (1 + etas[i - 1]), rel=1e-14)
            assert rec["gamma"][0] == 0.0  # 0.1 <= |r_v| = 0.3 <= 0.5: ζ = 0


def test_initial_gain_outside_the_bounds_is_clamped_and_counted():
    """L0 = (12, 2) against L ∈ [0.5, 4.18] (the independent check's case: 12 against a derived 4.18): operation 1
    runs with L = (4.18, 2), not 12, and the clamp is counted; an L0 inside the bounds is not touched."""
    g = HanGains(L0=(12.0, 2.0), L_bounds=(0.5, 4.18))
    pc, rec = HanController(gains=g).adapter(2).before_trial(0, [])
    np.testing.assert_array_equal(pc[:, han2023.O_L:han2023.O_L + 2], [[4.18, 2.0]] * 2)
    np.testing.assert_array_equal(rec["L1"], [4.18, 4.18])
    np.testing.assert_array_equal(rec["clamps_L"], [1.0, 1.0])
    pc, rec = HanController(gains=HanGains(L0=(2.0, 3.0), L_bounds=(0.5, 4.18))).adapter(1).before_trial(0, [])
    np.testing.assert_array_equal(pc[0, han2023.O_L:han2023.O_L + 2], [2.0, 3.0])
    assert rec["clamps_L"][0] == 0.0
