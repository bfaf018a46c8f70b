"""Xu 2023 eq. (1), a(u) = (exp(A u/R) − 1)/(exp(A) − 1): hand values, its limits and its guards.

Oracles: the closed form a(R/2) = 1/(1 + exp(A/2)) (since (1 − e^{A/2})/(1 − e^A) factors), the
end points a(0) = 0, a(R) = 1, the series a ≈ x(1 + A(x − 1)/2) for small |A|, and round trips."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aan._validate import ConfigError
from aan.emg.activation import activation, activation_inverse


@pytest.mark.parametrize("A", [-0.5, -2.0, -4.0])
def test_half_mvc_closed_form_and_end_points(A):
    R = 2.5
    assert activation(0.5 * R, A, R) == pytest.approx(1.0 / (1.0 + math.exp(A / 2.0)), rel=1e-14)
    assert activation(0.0, A, R) == 0.0
    assert activation(R, A, R) == pytest.approx(1.0, rel=1e-14)
    # concave for A < 0: above the identity strictly inside (0, R)
    u = np.linspace(0.1, 2.4, 7)
    assert np.all(activation(u, A, R) > u / R)


def test_default_mvc_is_one():
    # A = −2, u = 0.5 with the default R = 1: 1/(1 + e^{−1}) = 0.7310585786300049
    assert activation(0.5, -2.0) == pytest.approx(0.7310585786300049, rel=1e-14)
    assert activation(1.0, -3.0) == pytest.approx(1.0, rel=1e-14)
    assert activation_inverse(0.7310585786300049, -2.0) == pytest.approx(0.5, rel=1e-12)
    assert activation_inverse(0.25, 0.0) == 0.25


def test_linear_limit_and_its_threshold():
    # A = 0 is allowed (the linear limit u/R), not rejected
    np.testing.assert_array_equal(activation([0.3, 1.2], 0.0, 2.0), [0.15, 0.6])
    np.testing.assert_array_equal(activation_inverse([0.15, 0.6], 0.0, 2.0), [0.3, 1.2])
    # just below the 1e-8 threshold: exactly the identity
    assert activation(0.5, -0.9e-8) == 0.5
    assert activation_inverse(0.5, -0.9e-8) == 0.5
    # at and above it the exponential form is used: its first-order deviation A x (x − 1)/2 is visible
    for A in (-1e-8, -1e-6, -1e-3):
        x = 0.5
        expected = x * (1.0 + A * (x - 1.0) / 2.0)
        got = activation(x, A)
        assert got != x
        assert got == pytest.approx(expected, rel=1e-6 * abs(A) + 1e-15)
        assert activation_inverse(got, A) == pytest.approx(x, rel=1e-12)


@pytest.mark.parametrize("A", [-0.7, -3.0])
def test_inverse_round_trip_with_broadcast_mvc(A, rng):
    R = np.array([[0.8], [2.0]])
    u = rng.uniform(0.0, 1.0, (2, 9)) * R
    a = activation(u, A, R)
    assert a.shape == (2, 9)
    np.testing.assert_allclose(a[1], activation(u[1], A, 2.0), rtol=0, atol=0)
    np.testing.assert_allclose(activation_inverse(a, A, R), u, rtol=1e-12, atol=1e-15)
    # inverse at the half-MVC closed form
    assert activation_inverse(1.0 / (1.0 + math.exp(A / 2.0)), A, 3.0) == pytest.approx(1.5, rel=1e-12)


@pytest.mark.parametrize("A", [0.5, 1e-9, float("nan"), float("inf"), -float("inf")])
def test_bad_shape_factor_raises(A):
    with pytest.raises(ConfigError, match="shape factor"):
        activation(0.5, A)
    with pytest.raises(ConfigError, match="shape factor"):
        activation_inverse(0.5, A)


def test_shape_factor_negative_values_accepted():
    # a shape factor in (−1, 0) is valid (the paper only asks A < 0)
    assert 0.5 < activation(0.5, -0.5) < 0.6
    assert activation(0.5, -1.0) == pytest.approx(1.0 / (1.0 + math.exp(-0.5)), rel=1e-14)


@pytest.mark.parametrize("R", [0.0, -1.0, float("nan"), float("inf"), [1.0, 0.0], [1.0, float("inf")]])
def test_bad_mvc_raises(R):
    with pytest.raises(ConfigError, match="MVC"):
        activation(0.5, -2.0, R)
