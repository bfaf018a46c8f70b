"""The planar 2-link arm: structural properties of M, C, G and the kinematics.

Oracles: Property 1 of Cao 2021 (Ṁ − 2C skew-symmetric), finite differences of
M, of the potential energy and of the forward kinematics, and the model's
formulas as printed in Cao 2021 §3, re-typed here independently.
"""

from __future__ import annotations

import numpy as np
import pytest

from aan.robots import Arm2, Arm2Params
from aan.robots.arm2 import N_MCG

N_SAMPLES = 200


def paper_model(p: Arm2Params, q, qd):
    """M, C, G exactly as printed in Cao 2021 §3 (independent of the packed kernel)."""
    q1, q2 = q
    v1, v2 = qd
    m1, m2, l1, lc1, lc2, I1, I2, g = p.m1, p.m2, p.l1, p.lc1, p.lc2, p.I1, p.I2, p.g
    M11 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * np.cos(q2)) + I1 + I2
    M12 = m2 * (lc2**2 + l1 * lc2 * np.cos(q2)) + I2
    M22 = m2 * lc2**2 + I2
    h = m2 * l1 * lc2 * np.sin(q2)
    C = np.array([[-h * v2, -h * (v1 + v2)], [h * v1, 0.0]])
    G = np.array([(m1 * lc1 + m2 * l1) * g * np.sin(q1) + m2 * lc2 * g * np.sin(q1 + q2),
                  m2 * lc2 * g * np.sin(q1 + q2)])
    return np.array([[M11, M12], [M12, M22]]), C, G


def random_states(rng, n=N_SAMPLES):
    q = rng.uniform(-2 * np.pi, 2 * np.pi, size=(n, 2))
    qd = rng.normal(0.0, 3.0, size=(n, 2))
    return q, qd


@pytest.fixture(scope="module")
def arm():
    return Arm2()


@pytest.fixture(scope="module")
def odd_arm():
    """A non-default arm, so that no test passes by accident of the default numbers."""
    return Arm2(Arm2Params(m1=2.3, m2=0.7, l1=0.8, l2=0.9, lc1=0.35, lc2=0.6, I1=0.11, I2=0.07, g=3.7))


@pytest.mark.parametrize("which", ["arm", "odd_arm"])
def test_dynamics_match_paper_formulas(which, request, rng):
    a = request.getfixturevalue(which)
    for q, qd in zip(*random_states(rng, 50)):
        M, C, G = a.dynamics(q, qd)
        Mp, Cp, Gp = paper_model(a.params, q, qd)
        np.testing.assert_allclose(M, Mp, rtol=1e-13, atol=1e-14)
        np.testing.assert_allclose(C, Cp, rtol=1e-13, atol=1e-14)
        np.testing.assert_allclose(G, Gp, rtol=1e-13, atol=1e-14)


@pytest.mark.parametrize("which", ["arm", "odd_arm"])
def test_mdot_minus_2c_is_skew_symmetric(which, request, rng):
    a = request.getfixturevalue(which)
    worst = 0.0
    for q, qd in zip(*random_states(rng)):
        _, C, _ = a.dynamics(q, qd)
        N = a.mass_matrix_derivative(q, qd) - 2.0 * C
        scale = 1.0 + np.abs(C).max()
        worst = max(worst, np.abs(N + N.T).max() / scale)
        # and the quadratic form vanishes: xᵀ N x = 0 for all x
        x = rng.normal(size=2)
        assert abs(x @ N @ x) <= 1e-12 * scale * (x @ x)
    assert worst <= 1e-13


@pytest.mark.parametrize("which", ["arm", "odd_arm"])
def test_mass_matrix_derivative_is_finite_difference_of_M(which, request, rng):
    a = request.getfixturevalue(which)
    h = 1e-6
    for q, qd in zip(*random_states(rng, 100)):
        Mp, _, _ = a.dynamics(q + h * qd, [0, 0])
        Mm, _, _ = a.dynamics(q - h * qd, [0, 0])
        fd = (Mp - Mm) / (2 * h)
        # central difference: error O(h²·|q̇|³) plus roundoff O(eps/h)
        np.testing.assert_allclose(a.mass_matrix_derivative(q, qd), fd, atol=1e-7 * (1 + np.abs(qd).max() ** 3))


@pytest.mark.parametrize("which", ["arm", "odd_arm"])
def test_mass_matrix_is_symmetric_positive_definite(which, request, rng):
    a = request.getfixturevalue(which)
    for q, qd in zip(*random_states(rng)):
        M, _, _ = a.dynamics(q, qd)
        assert M[0, 1] == M[1, 0]
        assert np.linalg.eigvalsh(M).min() > 0.0
    # the extreme over q2 (M depends on q2 only): det M = A1 A3 − A3² − (A2 cos q2)² ... > 0 at cos q2 = ±1
    for q2 in (0.0, np.pi):
        M, _, _ = a.dynamics([0.0, q2], [0.0, 0.0])
        assert np.linalg.det(M) > 0.0


@pytest.mark.parametrize("which", ["arm", "odd_arm"])
def test_gravity_is_gradient_of_potential_energy(which, request, rng):
    a = request.getfixturevalue(which)
    h = 1e-6

    def potential(q):
        return a.energy(np.r_[q, 0.0, 0.0])

    for q, _ in zip(*random_states(rng, 100)):
        grad = np.array([(potential(q + h * e) - potential(q - h * e)) / (2 * h) for e in np.eye(2)])
        _, _, G = a.dynamics(q, [0.0, 0.0])
        np.testing.assert_allclose(G, grad, atol=1e-7 * (1 + a.params.g))


def test_kinetic_energy_is_half_qd_M_qd(arm, rng):
    for q, qd in zip(*random_states(rng, 50)):
        M, _, _ = paper_model(Arm2Params(g=0.0), q, qd)
        assert Arm2(Arm2Params(g=0.0)).energy(np.r_[q, qd]) == pytest.approx(0.5 * qd @ M @ qd, rel=1e-13)


def test_potential_is_zero_at_hanging_rest(arm):
    assert arm.energy([0.0, 0.0, 0.0, 0.0]) == 0.0
    # upright (q1 = π, q2 = 0): (m1 lc1 + m2 l1) g · 2 + m2 lc2 g · 2
    p = arm.params
    assert arm.energy([np.pi, 0.0, 0.0, 0.0]) == pytest.approx(2 * p.g * (p.m1 * p.lc1 + p.m2 * p.l1 + p.m2 * p.lc2))


@pytest.mark.parametrize("which", ["arm", "odd_arm"])
def test_jacobian_is_finite_difference_of_forward_kinematics(which, request, rng):
    a = request.getfixturevalue(which)
    h = 1e-6
    q, _ = random_states(rng, 100)
    J = a.jacobian(q)  # batched (..., 2, 2)
    assert J.shape == (100, 2, 2)
    for k in range(q.shape[0]):
        fd = np.stack([(a.forward_kinematics(q[k] + h * e) - a.forward_kinematics(q[k] - h * e)) / (2 * h)
                       for e in np.eye(2)], axis=1)
        np.testing.assert_allclose(J[k], fd, atol=1e-8)
        np.testing.assert_allclose(a.jacobian(q[k]), J[k], rtol=0, atol=0)


def test_forward_kinematics_reach_and_hanging_pose(arm, rng):
    p = arm.params
    np.testing.assert_allclose(arm.forward_kinematics([0.0, 0.0]), [0.0, -(p.l1 + p.l2)], atol=1e-15)
    np.testing.assert_allclose(arm.forward_kinematics([np.pi / 2, 0.0]), [p.l1 + p.l2, 0.0], atol=1e-15)
    q, _ = random_states(rng)
    r = np.linalg.norm(arm.forward_kinematics(q), axis=-1)
    # law of cosines for the distance of the end point from the base
    np.testing.assert_allclose(r, np.sqrt(p.l1**2 + p.l2**2 + 2 * p.l1 * p.l2 * np.cos(q[:, 1])), rtol=1e-12)


@pytest.mark.parametrize("which", ["arm", "odd_arm"])
def test_plant_deriv_solves_equation_of_motion(which, request, rng):
    """ẋ from the kernels satisfies eq. (1): M q̈ + C q̇ + G = u + τ_h.

    Kernel ABI (aan.sim.kernel): ``dynamics(p, x, d)`` then ``deriv(p, x, u, tau_h, d, dx)``.
    """
    a = request.getfixturevalue(which)
    p = a.packed()
    dx = np.full(4, np.nan)
    d = np.full(N_MCG, np.nan)
    for q, qd in zip(*random_states(rng, 100)):
        u = rng.normal(0, 20, 2)
        th = rng.normal(0, 10, 2)
        x = np.r_[q, qd]
        a.dynamics_kernel(p, x, d)
        a.kernel(p, x, u, th, d, dx)
        M, C, G = paper_model(a.params, q, qd)
        np.testing.assert_array_equal(dx[:2], qd)
        np.testing.assert_allclose(M @ dx[2:] + C @ qd + G, u + th, rtol=1e-11, atol=1e-10)


@pytest.mark.parametrize("bad", [{"m1": 0.0}, {"l2": -1.0}, {"I1": -0.1}, {"g": float("nan")},
                                 {"lc1": 1.5}, {"lc2": 0.7}])
def test_params_reject_bad_values_naming_the_field(bad):
    name = next(iter(bad))
    with pytest.raises(ValueError, match=rf"^{name}\b"):
        Arm2Params(**bad)


@pytest.mark.parametrize("robot_name", ["arm2", "sea"])
def test_fused_dynamics_and_kinematics_equal_the_two_kernels(robot_name):
    """The fused kernel (one set of trig for both) against ``dynamics`` + ``planar_kinematics`` at the state:
    M, C, G bit for bit (the same arithmetic), the end point and Jacobian to a few ulp (sin/cos(q1 + q2) by
    the angle-sum identities), over random states of several turns; and against the robot's numpy
    forward kinematics and Jacobian (the independent formulas)."""
    from aan.robots import SEAArm2
    from aan.sim.layout import D_KIN, K_J11, K_J12, K_J21, K_J22, K_PX, K_PY, N_DYN

    robot = Arm2() if robot_name == "arm2" else SEAArm2()
    p = robot.packed()
    rng = np.random.default_rng(5)
    for _ in range(500):
        x = np.zeros(robot.nx)
        x[:4] = rng.uniform(-8.0, 8.0, 4)
        fused = np.full(N_DYN, np.nan)
        plain = np.full(N_DYN, np.nan)
        robot.dynamics_kinematics_kernel(p, x, fused)
        robot.dynamics_kernel(p, x, plain)
        robot.kinematics_kernel(p, x[0], x[1], plain, D_KIN)
        assert np.array_equal(fused[:N_MCG], plain[:N_MCG])
        k = slice(D_KIN, D_KIN + 6)
        np.testing.assert_allclose(fused[k], plain[k], rtol=0, atol=8 * np.finfo(float).eps * 2.0)
        pos = robot.forward_kinematics(x[:2])
        jac = robot.jacobian(x[:2])
        np.testing.assert_allclose(fused[[D_KIN + K_PX, D_KIN + K_PY]], np.ravel(pos)[-2:], atol=1e-14)
        np.testing.assert_allclose(fused[[D_KIN + K_J11, D_KIN + K_J12, D_KIN + K_J21, D_KIN + K_J22]],
                                   jac.ravel(), atol=1e-14)
