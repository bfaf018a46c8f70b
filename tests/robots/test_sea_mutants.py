"""SEA-driven arm (Han 2023 eq. (2), inner loops): hand values of the motor input, the kernels' layouts,
the power balance, the preloaded initial state and the declared constants.

Oracles: u = (1 + K_t)u_r − K_t k(θ − q) − D(θ̇ − q̇), clipped at the nominal torque, evaluated by hand
at a point where every term is non-zero (numbers in the comments); the power balance
dE/dt = q̇ᵀτ_h + θ̇ᵀu of eq. (2) (link, motor and spring energy; C, G and the spring do no net work);
the boundary-layer closed forms ω = √((1 + K_t)k/J), ζ = D/(2√((1 + K_t)kJ)); Han 2023 Table I."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aan._validate import ConfigError
from aan.robots import HAN_LINKS, Arm2, Arm2Params, SEAArm2, SEAParams
from aan.robots.arm2 import N_PARAMS, planar_kinematics
from aan.robots.sea import (N_MCG, N_PACKED, NX, motor_input, sea_deriv, sea_dynamics, sea_signals)

GRAVITY_LINKS = Arm2Params(m1=1.1, m2=0.4, l1=0.37, l2=0.285, lc1=0.185, lc2=0.1425, I1=0.0125, I2=0.0027, g=9.81)
TORQUE = SEAParams(k=20.0, J=0.25, inner_loop="torque", k_t=2.0, d_t=0.5, torque_limit=5.0)
VELOCITY = SEAParams(k=20.0, J=0.25, k_fast=0.5, torque_limit=5.0)
# q = (0.1, −0.2), q̇ = (0.3, 0.4), θ = (0.15, −0.1), θ̇ = (0.5, 0.2): spring torques k(θ − q) = (1.0, 2.0),
# θ̇ − q̇ = (0.2, −0.2)
X = np.array([0.1, -0.2, 0.3, 0.4, 0.15, -0.1, 0.5, 0.2])
U_R = np.array([1.4, 2.5])


def test_motor_input_hand_values_of_both_loops():
    for sea, expected in ((TORQUE, [2.1, 3.6]),       # 1.4 + 2(1.4 − 1) − 0.5·0.2; 2.5 + 2(2.5 − 2) + 0.5·0.2
                          (VELOCITY, [1.3, 2.6])):    # 1.4 − 0.5·0.2; 2.5 + 0.5·0.2
        p = SEAArm2(HAN_LINKS, sea).packed()
        for j in range(2):
            m, z = motor_input(p, X, U_R, j)
            assert m == pytest.approx(expected[j], abs=1e-12)
            assert z == pytest.approx([1.0, 2.0][j], abs=1e-12)
        out = np.full(6, np.nan)
        sea_signals(p, X, U_R, np.empty(N_MCG), out)
        np.testing.assert_allclose(out[:4], expected + [1.0, 2.0], atol=1e-12)
        assert np.all(np.isnan(out[4:]))


def test_motor_input_saturates_on_both_sides_per_joint():
    p = SEAArm2(HAN_LINKS, TORQUE).packed()
    u_r = np.array([3.0, -3.0])          # unclipped: 3 + 2·2 − 0.1 = 6.9; −3 + 2(−5) + 0.1 = −12.9
    assert motor_input(p, X, u_r, 0)[0] == 5.0
    assert motor_input(p, X, u_r, 1)[0] == -5.0
    u_r = np.array([2.4, 2.5])           # 2.4 + 2·1.4 − 0.1 = 5.1 → 5; joint 2 unchanged, 3.6
    assert motor_input(p, X, u_r, 0)[0] == 5.0
    assert motor_input(p, X, u_r, 1)[0] == pytest.approx(3.6, abs=1e-12)


@pytest.mark.parametrize("sea", [TORQUE, VELOCITY], ids=["torque", "velocity"])
def test_derivative_layout_and_motor_equation(sea):
    arm = SEAArm2(GRAVITY_LINKS, sea)
    p = arm.packed()
    d = np.full(N_MCG, np.nan)
    sea_dynamics(p, X, d)
    assert np.all(np.isfinite(d))
    dx = np.full(NX, np.nan)
    th = np.array([0.7, -0.3])
    sea_deriv(p, X, U_R, th, d, dx)
    np.testing.assert_array_equal(dx[[0, 1, 4, 5]], X[[2, 3, 6, 7]])
    m = np.array([motor_input(p, X, U_R, j)[0] for j in range(2)])
    np.testing.assert_allclose(dx[6:8], (m - np.array([1.0, 2.0])) / 0.25, rtol=1e-13)
    # links: M q̈ + C q̇ + G = k(θ − q) + τ_h (M, C, G of the same links, through the arm's public helper)
    M, C, G = Arm2(GRAVITY_LINKS).dynamics(X[:2], X[2:4])
    np.testing.assert_allclose(M @ dx[2:4] + C @ X[2:4] + G, np.array([1.0, 2.0]) + th, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("sea", [TORQUE, VELOCITY, SEAParams()], ids=["torque", "velocity", "default"])
def test_power_balance(sea):
    """d/dt (link + motor kinetic + spring + gravity energy) = q̇ᵀτ_h + θ̇ᵀu along the kernel's ẋ."""
    arm = SEAArm2(GRAVITY_LINKS, sea)
    p = arm.packed()
    for x in (X, np.array([1.2, 0.7, -0.5, 0.8, 1.0, 0.9, 0.1, -0.6])):
        d = np.empty(N_MCG)
        sea_dynamics(p, x, d)
        dx = np.empty(NX)
        th = np.array([0.7, -0.3])
        sea_deriv(p, x, U_R, th, d, dx)
        m = np.array([motor_input(p, x, U_R, j)[0] for j in range(2)])
        h = 1e-6
        dE = (arm.energy(x + h * dx) - arm.energy(x - h * dx)) / (2 * h)
        assert dE == pytest.approx(x[2:4] @ th + x[6:8] @ m, rel=1e-7, abs=1e-8)


def test_energy_hand_value_of_motor_and_spring_terms():
    arm = SEAArm2(GRAVITY_LINKS, TORQUE)
    x = np.array([0.0, 0.0, 0.0, 0.0, 0.1, -0.3, 2.0, -1.0])
    # links at rest hanging (zero energy); motors ½·0.25·(4 + 1) = 0.625; springs ½·20·(0.01 + 0.09) = 1.0
    assert arm.energy(x) == pytest.approx(1.625, rel=1e-14)


def test_initial_state_preloads_each_batch_row():
    arm = SEAArm2(GRAVITY_LINKS, TORQUE)
    q0 = np.array([[0.7, 0.4], [-0.3, 1.1]])
    qd0 = np.array([[0.2, -0.1], [0.5, 0.3]])
    x = arm.initial_state(q0, qd0, np.tile(arm.packed(), (2, 1)))
    assert x.shape == (2, NX)
    for b in range(2):
        _, _, G = Arm2(GRAVITY_LINKS).dynamics(q0[b], [0.0, 0.0])
        np.testing.assert_array_equal(x[b, :2], q0[b])
        np.testing.assert_array_equal(x[b, 2:4], qd0[b])
        np.testing.assert_allclose(x[b, 4:6], q0[b] + G / 20.0, rtol=1e-14)
        np.testing.assert_array_equal(x[b, 6:8], qd0[b])


def test_packed_layout_and_loop_closed_forms():
    for sea, damping, kt in ((TORQUE, 0.5, 2.0), (VELOCITY, 0.5, 0.0)):
        pk = SEAArm2(HAN_LINKS, sea).packed()
        assert pk.shape == (N_PACKED,) == (N_PARAMS + 5,)
        np.testing.assert_array_equal(pk[:N_PARAMS], HAN_LINKS.packed())
        np.testing.assert_array_equal(pk[N_PARAMS:], [20.0, 0.25, damping, 5.0, kt])
    assert TORQUE.loop_gains == (2.0, 0.5) and VELOCITY.loop_gains == (0.0, 0.5)
    assert TORQUE.natural_frequency == pytest.approx(math.sqrt(240.0), rel=1e-14)       # √(3·20/0.25)
    assert VELOCITY.natural_frequency == pytest.approx(math.sqrt(80.0), rel=1e-14)
    assert TORQUE.damping_ratio == pytest.approx(0.5 / (2 * math.sqrt(15.0)), rel=1e-14)
    assert VELOCITY.damping_ratio == pytest.approx(0.5 / (2 * math.sqrt(5.0)), rel=1e-14)
    assert TORQUE.apparent_inertia == pytest.approx(0.25 / 3, rel=1e-14)
    assert VELOCITY.apparent_inertia == 0.25
    assert SEAParams(k=20.0, J=0.25, inner_loop="torque", k_t=2.0).d_t == pytest.approx(1.4 * math.sqrt(15.0))
    assert SEAParams.k_fast_for(0.5) == pytest.approx(math.sqrt(29.4 * 0.1562), rel=1e-14)
    assert SEAParams.k_fast_for(1.0, 4.0, 1.0) == 4.0


def test_han_table_i_links_and_declarations():
    L = HAN_LINKS
    assert (L.m1, L.m2, L.l1, L.l2, L.g) == (1.1, 0.4, 0.37, 0.285, 0.0)
    assert L.lc1 == pytest.approx(0.37 / 2) and L.lc2 == pytest.approx(0.285 / 2)
    assert L.I1 == pytest.approx(1.1 * 0.37**2 / 12) and L.I2 == pytest.approx(0.4 * 0.285**2 / 12)
    s = SEAParams()
    assert (s.k, s.J, s.torque_limit, s.inner_loop, s.k_fast) == (29.4, 0.1562, 10.21, "velocity", 3.0)
    arm = SEAArm2()
    assert arm.links is HAN_LINKS and arm.torque_limits == (10.21, 10.21)
    assert arm.n_dof == 2 and arm.nx == NX == 8 == len(arm.state_names) and arm.n_model_params == N_PARAMS
    assert arm.kernel is sea_deriv and arm.dynamics_kernel is sea_dynamics
    assert arm.signals_kernel is sea_signals and arm.kinematics_kernel is planar_kinematics
    assert len(arm.signal_names) == 4
    ws = arm.workspace_limits            # "one turn either way and 4π rad/s"
    np.testing.assert_allclose(ws.position_lo, [-2 * math.pi] * 2)
    np.testing.assert_allclose(ws.position_hi, [2 * math.pi] * 2)
    np.testing.assert_allclose(ws.velocity, [4 * math.pi] * 2)
    q = np.array([[0.4, -1.2], [2.1, 0.3]])
    np.testing.assert_array_equal(arm.forward_kinematics(q), Arm2(HAN_LINKS).forward_kinematics(q))
    np.testing.assert_array_equal(arm.jacobian(q), Arm2(HAN_LINKS).jacobian(q))


@pytest.mark.parametrize("kw, field", [({"k": 0.0}, "k"), ({"torque_limit": 0.0}, "torque_limit"),
                                       ({"J": -1.0}, "J")])
def test_bad_parameters_name_the_field(kw, field):
    with pytest.raises(ConfigError, match=field):
        SEAParams(**kw)
    SEAParams(k_fast=0.0, k_t=0.0, d_t=0.0)          # zero gains are allowed
