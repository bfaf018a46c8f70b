"""Joint torques of the EMG-driven model (Xu 2023 eqs. (2)-(5)) on a small analytic geometry, the packed
layout of the compiled kernel, the activation mapping and the static optimisation's solvers.

The geometry is a table of a known function (l_mt quadratic in each joint angle, so the Catmull-Rom table
reproduces it and its moment arms exactly), which gives an independent oracle: τ_j = −Σ_m F_m ∂l_m/∂q_j with
F_m from :func:`aan.musculo.hill.mtu_force` (eq. (2), tested on its own) at the analytic l_mt and l̇_mt."""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import pytest

from aan._validate import ConfigError
from aan.musculo import hill
from aan.musculo.geometry import GridSpec, MuscleGeometry
from aan.musculo.model import (MUSCLE_HEADER, MUSCLE_STRIDE, PASSIVE_MODES, MuscleModel, _box_qp_dual,
                               _exact_step, muscle_torque)
from aan.musculo.parameters import HillConstants, MuscleParameters
from aan.musculo.passive import riener_edrich_1999

NAMES = ("glmax1_r", "iliacus_r", "recfem_r", "bfsh_r", "vasmed_r", "vaslat_r", "vasint_r")
CHANNELS = ("glmax", "iliopsoas", "recfem", "bflh", "vasmed", "vaslat")
#: l_mt = c + ah qh + ak qk + bh qh² + bk qk²  (c relative to l_ts + l0 cos φ0)
STRETCH = np.array([1.02, 0.98, 1.05, 1.0, 0.97, 1.01, 0.99])
AH = np.array([0.05, -0.03, -0.04, 0.0, 0.0, 0.0, 0.0])
AK = np.array([0.0, 0.0, 0.045, -0.025, 0.04, 0.038, 0.041])
BH = np.array([0.004, -0.006, 0.003, 0.0, 0.0, 0.0, 0.0])
BK = np.array([0.0, 0.0, -0.005, 0.004, -0.006, -0.005, -0.004])
PARAMS = MuscleParameters.default(NAMES, HillConstants(gamma=0.5, k_pe=4.5, eps0=0.55, A_f=0.3, f_len=1.5,
                                                       vmax_per_l0=9.0))
C0 = PARAMS.l_ts + STRETCH * PARAMS.l0 * np.cos(PARAMS.phi0)


def _analytic(q):
    qh, qk = q[:, :1], q[:, 1:]
    l = C0 + AH * qh + AK * qk + BH * qh ** 2 + BK * qk ** 2
    r = np.stack([AH + 2 * BH * qh, AK + 2 * BK * qk], axis=-1)      # (T, M, 2)
    return l, r


def _geometry():
    grid = GridSpec(hip=(-0.6, 1.2), knee=(0.0, 1.6), step=0.1)
    H, K = np.meshgrid(grid.hip_nodes(), grid.knee_nodes(), indexing="ij")
    l, r = _analytic(np.column_stack([H.ravel(), K.ravel()]))
    table = np.stack([l, r[..., 0], r[..., 1]], axis=1).reshape(grid.n_hip, grid.n_knee, 3, len(NAMES))
    return MuscleGeometry(grid, NAMES, table)


GEOM = _geometry()
Q = np.array([[0.3, 0.5], [-0.2, 1.1], [0.9, 0.2], [0.05, 1.45], [0.6, 0.8]])
QD = np.array([[1.2, -0.8], [-0.5, 2.0], [0.3, 0.4], [-1.5, -1.0], [0.0, 0.7]])
ACT = np.random.default_rng(4).uniform(0.05, 0.9, (len(Q), len(NAMES)))


def _kernel_torques(m, q, qd, a, alpha):
    """τ (T, 2) from the compiled :func:`muscle_torque`, called sample by sample from Python (the
    kernel is cached on disk; a compiled loop around it would be compiled anew in every process)."""
    pg, pm = m.packed_geometry(), m.packed_muscles()
    out, tau = np.empty((len(q), 2)), np.empty(2)
    l_, r_ = np.empty(m.n_muscles), np.empty(2 * m.n_muscles)
    for k in range(len(q)):
        muscle_torque(pg, pm, q[k, 0], q[k, 1], qd[k, 0], qd[k, 1], np.ascontiguousarray(a[k]), alpha, tau, l_, r_)
        out[k] = tau
    return out


def _model(passive="fibre", scale=1.0, channels=CHANNELS):
    return MuscleModel(GEOM, PARAMS, channels=channels, passive=passive, passive_scale=scale)


def _oracle(q, qd, a, alpha, passive, scale=1.0):
    l, r = _analytic(q)
    ldot = np.einsum("tmj,tj->tm", r, qd)
    F = hill.mtu_force(a, l, ldot, PARAMS, alpha)
    if passive != "fibre":
        F = F - hill.mtu_force(np.zeros_like(a), l, ldot, PARAMS, alpha)    # no fibre passive force
    tau = -np.einsum("tm,tmj->tj", F, r)
    if passive == "joint":
        tau = tau + scale * riener_edrich_1999(q)
    return tau, F


def test_analytic_geometry_is_reproduced():
    l, r = GEOM.evaluate(Q[:, 0], Q[:, 1])
    l_ref, r_ref = _analytic(Q)
    np.testing.assert_allclose(l, l_ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(r, r_ref, rtol=0, atol=1e-12)
    ln = np.sqrt((l_ref - PARAMS.l_ts) ** 2 + PARAMS.thickness ** 2) / PARAMS.l0
    assert np.any(ln > 1.05) and np.any(ln < 0.95)          # passive force on for some, off for others


@pytest.mark.parametrize("passive,scale", [("fibre", 1.0), ("joint", 1.3), ("none", 1.0)])
def test_torque_numpy_and_kernel_equal_minus_sum_F_r(passive, scale):
    m = _model(passive, scale)
    alpha = 1.4
    ref, F_ref = _oracle(Q, QD, ACT, alpha, passive, scale)
    np.testing.assert_allclose(m.torque(Q, QD, ACT, alpha=alpha), ref, rtol=1e-11, atol=1e-9)
    np.testing.assert_allclose(m.muscle_forces(Q, QD, ACT, alpha=alpha), F_ref, rtol=1e-11, atol=1e-9)
    got = _kernel_torques(m, Q, QD, ACT, alpha)
    np.testing.assert_allclose(got, ref, rtol=1e-11, atol=1e-9)
    B, tp = m.torque_matrix(Q, QD, alpha)
    assert B.shape == (len(Q), 2, len(NAMES))
    np.testing.assert_allclose(tp, _oracle(Q, QD, np.zeros_like(ACT), alpha, passive, scale)[0],
                               rtol=1e-11, atol=1e-9)
    np.testing.assert_allclose(np.einsum("tjm,tm->tj", B, ACT) + tp, ref, rtol=1e-11, atol=1e-9)
    # a single sample as (2,) arrays
    np.testing.assert_allclose(m.torque(Q[1], QD[1], ACT[1], alpha=alpha), ref[1:2], rtol=1e-11, atol=1e-9)


def test_passive_torques_per_mode():
    q, qd = Q[:3], QD[:3]
    z = np.zeros((3, len(NAMES)))
    fib = _model("fibre").torque_matrix(q, qd, 0.8)[1]
    np.testing.assert_allclose(fib, _oracle(q, qd, z, 0.8, "fibre")[0], rtol=1e-12, atol=1e-12)
    assert np.abs(fib).max() > 1.0
    np.testing.assert_array_equal(_model("none").torque_matrix(q, qd, 0.8)[1], 0.0)
    jm = _model("joint", 0.7)
    np.testing.assert_allclose(jm.joint_passive_torque(q), 0.7 * riener_edrich_1999(q), rtol=1e-15)
    np.testing.assert_allclose(jm.torque_matrix(q, qd, 0.8)[1], 0.7 * riener_edrich_1999(q), rtol=1e-15)
    for mode in ("fibre", "none"):
        np.testing.assert_array_equal(_model(mode).joint_passive_torque(q), 0.0)


def test_state_and_channel_mapping():
    m = _model()
    l, r, ldot = m.state(Q, QD)
    l_ref, r_ref = _analytic(Q)
    np.testing.assert_allclose(ldot, r_ref[..., 0] * QD[:, :1] + r_ref[..., 1] * QD[:, 1:], rtol=1e-11, atol=1e-14)
    a_ch = np.array([[0.1, 0.2, 0.3, 0.4, 0.5, 0.7]])
    np.testing.assert_allclose(m.muscle_activations(a_ch), [[0.1, 0.2, 0.3, 0.4, 0.5, 0.7, 0.6]], rtol=1e-15)
    np.testing.assert_allclose(m.torque(Q[:1], QD[:1], a_ch), m.torque(Q[:1], QD[:1], m.muscle_activations(a_ch)),
                               rtol=1e-14)
    a_mu = ACT[:2]
    np.testing.assert_array_equal(m.muscle_activations(a_mu), a_mu)
    assert m.n_muscles == 7 and m.n_channels == 6 and m.muscles == NAMES
    # as many channels as muscles: the activations are read as muscle activations
    sq = _model(channels=CHANNELS + ("spare",))
    np.testing.assert_array_equal(sq.muscle_activations(a_mu), a_mu)
    # activations are taken as they are (0 and above 1 allowed), negative ones refused
    np.testing.assert_array_equal(m.muscle_activations(np.zeros((1, 7))), 0.0)
    with pytest.raises(ConfigError, match=">= 0"):
        m.muscle_activations(np.full((1, 7), -1e-12))
    with pytest.raises(ConfigError, match="finite"):
        m.muscle_activations(np.full((1, 7), np.inf))
    with pytest.raises(ConfigError, match="activations must have shape"):
        m.muscle_activations(np.zeros((1, 5)))
    with pytest.raises(ConfigError, match="activations must have shape"):
        m.muscle_activations(np.zeros((1, 1, 7)))
    with pytest.raises(ConfigError, match="activations must have shape"):
        m.muscle_activations(np.zeros((2, 7, 7)))        # 3-D, even with M columns


def test_shape_checks():
    m = _model()
    with pytest.raises(ConfigError, match=r"q must have shape \(T, 2\)"):
        m.state(np.zeros((3, 3)), np.zeros((3, 3)))
    with pytest.raises(ConfigError, match=r"q must have shape \(T, 2\), got \(3,\)"):
        m.state(np.zeros(3), np.zeros(3))
    with pytest.raises(ConfigError, match=r"q must have shape \(T, 2\), got \(1, 2, 2\)"):
        m.state(np.zeros((1, 2, 2)), np.zeros((1, 2, 2)))
    with pytest.raises(ConfigError, match="same shape"):
        m.state(np.zeros((3, 2)), np.zeros((2, 2)))
    with pytest.raises(ConfigError, match="q must be finite"):
        m.state(np.full((1, 2), np.nan), np.zeros((1, 2)))
    for few, many in ((2, len(Q)), (len(Q), 2)):       # fewer and more activations than samples
        with pytest.raises(ConfigError, match="samples"):
            m.torque(Q[:many], QD[:many], ACT[:few])
        with pytest.raises(ConfigError, match="samples"):
            m.muscle_forces(Q[:many], QD[:many], ACT[:few])
        with pytest.raises(ConfigError, match="samples"):
            m.activations_for_torque(Q[:many], QD[:many], np.zeros((few, 2)))
    with pytest.raises(ConfigError, match="parameters.names"):
        MuscleModel(GEOM, MuscleParameters.default(NAMES[::-1]), channels=CHANNELS)
    with pytest.raises(ConfigError, match="geometry must be"):
        MuscleModel("geometry", PARAMS)
    with pytest.raises(ConfigError, match="parameters must be"):
        MuscleModel(GEOM, "params")
    assert MuscleModel(GEOM, channels=CHANNELS).parameters.names == NAMES     # default parameters


def test_packed_muscles_layout():
    """Header [M, γ, k_PE, ε0, A_f, f_len, mode, scale], then the columns F0, l0, l_ts, h, v_max, φ0 (M each)."""
    assert MUSCLE_HEADER == 8 and MUSCLE_STRIDE == 6
    k = PARAMS.constants
    for mode, code in (("fibre", 0), ("joint", 1), ("none", 2)):
        assert PASSIVE_MODES.index(mode) == code
        pm = _model(mode, 1.7).packed_muscles()
        assert pm.shape == (8 + 6 * 7,)
        np.testing.assert_array_equal(pm[:8], [7, 0.5, 4.5, 0.55, 0.3, 1.5, code, 1.7])
        cols = pm[8:].reshape(6, 7)  # structure of arrays
        np.testing.assert_allclose(cols.T, np.column_stack([PARAMS.F0, PARAMS.l0, PARAMS.l_ts,
                                                          PARAMS.l0 * np.sin(PARAMS.phi0), 9.0 * PARAMS.l0,
                                                          PARAMS.phi0]), rtol=1e-15)
    assert k.gamma == 0.5


def _phi(B, b, lam, w, u):
    """Dual objective |λ|²/(2w) + Σ ψ(B_mᵀλ) − bᵀλ, ψ(s) = ∫₀ˢ Π_[0,u](σ) dσ (per sample)."""
    s = np.einsum("tjm,tj->tm", B, lam)
    psi = np.where(s <= 0, 0.0, np.where(s <= u, 0.5 * s * s, 0.5 * u * u + u * (s - u)))
    return np.sum(lam * lam, axis=1) / (2 * w) + psi.sum(axis=1) - np.sum(b * lam, axis=1)


def _kkt(B, b, a, w, u):
    """Max KKT violation of min Σa² + w|Ba − b|², 0 ≤ a ≤ u (gradient relative to its scale)."""
    g = 2 * a + 2 * w * np.einsum("tjm,tj->tm", B, np.einsum("tjm,tm->tj", B, a) - b)
    g = g / (1.0 + 2 * w * np.abs(B).max(axis=(1, 2)) * np.abs(b).max(axis=1))[:, None]
    lo, hi = a <= 1e-12, a >= u - 1e-12
    v = np.where(lo, np.maximum(-g, 0.0), np.where(hi, np.maximum(g, 0.0), np.abs(g)))
    return v.max()


def _problem(T=40, n=7, seed=9):
    rng = np.random.default_rng(seed)
    B = rng.normal(0.0, 30.0, (T, 2, n))
    b = rng.normal(0.0, 40.0, (T, 2))
    return B, b


@pytest.mark.parametrize("w,u", [(1e4, 1.0), (3.0, 0.4), (0.05, 2.0)])
def test_dual_newton_converges_to_the_kkt_point(w, u):
    B, b = _problem()
    a, todo = _box_qp_dual(B, b, w, u)
    assert todo.size == 0                          # no fallback to bvls needed
    assert np.all((a >= 0) & (a <= u))
    assert _kkt(B, b, a, w, u) < 5e-8              # the dual stops at |F| <= 1e-8 (1 + |b|)
    # some activations sit on each bound, others are free: every branch of the projection is used
    assert np.any(a == 0) and np.any(a == u) and np.any((a > 0) & (a < u))


def test_exact_step_minimises_the_dual_along_the_direction():
    B, b = _problem(T=30, seed=10)
    w, u = 2.0, 0.5
    rng = np.random.default_rng(11)
    lam = rng.normal(0.0, 0.5, (30, 2))
    s = np.einsum("tjm,tj->tm", B, lam)
    a = np.clip(s, 0, u)
    grad = lam / w + np.einsum("tjm,tm->tj", B, a) - b
    d = -grad * rng.uniform(0.001, 0.05, (30, 1))       # descent directions of different lengths
    t = _exact_step(B, b, lam, s, d, w, u)
    assert np.all(t > 0)
    grid = np.concatenate([np.linspace(0, 1, 2001) * tt * 3 for tt in t]).reshape(30, -1)
    phis = np.stack([_phi(B, b, lam + grid[:, k:k + 1] * d, w, u) for k in range(grid.shape[1])], axis=1)
    best = _phi(B, b, lam + t[:, None] * d, w, u)
    assert np.all(best <= phis.min(axis=1) + 1e-9 * (1 + np.abs(phis.min(axis=1))))
    # and it is a stationary point: the directional derivative vanishes there
    lt = lam + t[:, None] * d
    g = np.sum(d * (lt / w + np.einsum("tjm,tm->tj", B, np.clip(np.einsum("tjm,tj->tm", B, lt), 0, u)) - b), axis=1)
    np.testing.assert_allclose(g, 0.0, atol=1e-8 * np.abs(d).sum())


@pytest.mark.parametrize("level", ["muscle", "channel"])
def test_static_optimisation_on_the_analytic_model(level):
    m = _model("joint", 1.1)
    n = 7 if level == "muscle" else 6
    a_true = np.random.default_rng(12).uniform(0.0, 0.25, (len(Q), n))
    target = m.torque(Q, QD, a_true, alpha=0.9)
    for method in ("dual", "bvls"):
        a = m.activations_for_torque(Q, QD, target, alpha=0.9, level=level, method=method)
        assert a.shape == (len(Q), n)
        np.testing.assert_allclose(m.torque(Q, QD, a, alpha=0.9), target, rtol=0, atol=2e-3)
        B, tp = m.torque_matrix(Q, QD, 0.9)
        if level == "channel":
            B = B @ m.channel_map
        assert _kkt(B, target - tp, a, 1e4, 1.0) < 1e-8
    # a low weight on the torque error and a low upper bound: both enter the optimum
    a = m.activations_for_torque(Q, QD, 3 * target, alpha=0.9, level=level, residual_weight=0.5, upper=0.2)
    B, tp = m.torque_matrix(Q, QD, 0.9)
    if level == "channel":
        B = B @ m.channel_map
    assert a.max() <= 0.2 and np.any(a == 0.2)
    assert _kkt(B, 3 * target - tp, a, 0.5, 0.2) < 1e-8
    a_b = m.activations_for_torque(Q, QD, 3 * target, alpha=0.9, level=level, residual_weight=0.5, upper=0.2,
                                   method="bvls")
    np.testing.assert_allclose(a, a_b, rtol=0, atol=1e-7)


def test_static_optimisation_options_are_checked():
    m = _model()
    z = np.zeros((len(Q), 2))
    for kw in ({"level": "joint"}, {"method": "newton"}, {"residual_weight": 0.0}, {"upper": -1.0}):
        with pytest.raises(ConfigError):
            m.activations_for_torque(Q, QD, z, **kw)
    with pytest.raises(ConfigError, match="tau_target"):
        m.activations_for_torque(Q, QD, np.zeros((len(Q), 3)))
    # zero target with the passive torque removed: the passive torque alone is produced by a = 0
    tp = m.torque_matrix(Q, QD)[1]
    np.testing.assert_allclose(m.activations_for_torque(Q, QD, tp), 0.0, atol=1e-12)
    assert math.isclose(m.passive_scale, 1.0) and repr(m).startswith("MuscleModel(muscles=7, channels=6")


def test_the_method_option_selects_the_solver():
    """method="dual" returns the dual Newton's activations, "bvls" lsq_linear's, each bit for bit."""
    from aan.musculo.model import _box_qp_bvls

    m = _model("fibre")
    target = m.torque(Q, QD, np.random.default_rng(13).uniform(0, 0.3, ACT.shape), alpha=1.2)
    B, tp = m.torque_matrix(Q, QD, 1.2)
    a_d, todo = _box_qp_dual(B, target - tp, 50.0, 0.8)
    assert todo.size == 0
    np.testing.assert_array_equal(m.activations_for_torque(Q, QD, target, alpha=1.2, residual_weight=50.0,
                                                           upper=0.8), np.clip(a_d, 0, 0.8))
    np.testing.assert_array_equal(m.activations_for_torque(Q, QD, target, alpha=1.2, residual_weight=50.0,
                                                           upper=0.8, method="bvls"),
                                  np.clip(_box_qp_bvls(B, target - tp, 50.0, 0.8), 0, 0.8))


def test_dual_start_is_the_unconstrained_optimum():
    """Where no bound is active the QP is unconstrained: λ0 = (B Bᵀ + I/w)⁻¹ b already solves it (0 iterations),
    with a = Bᵀλ0 = the ridge solution (Bᵀ B + I/w)⁻¹ Bᵀ b."""
    rng = np.random.default_rng(14)
    B = rng.uniform(5.0, 20.0, (6, 2, 7))
    w = 0.01
    a_ref = rng.uniform(0.2, 0.6, (6, 7))
    b = np.einsum("tjm,tm->tj", B, a_ref)          # a target these activations reach
    a_ridge = np.stack([np.linalg.solve(B[t].T @ B[t] + np.eye(7) / w, B[t].T @ b[t]) for t in range(6)])
    assert np.all((a_ridge > 0.05) & (a_ridge < 0.95))
    a, todo = _box_qp_dual(B, b, w, 1.0, iters=0)
    assert todo.size == 0
    np.testing.assert_allclose(a, a_ridge, rtol=1e-9)


def test_dual_newton_stops_once_converged(monkeypatch):
    """A well-posed sample converges in a few Newton steps (measured: <= 7), and the loop then stops:
    counting the exact line searches, 40 samples take far fewer than 60 iterations' worth."""
    from aan.musculo import model

    B, b = _problem()
    calls = []
    real = model._exact_step
    monkeypatch.setattr(model, "_exact_step", lambda *a: calls.append(len(a[0])) or real(*a))
    a, todo = _box_qp_dual(B, b, 3.0, 0.4)
    assert todo.size == 0
    assert len(calls) <= 12 and sum(calls) <= 12 * len(b)


def test_dual_newton_converges_for_a_tiny_target_without_falling_back():
    """A target of ~1e-12 N m is met, not sent to the bvls fallback (the problem scales with b below the
    upper bound, so the iteration converges in relative terms)."""
    B, b = _problem(T=10, seed=3)
    a, todo = _box_qp_dual(B, b * 1e-13, 3.0, 0.4)
    assert todo.size == 0
    assert np.all((a >= 0) & (a <= 0.4))


def _scalar_reference(pg, pm, q_hip, q_knee, qd_hip, qd_knee, act, alpha, tau, l_, r_):
    """The torque muscle by muscle from :func:`aan.musculo.hill.nb_mtu_force_parts` (the kernel's arithmetic
    before it was split into passes): F = α (a F_a + p F_p), p = 1 for ``passive="fibre"``, else 0."""
    from aan.musculo.geometry import geometry_eval_split
    from aan.musculo.passive import nb_riener_edrich_1999
    geometry_eval_split(pg, q_hip, q_knee, l_, r_)
    M, mode = int(pm[0]), int(pm[6])
    t0 = t1 = 0.0
    for m in range(M):
        F0, l0, lts, h, vmax = (pm[MUSCLE_HEADER + f * M + m] for f in range(5))
        fa, fp = hill.nb_mtu_force_parts(l_[m], r_[m] * qd_hip + r_[M + m] * qd_knee, F0, l0, lts, h, vmax,
                                         *pm[1:6])
        F = alpha * (act[m] * fa + (1.0 * fp if mode == 0 else 0.0))
        t0 -= F * r_[m]
        t1 -= F * r_[M + m]
    if mode == 1:
        mh, mk = nb_riener_edrich_1999(q_hip, q_knee, 0.0)
        t0 += pm[7] * mh
        t1 += pm[7] * mk
    tau[0], tau[1] = t0, t1


@nb.njit(error_model="numpy")
def _compiled_torques(pg, pm, Q, QD, A, alpha, out):
    """muscle_torque inlined in a loop compiled as the trial loops are (one compile for the three modes)."""
    tau = np.empty(2)
    l_ = np.empty(64)
    r_ = np.empty(128)
    for k in range(Q.shape[0]):
        muscle_torque(pg, pm, Q[k, 0], Q[k, 1], QD[k, 0], QD[k, 1], A[k], alpha, tau, l_, r_)
        out[k, 0] = tau[0]
        out[k, 1] = tau[1]


@pytest.mark.parametrize("mode", PASSIVE_MODES)
def test_vectorised_kernel_is_the_scalar_arithmetic_bit_for_bit(mode):
    """Oracle: the per-muscle scalar Hill kernels. The compiled loop (``error_model="numpy"``, as the trial loops
    are compiled, so the first pass vectorises) must give the same bits on states that visit every branch: slack
    tendons (l_mt < l_ts), a zero-thickness muscle at zero fibre length (l_m below the floor), shortening beyond
    v_max, shortening, lengthening, and fibres above and below l0."""
    rng = np.random.default_rng(11)
    T = 400
    q = np.column_stack([rng.uniform(-0.6, 1.2, T), rng.uniform(0.0, 1.6, T)])
    qd = rng.normal(0.0, 1.0, (T, 2)) * rng.choice([0.1, 3.0, 60.0], (T, 1))  # from slow to beyond v_max
    a = rng.uniform(0.0, 1.0, (T, len(NAMES)))
    # slack tendons for some muscles; muscle 3 has no pennation thickness (h = 0)
    l_ts = PARAMS.l_ts * np.array([1, 1, 1.6, 1, 1, 1.3, 1])
    l_ts[3] = np.median(_analytic(q)[0][:, 3])  # muscle 3's tendon is slack in half of the states
    params = MuscleParameters(NAMES, PARAMS.F0, PARAMS.l0, l_ts, np.where(np.arange(7) == 3, 0.0, PARAMS.phi0),
                              PARAMS.constants)
    model = MuscleModel(GEOM, params, channels=CHANNELS, passive=mode, passive_scale=1.3)
    pg, pm = model.packed_geometry(), model.packed_muscles()
    got = np.empty((T, 2))
    _compiled_torques(pg, pm, q, qd, a, 0.8, got)
    want = np.empty((T, 2))
    tau, l_, r_ = np.empty(2), np.empty(7), np.empty(14)
    for k in range(T):
        _scalar_reference(pg, pm, q[k, 0], q[k, 1], qd[k, 0], qd[k, 1], a[k], 0.8, tau, l_, r_)
        want[k] = tau
    np.testing.assert_array_equal(got, want)
    # the states did visit the branches
    l_all, r_all, ldot = model.state(q, qd)
    x = l_all - params.l_ts
    assert (x < 0).any() and (x > 0).any()
    lm, c, vm = hill.fibre(l_all, ldot, params.l_ts, params.thickness)
    v = vm / params.vmax
    assert (v <= -1).any() and ((v > -1) & (v <= 0)).any() and (v > 0).any()
    assert (lm / params.l0 > 1).any() and (lm / params.l0 <= 1).any()
    assert (lm[:, 3] <= 1e-12).any()
