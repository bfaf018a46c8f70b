"""han2023/case1 (work in progress): derived bounds and the Case I acceptance trends."""

from __future__ import annotations

import numpy as np
import pytest

from aan._validate import ConfigError
from aan.controllers.han2023 import HanController, derive_bounds, stability_scan, tau_gain
from aan.patients import ConstantTorque, ImpedanceHuman, limb_loaded_links
from aan.robots import HAN_LINKS, SEAArm2, SEAParams
from aan.scenarios import get
from aan.trajectories import RoundTripReaching
from support import held_direction

REF = RoundTripReaching()


def _arm(k_fast, mass=2.0):
    return SEAArm2(limb_loaded_links(HAN_LINKS, mass), SEAParams(k_fast=k_fast))


def test_paper_fast_gain_is_linearly_unstable_and_the_default_is_stable():
    passive = ImpedanceHuman(REF, level="passive")
    re_paper = stability_scan(_arm(0.2), passive, REF, HanController(model=HAN_LINKS), [0.0, 1.0, 2.0])
    re_default = stability_scan(_arm(3.0), passive, REF, HanController(model=HAN_LINKS), [1.0, 2.0])
    assert np.all(re_paper > 0)
    assert np.all(re_default < -1.0)
    with pytest.raises(ConfigError, match="not stable"):
        derive_bounds(_arm(0.2), passive, REF, HanController(model=HAN_LINKS))


def test_no_human_is_the_least_stable_case():
    """Without the limb's damping the same gains leave less margin (the issue's observation)."""
    L = [1.0, 2.0, 3.0]
    with_h = stability_scan(_arm(3.0), ImpedanceHuman(REF, level="passive"), REF, HanController(model=HAN_LINKS), L)
    without = stability_scan(_arm(3.0, mass=0.0), ConstantTorque([0.0, 0.0]), REF, HanController(model=HAN_LINKS), L)
    assert np.all(without > with_h)


def test_derived_bounds_are_consistent_with_the_scan():
    b = derive_bounds(_arm(3.0), ImpedanceHuman(REF, level="passive"), REF, HanController(model=HAN_LINKS))
    grid, re = b["L_grid"], b["max_real"]
    assert np.all(re[grid <= b["L_eff_max"]] < -b["margin"])
    lo, hi = b["L_bounds"]
    assert hi == pytest.approx(b["L_eff_max"] - tau_gain(b["gamma_bounds"][0], (20.0, 20.0)))
    assert 0 < lo < 2.0 < hi


def test_tau_gain_formula():
    assert tau_gain(0.0, (20.0, 20.0)) == pytest.approx(20 / 21)
    assert tau_gain(-0.5, (20.0, 20.0)) == pytest.approx(20 / 11)


@pytest.fixture(scope="module")
def case1():
    sc = get("han2023/case1")
    run, = sc.runs({"operations": 12, "record_every": 1})  # every sample: the metrics' oracle reads the traces
    res = run.execute()
    return run, res, sc.trial_metrics(res)


def test_case1_error_falls_L_rises_gamma_falls(case1):
    run, res, m = case1
    first = np.mean([r["cartesian_error_mean"] for r in m[:4]])
    last = np.mean([r["cartesian_error_mean"] for r in m[-4:]])
    assert last < first  # paper: 34.49 → 20.06 mm
    assert m[-1]["L"][0] > m[0]["L"][0] and m[-1]["gamma"] < m[0]["gamma"]
    assert m[0]["r_tangential"] < 0  # a passive limb resists the motion
    assert not res.diverged.any() and res.counters[:, :, :2].sum() == 0  # no holds
    lo, hi = run.info["bounds"]["L_bounds"]
    assert all(lo - 1e-12 <= r["L"][0] <= hi + 1e-12 for r in m)


def _fk(q):
    """Planar forward kinematics of the Han arm's handle (link lengths of HAN_LINKS)."""
    l1, l2 = HAN_LINKS.l1, HAN_LINKS.l2
    a, b = q[..., 0], q[..., 0] + q[..., 1]
    return np.stack([l1 * np.cos(a) + l2 * np.cos(b), l1 * np.sin(a) + l2 * np.sin(b)], axis=-1)


def test_case1_metrics_are_the_definitions(case1):
    """Each reported number of an operation against an independent recomputation from its recorded traces.

    * eq. (52): the time mean of ‖p(q) − p(q_d)‖ (kinematics typed here, q_d from the reference), and its RMS;
    * eq. (53): ∫(u₁² + u₂²) dt by the trapezoidal rule on the recorded commands. The engine's statistic is the
      mean over the N + 1 grid samples times T, which is exactly N/(N+1) · (trapezoid + (T/N)(f₀ + f_N)/2)
      (both ends weighted in full): matched to 1e-9, and to the plain trapezoid within its O(1/N) bias;
    * eqs. (24)–(27): F = J(q)^{-T} τ_h projected on the direction of the reference's Cartesian velocity (the
      last one kept where it vanishes, none at an operation's start); r_i = mean F_∥, r_i^vertical = mean |F_⊥|
      (Case I reads eq. (27) with |·|);
    * the factors reported for operation i are the ones the adapter used for operation i + 1.
    """
    from aan.trajectories import planar_jacobian

    run, res, m = case1
    assert res.meta["vertical"] == "abs"
    T, N = run.options.trial_period, run.options.steps_per_trial
    t = res.time
    assert len(t) == N + 1 and t[-1] == pytest.approx(T)
    ref = run.reference
    q_d = ref.joint(t)[0]
    v = ref.cartesian(t)[1]
    direction = held_direction(v)
    assert np.all(direction[0] == 0.0)  # the reference starts at rest: no direction yet
    for i, r in enumerate(m):
        assert r["status"] == "ok"
        q = np.c_[res.signal("q1", i), res.signal("q2", i)]
        err = np.linalg.norm(_fk(q) - _fk(q_d), axis=1)
        assert r["cartesian_error_mean"] == pytest.approx(err.mean(), rel=1e-9)
        assert r["cartesian_rms"] == pytest.approx(np.sqrt(np.mean(err ** 2)), rel=1e-9)
        u = np.c_[res.signal("u1", i), res.signal("u2", i)]
        usq = np.sum(u * u, axis=1)
        trap = np.trapezoid(usq, t)
        assert r["energy"] == pytest.approx(N / (N + 1) * (trap + T / N * (usq[0] + usq[-1]) / 2), rel=1e-9)
        assert r["energy"] == pytest.approx(trap, rel=2.0 / N)
        tau = np.c_[res.signal("tau_h1", i), res.signal("tau_h2", i)]
        J = planar_jacobian(q, HAN_LINKS.l1, HAN_LINKS.l2)
        F = np.linalg.solve(np.swapaxes(J, -1, -2), tau[..., None])[..., 0]
        F_par = np.sum(F * direction, axis=1)
        F_perp = -F[:, 0] * direction[:, 1] + F[:, 1] * direction[:, 0]
        scale = np.abs(F).max()
        assert r["r_tangential"] == pytest.approx(F_par.mean(), rel=1e-9, abs=1e-9 * scale)
        assert r["r_vertical"] == pytest.approx(np.abs(F_perp).mean(), rel=1e-9, abs=1e-9 * scale)
        if i + 1 < len(m):
            nxt = res.records[i + 1]
            assert r["r_vertical"] == nxt["r_vertical_prev"][0]
            assert r["r_tangential"] == nxt["r_tangential_prev"][0]
    # the readings differ enough for the checks above to tell them apart (|F_⊥| vs F_⊥, mean vs RMS)
    assert np.abs(F_perp).mean() > 2 * abs(F_perp.mean()) + 0.1
    assert np.sqrt(np.mean(err ** 2)) > 1.01 * err.mean()


def _run(sid, **overrides):
    sc = get(sid)
    run, = sc.runs({"record_every": 0, **overrides})
    res = run.execute()
    return res, sc.trial_metrics(res)


def test_case2_pulses_move_gamma_not_L_and_the_error_falls():
    res, m = _run("han2023/case2")
    assert all(r["eta"] == 0.0 for r in m)  # |r_i| ≤ 1 throughout: η changes never (the paper: rarely)
    assert m[-1]["gamma"] < m[0]["gamma"]  # |r_v| > 0.5 from the pulses: ζ = −0.2
    first = np.mean([r["cartesian_error_mean"] for r in m[:4]])
    last = np.mean([r["cartesian_error_mean"] for r in m[-4:]])
    assert last < first
    assert not res.diverged.any() and res.counters[:, :, :2].sum() == 0


def test_case3_active_phase_lowers_L_and_passive_phases_cost_most_energy():
    res, m = _run("han2023/case3")
    L = np.array([r["L"][0] for r in m])
    err = np.array([r["cartesian_error_mean"] for r in m])
    energy = np.array([r["energy"] for r in m])
    active = slice(12, 18)
    assert np.all(np.diff(L[active]) < 0)  # L falls while the human leads
    assert err[active][-1] > err[active][0]  # and the error grows there
    passive = np.r_[0:6, 24:30]
    others = np.r_[6:24]
    assert energy[passive].mean() > energy[others].mean()  # Fig. 8(b): energy highest in the passive phases
    assert not res.diverged.any() and res.counters[:, :, :2].sum() == 0


# ---------------------------------------------------------------------------
# oracles of the two-time-scale design (no human, learning off in the first operation)
# ---------------------------------------------------------------------------
def _setpoint_run(arm, L, T=3.0, dq0=(0.05, -0.04), record_every=1):
    from aan.controllers.han2023 import HanGains
    from aan.sim import SafetyConfig, SimOptions, simulate
    from aan.trajectories import Setpoint

    q_goal = np.array([1.2, -1.4])
    ctrl = HanController(gains=HanGains(L0=(L, L)), model=HAN_LINKS, J=arm.sea.J)
    res = simulate(arm, ConstantTorque([0.0, 0.0]), Setpoint(q_goal), ctrl, q0=q_goal + np.array(dq0),
                   qd0=[0.0, 0.0], options=SimOptions(trial_period=T, trials=1, record_every=record_every),
                   # the loop's mathematics, not a device: the paper's soft SEA swings the elbow past 4π rad/s
                   # (out of the arm's workspace) near the end of 3 s, which the comparison with the reduced
                   # model needs to see
                   safety=SafetyConfig(torque_limit=(1e3, 1e3), workspace="off"))
    return res, q_goal, ctrl


def test_linearized_eigenvalue_matches_the_simulated_decay_rate():
    """Around a set-point the loop is at rest; a small deviation evolves as the linearized loop says.

    Oracle: f = the closed loop composed from the same kernels (aan.sim.linearize), A = ∂f/∂x at the
    equilibrium x_eq. Variation of constants gives, exactly,

        x(t) − x_eq = e^{At} x₀ + ∫₀ᵗ e^{A(t−s)} N(x(s)) ds,    N(x) = f(x_eq + x) − A x = O(‖x‖²).

    Tolerances, for ‖x₀‖ = 2e-4 (q and θ of both joints displaced by ±1e-4 rad):

    * sample by sample, ‖x(t) − x_eq − e^{At}x₀‖ ≤ 1e-3 ‖x₀‖: what remains is the second-order term, of order
      ‖x₀‖² (measured 1.2e-4 ‖x₀‖ = 0.6 ‖x₀‖²); a first-order discrepancy (a wrong integrator stage, a loop the
      engine composes differently) is ~1e-2 ‖x₀‖ and more;
    * that remainder is the integral above, evaluated by the trapezoidal rule on the recorded path
      (Φ = e^{AΔt}), to 5 % of its size: the quadrature of the fastest mode (|λ| ≈ 58 1/s, N doubles its
      frequency) at Δt = 1 ms errs by ~(ωΔt)²/12 ≈ 0.2 % per period (measured 0.7 % in all), RK4 by ~(|λ|Δt)⁴;
    * the slowest mode's coordinate y = wᵀ(x − x_eq) (wᵀA = λwᵀ) decays at Re λ and turns at
      Im λ: the fitted rates match to 1e-3 (the second-order part of y is ~1e-4 of it; measured 1e-6).
    """
    from scipy.linalg import expm

    from aan.sim.linearize import closed_loop_rhs, jacobian, max_real_eigenvalue
    from aan.trajectories import Setpoint

    arm = SEAArm2(HAN_LINKS, SEAParams(k_fast=3.0))
    res, q_goal, ctrl = _setpoint_run(arm, L=1.0, T=6.0, dq0=(1e-4, -1e-4))
    f = closed_loop_rhs(arm, ConstantTorque([0.0, 0.0]), Setpoint(q_goal), ctrl, ctrl.base_params())
    x_eq = np.r_[q_goal, 0.0, 0.0, q_goal, 0.0, 0.0]
    assert np.abs(f(0.0, x_eq)).max() < 1e-12  # an equilibrium
    lam = max_real_eigenvalue(f, 0.0, x_eq)
    assert lam < 0
    A = jacobian(f, 0.0, x_eq)
    t = res.time
    dt = t[1] - t[0]
    X = np.stack([res.signal(n, 0) for n in arm.state_names], axis=1) - x_eq
    x0 = X[0]
    n0 = np.linalg.norm(x0)
    assert n0 == pytest.approx(2e-4)
    Phi = expm(A * dt)
    X_lin = np.empty_like(X)  # e^{A t_k} x₀ = Φ^k x₀
    X_lin[0] = x0
    for k in range(len(t) - 1):
        X_lin[k + 1] = Phi @ X_lin[k]
    resid = X - X_lin
    assert np.linalg.norm(resid, axis=1).max() <= 1e-3 * n0
    # the remainder is the nonlinear one: variation of constants on the recorded path
    Nx = np.array([f(0.0, x_eq + x) - A @ x for x in X])
    delta = np.zeros_like(X)
    for k in range(len(t) - 1):
        delta[k + 1] = Phi @ (delta[k] + 0.5 * dt * Nx[k]) + 0.5 * dt * Nx[k + 1]
    assert np.linalg.norm(resid - delta, axis=1).max() <= 0.05 * np.linalg.norm(resid, axis=1).max()
    # the slowest mode decays at Re λ and turns at Im λ
    ev, W = np.linalg.eig(A.T)
    i = int(np.argmax(ev.real))
    assert ev[i].real == pytest.approx(lam, rel=1e-12)
    y = X @ W[:, i]
    sel = t < 5.5
    assert np.polyfit(t[sel], np.log(np.abs(y[sel])), 1)[0] == pytest.approx(lam, rel=1e-3)
    assert np.polyfit(t[sel], np.unwrap(np.angle(y[sel])), 1)[0] == pytest.approx(ev[i].imag, rel=1e-3)


def test_sea_loop_approaches_the_reduced_model_as_k_over_J_grows():
    """Eq. (20): with a stiff, well-damped SEA the robot-level error follows (M+J)ε̇ + (C + L)ε = 0."""
    from scipy.integrate import solve_ivp

    from aan.robots import Arm2

    L = 2.0
    lam = 10.0

    def reduced(J, q_goal, dq0, T):
        arm = Arm2(HAN_LINKS)

        def rhs(t, x):
            q, v = x[:2], x[2:]
            M, C, G = arm.dynamics(q, v)
            Mj = M + J * np.eye(2)
            e, ed = q_goal - q, -v
            eps = ed + lam * e
            u = Mj @ (lam * ed) + C @ (lam * e) + G + L * eps
            return np.r_[v, np.linalg.solve(Mj, u - C @ v - G)]

        sol = solve_ivp(rhs, (0, T), np.r_[q_goal + dq0, 0.0, 0.0], rtol=1e-10, atol=1e-12, dense_output=True)
        return sol

    errs = []
    for scale in (1.0, 100.0):
        k, J = 29.4 * scale, 0.1562
        sea = SEAParams(k=k, J=J, k_fast=SEAParams.k_fast_for(0.7, k, J), torque_limit=1e3)
        res, q_goal, _ = _setpoint_run(SEAArm2(HAN_LINKS, sea), L=L, T=3.0)
        sol = reduced(J, q_goal, np.array([0.05, -0.04]), 3.0)
        q_red = sol.sol(res.time)[:2].T
        q_sea = np.c_[res.signal("q1", 0), res.signal("q2", 0)]
        errs.append(np.abs(q_sea - q_red).max())
    assert errs[1] < errs[0] / 10
    assert errs[1] < 2e-3


def test_subjects_are_stable_and_the_passive_ones_improve():
    from aan.metrics.han import subject_statistics
    from aan.scenarios.han2023 import TABLE_II

    sc = get("han2023/subjects")
    run, = sc.runs({"operations": 12})
    res = run.execute()
    assert res.batch_size == len(TABLE_II) == 8
    rows = subject_statistics(res)
    assert all(not r["diverged"] and r["holds"] == 0 for r in rows)
    for r in rows[:4]:  # passive, braced: the error falls and the robot works harder (the paper's Subjects 1–4)
        assert r["error_last4"] < r["error_first4"] and r["effort_last4"] > r["effort_first4"]
    # the statistics of each subject from its own per-operation values (first 4 vs last 4 operations)
    from scipy.stats import f_oneway, tukey_hsd

    from aan.metrics import han_trial_metrics

    for b, r in enumerate(rows):
        assert r["subject"] == b + 1 and r["status"] == "ok"
        mb = han_trial_metrics(res, robot=b)
        for name, key in (("error", "cartesian_error_mean"), ("effort", "energy")):
            x = np.array([row[key] for row in mb])
            first, last = x[:4], x[-4:]
            assert r[f"{name}_first4"] == pytest.approx(first.mean(), rel=1e-12)
            assert r[f"{name}_last4"] == pytest.approx(last.mean(), rel=1e-12)
            assert r[f"{name}_p_anova"] == pytest.approx(f_oneway(first, last).pvalue, rel=1e-10, abs=1e-300)
            assert r[f"{name}_p_tukey"] == pytest.approx(tukey_hsd(first, last).pvalue[0, 1], rel=1e-10, abs=1e-300)
            # two groups: one-way ANOVA and Tukey's HSD give the same p-value
            assert r[f"{name}_p_anova"] == pytest.approx(r[f"{name}_p_tukey"], rel=1e-6)
    # the subjects differ (a statistic of the wrong subject or quantity would not pass the checks above)
    assert len({round(r["error_p_anova"], 12) for r in rows}) == len(rows)
    assert len({round(r["effort_first4"], 9) for r in rows}) == len(rows)


def test_no_human_epsilon_decays_as_the_reduced_model_lyapunov_rate():
    """Eq. (20) with u_r of eq. (21) (learning off, no human): V = ½εᵀ(M+J)ε has V̇ = −εᵀLε
    (Ṁ − 2C skew-symmetric). With a stiff, well-damped SEA the simulated V follows that rate."""
    from aan.robots import Arm2

    L, k, J = 2.0, 29.4 * 100, 0.1562
    sea = SEAParams(k=k, J=J, k_fast=SEAParams.k_fast_for(0.7, k, J), torque_limit=1e3)
    res, q_goal, _ = _setpoint_run(SEAArm2(HAN_LINKS, sea), L=L, T=2.0)
    t = res.time
    eps = np.c_[res.signal("eps1", 0), res.signal("eps2", 0)]
    q = np.c_[res.signal("q1", 0), res.signal("q2", 0)]
    arm = Arm2(HAN_LINKS)
    V = np.array([0.5 * e @ (arm.dynamics(qq, [0, 0])[0] + J * np.eye(2)) @ e for e, qq in zip(eps, q)])
    Vdot = np.gradient(V, t)
    rate = -L * np.sum(eps * eps, axis=1)
    sel = (t > 0.1) & (t < 1.0)  # after the SEA's boundary layer, while ε is well above round-off
    assert np.all(np.diff(V[sel]) < 0)
    # (the residual, ≤ 6 %, is the SEA's finite stiffness: the reduced model is its k/J → ∞ limit)
    np.testing.assert_allclose(Vdot[sel], rate[sel], rtol=0.08)


# ---------------------------------------------------------------------------
# the issue's linearization, the torque inner loop and the memory-carrying learning rates
# ---------------------------------------------------------------------------
def test_issue_scan_is_the_light_limb():
    """The issue's −4.7, −2.4, +0.7 at L = 1, 2, 4 (k_fast = 3, passive, mid-path) are what this loop gives for
    the *light* limb of the issue (1.75 kg, K_h = (3, 2), D_h = (0.8, 0.5)); the heavy Case I limb's extra
    damping D_h = (3, 2) moves the loss of stability from L ≈ 3.5 to L ≈ 8."""
    light = ImpedanceHuman(REF, level="passive", K_h=(3.0, 2.0), D_h=(0.8, 0.5))
    re = stability_scan(_arm(3.0, mass=1.75), light, REF, HanController(model=HAN_LINKS), [1.0, 2.0, 4.0])
    np.testing.assert_allclose(re, [-4.7, -2.4, 0.7], atol=0.05)
    heavy = stability_scan(_arm(3.0), ImpedanceHuman(REF, level="passive"), REF, HanController(model=HAN_LINKS), [1.0, 2.0, 4.0])
    np.testing.assert_allclose(heavy, [-4.3, -4.6, -2.4], atol=0.05)


def _sea_arm(inner, mass=2.0):
    return SEAArm2(limb_loaded_links(HAN_LINKS, mass), SEAParams(inner_loop=inner))


def test_torque_loop_widens_the_stable_range_of_L_for_the_case1_limb():
    """Case I model: the torque loop (K_t = 3, ζ = 0.7, controller with J/(1+K_t)) keeps every L ≤ 6 stable with a
    wider margin than eq. (9); without a human both loops lose stability by L = 2 (the robot-level rate
    L/(M + J_app) approaches the boundary layer)."""
    L = [1.0, 2.0, 4.0, 6.0]
    passive = ImpedanceHuman(REF, level="passive")
    vel, tq = SEAParams(), SEAParams(inner_loop="torque")
    re_v = stability_scan(_sea_arm("velocity"), passive, REF, HanController(J=vel.apparent_inertia), L)
    re_t = stability_scan(_sea_arm("torque"), passive, REF, HanController(J=tq.apparent_inertia), L)
    assert np.all(re_t < re_v) and np.all(re_t < -1.0)
    none = ConstantTorque([0.0, 0.0])
    for inner, sea in (("velocity", vel), ("torque", tq)):
        re0 = stability_scan(_sea_arm(inner, mass=0.0), none, REF, HanController(J=sea.apparent_inertia), [0.5, 2.0])
        assert re0[0] < 0 < re0[1]


@pytest.mark.parametrize("overrides", [{"inner_loop": "torque"}, {"learning_rates": "memory"}])
def test_case1_options_stay_stable_and_improve(overrides):
    res, m = _run("han2023/case1", operations=12, **overrides)
    first = np.mean([r["cartesian_error_mean"] for r in m[:4]])
    last = np.mean([r["cartesian_error_mean"] for r in m[-4:]])
    assert last < first
    assert not res.diverged.any() and res.counters[:, :, :2].sum() == 0


def test_case1_option_errors_name_the_setting():
    sc = get("han2023/case1")
    with pytest.raises(ConfigError, match="inner_loop"):
        sc.runs({"inner_loop": "force"})
    with pytest.raises(ConfigError, match="Q_K"):
        sc.runs({"learning_rates": "memory", "Q_K": [1.0, 1.0]})
    with pytest.raises(ConfigError, match="d_t"):
        sc.runs({"d_t": -1.0})


def test_paper_and_memory_rates_share_the_periodic_fixed_point():
    """X(t) = X(t−T) in eq. (30) gives X = target/(1+γ) for any Q: held at the same L bound, the memory rates end
    Case I at the paper rates' error (within 1 %), only later (their first four operations are worse)."""
    from dataclasses import replace

    sc = get("han2023/case1")
    out = {}
    for rates in ("paper", "memory"):
        run, = sc.runs({"record_every": 0, "operations": 28, "learning_rates": rates})
        if rates == "memory":
            c = run.controller
            run.controller = HanController(gains=replace(c.gains, L_bounds=out["paper"][0]), model=c.model, J=c.J)
        m = sc.trial_metrics(run.execute())
        e = np.array([r["cartesian_error_mean"] for r in m])
        out[rates] = (run.controller.gains.L_bounds, e[:4].mean(), e[-4:].mean())
    assert out["memory"][2] == pytest.approx(out["paper"][2], rel=0.01)
    assert out["memory"][1] > 1.2 * out["paper"][1]


def test_energy_is_what_the_saturated_command_delivers():
    """With a 1 N m torque limit the law asks for more than the safety stage lets through: eq. (53)'s energy is
    that of the applied command, so it is at most 2 · (1 N m)² · T per operation, equal to the recorded
    applied torques' integral; the motor input of eqs. (2)/(9) is its own column, equal to the integral of the
    SEA's recorded motor_u signals (its inner loop adds the spring-velocity term, so it differs)."""
    sc = get("han2023/case1")
    run, = sc.runs({"operations": 2, "record_every": 1, "torque_limit": 1.0})
    res = run.execute()
    T = run.options.trial_period
    m = sc.trial_metrics(res)
    assert res.counters[:, 0, res.counter_names.index("saturations")].sum() > 100   # it does saturate
    for i, r in enumerate(m):
        u = np.c_[res.signal("u1", i), res.signal("u2", i)]
        assert np.abs(u).max() <= 1.0 + 1e-12
        assert r["energy"] <= 2 * 1.0 ** 2 * T
        assert r["energy"] == pytest.approx(np.mean(np.sum(u * u, axis=1)) * T, rel=1e-9)
        mu = np.c_[res.signal("motor_u1", i), res.signal("motor_u2", i)]
        assert r["energy_motor"] == pytest.approx(np.mean(np.sum(mu * mu, axis=1)) * T, rel=1e-9)
        assert r["energy_motor"] != pytest.approx(r["energy"], rel=1e-3)
