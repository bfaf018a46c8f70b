"""Neural activation, Xu et al. 2023 eq. (1).

    a(u) = (exp(A u / R) − 1) / (exp(A) − 1),    A < 0

``u`` is the processed EMG envelope (same unit as ``R``), ``R`` the envelope
at maximum voluntary isometric contraction (MVC), and ``A`` the dimensionless
shape factor. ``a(0) = 0`` and ``a(R) = 1``; for A < 0 the curve is concave
(activation rises fastest at low EMG). As A → 0 it tends to the identity
u / R, which is used below |A| < 1e-8 so that the function stays finite.
"""

from __future__ import annotations

import numpy as np

from .._validate import ConfigError

__all__ = ["activation", "activation_inverse"]

_LINEAR_BELOW = 1e-8


def activation(u, A: float, R=1.0):
    """Muscle activation a(u) of eq. (1), elementwise (dimensionless).

    Parameters
    ----------
    u : array_like
        Processed EMG envelope; any shape.
    A : float
        Shape factor, must be < 0 (the paper's condition) or 0 (linear limit).
    R : float or array_like
        MVC envelope, broadcast against ``u`` (for example shape (channels, 1)
        for ``u`` of shape (channels, samples)). Must be > 0.
    """
    A = float(A)
    if not np.isfinite(A) or A > 0.0:
        raise ConfigError(f"activation shape factor A must be finite and <= 0, got {A!r}")
    R = np.asarray(R, dtype=float)
    if np.any(~np.isfinite(R)) or np.any(R <= 0.0):
        raise ConfigError("activation MVC normaliser R must be finite and > 0")
    x = np.asarray(u, dtype=float) / R
    if abs(A) < _LINEAR_BELOW:
        return x
    return np.expm1(A * x) / np.expm1(A)


def activation_inverse(a, A: float, R=1.0):
    """Inverse of :func:`activation`: the envelope u that gives activation a."""
    A = float(A)
    if not np.isfinite(A) or A > 0.0:
        raise ConfigError(f"activation shape factor A must be finite and <= 0, got {A!r}")
    R = np.asarray(R, dtype=float)
    a = np.asarray(a, dtype=float)
    if abs(A) < _LINEAR_BELOW:
        return a * R
    return R * np.log1p(a * np.expm1(A)) / A
