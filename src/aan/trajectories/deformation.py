r"""Minimum-jerk trajectory deformation of Xu et al. 2023, Section 3 and Appendix eqs. (26)–(36).

When the human pushes with torque τ_h(t_i) at t_i, the reference q_d* is deformed on the
window [t_i, t_f], p = t_f − t_i, sampled at N = p/δ + 1 waypoints:

.. math::
    \tilde\gamma_d = \gamma_d + \Phi,\qquad
    \Phi = \mu\,\delta\,H\,\beta\,\tau_h(t_i)\quad(10)/(36),\qquad
    H = \frac{G}{(p+\delta)\,\lVert G\rVert}\quad(11),

    G = \bigl(I - (A^\top A)^{-1}B^\top(B(A^\top A)^{-1}B^\top)^{-1}B\bigr)(A^\top A)^{-1}\quad(12)/(34).

``A`` ((N+3)×N, eq. (28)) takes third differences of Φ padded with zeros on both sides
(column j holds [1, −3, 3, −1] in rows j..j+3); ``B`` (4×N, eq. (27)) pins the first two and
the last two waypoints, so Φ and its discrete velocity vanish at both ends (eq. (26)).
Φ minimises the cost (29), −Φᵀβτ_h + ΦᵀAᵀAΦ/(2α), subject to BΦ = 0 (30); its KKT
conditions (31)–(32) give Φ = αGβτ_h, and eq. (36) fixes α = μδ/((p+δ)‖G‖).

How G is computed
-----------------
Because B selects coordinates, eq. (34) is exactly the constrained inverse restricted to the
interior waypoints I = {2, …, N−3}: G = Z (A_Iᵀ A_I)⁻¹ Zᵀ, with A_I the interior columns of A
and Z the embedding of I (a standard identity for coordinate constraints: G BᵀB = 0 and
G AᵀA = I − BᵀB on the interior). A_IᵀA_I is banded SPD (bandwidth 3); it is factorised once
by Cholesky (``scipy.linalg.cho_factor``) and solved, never inverted explicitly, and no
cancellation between two large terms occurs, so BΦ = 0 holds exactly. The tests check
this form against eq. (34) evaluated literally. G and H are cached per (N, δ, norm).
The problem is ill-conditioned by nature: cond(A_IᵀA_I) grows like N⁶, and the relative error
of G against an extended-precision (80-bit) Cholesky is 2e-12 at N = 31, 2e-9 at N = 101,
6e-8 at N = 186 and 3e-6 at N = 316 (a 3.15 s window) — below 1e-8 rad per N·m of deformation.

Continuous limit (an oracle): for β = 1 the discrete problem tends to min ∫Φ⃛² with Φ ≡ 0
outside the window (the zero padding of A makes Φ, Φ̇ and Φ̈ continuous there), whose
solution is Φ ∝ s³(p − s)³, s = t − t_i. The discrete shape matches it within 0.8 % of the peak
for p = 0.25 s and 0.05 % for p = 1 s.

Deviations from the printed paper, and choices
----------------------------------------------
* **‖G‖ is unspecified.** Default: the spectral norm (``norm="2"``), the norm induced by the
  Euclidean vector norm. It is the natural gain of G as a map from torque predictions to
  deformations and gives a documented bound: ‖Φ‖₂ ≤ μ·gain·|τ_h|·‖β‖₂ / N (with β = 1,
  ≤ μ·gain·|τ_h|/√N). ``"fro"`` (Frobenius, what ``numpy.linalg.norm(G)`` returns) is
  within 0.40 % of it for every N ≥ 26 checked; ``"max"`` (largest |G_ij|) is N-dependent:
  8.3× more deformation than "2" for p = 0.25 s, 9.9× for 0.3 s, 33× for 1 s.
* **Units.** A and δH are dimensionless (δH = G/(N‖G‖)), so eq. (10) maps N·m to N·m; the
  implicit factor is made explicit as ``compliance_gain`` [rad/(N·m)], default 1.0 so that the
  formula is numerically literal. Scale (μ = 1, gain 1, norm "2"): a 0.25 s window gives a peak
  Φ of 0.0510 rad per N·m; a 0.3 s window with τ_h = 10 N·m gives 0.430 rad; a 1 s window
  0.0132 rad per N·m.
* **Eq. (32)** prints the smoothness term as (1/(αs)) AᵀA(γ̃_d − γ_d); the stray ``s`` (the
  deformation factor, = 1 for γ̃_d) is a typo: it is 1/α, the derivative of the cost (29).
* **Eq. (35)** prints ρ = μδG/((p+δ)‖G‖) and eq. (33) V = ρGβτ_h, which would apply G twice;
  eqs. (10) and (36) (Φ = μδHβτ_h) are followed.
* **Assistance level μ.** The paper sets μ = τ_h/τ̂_h (τ̂_h: the EMG-estimated torque the
  subject needs to do the task alone). Pointwise this is ill-posed: τ̂_h crosses zero during
  gait (μ → ∞), and since Φ ∝ μτ_h = τ_h²/τ̂_h the deformation then takes the sign of τ̂_h,
  not of the human's push. :func:`window_assistance_level` is the default used here:
  μ = clip(mean|τ_h| / max(mean|τ̂_h|, floor), 0, 1) over a window, so Φ keeps the sign of
  τ_h(t_i). :func:`pointwise_assistance_level` is the literal version, for comparison only.

Kernel form
-----------
With β fixed, Φ(t_i + s) = c·h(s), c = μ·τ_h(t_i)·compliance_gain [rad] a scalar decided at
t_i and h = δHβ a fixed shape. :class:`DeformationShape` holds h and its first two time
derivatives on the waypoint grid, from the quintic spline through the waypoints with
h' = h'' = 0 at both ends (C⁴ inside; the desired trajectory keeps a continuous acceleration
where the window starts and ends). :func:`deformation_eval` evaluates that spline in compiled
code by quintic Hermite interpolation, which reproduces it exactly.

The paper updates the deformation four times per gait cycle (hip flexion, hip extension, knee
flexion, knee extension): :func:`phase_windows` cuts a periodic joint reference into its
flexion and extension phases.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numba as nb
import numpy as np
from scipy.interpolate import make_interp_spline
from scipy.linalg import cho_factor, cho_solve

from .._validate import ConfigError, choice, finite, positive

__all__ = [
    "DEFAULT_DELTA", "DEFAULT_NORM", "NORMS",
    "waypoint_count", "jerk_matrix", "boundary_matrix", "deformation_g", "deformation_h",
    "deformation_field", "window_assistance_level", "pointwise_assistance_level",
    "DeformationShape", "pack_shapes", "deformation_eval", "quintic_hermite",
    "PhaseWindow", "phase_windows",
]

DEFAULT_DELTA = 0.01
"""Waypoint spacing δ [s] (Xu 2023 Section 5)."""

DEFAULT_NORM = "2"
"""Matrix norm ‖G‖ of eq. (11) used by default (spectral; see the module notes)."""

NORMS = ("2", "fro", "max")

MIN_WAYPOINTS = 5
"""Fewest waypoints allowed: four are pinned by B, so at least one must be free."""

_RATIO_TOL = 1e-9


# ---------------------------------------------------------------------------
# Matrices of eqs. (27), (28), (34) and (11)
# ---------------------------------------------------------------------------
def waypoint_count(duration: float, delta: float = DEFAULT_DELTA) -> int:
    """N = p/δ + 1 (Appendix), with p/δ required to be an integer (relative tolerance 1e-9).

    Parameters
    ----------
    duration : float
        Window length p = t_f − t_i [s].
    delta : float
        Waypoint spacing δ [s].
    """
    p = positive("duration", duration)
    d = positive("delta", delta)
    ratio = p / d
    k = round(ratio)
    if abs(ratio - k) > _RATIO_TOL * max(1.0, ratio):
        raise ConfigError(f"duration / delta must be an integer, got {p} / {d} = {ratio!r}")
    n = int(k) + 1
    if n < MIN_WAYPOINTS:
        raise ConfigError(f"duration must span at least {MIN_WAYPOINTS} waypoints (N = p/δ + 1), "
                          f"got N = {n} for duration {p} s and delta {d} s")
    return n


def _check_n(n) -> int:
    if isinstance(n, (bool, np.bool_)) or not isinstance(n, (int, np.integer)):
        raise ConfigError(f"n (number of waypoints) must be an integer, got {n!r}")
    n = int(n)
    if n < MIN_WAYPOINTS:
        raise ConfigError(f"n (number of waypoints) must be >= {MIN_WAYPOINTS}, got {n}")
    return n


def jerk_matrix(n: int) -> np.ndarray:
    """A of eq. (28), shape (n+3, n): column j holds [1, −3, 3, −1] in rows j..j+3.

    (AΦ)_k = Φ_k − 3Φ_{k−1} + 3Φ_{k−2} − Φ_{k−3} with Φ = 0 outside the window, i.e. δ³ times
    the third derivative; the paper's δ⁻³ scaling in eq. (28) is absorbed into α.
    """
    n = _check_n(n)
    a = np.zeros((n + 3, n))
    for j in range(n):
        a[j:j + 4, j] = (1.0, -3.0, 3.0, -1.0)
    return a


def boundary_matrix(n: int) -> np.ndarray:
    """B of eq. (27), shape (4, n): selects waypoints 0, 1, n−2 and n−1."""
    n = _check_n(n)
    b = np.zeros((4, n))
    b[0, 0] = b[1, 1] = b[2, n - 2] = b[3, n - 1] = 1.0
    return b


@lru_cache(maxsize=64)
def _g_cached(n: int) -> np.ndarray:
    a_int = jerk_matrix(n)[:, 2:n - 2]
    q = a_int.T @ a_int                         # banded SPD, bandwidth 3
    factor = cho_factor(q, lower=True)
    g = np.zeros((n, n))
    g[2:n - 2, 2:n - 2] = cho_solve(factor, np.eye(n - 4))
    g = 0.5 * (g + g.T)
    g.setflags(write=False)
    return g


def deformation_g(n: int) -> np.ndarray:
    """G of eq. (12)/(34), shape (n, n), symmetric positive semi-definite, read-only (cached).

    Computed as Z (A_IᵀA_I)⁻¹ Zᵀ over the interior waypoints by a Cholesky solve (identical to
    eq. (34); see the module notes). Rows and columns 0, 1, n−2, n−1 are exactly zero.
    """
    return _g_cached(_check_n(n))


def _matrix_norm(g: np.ndarray, norm: str) -> float:
    if norm == "2":
        return float(np.linalg.norm(g, 2))
    if norm == "fro":
        return float(np.linalg.norm(g, "fro"))
    return float(np.abs(g).max())


@lru_cache(maxsize=128)
def _h_cached(n: int, delta: float, norm: str) -> np.ndarray:
    g = _g_cached(n)
    h = g / (n * delta * _matrix_norm(g, norm))    # p + δ = (N − 1)δ + δ = Nδ
    h.setflags(write=False)
    return h


def deformation_h(duration: float, delta: float = DEFAULT_DELTA, norm: str = DEFAULT_NORM) -> np.ndarray:
    """H = G / ((p + δ)‖G‖) of eq. (11), shape (N, N) [1/s], read-only (cached per (N, δ, norm)).

    Parameters
    ----------
    duration : float
        Window length p [s]; p/δ must be an integer and N = p/δ + 1 >= 5.
    delta : float
        Waypoint spacing δ [s].
    norm : {"2", "fro", "max"}
        ‖G‖: spectral (default), Frobenius, or largest absolute element.
    """
    n = waypoint_count(duration, delta)
    norm = choice("norm", norm, NORMS)
    return _h_cached(n, float(delta), norm)


def _beta(beta, n: int) -> np.ndarray:
    if beta is None:
        return np.ones(n)
    b = np.asarray(beta, dtype=float)
    if b.shape != (n,):
        raise ConfigError(f"beta (prediction vector) must have shape ({n},), got {b.shape}")
    if not np.all(np.isfinite(b)):
        raise ConfigError("beta (prediction vector) must be finite")
    return b


def deformation_field(tau_h, duration: float, *, delta: float = DEFAULT_DELTA, mu=1.0, beta=None,
                      norm: str = DEFAULT_NORM, compliance_gain: float = 1.0) -> np.ndarray:
    """Φ = μ δ H β τ_h(t_i) · compliance_gain, eqs. (10)/(36), on the N waypoints [rad].

    Parameters
    ----------
    tau_h : float or array_like
        Interaction torque at the start of the window τ_h(t_i) [N·m]; an array gives a batch.
    duration : float
        Window length p [s].
    delta : float
        Waypoint spacing δ [s].
    mu : float or array_like
        Assistance level μ (dimensionless), broadcast against ``tau_h``; see
        :func:`window_assistance_level`.
    beta : array_like (N,), optional
        Prediction vector β (future torque ≈ β τ_h(t_i)); default the vector of ones (Section 5).
    norm : {"2", "fro", "max"}
        ‖G‖ in eq. (11).
    compliance_gain : float
        The implicit unit factor of eq. (10) [rad/(N·m)] (δH is dimensionless).

    Returns
    -------
    ndarray, shape broadcast(tau_h, mu).shape + (N,)
        The deformation Φ at t_i + kδ, k = 0..N−1 (Φ_0 = Φ_1 = Φ_{N−2} = Φ_{N−1} = 0).
    """
    h = deformation_h(duration, delta, norm)
    b = _beta(beta, h.shape[0])
    gain = finite("compliance_gain", compliance_gain)
    tau = np.asarray(tau_h, dtype=float)
    mu = np.asarray(mu, dtype=float)
    if not np.all(np.isfinite(tau)):
        raise ConfigError("tau_h must be finite")
    if not np.all(np.isfinite(mu)):
        raise ConfigError("mu (assistance level) must be finite")
    shape = float(delta) * (h @ b)
    return (gain * mu * tau)[..., None] * shape


# ---------------------------------------------------------------------------
# Assistance level μ
# ---------------------------------------------------------------------------
def window_assistance_level(tau_h_window, tau_hat_window, floor: float = 1.0):
    """Windowed assistance level μ = clip(mean|τ_h| / max(mean|τ̂_h|, floor), 0, 1).

    This replaces the paper's pointwise μ = τ_h/τ̂_h (Section 3), which diverges where τ̂_h
    crosses zero and flips the deformation to the sign of τ̂_h. Used with
    :func:`deformation_field`, Φ then follows sign(τ_h(t_i)), the human's push.

    Parameters
    ----------
    tau_h_window : array_like (..., n)
        Interaction torque over the averaging window (time on the last axis) [N·m]; causal use
        passes the samples preceding t_i.
    tau_hat_window : array_like (..., n)
        EMG-estimated torque the subject needs to do the task alone, same window [N·m].
    floor : float
        Lower bound on mean|τ̂_h| [N·m], > 0. Default 1 N·m: well below the tens of N·m that
        hip and knee need in gait, and of the order of the error of EMG-driven torque
        estimates, so it only acts when the estimate is indistinguishable from zero; there it
        caps μ at mean|τ_h|/floor (still clipped to 1).

    Returns
    -------
    float or ndarray (...)
        μ in [0, 1].
    """
    th = np.asarray(tau_h_window, dtype=float)
    tt = np.asarray(tau_hat_window, dtype=float)
    if th.ndim == 0 or th.shape[-1] == 0:
        raise ConfigError("tau_h_window must have at least one sample on its last axis")
    if th.shape != tt.shape:
        raise ConfigError(f"tau_h_window {th.shape} and tau_hat_window {tt.shape} must have the same shape")
    if not (np.all(np.isfinite(th)) and np.all(np.isfinite(tt))):
        raise ConfigError("tau_h_window and tau_hat_window must be finite")
    fl = positive("floor", floor)
    mu = np.abs(th).mean(axis=-1) / np.maximum(np.abs(tt).mean(axis=-1), fl)
    mu = np.clip(mu, 0.0, 1.0)
    return float(mu) if mu.ndim == 0 else mu


def pointwise_assistance_level(tau_h, tau_hat):
    """The paper-literal μ = τ_h / τ̂_h (Section 3), elementwise — for comparison only.

    Unbounded near zero crossings of τ̂_h and of either sign; an exact zero of τ̂_h raises
    :class:`ConfigError`.
    """
    th = np.asarray(tau_h, dtype=float)
    tt = np.asarray(tau_hat, dtype=float)
    if not (np.all(np.isfinite(th)) and np.all(np.isfinite(tt))):
        raise ConfigError("tau_h and tau_hat must be finite")
    if np.any(tt == 0.0):
        raise ConfigError("tau_hat is exactly zero somewhere: the pointwise assistance level is undefined")
    mu = th / tt
    return float(mu) if mu.ndim == 0 else mu


# ---------------------------------------------------------------------------
# Kernel form: Φ(t_i + s) = c · h(s)
# ---------------------------------------------------------------------------
@nb.njit(cache=True, inline="always")
def quintic_hermite(p0, v0, a0, p1, v1, a1, h, u):
    """Value, first and second derivative at x = x0 + u·h of the quintic matching value,
    slope and curvature (p, v, a) at both ends of an interval of length h (0 <= u <= 1)."""
    u2 = u * u
    u3 = u2 * u
    u4 = u3 * u
    u5 = u4 * u
    hv0 = h * v0
    hv1 = h * v1
    ha0 = h * h * a0
    ha1 = h * h * a1
    f = ((1.0 - 10.0 * u3 + 15.0 * u4 - 6.0 * u5) * p0
         + (u - 6.0 * u3 + 8.0 * u4 - 3.0 * u5) * hv0
         + (0.5 * u2 - 1.5 * u3 + 1.5 * u4 - 0.5 * u5) * ha0
         + (10.0 * u3 - 15.0 * u4 + 6.0 * u5) * p1
         + (-4.0 * u3 + 7.0 * u4 - 3.0 * u5) * hv1
         + (0.5 * u3 - u4 + 0.5 * u5) * ha1)
    d1 = ((-30.0 * u2 + 60.0 * u3 - 30.0 * u4) * p0
          + (1.0 - 18.0 * u2 + 32.0 * u3 - 15.0 * u4) * hv0
          + (u - 4.5 * u2 + 6.0 * u3 - 2.5 * u4) * ha0
          + (30.0 * u2 - 60.0 * u3 + 30.0 * u4) * p1
          + (-12.0 * u2 + 28.0 * u3 - 15.0 * u4) * hv1
          + (1.5 * u2 - 4.0 * u3 + 2.5 * u4) * ha1) / h
    d2 = ((-60.0 * u + 180.0 * u2 - 120.0 * u3) * p0
          + (-36.0 * u + 96.0 * u2 - 60.0 * u3) * hv0
          + (1.0 - 9.0 * u + 18.0 * u2 - 10.0 * u3) * ha0
          + (60.0 * u - 180.0 * u2 + 120.0 * u3) * p1
          + (-24.0 * u + 84.0 * u2 - 60.0 * u3) * hv1
          + (3.0 * u - 12.0 * u2 + 10.0 * u3) * ha1) / (h * h)
    return f, d1, d2


@nb.njit(cache=True, inline="always")
def deformation_eval(packed, offset, n, delta, s):
    """(h, ḣ, ḧ) of a packed deformation shape at s = t − t_i [s]; zeros outside [0, (n−1)δ].

    ``packed[offset:offset + 3n]`` holds rows (h_k, ḣ_k, ḧ_k), k = 0..n−1, as written by
    :meth:`DeformationShape.packed`; the quintic Hermite interpolation between rows reproduces
    the quintic spline of the shape exactly. Multiply by c = μ·τ_h(t_i)·compliance_gain for
    (Φ, Φ̇, Φ̈) [rad, rad/s, rad/s²]. Scalars in and out: no scratch arrays or views.
    """
    if s < 0.0 or s > (n - 1) * delta:
        return 0.0, 0.0, 0.0
    k = int(s / delta)
    if k > n - 2:
        k = n - 2
    u = (s - k * delta) / delta
    i0 = offset + 3 * k
    return quintic_hermite(packed[i0], packed[i0 + 1], packed[i0 + 2],
                           packed[i0 + 3], packed[i0 + 4], packed[i0 + 5], delta, u)


class DeformationShape:
    """The fixed deformation shape h = δHβ of one window and its time derivatives.

    Φ(t_i + s) = c·h(s) with c = μ·τ_h(t_i)·compliance_gain [rad]. ``h`` (dimensionless per
    unit c), ``h_dot`` [1/s] and ``h_ddot`` [1/s²] are given on the waypoint grid s_k = kδ;
    between waypoints the shape is the quintic spline through the waypoints with h' = h'' = 0 at
    both ends (exact derivatives of that spline; h and h' are zero at both ends by eq. (26)).

    Parameters
    ----------
    duration : float
        Window length p [s] (p/δ an integer, N = p/δ + 1 >= 5).
    delta : float
        Waypoint spacing δ [s].
    norm : {"2", "fro", "max"}
        ‖G‖ of eq. (11).
    beta : array_like (N,), optional
        Prediction vector; default ones.
    """

    __slots__ = ("duration", "delta", "norm", "n", "h", "h_dot", "h_ddot", "_spline")

    def __init__(self, duration: float, delta: float = DEFAULT_DELTA, *, norm: str = DEFAULT_NORM, beta=None):
        hm = deformation_h(duration, delta, norm)
        n = hm.shape[0]
        d = float(delta)
        h = d * (hm @ _beta(beta, n))
        s = np.arange(n) * d
        spline = make_interp_spline(s, h, k=5, bc_type=([(1, 0.0), (2, 0.0)], [(1, 0.0), (2, 0.0)]))
        rows = (h, spline(s, 1), spline(s, 2))
        for r in rows:
            r.setflags(write=False)
        for name, value in (("duration", (n - 1) * d), ("delta", d), ("norm", norm), ("n", n),
                            ("h", rows[0]), ("h_dot", rows[1]), ("h_ddot", rows[2]), ("_spline", spline)):
            object.__setattr__(self, name, value)

    def __setattr__(self, name, value):
        raise AttributeError("DeformationShape is immutable")

    def __repr__(self):
        return f"DeformationShape(duration={self.duration}, delta={self.delta}, norm={self.norm!r}, n={self.n})"

    def evaluate(self, s):
        """(h, ḣ, ḧ) at times s = t − t_i [s] (any shape); zeros outside [0, p]."""
        s = np.asarray(s, dtype=float)
        inside = (s >= 0.0) & (s <= self.duration)
        sc = np.clip(s, 0.0, self.duration)
        return tuple(np.where(inside, self._spline(sc, k), 0.0) for k in range(3))

    def packed(self) -> np.ndarray:
        """Flat float64 (3N,): rows (h_k, ḣ_k, ḧ_k), k = 0..N−1, for :func:`deformation_eval`."""
        return np.ascontiguousarray(np.stack([self.h, self.h_dot, self.h_ddot], axis=1).ravel())


def pack_shapes(shapes) -> tuple[np.ndarray, np.ndarray]:
    """Concatenate the packed tables of several shapes.

    Returns ``(packed, offsets)``: shape k is read by
    ``deformation_eval(packed, offsets[k], shapes[k].n, shapes[k].delta, s)``.
    """
    shapes = list(shapes)
    if not shapes:
        raise ConfigError("shapes must not be empty")
    parts = [sh.packed() for sh in shapes]
    offsets = np.cumsum([0] + [p.size for p in parts[:-1]]).astype(np.int64)
    return np.concatenate(parts), offsets


# ---------------------------------------------------------------------------
# Four updates per gait cycle: flexion / extension phases of each joint
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class PhaseWindow:
    """One deformation window: ``joint`` index, ``kind`` ("flexion" or "extension"),
    ``start`` in [0, period) [s], ``duration`` (a multiple of δ) [s], ``n_waypoints`` = p/δ + 1."""

    joint: int
    kind: str
    start: float
    duration: float
    n_waypoints: int


def _parabolic_peak(y: np.ndarray, k: int) -> float:
    """Sub-sample offset of the extremum at index k of a periodic sequence."""
    n = y.size
    ym, y0, yp = y[(k - 1) % n], y[k], y[(k + 1) % n]
    den = ym - 2.0 * y0 + yp
    return 0.0 if den == 0.0 else float(np.clip(0.5 * (ym - yp) / den, -0.5, 0.5))


def phase_windows(q, period: float, *, delta: float = DEFAULT_DELTA, mode: str = "extrema", qdot=None,
                  min_excursion: float = math.radians(2.0), min_waypoints: int = MIN_WAYPOINTS) -> list[PhaseWindow]:
    """Flexion and extension phases of each joint of a periodic reference (Xu 2023 Section 5).

    Parameters
    ----------
    q : array_like (n, J), or (n,) for one joint
        One period of the reference, sampled at t_k = k·period/n, k = 0..n−1 (endpoint
        excluded) [rad]; flexion positive.
    period : float
        Period T [s].
    delta : float
        Waypoint spacing δ [s]; window starts and ends are rounded to the δ grid, so the windows
        of a joint tile the cycle exactly when T is a multiple of δ.
    mode : {"extrema", "monotone"}
        "extrema" (default): per joint, flexion from the cycle minimum to the maximum and
        extension back — two windows per joint, four per cycle for hip and knee, the paper's
        count. For the knee the "flexion" window then also spans the stance-phase
        loading-response wave. "monotone": the maximal intervals on which sign(q̇) is constant,
        after merging every interval whose excursion |Δq| is below ``min_excursion`` into its
        neighbours (the knee then has four windows, the hip two).
    qdot : array_like (n, J) or (n,) for one joint, optional
        Reference velocity [rad/s]; default periodic central differences of q ("monotone" only).
    min_excursion : float
        Smallest excursion of a kept monotone interval [rad] ("monotone" only); default 2°.
    min_waypoints : int
        Fewest waypoints of a window (>= 5): shorter monotone windows are dropped; a shorter
        extrema window raises :class:`ConfigError`.

    Returns
    -------
    list of PhaseWindow
        Sorted by joint, then start time.
    """
    q = np.asarray(q, dtype=float)
    if q.ndim == 1:
        q = q[:, None]
    if q.ndim != 2 or q.shape[0] < 8:
        raise ConfigError(f"q must have shape (n >= 8, joints), got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ConfigError("q must be finite")
    T = positive("period", period)
    d = positive("delta", delta)
    mode = choice("mode", mode, ("extrema", "monotone"))
    thr = finite("min_excursion", min_excursion)
    if thr < 0.0:
        raise ConfigError(f"min_excursion must be >= 0, got {min_excursion!r}")
    min_waypoints = _check_n(min_waypoints)
    n, n_joints = q.shape
    dt = T / n
    if qdot is None:
        v = (np.roll(q, -1, axis=0) - np.roll(q, 1, axis=0)) / (2.0 * dt)
    else:
        v = np.asarray(qdot, dtype=float)
        if v.ndim == 1:
            v = v[:, None]  # one joint, as for q
        if v.shape != q.shape:
            raise ConfigError(f"qdot must have the shape of q {q.shape}, got {v.shape}")
        if not np.all(np.isfinite(v)):
            raise ConfigError("qdot must be finite")

    def window(j, kind, t0, t1):
        length = (t1 - t0) % T
        a = round(t0 / d) * d
        b = round((t0 + length) / d) * d
        m = int(round((b - a) / d))
        start = a % T
        if T - start < 1e-9 * T:
            start = 0.0
        return PhaseWindow(j, kind, float(start), m * d, m + 1)

    tgrid = np.arange(n + 1) * dt
    out = []
    for j in range(n_joints):
        y = q[:, j]
        if np.ptp(y) == 0.0:
            raise ConfigError(f"joint {j} is constant: it has no flexion or extension phase")
        if mode == "extrema":
            kmin, kmax = int(np.argmin(y)), int(np.argmax(y))
            tmin = (kmin + _parabolic_peak(y, kmin)) * dt
            tmax = (kmax + _parabolic_peak(y, kmax)) * dt
            ws = [window(j, "flexion", tmin, tmax), window(j, "extension", tmax, tmin)]
            for w in ws:
                if w.n_waypoints < min_waypoints:
                    raise ConfigError(f"joint {j} {w.kind} phase spans {w.n_waypoints} waypoints, "
                                      f"fewer than min_waypoints = {min_waypoints}: use a smaller delta")
        else:
            sv = np.sign(v[:, j])
            if not np.any(sv):
                raise ConfigError(f"joint {j} has zero velocity everywhere")
            # zero-velocity samples take the sign of the previous non-zero one (cyclically)
            first = int(np.flatnonzero(sv)[0])
            for k in range(first + 1, first + n):
                if sv[k % n] == 0.0:
                    sv[k % n] = sv[(k - 1) % n]
            changes = np.flatnonzero(sv != np.roll(sv, 1))      # sign(q̇) differs at k−1 and k
            if changes.size < 2:
                raise ConfigError(f"joint {j}: q̇ never changes sign, so q is not periodic")
            times = []
            for k in changes:
                v0, v1 = v[(k - 1) % n, j], v[k, j]
                frac = v0 / (v0 - v1) if v0 != v1 else 0.5
                times.append(((k - 1) + float(np.clip(frac, 0.0, 1.0))) * dt)
            yc = np.append(y, y[0])

            def at(tk):
                return float(np.interp(tk % T, tgrid, yc))

            segs = [[times[i], times[(i + 1) % len(times)], "flexion" if sv[k] > 0 else "extension"]
                    for i, k in enumerate(changes)]
            while len(segs) > 2:
                exc = [abs(at(b) - at(a)) for a, b, _ in segs]
                i = int(np.argmin(exc))
                if exc[i] >= thr:
                    break
                m = len(segs)
                prev, nxt = segs[(i - 1) % m], segs[(i + 1) % m]
                merged = [prev[0], nxt[1], prev[2]]
                keep = [s for k, s in enumerate(segs) if k not in ((i - 1) % m, i, (i + 1) % m)]
                segs = keep + [merged]
            ws = [w for w in (window(j, kind, a, b) for a, b, kind in segs) if w.n_waypoints >= min_waypoints]
        out.extend(sorted(ws, key=lambda w: w.start))
    return out
