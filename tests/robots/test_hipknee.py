"""Hip–knee robot with a strapped leg: dynamics against an independent Lagrangian, energy balance."""

import numpy as np
import pytest

from aan.robots.hipknee import (N_DYN, FrictionParams, HipKneeRobot, LegParams, Segment, combine,
                                hipknee_deriv, hipknee_dynamics)


def com_positions(robot, q):
    """Centres of mass of the combined thigh and shank (x forward, y up), independent of the kernels."""
    a, b = robot.links()
    th, sh = q[0], q[0] - q[1]
    c1 = np.array([a.com * np.sin(th), -a.com * np.cos(th)])
    knee = np.array([a.length * np.sin(th), -a.length * np.cos(th)])
    c2 = knee + np.array([b.com * np.sin(sh), -b.com * np.cos(sh)])
    return c1, c2


def mass_matrix_oracle(robot, q, h=1e-6):
    """M from T = ½ Σ m |v_c|² + I ω² with COM Jacobians by central differences (ω = [q̇1, q̇1 − q̇2])."""
    a, b = robot.links()
    J = np.zeros((2, 2, 2))  # body, xy, joint
    for j in range(2):
        dq = np.zeros(2)
        dq[j] = h
        p_plus, p_minus = com_positions(robot, q + dq), com_positions(robot, q - dq)
        for k in range(2):
            J[k, :, j] = (p_plus[k] - p_minus[k]) / (2 * h)
    Jw1 = np.array([1.0, 0.0])
    Jw2 = np.array([1.0, -1.0])
    return (a.mass * J[0].T @ J[0] + b.mass * J[1].T @ J[1]
            + a.inertia * np.outer(Jw1, Jw1) + b.inertia * np.outer(Jw2, Jw2))


@pytest.mark.parametrize("q", [(0.0, 0.0), (0.4, 1.1), (-0.3, 0.2), (1.0, 1.6)])
def test_mass_matrix_matches_lagrangian(q):
    robot = HipKneeRobot(LegParams(80.0, 1.8))
    M, _, _, _ = robot.dynamics(q, (0.0, 0.0))
    np.testing.assert_allclose(M, mass_matrix_oracle(robot, np.asarray(q, float)), rtol=1e-7, atol=1e-9)


def test_gravity_is_the_gradient_of_potential():
    robot = HipKneeRobot()
    q = np.array([0.5, 0.9])
    _, _, G, _ = robot.dynamics(q, (0.0, 0.0))
    h = 1e-6
    grad = [(robot.energy(np.r_[q + dq, 0, 0]) - robot.energy(np.r_[q - dq, 0, 0])) / (2 * h)
            for dq in (np.array([h, 0.0]), np.array([0.0, h]))]
    np.testing.assert_allclose(G, grad, rtol=1e-6)


def test_energy_conserved_without_friction_and_input():
    robot = HipKneeRobot(friction=FrictionParams((0.0, 0.0), (0.0, 0.0)))
    p = robot.packed()
    x = np.array([0.6, 0.3, 0.0, 1.0])
    d = np.empty(N_DYN)
    u = np.zeros(2)
    th = np.zeros(2)
    dt = 1e-3

    def f(x):
        dx = np.empty(4)
        hipknee_dynamics(p, x, d)
        hipknee_deriv(p, x, u, th, d, dx)
        return dx

    E0 = robot.energy(x)
    for _ in range(2000):
        k1 = f(x); k2 = f(x + 0.5 * dt * k1); k3 = f(x + 0.5 * dt * k2); k4 = f(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert abs(robot.energy(x) - E0) < 1e-6 * max(1.0, abs(E0))


def test_friction_dissipates_and_has_the_coulomb_level():
    robot = HipKneeRobot()
    _, _, _, f = robot.dynamics((0.2, 0.3), (1.0, -2.0))
    fr = robot.friction
    np.testing.assert_allclose(f, [fr.viscous[0] * 1.0 + fr.coulomb[0] * np.tanh(100.0),
                                   fr.viscous[1] * -2.0 - fr.coulomb[1] * np.tanh(200.0)])
    assert f[0] * 1.0 > 0 and f[1] * -2.0 > 0


def test_inverse_dynamics_is_consistent_with_forward_dynamics():
    robot = HipKneeRobot()
    p = robot.packed()
    x = np.array([0.3, 0.7, -0.5, 1.2])
    tau = np.array([12.0, -4.0])
    d = np.empty(N_DYN)
    dx = np.empty(4)
    hipknee_dynamics(p, x, d)
    hipknee_deriv(p, x, tau, np.zeros(2), d, dx)
    np.testing.assert_allclose(robot.inverse_dynamics(x[None, :2], x[None, 2:], dx[None, 2:])[0], tau, rtol=1e-10)


@pytest.mark.parametrize("friction", [True, False])
def test_inverse_dynamics_along_a_trajectory_inverts_the_forward_dynamics(friction, rng):
    """The compiled pass over T samples: at each random state and torque, q̈ from the forward kernel gives
    back the torque (friction=False: the robot without friction), row for row."""
    robot = HipKneeRobot() if friction else HipKneeRobot(friction=FrictionParams((0.0, 0.0), (0.0, 0.0)))
    p = robot.packed()
    X = rng.uniform(-1.0, 1.0, size=(200, 4)) * [1.0, 1.0, 3.0, 3.0] + [0.3, 0.6, 0.0, 0.0]
    tau = rng.uniform(-30.0, 30.0, size=(200, 2))
    qdd = np.empty((200, 2))
    d, dx = np.empty(N_DYN), np.empty(4)
    for k in range(200):
        hipknee_dynamics(p, X[k], d)
        hipknee_deriv(p, X[k], tau[k], np.zeros(2), d, dx)
        qdd[k] = dx[2:]
    got = robot.inverse_dynamics(X[:, :2], X[:, 2:], qdd, friction=friction)
    np.testing.assert_allclose(got, tau, rtol=1e-9, atol=1e-9)


def test_inverse_dynamics_refuses_mismatched_shapes():
    from aan._validate import ConfigError

    with pytest.raises(ConfigError, match="one shape"):
        HipKneeRobot().inverse_dynamics(np.zeros((3, 2)), np.zeros((2, 2)), np.zeros((3, 2)))


def test_winter_segments_and_combination():
    leg = LegParams(70.0, 1.75)
    assert leg.thigh.mass == pytest.approx(7.0) and leg.thigh.length == pytest.approx(0.42875)
    assert leg.shank.com == pytest.approx(0.606 * 0.246 * 1.75)
    a, b = Segment.rod(2.0, 1.0), Segment(1.0, 1.0, 0.8, 0.01)
    c = combine(a, b)
    # the combined body's inertia about the pivot is the sum of the parts' inertias about the pivot
    pivot = lambda s: s.inertia + s.mass * s.com**2
    assert pivot(c) == pytest.approx(pivot(a) + pivot(b))
    with pytest.raises(ValueError, match="body_mass"):
        LegParams(-1.0, 1.7)
