"""Minimum-jerk trajectory deformation (Xu 2023 eqs. (10)–(12), (26)–(36)): matrices, the
constrained optimum against independent solutions, scale, assistance level, kernel, windows."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import LinearConstraint, minimize

from aan._validate import ConfigError
from aan.trajectories.deformation import (DeformationShape, boundary_matrix, deformation_eval,
                                          deformation_field, deformation_g, deformation_h, jerk_matrix,
                                          pack_shapes, phase_windows, pointwise_assistance_level,
                                          waypoint_count, window_assistance_level)

DELTA = 0.01


def literal_g(n):
    """Eq. (34) exactly as printed, with explicit inverses (test oracle only)."""
    a = jerk_matrix(n)
    b = boundary_matrix(n)
    r = np.linalg.inv(a.T @ a)
    return (np.eye(n) - r @ b.T @ np.linalg.inv(b @ r @ b.T) @ b) @ r


def alpha_of(duration, norm="2", mu=1.0, gain=1.0):
    """α of the cost (29) implied by eq. (36): Φ = αGβτ, α = μ·gain·δ/((p+δ)‖G‖)."""
    n = waypoint_count(duration, DELTA)
    g = literal_g(n)
    nrm = {"2": np.linalg.norm(g, 2), "fro": np.linalg.norm(g, "fro"), "max": np.abs(g).max()}[norm]
    return mu * gain * DELTA / ((duration + DELTA) * nrm), n


def test_matrices_are_those_of_eqs_27_and_28():
    a = jerk_matrix(6)
    assert a.shape == (9, 6)
    for j in range(6):
        col = np.zeros(9)
        col[j:j + 4] = [1, -3, 3, -1]
        np.testing.assert_array_equal(a[:, j], col)
    # A takes third differences with zero padding: a cubic's third difference is constant inside
    x = np.arange(6.0) ** 3
    np.testing.assert_allclose((a @ x)[3:6], 6.0)
    b = boundary_matrix(6)
    np.testing.assert_array_equal(b @ np.arange(1.0, 7.0), [1, 2, 5, 6])


@pytest.mark.parametrize("n", [5, 8, 15, 26])
def test_g_equals_eq_34_evaluated_literally(n):
    g = deformation_g(n)
    ref = literal_g(n)
    np.testing.assert_allclose(g, ref, rtol=0, atol=1e-9 * np.abs(ref).max())
    np.testing.assert_array_equal(g, g.T)
    assert not g.flags.writeable


@pytest.mark.parametrize("duration", [0.04, 0.12, 0.3, 1.0])
def test_boundary_constraint_holds_exactly(duration, rng):
    n = waypoint_count(duration)
    beta = rng.normal(size=n)
    phi = deformation_field(3.7, duration, beta=beta, mu=0.6)
    b = boundary_matrix(n)
    assert np.abs(b @ phi).max() <= 1e-15 * np.abs(phi).max()
    assert np.abs(phi[2:-2]).max() > 0


@pytest.mark.parametrize("duration, norm", [(0.09, "2"), (0.15, "fro"), (0.3, "max")])
def test_kkt_conditions_of_eqs_30_to_32(duration, norm, rng):
    # eq. (32) with the stray 1/(αs) read as 1/α: −βτ + (1/α)AᵀAΦ + Bᵀλ = 0, BΦ = 0
    mu, tau, gain = 0.7, -4.2, 1.3
    alpha, n = alpha_of(duration, norm, mu, gain)
    beta = 1.0 + 0.3 * rng.normal(size=n)
    phi = deformation_field(tau, duration, mu=mu, beta=beta, norm=norm, compliance_gain=gain)
    a, b = jerk_matrix(n), boundary_matrix(n)
    r = -beta * tau + (a.T @ a) @ phi / alpha
    lam = -b @ r                                   # the multipliers that cancel the boundary rows
    residual = r + b.T @ lam
    rel = np.abs(residual).max() / np.abs(beta * tau).max()
    assert rel < 1e-9, rel
    assert np.abs(b @ phi).max() == 0.0


@pytest.mark.parametrize("duration", [0.09, 0.14, 0.19])
def test_matches_an_independent_solution_of_the_kkt_system(duration, rng):
    alpha, n = alpha_of(duration)
    beta = rng.uniform(0.5, 1.5, n)
    tau = 2.5
    a, b = jerk_matrix(n), boundary_matrix(n)
    kkt = np.block([[a.T @ a / alpha, b.T], [b, np.zeros((4, 4))]])
    sol = np.linalg.solve(kkt, np.concatenate([beta * tau, np.zeros(4)]))
    phi = deformation_field(tau, duration, beta=beta)
    np.testing.assert_allclose(phi, sol[:n], rtol=0, atol=1e-9 * np.abs(sol[:n]).max())


def test_matches_a_direct_minimisation_of_the_cost_29():
    duration, tau = 0.11, 1.0
    alpha, n = alpha_of(duration)
    a, b = jerk_matrix(n), boundary_matrix(n)
    q = a.T @ a / alpha
    f = np.ones(n) * tau
    res = minimize(lambda x: -x @ f + 0.5 * x @ q @ x, np.zeros(n), jac=lambda x: -f + q @ x,
                   hess=lambda x: q, method="trust-constr",
                   constraints=[LinearConstraint(b, 0.0, 0.0)], options={"gtol": 1e-12, "xtol": 1e-14})
    phi = deformation_field(tau, duration)
    np.testing.assert_allclose(res.x, phi, rtol=0, atol=1e-6 * np.abs(phi).max())


@settings(max_examples=40)
@given(t1=st.floats(-50, 50), t2=st.floats(-50, 50), c1=st.floats(-3, 3), c2=st.floats(-3, 3),
       n=st.integers(5, 40))
def test_linear_in_the_interaction_torque(t1, t2, c1, c2, n):
    p = (n - 1) * DELTA
    lhs = deformation_field(c1 * t1 + c2 * t2, p)
    rhs = c1 * deformation_field(t1, p) + c2 * deformation_field(t2, p)
    np.testing.assert_allclose(lhs, rhs, rtol=0, atol=1e-12 * (1 + abs(c1 * t1) + abs(c2 * t2)))
    np.testing.assert_allclose(deformation_field([t1, t2], p), [deformation_field(t1, p), deformation_field(t2, p)])


@settings(max_examples=30)
@given(n=st.integers(5, 60), tau=st.floats(-30, 30), mu=st.floats(0, 1), seed=st.integers(0, 10_000))
def test_spectral_norm_bounds_the_deformation(n, tau, mu, seed):
    # with ‖G‖₂: ‖Φ‖₂ = μ|τ|·‖Gβ‖/(N‖G‖₂) <= μ|τ|‖β‖/N
    beta = np.random.default_rng(seed).normal(size=n)
    phi = deformation_field(tau, (n - 1) * DELTA, mu=mu, beta=beta)
    assert np.linalg.norm(phi) <= mu * abs(tau) * np.linalg.norm(beta) / n * (1 + 1e-12) + 1e-300


def test_scale_against_the_independent_check():
    # μ = 1, gain 1: 2-norm and Frobenius within 0.4 %; 0.25 s -> about 0.05 rad per N·m;
    # 0.3 s with 10 N·m -> 0.43 rad; the element-wise max norm gives about 8x more (0.25 s)
    p2 = deformation_field(1.0, 0.25, norm="2").max()
    pf = deformation_field(1.0, 0.25, norm="fro").max()
    pm = deformation_field(1.0, 0.25, norm="max").max()
    assert p2 == pytest.approx(0.05, rel=0.03)
    assert 0.0 < p2 / pf - 1.0 < 0.0045
    assert 8.0 < pm / p2 < 8.5
    assert deformation_field(10.0, 0.3).max() == pytest.approx(0.43, rel=0.005)
    # and the same peak from the literal eq. (11) with numpy's own norms
    g = literal_g(26)
    ref = g / (0.26 * np.linalg.norm(g, 2))
    np.testing.assert_allclose(deformation_h(0.25), ref, rtol=0, atol=1e-9 * np.abs(ref).max())


def test_shape_tends_to_the_continuous_minimum_jerk_bump():
    # min ∫Φ⃛² with Φ ≡ 0 outside [0, p] and a uniform push: Φ ∝ s³(p − s)³
    p = 1.0
    sh = DeformationShape(p)
    s = np.arange(sh.n) * DELTA
    bump = s ** 3 * (p - s) ** 3
    err = np.abs(sh.h / sh.h.max() - bump / bump.max()).max()
    assert err < 1e-3, err
    assert np.argmax(sh.h) == (sh.n - 1) // 2


def test_deformation_shape_spline_and_compiled_reader(rng):
    sh = DeformationShape(0.37)
    pk = sh.packed()
    assert pk.dtype == np.float64 and pk.shape == (3 * sh.n,)
    # interpolates the waypoints; h, ḣ, ḧ vanish at both ends
    f, d1, d2 = sh.evaluate(np.arange(sh.n) * DELTA)
    np.testing.assert_allclose(f, sh.h, atol=1e-15)
    np.testing.assert_allclose(d1, sh.h_dot, atol=1e-12)
    for arr in (sh.h, sh.h_dot, sh.h_ddot):
        assert abs(arr[0]) < 1e-12 * np.abs(arr).max() and abs(arr[-1]) < 1e-12 * np.abs(arr).max()
    # ḣ and ḧ are the derivatives of h (central differences)
    s = rng.uniform(0.01, 0.36, 200)
    e = 1e-6
    fp, dp, _ = sh.evaluate(s + e)
    fm, dm, _ = sh.evaluate(s - e)
    _, d1, d2 = sh.evaluate(s)
    np.testing.assert_allclose((fp - fm) / (2 * e), d1, atol=1e-7 * np.abs(sh.h_dot).max())
    np.testing.assert_allclose((dp - dm) / (2 * e), d2, atol=1e-6 * np.abs(sh.h_ddot).max())
    # the kernel reproduces the spline, and is zero outside the window
    s = np.concatenate([rng.uniform(-0.05, 0.42, 300), [0.0, 0.37, 0.37 + 1e-12, -1e-12]])
    ref = np.stack(sh.evaluate(s), axis=1)
    got = np.array([deformation_eval(pk, 0, sh.n, sh.delta, x) for x in s])
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-11 * np.abs(ref).max())
    assert np.all(got[(s < 0) | (s > 0.37)] == 0.0)


def test_packed_shapes_are_read_at_their_offsets():
    a, b = DeformationShape(0.2), DeformationShape(0.5, norm="fro")
    pk, off = pack_shapes([a, b])
    for sh, o in zip((a, b), off):
        for s in (0.013, 0.1, 0.187):
            np.testing.assert_allclose(deformation_eval(pk, o, sh.n, sh.delta, s),
                                       [x.item() for x in sh.evaluate(s)], atol=1e-13)


def test_cached_h_is_shared_and_read_only():
    h1 = deformation_h(0.3)
    assert deformation_h(0.3) is h1 and not h1.flags.writeable
    assert deformation_h(0.3, norm="fro") is not h1


# ---------------------------------------------------------------------------
# Assistance level
# ---------------------------------------------------------------------------
def test_pointwise_level_blows_up_at_a_zero_crossing_while_the_windowed_one_stays_bounded():
    T, dt, p = 5.0, 0.01, 0.3
    t = np.arange(0.0, T, dt) + 0.5 * dt                    # no sample exactly at a zero
    tau_hat = 20.0 * np.sin(2 * np.pi * t / T)              # needed torque, crosses zero at T/2
    tau_h = np.full_like(t, 4.0)                            # the human always pushes forward
    w = int(round(p / dt))
    mu_point = pointwise_assistance_level(tau_h, tau_hat)
    phi_point = np.array([deformation_field(tau_h[i], p, mu=mu_point[i]) for i in range(w, t.size)])
    mu_win = np.array([window_assistance_level(tau_h[i - w:i], tau_hat[i - w:i]) for i in range(w, t.size)])
    phi_win = np.array([deformation_field(tau_h[i], p, mu=mu_win[k]) for k, i in enumerate(range(w, t.size))])
    peak_point = np.abs(phi_point).max()
    # pointwise: |μ| explodes near T/2 and Φ follows sign(τ̂_h), against the human's push
    assert np.abs(mu_point).max() > 25
    assert peak_point > 5.0
    assert np.any(phi_point.min(axis=1) < -1.0)
    # windowed: μ in [0, 1], Φ never opposes the push and is bounded by the μ = 1 deformation
    assert np.all((mu_win >= 0) & (mu_win <= 1))
    assert np.all(phi_win >= 0.0)
    assert np.abs(phi_win).max() <= deformation_field(4.0, p).max() * (1 + 1e-12)
    assert peak_point > 20 * np.abs(phi_win).max()
    # and a backward push gives a backward deformation
    assert np.all(deformation_field(-4.0, p, mu=mu_win[0]) <= 0.0)


def test_window_level_closed_forms_and_floor():
    assert window_assistance_level([2.0, -2.0], [8.0, -8.0]) == pytest.approx(0.25)
    assert window_assistance_level([20.0, 20.0], [8.0, 8.0]) == 1.0        # clipped
    assert window_assistance_level([0.3, 0.3], [0.0, 0.0]) == pytest.approx(0.3)   # floor 1 N·m
    assert window_assistance_level([0.3, 0.3], [0.0, 0.0], floor=0.5) == pytest.approx(0.6)
    np.testing.assert_allclose(window_assistance_level([[1.0, 1.0], [2.0, 4.0]], [[4.0, 4.0], [12.0, 12.0]]),
                               [0.25, 0.25])


@pytest.mark.parametrize("call, field", [
    (lambda: deformation_field(1.0, 0.03), "waypoints"),
    (lambda: deformation_field(1.0, 0.255), "integer"),
    (lambda: deformation_field(np.nan, 0.3), "tau_h"),
    (lambda: deformation_field(np.inf, 0.3), "tau_h"),
    (lambda: deformation_field(1.0, 0.3, beta=np.ones(30)), "beta"),
    (lambda: deformation_field(1.0, 0.3, beta=np.full(31, np.nan)), "beta"),
    (lambda: deformation_field(1.0, 0.3, norm="inf"), "norm"),
    (lambda: deformation_field(1.0, 0.3, mu=np.nan), "mu"),
    (lambda: deformation_field(1.0, -0.3), "duration"),
    (lambda: deformation_field(1.0, 0.3, delta=0.0), "delta"),
    (lambda: deformation_field(1.0, 0.3, compliance_gain=np.inf), "compliance_gain"),
    (lambda: DeformationShape(0.3, norm="nuc"), "norm"),
    (lambda: deformation_g(4), "n"),
    (lambda: window_assistance_level([1.0], [1.0], floor=0.0), "floor"),
    (lambda: window_assistance_level([1.0, 2.0], [1.0]), "shape"),
    (lambda: window_assistance_level([], []), "tau_h_window"),
    (lambda: pointwise_assistance_level(1.0, 0.0), "tau_hat"),
    (lambda: phase_windows(np.zeros((20, 1)), 1.0), "constant"),
    (lambda: phase_windows(np.ones((20, 1)), 1.0, mode="sign"), "mode"),
])
def test_bad_input_names_the_field(call, field):
    with pytest.raises(ConfigError, match=field):
        call()


# ---------------------------------------------------------------------------
# Phase windows
# ---------------------------------------------------------------------------
def test_phase_windows_of_closed_form_references():
    T = 4.0
    t = np.arange(400) * (T / 400)
    # −cos: minimum at 0, maximum at T/2
    ws = phase_windows(-np.cos(2 * np.pi * t / T), T)
    assert [(w.kind, w.start, w.duration, w.n_waypoints) for w in ws] == [
        ("flexion", 0.0, pytest.approx(2.0), 201), ("extension", pytest.approx(2.0), pytest.approx(2.0), 201)]
    # two waves per cycle: four monotone windows of T/4, starting with extension at 0
    y = np.cos(4 * np.pi * t / T)
    ws = phase_windows(y, T, mode="monotone")
    assert [w.kind for w in ws] == ["extension", "flexion", "extension", "flexion"]
    np.testing.assert_allclose([w.start for w in ws], [0.0, 1.0, 2.0, 3.0], atol=1e-12)
    np.testing.assert_allclose([w.duration for w in ws], 1.0, atol=1e-12)
    # a wiggle smaller than min_excursion is merged away, a larger one is kept
    tf = np.arange(4000) * (T / 4000)
    yw = -np.cos(2 * np.pi * tf / T) + 0.01 * np.sin(2 * np.pi * (tf - 2.0) / 0.05) * (tf > 2.0) * (tf < 2.1)
    assert len(phase_windows(yw, T, mode="monotone", min_excursion=0.0, delta=0.001)) > 2
    ws = phase_windows(yw, T, mode="monotone", delta=0.001)          # excursions <= 0.02 rad < 2°
    assert [w.kind for w in ws] == ["flexion", "extension"]
    assert sum(w.duration for w in ws) == pytest.approx(T)
    # one joint given as 1-D q and q̇ (the exact velocity of cos 4πt/T): the windows of the (n, 1) form, and a
    # velocity of another length is refused by name
    yd = -4 * np.pi / T * np.sin(4 * np.pi * t / T)
    one = phase_windows(y, T, mode="monotone", qdot=yd)
    assert one == phase_windows(y[:, None], T, mode="monotone", qdot=yd[:, None])
    assert [w.kind for w in one] == ["extension", "flexion", "extension", "flexion"]
    with pytest.raises(ConfigError, match="qdot must have the shape"):
        phase_windows(y, T, mode="monotone", qdot=yd[:-1])
    # two joints at once, sorted by joint then start
    ws = phase_windows(np.stack([-np.cos(2 * np.pi * t / T), np.sin(2 * np.pi * t / T)], axis=1), T)
    assert [w.joint for w in ws] == [0, 0, 1, 1]
    assert ws[2].kind == "extension" and ws[2].start == pytest.approx(1.0)
