"""Mutation-driven tests of aan.musculo.calibration (issue 15).

The estimator runs on a small synthetic geometry (constant moment arms, lengths linear in q, a
0.2 rad grid): no MuJoCo, so this file is fast and independent of the session geometry fixture.
Oracles: recovery of known (A, α, lag) from data of the model itself, and closed forms.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from aan._validate import ConfigError
from aan.emg import activation_inverse
from aan.musculo import MUSCLES, EMGTorqueEstimator, GridSpec, MuscleModel
from aan.musculo.calibration import _psi
from aan.musculo.geometry import MuscleGeometry
from aan.musculo.parameters import MuscleParameters

A_TRUE, ALPHA_TRUE = -2.0, 1.3
DT = 0.01


def _geometry():
    p = MuscleParameters.default(MUSCLES)
    g = GridSpec(hip=(-0.6, 1.2), knee=(0.0, 1.6), step=0.2)
    r = np.random.default_rng(0).uniform(-0.04, 0.04, (len(MUSCLES), 2))
    qh, qk = np.meshgrid(g.hip_nodes(), g.knee_nodes(), indexing="ij")
    tab = np.empty(qh.shape + (3, len(MUSCLES)))
    tab[:, :, 0] = p.l_ts + p.l0 + r[:, 0] * (qh[..., None] - 0.3) + r[:, 1] * (qk[..., None] - 0.8)
    tab[:, :, 1] = r[:, 0]
    tab[:, :, 2] = r[:, 1]
    return MuscleGeometry(g, MUSCLES, tab)


@pytest.fixture(scope="module")
def geo():
    return _geometry()


def _data(model, seed=1):
    t = np.arange(600) * DT
    w = 2 * np.pi / 1.1
    q = np.column_stack([0.3 + 0.45 * np.sin(w * t), 0.65 + 0.55 * np.sin(w * t - 1.2)])
    qd = np.column_stack([0.45 * w * np.cos(w * t), 0.55 * w * np.cos(w * t - 1.2)])
    rng = np.random.default_rng(seed)
    C = model.n_channels
    a = 0.05 + 0.25 * (1 + np.sin(np.outer(rng.uniform(0.5, 2, C), t) + rng.uniform(0, 6, (C, 1))))
    return q, qd, a, activation_inverse(a, A_TRUE), model.torque(q, qd, a.T, alpha=ALPHA_TRUE)


def test_joint_passive_moment_is_not_fitted_by_alpha(geo):
    # passive="joint": τ = α B S a + τ_j(q); τ_j must be subtracted from τ_ref before fitting α
    model = MuscleModel(geo, passive="joint")
    q, qd, _, u, tau = _data(model)
    tj = model.joint_passive_torque(q)
    assert np.abs(tj).max() > 0.1 * np.abs(tau).max()     # the joint moment matters here
    est = EMGTorqueEstimator(model).fit(u, q, qd, tau)
    assert est.A_ == pytest.approx(A_TRUE, abs=1e-3)
    assert est.alpha_ == pytest.approx(ALPHA_TRUE, rel=1e-4)
    assert est.rel_error_ < 1e-4
    np.testing.assert_allclose(est.predict(u, q, qd), tau, atol=1e-3 * np.abs(tau).max())


@pytest.mark.parametrize("shift", [2.4, 5.7])
def test_fractional_envelope_lag_is_recovered_by_the_parabola(geo, shift):
    # envelopes lagging the activations by a non-integer number of samples: the scan's best
    # whole sample plus the parabola's vertex give the lag to 0.01 sample
    model = MuscleModel(geo)
    q, qd, _, u, tau = _data(model)
    n = np.arange(u.shape[1])
    lagged = np.array([np.interp(n - shift, n, row) for row in u])
    est = EMGTorqueEstimator(model, fit_delay=True, dt=DT, max_delay=0.1).fit(lagged, q, qd, tau)
    assert est.delay_ / DT == pytest.approx(shift, abs=0.01)
    assert est.A_ == pytest.approx(A_TRUE, abs=5e-3)
    assert est.alpha_ == pytest.approx(ALPHA_TRUE, rel=1e-3)


def test_penalty_barrier_is_the_second_order_taylor_continuation_of_minus_log():
    s0 = 1e-3
    # ψ = −log s above s0
    for s in (s0, 0.02, 0.7, 3.0):
        v, dv = _psi(s)
        assert v == pytest.approx(-math.log(s), rel=1e-14) and dv == pytest.approx(-1.0 / s, rel=1e-14)
    # below: −log s0 − d/s0 + d²/(2 s0²), d = s − s0; by hand at s = s0/2 (d = −s0/2): + 0.5 + 0.125,
    # slope −1/s0 − 1/(2 s0) = −1500; at s = −s0 (d = −2 s0): + 2 + 2, slope −3000
    v, dv = _psi(0.5 * s0)
    assert v == pytest.approx(-math.log(s0) + 0.625, rel=1e-14) and dv == pytest.approx(-1500.0, rel=1e-12)
    v, dv = _psi(-s0)
    assert v == pytest.approx(-math.log(s0) + 4.0, rel=1e-14) and dv == pytest.approx(-3000.0, rel=1e-12)
    # C¹ at s0 and the slope is the derivative of the value (central differences)
    h = 1e-9
    for s in (0.3 * s0, 0.9 * s0):
        fd = (_psi(s + h)[0] - _psi(s - h)[0]) / (2 * h)
        assert _psi(s)[1] == pytest.approx(fd, rel=1e-5)


def test_one_iteration_is_a_valid_limit(geo):
    est = EMGTorqueEstimator(MuscleModel(geo), maxiter=1)
    assert est.maxiter == 1
    for bad in (0, -3, 1.5):
        with pytest.raises(ConfigError, match="maxiter"):
            EMGTorqueEstimator(MuscleModel(geo), maxiter=bad)


def test_a_shape_factor_near_zero_is_recovered(geo):
    # A = −0.2 lies inside the default bounds (−6, −0.05): the optimiser must evaluate eq. (1) there
    model = MuscleModel(geo)
    q, qd, a, _, tau = _data(model)
    est = EMGTorqueEstimator(model).fit(activation_inverse(a, -0.2), q, qd, tau)
    assert est.A_ == pytest.approx(-0.2, abs=2e-3)
    assert est.alpha_ == pytest.approx(ALPHA_TRUE, rel=1e-3)


def test_zero_envelopes_give_a_flat_direction_reported_without_nan_or_warnings(geo):
    # a = 0 for every A: J does not depend on A, the Hessian is diag(0, ∂²J/∂α²) exactly; the
    # documented report is cond = inf and correlation 0 (no 0/0, no division warning)
    import warnings

    model = MuscleModel(geo)
    q, qd, _, u, _ = _data(model)
    _, tp = model.torque_matrix(q, qd, 1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        est = EMGTorqueEstimator(model).fit(np.zeros_like(u), q, qd, 1.3 * tp)
    assert est.hessian_[0, 0] == 0.0 and est.hessian_[1, 1] > 0.0
    assert est.condition_number_ == math.inf
    assert est.correlation_ == 0.0
    assert est.alpha_ == pytest.approx(1.3, rel=1e-5)


def _objective_parts(geo, alpha0=2.0, mu=0.5):
    model = MuscleModel(geo)
    q, qd, _, u, tau = _data(model)
    est = EMGTorqueEstimator(model, alpha0=alpha0, barrier_weight=mu)
    x, Bc, tp, tj = est._inputs(u, q, qd, tau)
    t = tau - tj
    scale = float(np.mean(np.sum(t * t, axis=1)))
    return est, x, Bc, tp, t, scale


@pytest.mark.parametrize("mu", [1e-9, 0.5])
@pytest.mark.parametrize("A, al", [(-2.5, 1.1), (-5.9999, 0.0015), (-0.0501, 3.0), (-0.02, 1.0),
                                   (2.0, 1.2), (-80.0, 0.8), (-1.0, -0.5)])
def test_objective_gradient_is_the_derivative_of_the_objective(geo, A, al, mu):
    # analytic gradient against central differences of the returned value, inside the bounds,
    # in the barrier's quadratic continuation (s < 1e-3) and where A is clamped for evaluation
    # (A > 0.5 or A < −60: the data term is constant in A there); μ = 1e-9 isolates the data term
    est, x, Bc, tp, t, scale = _objective_parts(geo, mu=mu)
    p = np.array([A, al])
    f, g = est._objective(p, x, Bc, tp, t, scale)
    for i in range(2):
        h = 1e-6 * max(1.0, abs(p[i]))
        e = np.zeros(2)
        e[i] = h
        fd = (est._objective(p + e, x, Bc, tp, t, scale)[0] - est._objective(p - e, x, Bc, tp, t, scale)[0]) / (2 * h)
        rounding = 50 * np.finfo(float).eps * abs(f) / h
        assert g[i] == pytest.approx(fd, rel=1e-6, abs=1e-8 + rounding)


def test_objective_value_is_the_scaled_cost_plus_the_log_barrier(geo):
    # F = J/scale + μ[−log((A − A_lo)/W) − log((A_hi − A)/W) − log(α/α0)], W = A_hi − A_lo (docstring);
    # J by the independent _cost; by hand at A = −2, α = 1.5, α0 = 2, bounds (−6, −0.05)
    est, x, Bc, tp, t, scale = _objective_parts(geo, alpha0=2.0, mu=0.5)
    A, al = -2.0, 1.5
    f, _ = est._objective(np.array([A, al]), x, Bc, tp, t, scale)
    J = est._cost(np.array([A, al]), x, Bc, tp, t)
    W = 5.95
    barrier = -math.log(4.0 / W) - math.log(1.95 / W) - math.log(0.75)
    assert f == pytest.approx(J / scale + 0.5 * barrier, rel=1e-12)


@pytest.mark.parametrize("per_channel", [True, False])
def test_activations_divide_each_channel_by_its_mvc(geo, per_channel):
    # envelopes in a raw unit, u_c = R_c · (u/R)_c: the fitted model's activations are the true ones
    model = MuscleModel(geo)
    q, qd, a, x, tau = _data(model)
    R = np.linspace(0.5, 2.1, model.n_channels) if per_channel else 0.7
    env = x * (R[:, None] if per_channel else R)
    est = EMGTorqueEstimator(model, R=R).fit(env, q, qd, tau)
    assert est.A_ == pytest.approx(A_TRUE, abs=1e-3)
    np.testing.assert_allclose(est.activations(env), a, atol=2e-4)
    np.testing.assert_allclose(est.predict(env, q, qd), tau, atol=1e-3 * np.abs(tau).max())
