"""Cao 2021 iterative AAN law: closed forms, Lemma 1, the kernel vs numpy, paper §3 numbers.

Oracles:

* the trial-end steady state of M ṡ + C s + K s = τ with eq. (7): K s = τ, s₂ = 0,
  c s₁³ + c w K_prev s₁ = τ₁, solved independently (numpy.roots and brentq);
* Lemma 1 (K symmetric positive definite), with Weyl's bound λ_min(K) ≥ c w_prev λ_min(K_prev);
* eq. (6) in the X = w vec K form, against the numpy reference of eq. (7);
* a numpy re-implementation of eq. (3)/(25) for the compiled law;
* the numbers printed in Cao 2021 §3.1 / §3.4 with the tolerances stated per test.
"""

from __future__ import annotations

import inspect

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.optimize import brentq

import aan.scenarios as scenarios
from aan.sim.layout import N_DYN
from aan._validate import ConfigError
from aan.controllers import CaoController, ErrorFactor, FixedFactor, TorqueFactor
from aan.controllers import cao2021
from aan.controllers.cao2021 import (O_C, O_OBS, O_PREV_S, O_WPREV, sigmoid, stiffness_coefficient,
                                     stiffness_update)
from aan.metrics import stiffness_mean, trial_metrics
from aan.sim import TrialSummary as TrialSummaryT
from aan.robots import Arm2, Arm2Params
from paper_model import impedance_np, sigmoid_np

TAU = 10.0
GAMMA = 0.01


def kmat(res, trial, robot=0):
    """Recorded K(t) of one trial as (n, 2, 2)."""
    return np.stack([res.signal(n, trial, robot) for n in ("K11", "K12", "K21", "K22")], axis=-1).reshape(-1, 2, 2)


# ---------------------------------------------------------------------------
# closed-form steady state
# ---------------------------------------------------------------------------
def steady_state_roots(w, n_trials=4, K0=1.0):
    """Trial-end s₁ from c s³ + c w K_prev s = τ, K_prev = K0 then τ / s_{i−1} (numpy.roots)."""
    c = stiffness_coefficient(w, GAMMA)
    out, kprev = [], K0
    for _ in range(n_trials):
        r = np.roots([c, 0.0, c * w * kprev, -TAU])
        real = r[np.abs(r.imag) < 1e-12].real
        assert real.size == 1  # the cubic is monotone in s: exactly one real root
        out.append(real[0])
        kprev = TAU / real[0]
    return np.array(out)


def steady_state_brentq(w, n_trials=4, K0=1.0):
    c = float(stiffness_coefficient(w, GAMMA))
    out, kprev = [], K0
    for _ in range(n_trials):
        s = brentq(lambda s: c * s**3 + c * w * kprev * s - TAU, 0.0, 100.0, xtol=1e-15, rtol=1e-15)
        out.append(s)
        kprev = TAU / s
    return np.array(out)


def test_closed_form_values_w04():
    expected = [1.51272, 1.07202, 0.89667, 0.79779]  # 5 decimals
    np.testing.assert_allclose(steady_state_roots(0.4), expected, atol=5e-6)
    np.testing.assert_allclose(steady_state_brentq(0.4), steady_state_roots(0.4), rtol=1e-12)


@pytest.mark.parametrize("w", [0.4, 0.6])
def test_trial_end_error_solves_the_steady_state_cubic(scenario_results, w):
    res = scenario_results("cao2021/3.1", {"interaction_factor": w})["cao"]
    s_end = res.stat("final", "s1", "s2")[:, 0, :]
    # the transient decays within T = 10 s far below this tolerance (observed ~1e-10)
    np.testing.assert_allclose(s_end[:, 0], steady_state_brentq(w), atol=1e-6)
    assert np.all(np.abs(s_end[:, 1]) < 2e-3)
    # and the trial-end stiffness satisfies K s = τ (the steady state of M ṡ + C s + K s = τ)
    K_end = res.stat("final", "K11", "K12", "K21", "K22")[:, 0, :].reshape(-1, 2, 2)
    np.testing.assert_allclose(np.einsum("tij,tj->ti", K_end, s_end), np.tile([TAU, 0.0], (4, 1)), atol=1e-5)


# ---------------------------------------------------------------------------
# paper §3.1 (acceptance)
# ---------------------------------------------------------------------------
PAPER_31 = {
    0.4: ([1.513, 1.072, 0.896, 0.798], [13.048, 0.956]),
    0.6: ([1.723, 1.231, 1.034, 0.924], [11.237, 0.922]),
}


@pytest.mark.parametrize("w", [0.4, 0.6])
def test_paper_31_tracking_errors_and_mean_stiffness(scenario_results, w):
    res = scenario_results("cao2021/3.1", {"interaction_factor": w})["cao"]
    rows = trial_metrics(res)
    errors, k_diag = PAPER_31[w]
    got = np.array([r["error_end"] for r in rows])
    np.testing.assert_allclose(got[:, 0], errors, atol=2e-3)  # paper prints 3 decimals
    np.testing.assert_allclose(got[:, 1], 0.0, atol=2e-3)      # paper: [·, 0]ᵀ
    Kbar = np.array(rows[-1]["stiffness_mean"])
    np.testing.assert_allclose(np.diag(Kbar), k_diag, rtol=0.05)
    assert abs(Kbar[0, 1] - Kbar[1, 0]) <= 1e-12
    assert all(r["w"] == w for r in rows)
    assert not any(r["diverged"] for r in rows)


def test_paper_31_larger_w_gives_larger_error_and_smaller_stiffness(scenario_results):
    """§3.1: 'a larger w_i can lead to the larger allowable tracking errors and the smaller stiffness'."""
    a = scenario_results("cao2021/3.1", {"interaction_factor": 0.4})["cao"]
    b = scenario_results("cao2021/3.1", {"interaction_factor": 0.6})["cao"]
    assert np.all(b.stat("final", "s1")[:, 0, 0] > a.stat("final", "s1")[:, 0, 0])
    Ka, Kb = stiffness_mean(a)[:, 0], stiffness_mean(b)[:, 0]
    assert np.all(Kb[:, 0, 0] < Ka[:, 0, 0]) and np.all(Kb[:, 1, 1] < Ka[:, 1, 1])
    # the error decreases from trial to trial (Theorem 1: V decreases until the bounded set)
    assert np.all(np.diff(a.stat("final", "s1")[:, 0, 0]) < 0)


# ---------------------------------------------------------------------------
# Lemma 1 and eq. (6)/(7), numpy reference
# ---------------------------------------------------------------------------
def spd_from(theta, l1, l2):
    R = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    A = R @ np.diag([l1, l2]) @ R.T
    return 0.5 * (A + A.T)


unit_open = st.floats(1e-3, 1 - 1e-3)
eig = st.floats(1e-3, 1e3)
svec = st.lists(st.floats(-100, 100), min_size=2, max_size=2)


@settings(max_examples=300, deadline=None)
@given(theta=st.floats(0, np.pi), l1=eig, l2=eig, ws=st.lists(unit_open, min_size=2, max_size=6),
       gamma=st.floats(1e-4, 10.0), ss=st.lists(svec, min_size=5, max_size=5))
def test_lemma1_stiffness_update_stays_spd(theta, l1, l2, ws, gamma, ss):
    K = spd_from(theta, l1, l2)
    w_prev = ws[0]
    for i, w in enumerate(ws[1:]):
        s = np.array(ss[i % len(ss)])
        K_new = stiffness_update(s, K, w, w_prev, gamma)
        c = float(stiffness_coefficient(w, gamma))
        assert c > 0
        np.testing.assert_array_equal(K_new, K_new.T)
        lam = np.linalg.eigvalsh(K_new)
        # Weyl: λmin(c(ssᵀ + w_prev K)) ≥ c w_prev λmin(K) > 0
        bound = c * w_prev * np.linalg.eigvalsh(K).min()
        assert lam.min() >= bound * (1 - 1e-9) - 1e-12 * np.abs(K_new).max()
        assert lam.min() > 0
        np.linalg.cholesky(K_new)
        # eq. (6): X = w vec K satisfies X = (1−w)/(1+γ−w) [vec(ssᵀ) + X(t−T)], X(t−T) = w_prev vec K_prev
        X = w * K_new
        np.testing.assert_allclose(X, (1 - w) / (1 + gamma - w) * (np.outer(s, s) + w_prev * K),
                                   rtol=1e-12, atol=1e-12 * np.abs(X).max())
        K, w_prev = K_new, w


@settings(max_examples=100, deadline=None)
@given(w=st.floats(1e-6, 1 - 1e-6), gamma=st.floats(1e-6, 1e3))
def test_stiffness_coefficient_formula_and_sign(w, gamma):
    c = stiffness_coefficient(w, gamma)
    assert c == pytest.approx((1 - w) / ((1 + gamma - w) * w), rel=1e-14)
    assert c > 0
    # larger w → smaller c (the 'more compliant' direction of the interaction factor)
    assert stiffness_coefficient(min(w * 1.01, 1 - 1e-7), gamma) < c


def test_sigmoid_is_the_logistic_function_without_overflow():
    x = np.linspace(-30, 30, 121)
    np.testing.assert_allclose(sigmoid(x), sigmoid_np(x), rtol=1e-14)
    with np.errstate(over="raise"):
        v = sigmoid(np.array([-1e4, -800.0, 800.0, 1e4]))
    np.testing.assert_array_equal(v, [0.0, 0.0, 1.0, 1.0])
    assert sigmoid(0.0) == 0.5


# ---------------------------------------------------------------------------
# the compiled law vs numpy
# ---------------------------------------------------------------------------
# Kernel ABI of a controller law (aan.sim.kernel docstring); one place to update if it changes.
LAW_ARGS = ("pc", "pst", "t", "trial", "x", "oz", "r", "tau_meas", "kprev", "d", "u", "sig", "pout", "w")


def test_cao_law_kernel_abi():
    """Guard: the direct kernel calls below follow this signature."""
    assert tuple(inspect.signature(cao2021.cao_law.py_func).parameters) == LAW_ARGS


def call_cao_law(pc, x, r, kprev, model=Arm2Params()):
    """Call the compiled law as the engine does: d = dynamics(model, x) first, observer at x[4:8]."""
    arm = Arm2(model)
    d = np.full(N_DYN, np.nan)
    arm.dynamics_kernel(model.packed(), np.ascontiguousarray(x[:4]), d)
    u = np.full(2, np.nan)
    sig = np.full(len(cao2021.SIGNALS), np.nan)
    pout = np.full(cao2021.N_PROFILE_KS, np.nan)
    w = np.full(1, np.nan)
    tau_meas = np.array([3.0, -1.0])
    cao2021.cao_law(pc, np.zeros(1), 0.25, 0.0, np.ascontiguousarray(x), 4, r, tau_meas, kprev, d, u, sig, pout, w)
    return u, sig, pout


def sym(p):
    """The 2x2 K of a packed profile sample [K11, K12, K22, ...]."""
    return np.array([[p[0], p[1]], [p[1], p[2]]])


def random_law_inputs(rng, observer=False):
    x = np.r_[rng.uniform(-3, 3, 2), rng.normal(0, 2, 2)]
    if observer:
        x = np.r_[x, rng.normal(0, 1, 2), rng.normal(0, 10, 2)]  # [p̂, τ̂]
    r = np.r_[rng.uniform(-1, 1, 2), rng.normal(0, 1, 2), rng.normal(0, 1, 2)]
    K = spd_from(rng.uniform(0, np.pi), *rng.uniform(0.01, 20, 2))
    kprev = np.r_[K[0, 0], K[0, 1], K[1, 1], rng.normal(0, 2, 2)]  # [K11, K12, K22, s1, s2]
    w_i, w_prev = rng.uniform(0.01, 0.99, 2)
    gamma = rng.uniform(1e-3, 1.0)
    return x, r, kprev, w_i, w_prev, gamma


@pytest.mark.parametrize("s_source", ["current", "previous"])
def test_compiled_cao_law_equals_numpy_reference(rng, s_source):
    ctrl = CaoController(s_source=s_source)
    for _ in range(300):
        x, r, kprev, w_i, w_prev, gamma = random_law_inputs(rng)
        pc = ctrl.base_params()
        pc[O_C] = stiffness_coefficient(w_i, gamma)
        pc[O_WPREV] = w_prev
        u, sig, pout = call_cao_law(pc, x, r, kprev)
        s_now = (x[2:4] - r[2:4]) + (x[:2] - r[:2])
        s_used = s_now if s_source == "current" else kprev[3:5]
        K_ref = stiffness_update(s_used, sym(kprev), w_i, w_prev, gamma)
        np.testing.assert_allclose(pout[:3], K_ref[[0, 0, 1], [0, 1, 1]], rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(sig[4:8], K_ref.ravel(), rtol=1e-13, atol=1e-13)
        assert sig[5] == sig[6]  # K12 == K21 to the bit
        if s_source == "previous":  # s is stored for the next trial only in that reading
            np.testing.assert_allclose(pout[3:5], s_now, rtol=1e-14, atol=1e-14)
        else:
            assert np.isnan(pout[3:5]).all()
        np.testing.assert_allclose(sig[:2], s_now, rtol=1e-14, atol=1e-14)
        assert sig[2] == pytest.approx(np.linalg.norm(s_now), rel=1e-14)
        np.testing.assert_allclose(u, impedance_np(Arm2Params(), x, r, sym(pout)),
                                   rtol=1e-11, atol=1e-10)
        np.testing.assert_allclose(sig[3], np.linalg.norm(x[:2] - r[:2]), rtol=1e-14)
        np.testing.assert_array_equal(sig[8:10], [0.0, 0.0])  # no observer: τ̂ = 0


def test_compiled_cao_law_with_observer_subtracts_the_estimate(rng):
    """Eq. (25): τ_u = eq. (3) − τ̂, with τ̂ = x[oz+2:oz+4] (the observer's states, oz = 4)."""
    from aan.observers import MomentumObserver

    ctrl = CaoController(observer=MomentumObserver())
    for _ in range(100):
        x, r, kprev, w_i, w_prev, gamma = random_law_inputs(rng, observer=True)
        pc = ctrl.base_params()
        assert pc[O_OBS] == 1.0 and pc[O_PREV_S] == 0.0
        pc[O_C] = stiffness_coefficient(w_i, gamma)
        pc[O_WPREV] = w_prev
        u, sig, pout = call_cao_law(pc, x, r, kprev)
        K = sym(pout)
        np.testing.assert_allclose(u, impedance_np(Arm2Params(), x, r, K, comp=x[6:8]), rtol=1e-11, atol=1e-10)
        np.testing.assert_array_equal(sig[8:10], x[6:8])


# hand-chosen M, C, G in the mcg layout [M11, M12, M22, C11, C12, C21, C22, G1, G2]
D_HAND = np.array([2.0, 0.3, 1.0, 0.1, -0.2, 0.4, 0.05, 1.5, -0.7])


def _cao_hand(s_source="current", observer=None, x_extra=()):
    x = np.r_[1.2, 0.4, 0.5, -0.3, x_extra]
    r = np.array([1.0, 0.7, 0.1, 0.2, 0.5, -0.1])
    ctrl = CaoController(s_source=s_source, observer=observer)
    pc = ctrl.base_params()
    pc[O_C] = float(stiffness_coefficient(0.4, 0.1))
    pc[O_WPREV] = 0.6
    kprev = np.array([2.0, 0.5, 3.0, 1.0, 2.0])  # K(t−T) = [[2, 0.5], [0.5, 3]]; s(t−T) = (1, 2)
    u = np.full(2, np.nan)
    sig = np.full(len(cao2021.SIGNALS), np.nan)
    pout = np.full(cao2021.N_PROFILE_KS, np.nan)
    cao2021.cao_law(pc, np.zeros(1), 0.0, 0.0, x, 4, r, np.zeros(2), kprev, D_HAND, u, sig, pout, np.zeros(1))
    return u, sig, pout


def test_stiffness_coefficient_hand_value():
    """c = (1 − w)/((1 + γ − w) w) at w = 0.4, γ = 0.1: 0.6/(0.7 · 0.4) = 15/7."""
    assert float(stiffness_coefficient(0.4, 0.1)) == pytest.approx(15.0 / 7.0, rel=1e-15)


def test_cao_law_eq7_and_eq3_hand_values_with_nonzero_K12():
    """q_e = (0.2, −0.3), q̇_e = (0.4, −0.5), s = (0.6, −0.8); c = 15/7, w_{i−1} = 0.6, K(t−T) = [[2, 0.5], [0.5, 3]].

    Eq. (7): s sᵀ + w_{i−1} K(t−T) = [[0.36 + 1.2, −0.48 + 0.3], [·, 0.64 + 1.8]] = [[1.56, −0.18], [−0.18, 2.44]],
    K = 15/7 · that. K s = 15/7 · (0.936 + 0.144, −0.108 − 1.952) = (16.2/7, −30.9/7).
    Eq. (3): M q̈_r = (0.32, 0.43) with q̈_r = q̈_d − q̇_e = (0.1, 0.4), C q̇_r = (−0.11, −0.015) with
    q̇_r = q̇_d − q_e = (−0.1, 0.5), G = (1.5, −0.7): τ = −K s + M q̈_r + C q̇_r + G
    = (−16.2/7 + 0.32 − 0.11 + 1.5, 30.9/7 + 0.43 − 0.015 − 0.7) = (−0.60429, 4.12929).
    """
    u, sig, pout = _cao_hand()
    K = 15.0 / 7.0 * np.array([[1.56, -0.18], [-0.18, 2.44]])
    np.testing.assert_allclose(pout[:3], [K[0, 0], K[0, 1], K[1, 1]], rtol=1e-14)
    np.testing.assert_allclose(sig[4:8], K.ravel(), rtol=1e-14)
    np.testing.assert_allclose(u, [-16.2 / 7 + 0.32 - 0.11 + 1.5, 30.9 / 7 + 0.43 - 0.015 - 0.7], rtol=0, atol=1e-13)
    np.testing.assert_allclose(sig[:4], [0.6, -0.8, 1.0, np.sqrt(0.13)], rtol=1e-14)


def test_cao_law_previous_trial_s_and_observer_compensation_hand_values():
    """ILC reading: s(t−T) = (1, 2) in eq. (7): s sᵀ + 0.6 K(t−T) = [[2.2, 2.3], [2.3, 5.8]]; the torque still
    uses the current s = (0.6, −0.8) in −K s; the current s is stored for the next trial.
    Eq. (25): the observer's τ̂ = x[oz+2:oz+4] = (2, −1) is subtracted."""
    from aan.observers import MomentumObserver

    u, sig, pout = _cao_hand(s_source="previous")
    K = 15.0 / 7.0 * np.array([[2.2, 2.3], [2.3, 5.8]])
    np.testing.assert_allclose(pout, [K[0, 0], K[0, 1], K[1, 1], 0.6, -0.8], rtol=1e-14)
    Ks = K @ [0.6, -0.8]
    np.testing.assert_allclose(u, -Ks + [0.32 - 0.11 + 1.5, 0.43 - 0.015 - 0.7], rtol=0, atol=1e-13)
    u0, _, _ = _cao_hand()
    u_obs, sig_obs, _ = _cao_hand(observer=MomentumObserver(), x_extra=(0.0, 0.0, 2.0, -1.0))
    np.testing.assert_allclose(u_obs, u0 - [2.0, -1.0], rtol=0, atol=1e-13)
    np.testing.assert_array_equal(sig_obs[8:10], [2.0, -1.0])


def test_error_factor_reads_the_named_signal_and_statistic():
    """w = σ(r̄ − r*) with r* = 0.8: the named (statistic, signal) holds 0.8 + ln 3 (σ = 3/4 exactly); every other
    entry holds 0.8 − ln 3 (σ = 1/4)."""
    names = ("s_norm", "e_norm", "q1")
    for signal, stat, col in (("s_norm_mean", "mean", 0), ("e_norm_mean", "mean", 1), ("q1_end", "final", 2)):
        tables = {k: np.full((1, 3), 0.8 - np.log(3.0)) for k in ("mean", "rms", "final")}
        tables[stat][0, col] = 0.8 + np.log(3.0)
        summ = TrialSummaryT(0, names, tables["mean"], tables["rms"], tables["final"], np.zeros((1, 4)))
        assert ErrorFactor(signal=signal).update(summ)[0] == pytest.approx(0.75, rel=1e-14)
    assert ErrorFactor(w_first=0.3).first(2).tolist() == [0.3, 0.3]


def test_law_uses_the_controller_model_not_the_plant(rng):
    """With a mismatched model (τ_c from the controller's M, C, G) the torque follows the model."""
    model = Arm2Params(m2=0.8, I2=0.07)
    x, r, kprev, w_i, w_prev, gamma = random_law_inputs(rng)
    pc = CaoController(model=model).base_params()
    pc[O_C] = stiffness_coefficient(w_i, gamma)
    pc[O_WPREV] = w_prev
    u, _, pout = call_cao_law(pc, x, r, kprev, model=model)
    K = sym(pout)
    np.testing.assert_allclose(u, impedance_np(model, x, r, K), rtol=1e-11, atol=1e-10)
    assert np.abs(u - impedance_np(Arm2Params(), x, r, K)).max() > 1e-3


# ---------------------------------------------------------------------------
# in the engine
# ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def varying_w_run(scenario_results):
    """§3.4 published computation: w changes every trial (0.4, 0.85, 0.87, 0.82), recorded every step."""
    return scenario_results("cao2021/3.4", {"error_signal": "q1_end", "record_every": 1})["cao"]


def test_engine_stiffness_is_spd_at_every_recorded_step(varying_w_run):
    res = varying_w_run
    assert res.trace_trials == (0, 1, 2, 3)
    for i in res.trace_trials:
        K = kmat(res, i)
        assert K.shape[0] == res.options.steps_per_trial + 1
        np.testing.assert_array_equal(K[:, 0, 1], K[:, 1, 0])
        assert np.linalg.eigvalsh(K).min() > 0.0, f"trial {i + 1}"


def test_engine_applies_eq7_with_previous_trial_profile_and_w_prev(varying_w_run):
    """At every grid sample of trial i: K_i(t) = c_i [s_i(t) s_i(t)ᵀ + w_{i−1} K_{i−1}(t)], K_0 = I, w_0 = w_1."""
    res = varying_w_run
    w = res.record("w")[:, 0]
    c = res.record("c")[:, 0]
    assert len(set(np.round(w, 6))) == 4  # the factor really changes, so w_{i−1} ≠ w_i is exercised
    np.testing.assert_allclose(c, (1 - w) / ((1 + GAMMA - w) * w), rtol=1e-14)
    K_prev = np.broadcast_to(np.eye(2), kmat(res, 0).shape)
    for i in range(4):
        s = np.stack([res.signal("s1", i), res.signal("s2", i)], axis=-1)
        w_prev = w[0] if i == 0 else w[i - 1]
        expected = c[i] * (np.einsum("ni,nj->nij", s, s) + w_prev * K_prev)
        K = kmat(res, i)
        np.testing.assert_allclose(K, expected, rtol=1e-13, atol=1e-13, err_msg=f"trial {i + 1}")
        K_prev = K


def test_first_trial_uses_w0_equal_w1(varying_w_run):
    """Solve K11(0) = c₁ (s₁(0)² + w₀ K0₁₁) for w₀ from the recorded signals; K0 = I."""
    res = varying_w_run
    c1 = res.record("c")[0, 0]
    w1 = res.record("w")[0, 0]
    s1_0 = res.signal("s1", 0)[0]
    assert s1_0 == pytest.approx(3.0)  # q̇e + qe = 1 + 2 at q(0) = [3, 2], q̇(0) = [1, 0]
    w0 = res.signal("K11", 0)[0] / c1 - s1_0**2
    assert w0 == pytest.approx(w1, rel=1e-12)


def test_torque_factor_is_sigmoid_of_previous_mean_torque(scenario_results):
    sc_values = scenarios.get("cao2021/3.2").resolve()
    res = scenario_results("cao2021/3.2")["cao"]
    w = res.record("w")[:, 0]
    tau_mean = res.stat("mean", "tau_h1", "tau_h2")[:, 0, :]
    assert w[0] == sc_values["w_first"]
    expected = sigmoid_np(np.linalg.norm(tau_mean[:-1], axis=1) - sc_values["tau_star"])
    np.testing.assert_allclose(w[1:], expected, rtol=1e-13)


def test_torque_factor_unit():
    from aan.sim import TrialSummary

    names = ("tau_h1", "tau_h2")
    summ = TrialSummary(0, names, np.array([[3.0, 4.0], [1.0, 0.0]]), np.zeros((2, 2)), np.zeros((2, 2)),
                        np.zeros((2, 4)))
    np.testing.assert_allclose(TorqueFactor(4.0).update(summ), sigmoid_np([5.0 - 4.0, 1.0 - 4.0]), rtol=1e-14)
    np.testing.assert_allclose(TorqueFactor(4.0, reduce="joint1").update(summ), sigmoid_np([-1.0, -3.0]),
                               rtol=1e-14)
    assert TorqueFactor(4.0).first(3) == pytest.approx(np.full(3, sigmoid_np(-4.0)))
    np.testing.assert_array_equal(TorqueFactor(4.0, w_first=0.2).first(2), [0.2, 0.2])


def test_error_factor_is_sigmoid_of_previous_mean_error(scenario_results):
    res = scenario_results("cao2021/3.4")["cao"]
    w = res.record("w")[:, 0]
    assert w[0] == 0.4
    r = res.stat("mean", "s_norm")[:, 0, 0]
    np.testing.assert_allclose(w[1:], sigmoid_np(r[:-1] - 0.8), rtol=1e-13)


def test_paper_34_published_computation_and_compliance(scenario_results):
    runs = scenario_results("cao2021/3.4", {"error_signal": "q1_end"})
    cao, mann = runs["cao"], runs["mann"]
    w = cao.record("w")[:, 0]
    np.testing.assert_allclose(w[1:], sigmoid_np(cao.stat("final", "q1")[:-1, 0, 0] - 0.8), rtol=1e-13)
    err = cao.stat("final", "s1", "s2")[:, 0, :]
    np.testing.assert_allclose(err[:, 0], [1.513, 1.666, 1.348, 1.131], atol=2e-3)  # Cao 2021 §3.4
    np.testing.assert_allclose(err[:, 1], 0.0, atol=2e-3)
    # 'the system under the controller defined by eq. (3) behaves more compliantly'
    Kc, Km = stiffness_mean(cao)[-1, 0], stiffness_mean(mann)[-1, 0]
    assert Kc[0, 0] < Km[0, 0] and Kc[1, 1] < Km[1, 1]
    # and by how much: the paper's final mean K of eq. (3) is [9.141, 0.117; 0.117, 0.406] (diagonal within 3 %;
    # the off-diagonal is 0.020 here, see docs/reproduction.md); mAAN's gain is a multiple of K₁ = I, and with
    # K s = τ at the trial end (M ṡ + C s + K s = τ at rest) it is τ₁/s₁(T) = 10/s₁(T)
    np.testing.assert_allclose(np.diag(Kc), [9.141, 0.406], rtol=0.03)
    assert Km[0, 1] == 0.0 and Km[1, 0] == 0.0 and Km[0, 0] == Km[1, 1]
    s_mann = mann.stat("final", "s1")[:, 0, 0]
    np.testing.assert_allclose(mann.record("K11_trial")[:, 0], 10.0 / s_mann, rtol=1e-3)
    np.testing.assert_allclose(stiffness_mean(mann)[:, 0, 0, 0], mann.record("K11_trial")[:, 0], rtol=1e-12)
    assert Km[0, 0] > 1.2 * Kc[0, 0] and Km[1, 1] > 10 * Kc[1, 1]


def test_previous_s_reading_with_zero_initial_stiffness_drifts(scenario_results):
    prev = scenario_results("cao2021/3.1", {"s_source": "previous", "stiffness_initial": 0.0})["cao"]
    cur = scenario_results("cao2021/3.1", {"interaction_factor": 0.4})["cao"]
    # trial 1: s(t − T) = 0 and K₀ = 0, so K ≡ 0 exactly, until the drift leaves the arm's workspace and the
    # engine stops the trial (NaN afterwards)
    assert prev.status_name(0) == "out_of_workspace"
    K1 = kmat(prev, 0)
    ran = np.isfinite(K1).all(axis=(1, 2))
    assert ran.sum() > 100 and np.all(ran[:ran.sum()])
    assert np.all(K1[ran] == 0.0)
    # no feedback: M ṡ + C s = τ, the error grows far beyond the current-state reading's bounded error
    qe_prev = np.abs(prev.stat("final", "q1")[0, 0, 0] - 1.0)
    qe_cur = np.abs(cur.stat("final", "q1")[0, 0, 0] - 1.0)
    assert qe_cur < 2.0
    assert qe_prev > 10 * qe_cur
    # nothing non-finite reached the summaries
    assert all(np.isfinite(s.mean).all() for s in prev.summaries)


# ---------------------------------------------------------------------------
# configuration errors name the field
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("make, field", [
    (lambda: FixedFactor(1.0), "interaction_factor"),
    (lambda: FixedFactor(0.0), "interaction_factor"),
    (lambda: TorqueFactor(float("nan")), "tau_star"),
    (lambda: TorqueFactor(4.0, reduce="max"), "reduce"),
    (lambda: TorqueFactor(4.0, w_first=1.5), "w_first"),
    (lambda: ErrorFactor(signal="q2"), "signal"),
    (lambda: ErrorFactor(w_first=0.0), "w_first"),
    (lambda: CaoController(gamma=0.0), "gamma"),
    (lambda: CaoController(stiffness_initial=[[1.0, 2.0], [0.0, 1.0]]), "stiffness_initial"),
    (lambda: CaoController(stiffness_initial=[[1.0, 2.0], [2.0, 1.0]]), "stiffness_initial"),
    (lambda: CaoController(stiffness_initial=[[1.0, 2.0]]), "stiffness_initial"),
    (lambda: CaoController(s_source="next"), "s_source"),
    (lambda: CaoController(factor=0.4), "factor"),
])
def test_bad_configuration_raises_config_error_naming_field(make, field):
    with pytest.raises(ConfigError, match=rf"^{field}\b"):
        make()
