r"""Hill-type muscle-tendon unit of Xu et al. 2023, eqs. (2)-(4), with Thelen 2003's curves.

.. math::
    F_{mt} = \alpha\,(F_{pe} + F_{ce})\cos\phi, \qquad                      &(2)\\
    l_{mt} = l_t + l_m\cos\phi, \qquad                                     &(3)\\
    \sin\phi = \frac{l_0\sin\phi_0}{l_m}, \qquad                           &(4)\ \text{corrected}\\
    F_{ce} = a\, f_L(\tilde l)\, f_V(\tilde v)\, F_0, \quad F_{pe} = f_{PE}(\tilde l)\, F_0,
    \quad \tilde l = l_m/l_0,\ \tilde v = v_m/v_{max}.

Choices and deviations from the printed paper
---------------------------------------------
* **Eq. (4)** is printed as φ = arcsin(sin φ0 / l0), which is dimensionally wrong
  (sin φ0 / l0 has units 1/m). This module uses the constant-thickness (constant
  volume) model it abbreviates, l_m sin φ = l0 sin φ0 =: h.
* **Rigid tendon**: l_t = l_ts (the tendon slack length), so eq. (3) gives
  l_m cos φ = l_mt − l_ts and, with (4), l_m = sqrt((l_mt − l_ts)² + h²). If
  l_mt < l_ts the tendon is slack: x = l_mt − l_ts is clamped to 0, so cos φ = 0 and
  the force is 0. The fibre velocity follows by differentiation,
  v_m = cos φ · l̇_mt, with l̇_mt = Σ_j r_j q̇_j. Rajagopal 2016 models the tendons
  of several of these muscles as compliant; the rigid tendon keeps the force
  explicit in the state (no fibre-length state) and affine in activation.
* **α** (the paper's scale factor of eq. (2)) multiplies the passive and the active
  force alike, as printed.
* **Curves** (Thelen 2003): f_L = exp(−(l̃−1)²/γ); f_PE = (exp(k_PE(l̃−1)/ε0) − 1) /
  (exp(k_PE) − 1) for l̃ > 1 and 0 below (a slack fibre does not push; Thelen's
  formula would be negative there); f_V is Thelen's force-velocity relation solved
  for the force at a f_L = 1,
  f_V = (1 + ṽ)/(1 − ṽ/A_f) for −1 ≤ ṽ ≤ 0 (shortening), 0 below −1, and
  f_V = (1 + c f_len ṽ)/(1 + c ṽ), c = (2 + 2/A_f)/(f_len − 1), for ṽ > 0
  (lengthening; f_V → f_len). Thelen scales v_max by (0.25 + 0.75 a); here v_max is
  fixed at its a = 1 value, 10 l0/s, so that F_ce is linear in a (static
  optimisation and eq. (6) rely on it). f_V is continuous at ṽ = 0 with slopes
  1 + 1/A_f = 5 (shortening) and 2 + 2/A_f = 10 (lengthening), as in Thelen.

Kernels (``nb_*``) are scalar ``@numba.njit(cache=True, inline="always")`` functions
for compiled loops; the unprefixed functions are their numpy counterparts.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .._validate import ConfigError

__all__ = [
    "nb_active_force_length", "nb_passive_force_length", "nb_force_velocity", "nb_fibre",
    "nb_mtu_force_parts", "nb_mtu_force",
    "active_force_length", "passive_force_length", "force_velocity", "fibre", "mtu_force_parts",
    "mtu_force",
]

_TINY = 1e-12


# ---------------------------------------------------------------------------
# compiled scalar kernels
# ---------------------------------------------------------------------------
@nb.njit(cache=True, inline="always")
def nb_active_force_length(l_norm, gamma):
    """Active force-length multiplier f_L(l̃) = exp(−(l̃ − 1)²/γ) (Thelen 2003)."""
    d = l_norm - 1.0
    return math.exp(-d * d / gamma)


@nb.njit(cache=True, inline="always")
def nb_passive_force_length(l_norm, k_pe, eps0):
    """Passive multiplier f_PE(l̃) = (exp(k_PE (l̃−1)/ε0) − 1)/(exp(k_PE) − 1) for l̃ > 1, else 0."""
    if l_norm <= 1.0:
        return 0.0
    return math.expm1(k_pe * (l_norm - 1.0) / eps0) / math.expm1(k_pe)


@nb.njit(cache=True, inline="always")
def nb_force_velocity(v_norm, A_f, f_len):
    """Force-velocity multiplier f_V(ṽ), ṽ = v_m/v_max (> 0 lengthening), Thelen 2003."""
    if v_norm <= -1.0:
        return 0.0
    if v_norm <= 0.0:
        return (1.0 + v_norm) / (1.0 - v_norm / A_f)
    c = (2.0 + 2.0 / A_f) / (f_len - 1.0)
    return (1.0 + c * f_len * v_norm) / (1.0 + c * v_norm)


@nb.njit(cache=True, inline="always")
def nb_fibre(l_mt, ldot_mt, l_ts, h):
    """Rigid-tendon fibre state: (l_m [m], cos φ, v_m [m/s]) from l_mt [m], l̇_mt [m/s].

    l_m cos φ = max(l_mt − l_ts, 0) (eq. (3)), l_m sin φ = h (eq. (4)), v_m = cos φ · l̇_mt.
    """
    x = l_mt - l_ts
    if x < 0.0:
        x = 0.0
    lm = math.sqrt(x * x + h * h)
    if lm < _TINY:
        return _TINY, 0.0, 0.0
    c = x / lm
    return lm, c, c * ldot_mt


@nb.njit(cache=True, inline="always")
def nb_mtu_force_parts(l_mt, ldot_mt, F0, l0, l_ts, h, vmax, gamma, k_pe, eps0, A_f, f_len):
    """(F_a, F_p) [N] with F_mt = α (a F_a + F_p): F_a = F0 f_L f_V cos φ, F_p = F0 f_PE cos φ."""
    lm, c, vm = nb_fibre(l_mt, ldot_mt, l_ts, h)
    ln = lm / l0
    fa = F0 * nb_active_force_length(ln, gamma) * nb_force_velocity(vm / vmax, A_f, f_len) * c
    fp = F0 * nb_passive_force_length(ln, k_pe, eps0) * c
    return fa, fp


@nb.njit(cache=True, inline="always")
def nb_mtu_force_active(l_mt, ldot_mt, F0, l0, l_ts, h, vmax, gamma, A_f, f_len):
    """F_a [N] of :func:`nb_mtu_force_parts` alone (the same arithmetic), for a model without fibre passive forces."""
    lm, c, vm = nb_fibre(l_mt, ldot_mt, l_ts, h)
    ln = lm / l0
    return F0 * nb_active_force_length(ln, gamma) * nb_force_velocity(vm / vmax, A_f, f_len) * c


@nb.njit(cache=True, inline="always")
def nb_mtu_force(a, alpha, l_mt, ldot_mt, F0, l0, l_ts, h, vmax, gamma, k_pe, eps0, A_f, f_len):
    """Muscle-tendon force F_mt = α (F_pe + F_ce) cos φ [N], eq. (2)."""
    fa, fp = nb_mtu_force_parts(l_mt, ldot_mt, F0, l0, l_ts, h, vmax, gamma, k_pe, eps0, A_f, f_len)
    return alpha * (a * fa + fp)


# ---------------------------------------------------------------------------
# numpy counterparts (elementwise, broadcasting)
# ---------------------------------------------------------------------------
def _arr(name, x):
    a = np.asarray(x, float)
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"{name} must be finite")
    return a


def active_force_length(l_norm, gamma=0.45):
    """f_L(l̃) = exp(−(l̃−1)²/γ), elementwise (Thelen 2003)."""
    l_norm = _arr("l_norm", l_norm)
    return np.exp(-((l_norm - 1.0) ** 2) / gamma)


def passive_force_length(l_norm, k_pe=5.0, eps0=0.6):
    """f_PE(l̃), 0 for l̃ ≤ 1, elementwise (Thelen 2003)."""
    l_norm = _arr("l_norm", l_norm)
    return np.where(l_norm > 1.0, np.expm1(k_pe * np.maximum(l_norm - 1.0, 0.0) / eps0) / np.expm1(k_pe), 0.0)


def force_velocity(v_norm, A_f=0.25, f_len=1.4):
    """f_V(ṽ), ṽ = v_m/v_max > 0 lengthening, elementwise (Thelen 2003 solved for the force)."""
    v = _arr("v_norm", v_norm)
    c = (2.0 + 2.0 / A_f) / (f_len - 1.0)
    vc = np.clip(v, -1.0, 0.0)
    ve = np.maximum(v, 0.0)
    conc = (1.0 + vc) / (1.0 - vc / A_f)
    ecc = (1.0 + c * f_len * ve) / (1.0 + c * ve)
    return np.where(v <= 0.0, conc, ecc)


def fibre(l_mt, ldot_mt, l_ts, h):
    """Rigid-tendon fibre length [m], cos φ and fibre velocity [m/s], elementwise (eqs. (3)-(4))."""
    l_mt, ldot_mt = _arr("l_mt", l_mt), _arr("ldot_mt", ldot_mt)
    x = np.maximum(l_mt - np.asarray(l_ts, float), 0.0)
    lm = np.sqrt(x * x + np.asarray(h, float) ** 2)
    ok = lm >= _TINY
    lm_safe = np.where(ok, lm, _TINY)
    c = np.where(ok, x / lm_safe, 0.0)
    return lm_safe, c, c * ldot_mt


def mtu_force_parts(l_mt, ldot_mt, params):
    """(F_a, F_p) [N] of every muscle, arrays (..., M), with F_mt = α (a F_a + F_p).

    Parameters
    ----------
    l_mt, ldot_mt : (..., M)
        Muscle-tendon lengths [m] and their rates [m/s].
    params : MuscleParameters
    """
    k = params.constants
    lm, c, vm = fibre(l_mt, ldot_mt, params.l_ts, params.thickness)
    ln = lm / params.l0
    fa = params.F0 * active_force_length(ln, k.gamma) * force_velocity(vm / params.vmax, k.A_f, k.f_len) * c
    fp = params.F0 * passive_force_length(ln, k.k_pe, k.eps0) * c
    return fa, fp


def mtu_force(a, l_mt, ldot_mt, params, alpha=1.0):
    """F_mt = α (F_pe + F_ce) cos φ [N], eq. (2), arrays (..., M)."""
    a = _arr("activation", a)
    fa, fp = mtu_force_parts(l_mt, ldot_mt, params)
    return float(alpha) * (a * fa + fp)
