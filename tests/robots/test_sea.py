"""SEA-driven arm (Han 2023 eq. (2) + fast loop eq. (9)): closed forms and conservation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aan.patients import ConstantTorque
from aan.robots import HAN_LINKS, Arm2Params, SEAArm2, SEAParams
from aan.robots.sea import K_FAST_PAPER, N_MCG, sea_deriv, sea_dynamics
from aan.sim import SafetyConfig, SimOptions, simulate
from aan.trajectories import Setpoint
from support import ZeroController


def test_boundary_layer_numbers_of_the_issue():
    """ω_n = √(k/J) = 13.7 rad/s, ζ(0.2) = 0.047, envelope 2J/k_fast = 1.56 s, ζ = 0.7 ↔ 3.0, ζ = 1 ↔ 4.29."""
    paper = SEAParams(k_fast=K_FAST_PAPER)
    assert paper.natural_frequency == pytest.approx(13.72, abs=0.01)
    assert paper.damping_ratio == pytest.approx(0.0467, abs=5e-4)
    assert 1.0 / (paper.damping_ratio * paper.natural_frequency) == pytest.approx(1.562, abs=1e-3)
    assert SEAParams.k_fast_for(0.7) == pytest.approx(3.0, abs=0.01)
    assert SEAParams.k_fast_for(1.0) == pytest.approx(4.29, abs=0.01)
    assert SEAParams().damping_ratio == pytest.approx(0.70, abs=0.01)


def _jacobian(arm: SEAArm2, x, h=1e-6):
    """Finite-difference Jacobian of the plant ẋ(x) with u_r = 0, τ_h = 0 (independent of the kernel's algebra)."""
    p = arm.packed()

    def f(xx):
        d = np.empty(N_MCG)
        sea_dynamics(p, xx, d)
        dx = np.empty(8)
        sea_deriv(p, xx, np.zeros(2), np.zeros(2), d, dx)
        return dx

    n = len(x)
    Jm = np.empty((n, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = h
        Jm[:, j] = (f(x + e) - f(x - e)) / (2 * h)
    return Jm


@pytest.mark.parametrize("k_fast", [K_FAST_PAPER, 3.0, 4.29])
def test_motor_modes_approach_the_boundary_layer_as_the_links_grow_heavy(k_fast):
    """With q held still (links 1e6 times heavier) the SEA modes are −ζω_n ± iω_n√(1−ζ²), eq. (10)."""
    heavy = Arm2Params(m1=1.1e6, m2=0.4e6, l1=0.37, l2=0.285, lc1=0.185, lc2=0.1425,
                       I1=1.1e6 * 0.37**2 / 12, I2=0.4e6 * 0.285**2 / 12, g=0.0)
    sea = SEAParams(k_fast=k_fast)
    arm = SEAArm2(heavy, sea)
    x = np.array([0.3, 1.2, 0, 0, 0.3, 1.2, 0, 0])
    eig = np.linalg.eigvals(_jacobian(arm, x))
    fast = eig[np.abs(eig) > 1.0]  # the link modes sit near 0 here
    wn, z = sea.natural_frequency, sea.damping_ratio
    expected = np.roots([1.0, 2 * z * wn, wn**2])
    for root in expected:
        assert np.min(np.abs(fast - root)) < 1e-3 * wn


def test_passive_sea_arm_conserves_energy_as_dt_shrinks():
    """No motor torque, no fast loop, no gravity: link + motor kinetic + spring energy is conserved (RK4, O(dt⁴))."""
    arm = SEAArm2(HAN_LINKS, SEAParams(k_fast=0.0))
    q0, qd0 = np.array([0.2, 1.0]), np.array([0.5, -0.3])
    # the engine starts at rest in the springs (θ = q, θ̇ = q̇); the springs then load as the links move
    e0 = arm.energy(arm.initial_state(q0[None], qd0[None], arm.packed()[None])[0])
    errs = []
    for dt in (4e-3, 2e-3, 1e-3):
        res = simulate(arm, ConstantTorque([0.0, 0.0]), Setpoint([0.0, 0.0]), ZeroController(HAN_LINKS),
                       q0=q0, qd0=qd0, options=SimOptions(dt=dt, trial_period=2.0, trials=1, record_every=0),
                       safety=SafetyConfig(torque_limit=(1e3, 1e3)))
        errs.append(abs(arm.energy(res.summaries[0].x_end[0]) - e0))
    assert errs[0] > errs[1] > errs[2]
    assert errs[-1] < 1e-9 * max(e0, 1.0)
    assert math.log2(errs[1] / errs[2]) > 3.5


def test_initial_state_preloads_the_springs_against_gravity():
    """θ₀ = q₀ + G(q₀)/k: the link is in static balance at the start (q̈ = 0 with q̇ = 0)."""
    links = Arm2Params(m1=1.1, m2=0.4, l1=0.37, l2=0.285, lc1=0.185, lc2=0.1425, I1=0.0125, I2=0.0027, g=9.81)
    arm = SEAArm2(links)
    q0 = np.array([[0.7, 0.4]])
    x = arm.initial_state(q0, np.zeros((1, 2)), arm.packed()[None, :])[0]
    p = arm.packed()
    d = np.empty(N_MCG)
    sea_dynamics(p, x, d)
    dx = np.empty(8)
    sea_deriv(p, x, d[7:9].copy(), np.zeros(2), d, dx)  # command G(q): motor holds the spring
    np.testing.assert_allclose(dx, 0.0, atol=1e-12)


def test_motor_torque_saturates_at_the_nominal_torque():
    arm = SEAArm2()
    p = arm.packed()
    x = np.zeros(8)
    d = np.empty(N_MCG)
    sea_dynamics(p, x, d)
    dx = np.empty(8)
    sea_deriv(p, x, np.array([100.0, -100.0]), np.zeros(2), d, dx)
    np.testing.assert_allclose(dx[6:8] * arm.sea.J, [10.21, -10.21])


def test_bad_sea_parameters_name_the_field():
    from aan._validate import ConfigError

    with pytest.raises(ConfigError, match="k_fast"):
        SEAParams(k_fast=-1.0)
    with pytest.raises(ConfigError, match="J"):
        SEAParams(J=0.0)


# ---------------------------------------------------------------------------
# torque-feedback inner loop: u = u_r + K_t(u_r − τ_s) − D_t(θ̇ − q̇)
# ---------------------------------------------------------------------------
_HEAVY = Arm2Params(m1=1.1e6, m2=0.4e6, l1=0.37, l2=0.285, lc1=0.185, lc2=0.1425,
                    I1=1.1e6 * 0.37**2 / 12, I2=0.4e6 * 0.285**2 / 12, g=0.0)


@pytest.mark.parametrize("k_t, d_t", [(1.0, None), (3.0, None), (8.0, None), (3.0, 1.0), (3.0, 12.0)])
def test_torque_loop_boundary_layer_closed_form(k_t, d_t):
    """q held still: J z̈ + D_t ż + (1+K_t)k z = (1+K_t)u_r, so the motor modes are the roots of
    s² + (D_t/J)s + (1+K_t)k/J; their modulus and damping are SEAParams' ω and ζ."""
    sea = SEAParams(inner_loop="torque", k_t=k_t, d_t=d_t)
    x = np.array([0.3, 1.2, 0, 0, 0.3, 1.2, 0, 0])
    eig = np.linalg.eigvals(_jacobian(SEAArm2(_HEAVY, sea), x))
    fast = eig[np.abs(eig) > 1.0]
    assert len(fast) == 4  # two per joint
    D = sea.d_t
    expected = np.roots([1.0, D / sea.J, (1 + k_t) * sea.k / sea.J])
    for root in expected:
        assert np.min(np.abs(fast - root)) < 1e-3 * sea.natural_frequency
    assert sea.natural_frequency == pytest.approx(math.sqrt((1 + k_t) * 29.4 / 0.1562), rel=1e-12)
    if d_t is None:  # the default damping gives ζ = 0.7
        assert sea.damping_ratio == pytest.approx(0.7, rel=1e-12)
    lam = fast[np.argmax(fast.imag)] if np.any(fast.imag > 1e-9) else fast[0]
    if abs(lam.imag) > 1e-9:  # underdamped: |s| = ω, −Re s/|s| = ζ
        assert abs(lam) == pytest.approx(sea.natural_frequency, rel=1e-4)
        assert -lam.real / abs(lam) == pytest.approx(sea.damping_ratio, rel=1e-4)


def test_torque_loop_default_doubles_the_boundary_layer_and_quarters_the_motor_inertia():
    sea = SEAParams(inner_loop="torque")
    base = SEAParams()
    assert sea.natural_frequency == pytest.approx(2 * base.natural_frequency, rel=1e-12)  # √(1 + 3) = 2
    assert sea.apparent_inertia == pytest.approx(base.J / 4, rel=1e-12)
    assert base.apparent_inertia == base.J  # eq. (9) leaves the motor inertia as it is
    assert sea.d_t == pytest.approx(2 * 0.7 * math.sqrt(4 * 29.4 * 0.1562), rel=1e-12)


@pytest.mark.parametrize("inner", ["velocity", "torque"])
def test_spring_torque_equal_to_the_command_is_an_equilibrium_of_the_motor(inner, rng):
    """Static torque tracking: with θ̇ = q̇ and K(θ − q) = u_r the motor does not accelerate; any other
    deflection accelerates it by (1 + K_t)(u_r − τ_s)/J (K_t = 0 for eq. (9))."""
    sea = SEAParams(inner_loop=inner)
    arm = SEAArm2(HAN_LINKS, sea)
    p = arm.packed()
    q, v = rng.uniform(-1, 1, 2), rng.normal(0, 1, 2)
    u_r = rng.uniform(-3, 3, 2)
    kt = sea.loop_gains[0]
    for off in (0.0, 0.01):
        x = np.r_[q, v, q + u_r / sea.k + off, v]
        d = np.empty(N_MCG)
        sea_dynamics(p, x, d)
        dx = np.empty(8)
        sea_deriv(p, x, u_r, np.zeros(2), d, dx)
        np.testing.assert_allclose(dx[6:8], -(1 + kt) * sea.k * off / sea.J, atol=1e-12)


def test_velocity_loop_is_the_torque_form_with_zero_torque_gain(rng):
    """Eq. (9) is K_t = 0, D = k_fast of the common kernel: the same derivative, to the bit."""
    a = SEAArm2(HAN_LINKS, SEAParams(k_fast=2.5))
    b = SEAArm2(HAN_LINKS, SEAParams(inner_loop="torque", k_t=0.0, d_t=2.5))
    for _ in range(5):
        x = rng.normal(0, 1, 8)
        u_r = rng.normal(0, 2, 2)
        out = []
        for arm in (a, b):
            d = np.empty(N_MCG)
            sea_dynamics(arm.packed(), x, d)
            dx = np.empty(8)
            sea_deriv(arm.packed(), x, u_r, np.zeros(2), d, dx)
            out.append(dx)
        np.testing.assert_array_equal(out[0], out[1])


def test_bad_inner_loop_settings_name_the_field():
    from aan._validate import ConfigError

    with pytest.raises(ConfigError, match="inner_loop"):
        SEAParams(inner_loop="force")
    with pytest.raises(ConfigError, match="k_t"):
        SEAParams(inner_loop="torque", k_t=-1.0)
    with pytest.raises(ConfigError, match="d_t"):
        SEAParams(inner_loop="torque", d_t=-0.5)
