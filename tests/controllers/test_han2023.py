"""Han 2023 robot-level controller: exact implicit learning, adaptation tables, force projections."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from aan.controllers import han2023
from aan.controllers.han2023 import HanController, HanGains, _learn, eta_rate, zeta_rate
from aan.robots import HAN_LINKS, SEAArm2
from aan.robots.sea import N_MCG, sea_dynamics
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
    return TrialSummary(i, names, mean, mean.copy(), mean.copy(), np.zeros((len(F_par), 8)))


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


def _call_law(pc, x, r, tau_h, kprev=None):
    arm = SEAArm2()
    d = np.empty(N_MCG)
    sea_dynamics(arm.packed(), x, d)
    u = np.empty(2)
    sig = np.empty(len(han2023.SIGNALS))
    pout = np.empty(han2023.N_PROFILE)
    w = np.zeros(64)
    han2023.han_law(pc, 0.0, x, 8, r, np.asarray(tau_h, float),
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
    defl = np.abs(res.signal("th1", 0) - res.signal("q1", 0))
    n = len(defl) // 4
    assert defl[-n:].max() > 5 * defl[:n].max()
    assert res.signal("cart_err", 0)[-n:].max() > 0.1  # > 10 cm off the path by the end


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
    exactly (the engine's learned-profile mechanism and eq. (30)); with the memory preset the carried part
    m·τ_{i−1} is about half of τ and growing, with the paper's rates a few per cent."""
    from aan.scenarios import get

    sc = get("han2023/case1")
    run, = sc.runs({"operations": 4, "record_every": 1, "learning_rates": rates})
    res = run.execute()
    gam = res.record("gamma")[:, 0]
    Q = run.controller.gains.Q_tau
    carried = []
    for i in range(2, 4):  # operation 1 learns nothing (eq. (31)); 2 carries zero; 3 and 4 carry
        for j in (1, 2):
            tau, tau_prev = res.signal(f"tau{j}", i), res.signal(f"tau{j}", i - 1)
            eps = res.signal(f"eps{j}", i)
            m = float(han2023.memory_factor(gam[i], Q[j - 1]))
            np.testing.assert_allclose(tau, m * tau_prev + m * Q[j - 1] * eps, rtol=1e-10, atol=1e-12)
            carried.append(np.abs(m * tau_prev).sum() / np.abs(tau).sum())
    if rates == "memory":
        assert min(carried) > 0.4  # 0.48 in operation 3, 0.64 in operation 4
    else:
        assert max(carried) < 0.1  # 0.065 and 0.083
