"""Generalized-momentum Kalman observer (Cao 2021 §2.3, eqs. (17)–(25)).

Oracles: the filter ARE residual, the closed-form Kalman gain of a double
integrator (A = 0, Q = q I, R = r I: poles ω(−1 ± i)/√2 with ω = (q/r)^{1/4}),
the momentum balance ṗ = Cᵀq̇ − G + τ_c + τ_i checked against Ṁ q̇ + M q̈, a numpy
re-implementation of eq. (21), and the §3.3 comparison (trend) of the paper.
"""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from aan._validate import ConfigError
from aan.controllers import CaoController
from aan.controllers import cao2021
from aan.controllers.cao2021 import O_OBS_P
from aan.observers import MomentumObserver
from aan.robots import Arm2, Arm2Params
from aan.sim.layout import D_F1, D_F2, N_DYN
from paper_model import mcg_np, plant_rhs

DESIGNS = [
    MomentumObserver(),
    MomentumObserver(A=-1.0, Q_tau=10.0, R_e=0.1),
    MomentumObserver(A=[[-0.5, 0.2], [0.0, -2.0]], Q_tau=[[50.0, 5.0], [5.0, 20.0]], R_e=[[0.02, 0.005], [0.005, 0.05]]),
    MomentumObserver(Q_tau=1e4, R_e=1e-4),
]


@pytest.mark.parametrize("obs", DESIGNS)
def test_riccati_residual_vanishes_and_P_is_spd(obs):
    Ae, Ce, Qe = obs.augmented()
    P = obs.riccati()
    R_inv = np.linalg.inv(obs.R_e)
    res = Ae @ P + P @ Ae.T - P @ Ce.T @ R_inv @ Ce @ P + Qe
    scale = np.abs(P @ Ce.T @ R_inv @ Ce @ P).max() + np.abs(Qe).max()
    assert np.abs(res).max() <= 1e-9 * scale
    np.testing.assert_allclose(P, P.T, atol=1e-12 * np.abs(P).max())
    assert np.linalg.eigvalsh(0.5 * (P + P.T)).min() > 0.0
    # eq. (22)
    np.testing.assert_allclose(obs.gain(), P @ Ce.T @ R_inv, rtol=1e-12)


def test_augmented_system_matches_eq20_with_corrected_sign():
    Ae, Ce, Qe = MomentumObserver(A=-3.0, Q_tau=7.0).augmented()
    np.testing.assert_array_equal(Ae, [[0, 0, 1, 0], [0, 0, 0, 1], [0, 0, -3, 0], [0, 0, 0, -3]])
    np.testing.assert_array_equal(Ce, [[1, 0, 0, 0], [0, 1, 0, 0]])
    np.testing.assert_array_equal(Qe, np.diag([0, 0, 7, 7]))


@pytest.mark.parametrize("obs", DESIGNS)
def test_error_poles_in_open_left_half_plane(obs):
    poles = obs.error_poles()
    assert poles.shape == (4,)
    assert np.all(poles.real < 0)
    Ae, Ce, _ = obs.augmented()
    np.testing.assert_allclose(np.sort_complex(poles), np.sort_complex(np.linalg.eigvals(Ae - obs.gain() @ Ce)))


@pytest.mark.parametrize("q, r", [(100.0, 0.01), (1.0, 1.0), (3.0, 0.2), (1e4, 1e-4)])
def test_double_integrator_design_closed_form(q, r):
    """A = 0: per joint s² + √2 ω s + ω² with ω = (q/r)^{1/4}; L = [√2 ω I; ω² I]."""
    obs = MomentumObserver(A=0.0, Q_tau=q, R_e=r)
    omega = (q / r) ** 0.25
    np.testing.assert_allclose(np.abs(obs.error_poles()), omega, rtol=1e-9)
    np.testing.assert_allclose(-obs.error_poles().real / np.abs(obs.error_poles()), 1 / np.sqrt(2), rtol=1e-9)
    np.testing.assert_allclose(obs.gain(), np.vstack([np.sqrt(2) * omega * np.eye(2), omega**2 * np.eye(2)]),
                               rtol=1e-9, atol=1e-9 * omega**2)


def test_default_design_natural_frequency_is_10_rad_s():
    assert np.abs(MomentumObserver().error_poles()) == pytest.approx(np.full(4, 10.0), rel=1e-9)


def test_momentum_balance_behind_eq18(rng):
    """ṗ = Ṁq̇ + Mq̈ equals Cᵀq̇ − G + τ_c + τ_i (the corrected sign of eq. (18))."""
    arm = Arm2()
    p = arm.params
    for _ in range(100):
        x = np.r_[rng.uniform(-3, 3, 2), rng.normal(0, 2, 2)]
        u, tau = rng.normal(0, 10, 2), rng.normal(0, 10, 2)
        M, C, G = mcg_np(p, x)
        qdd = plant_rhs(p, x, u, tau)[2:]
        pdot = arm.mass_matrix_derivative(x[:2], x[2:]) @ x[2:] + M @ qdd
        np.testing.assert_allclose(pdot, C.T @ x[2:] - G + u + tau, rtol=1e-10, atol=1e-10)


ZDOT_ARGS = ("pc", "pst", "x", "oz", "u", "d", "dx", "w")


def test_cao_zdot_kernel_abi():
    """Guard: the direct kernel call below follows this signature (aan.sim.kernel)."""
    assert tuple(inspect.signature(cao2021.cao_zdot.py_func).parameters) == ZDOT_ARGS


def test_observer_kernel_equals_numpy_eq21(rng):
    obs = MomentumObserver(A=[[-0.5, 0.2], [0.1, -1.0]], Q_tau=30.0, R_e=0.05)
    ctrl = CaoController(observer=obs)
    pc = ctrl.base_params()
    np.testing.assert_array_equal(pc[O_OBS_P:O_OBS_P + 12], obs.packed())
    Ae, Ce, _ = obs.augmented()
    L = obs.gain()
    arm = Arm2()
    params = Arm2Params()
    for _ in range(100):
        x = np.r_[rng.uniform(-3, 3, 2), rng.normal(0, 2, 2), rng.normal(0, 3, 2), rng.normal(0, 10, 2)]
        tau_c = rng.normal(0, 20, 2)
        d = np.zeros(N_DYN)
        arm.dynamics_kernel(params.packed(), x[:4], d)
        dx = np.full(8, np.nan)
        cao2021.cao_zdot(pc, np.zeros(1), x, 4, tau_c, d, dx, np.zeros(1))
        M, C, G = mcg_np(params, x)
        y = M @ x[2:4]                      # measured momentum, eq. (17)
        u = C.T @ x[2:4] - G + tau_c        # corrected u of eq. (18)
        z = x[4:8]
        ref = Ae @ z + np.r_[u, 0.0, 0.0] + L @ (y - Ce @ z)
        np.testing.assert_allclose(dx[4:8], ref, rtol=1e-11, atol=1e-10)
        assert np.all(np.isnan(dx[:4]))     # the plant part is not the observer's to write


def test_observer_derivative_hand_value_every_term():
    """Eq. (21) with a hand-packed observer: L = [[1, 2], [3, 4], [5, 6], [7, 8]] (rows: p̂₁, p̂₂, τ̂₁, τ̂₂),
    A = [[−1, 0.5], [0.2, −2]] and hand-chosen M = [[2, 0.3], [0.3, 1]], C = [[0.1, −0.2], [0.4, 0.05]], G = (1.5, −0.7).

    q̇ = (0.5, −0.3): p = M q̇ = (0.91, −0.15); Cᵀq̇ = (0.05 − 0.12, −0.1 − 0.015) = (−0.07, −0.115);
    τ_c = (3, −4): u = Cᵀq̇ − G + τ_c = (1.43, −3.415). p̂ = (0.8, −0.1), τ̂ = (2, −1): innovation (0.11, −0.05),
    L·innovation = (0.01, 0.13, 0.25, 0.37).
    dp̂ = u + τ̂ + (0.01, 0.13) = (3.44, −4.285); dτ̂ = A τ̂ + (0.25, 0.37) = (−2.5 + 0.25, 2.4 + 0.37) = (−2.25, 2.77).
    """
    from aan.observers.momentum import observer_deriv

    p = np.r_[np.arange(1.0, 9.0), -1.0, 0.5, 0.2, -2.0]
    d = np.zeros(N_DYN)
    d[:9] = [2.0, 0.3, 1.0, 0.1, -0.2, 0.4, 0.05, 1.5, -0.7]
    x = np.array([0.7, -0.2, 0.5, -0.3, 0.8, -0.1, 2.0, -1.0])
    dx = np.full(8, np.nan)
    observer_deriv(p, 0, x, 4, np.array([3.0, -4.0]), d, dx)
    np.testing.assert_allclose(dx[4:], [3.44, -4.285, -2.25, 2.77], rtol=0, atol=1e-13)
    assert np.isnan(dx[:4]).all()
    # a robot with friction f(q̇) = (0.3, −0.2): u = Cᵀq̇ − G − f + τ_c, so dp̂ drops by f, dτ̂ does not move
    d[D_F1:D_F2 + 1] = (0.3, -0.2)
    observer_deriv(p, 0, x, 4, np.array([3.0, -4.0]), d, dx)
    np.testing.assert_allclose(dx[4:], [3.44 - 0.3, -4.285 + 0.2, -2.25, 2.77], rtol=0, atol=1e-13)


def test_initial_state_is_measured_momentum_and_carries_estimate(rng):
    params = Arm2Params()
    x = np.c_[rng.uniform(-2, 2, (3, 2)), rng.normal(0, 2, (3, 2))]
    z_prev = rng.normal(size=(3, 4))
    for carry in (True, False):
        z = MomentumObserver(carry_estimate=carry).initial_z(Arm2().model_dynamics(params.packed(), x), x, z_prev)
        for b in range(3):
            M, _, _ = mcg_np(params, x[b])
            np.testing.assert_allclose(z[b, :2], M @ x[b, 2:], rtol=1e-13)
        np.testing.assert_array_equal(z[:, 2:], z_prev[:, 2:] if carry else 0.0)
    d0 = Arm2().model_dynamics(params.packed(), x)
    np.testing.assert_array_equal(MomentumObserver().initial_z(d0, x, None)[:, 2:], 0.0)


@pytest.mark.parametrize("kw, field", [({"Q_tau": -1.0}, "Q_tau"), ({"R_e": 0.0}, "R_e"),
                                       ({"R_e": [[1.0, 2.0], [2.0, 1.0]]}, "R_e"), ({"A": [1.0, 2.0]}, "A"),
                                       ({"Q_tau": [[1.0, 0.5], [0.0, 1.0]]}, "Q_tau")])
def test_bad_design_raises_config_error(kw, field):
    with pytest.raises(ConfigError, match=rf"^observer {field}\b"):
        MomentumObserver(**kw)


# ---------------------------------------------------------------------------
# in the engine: §3.3
# ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def runs_33(scenario_results):
    return scenario_results("cao2021/3.3")


def test_observer_converges_to_the_constant_torque(runs_33):
    res = runs_33["observer"]
    tau_hat = res.stat("final", "tau_hat1", "tau_hat2")[:, 0, :]
    np.testing.assert_allclose(tau_hat, np.tile([10.0, 0.0], (4, 1)), atol=1e-3)


def test_observer_estimate_is_carried_across_trial_resets(runs_33):
    res = runs_33["observer"]
    assert res.signal("tau_hat1", 0)[0] == 0.0
    for i in range(1, 4):
        assert res.signal("tau_hat1", i)[0] == res.stat("final", "tau_hat1")[i - 1, 0, 0]
        assert res.signal("tau_hat2", i)[0] == res.stat("final", "tau_hat2")[i - 1, 0, 0]


def test_paper_33_observer_gives_smaller_error_and_stiffness(runs_33):
    """§3.3: 'a better control performance because of the lower allowable tracking errors and the
    lower stiffness parameters' (the published magnitudes depend on the unpublished A, Q_τ, R_e)."""
    obs, plain = runs_33["observer"], runs_33["no_observer"]
    e_obs = np.abs(obs.stat("final", "s1")[:, 0, 0])
    e_plain = np.abs(plain.stat("final", "s1")[:, 0, 0])
    assert np.all(e_obs < e_plain / 100)
    K_obs = obs.stat("mean", "K11")[-1, 0, 0]
    K_plain = plain.stat("mean", "K11")[-1, 0, 0]
    assert K_obs < K_plain
    # without the observer the run is §3.1 with w = 0.4
    np.testing.assert_allclose(e_plain, [1.513, 1.072, 0.896, 0.798], atol=2e-3)
