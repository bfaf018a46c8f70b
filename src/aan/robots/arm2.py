r"""Planar two-link revolute arm (Kelly, Santibáñez & Loría 2005), as used in Cao et al. 2021 §3.

Dynamics, eq. (1) of Cao 2021:

.. math::  M(q)\ddot q + C(q,\dot q)\dot q + G(q) = \tau_c + \tau_i

with (Cao 2021 §3, ref. [36])

.. math::
    M_{11} &= m_1 l_{c1}^2 + m_2(l_1^2 + l_{c2}^2 + 2 l_1 l_{c2}\cos q_2) + I_1 + I_2 \\
    M_{12} &= M_{21} = m_2(l_{c2}^2 + l_1 l_{c2}\cos q_2) + I_2,\quad M_{22} = m_2 l_{c2}^2 + I_2 \\
    C_{11} &= -m_2 l_1 l_{c2}\sin q_2\,\dot q_2,\quad C_{12} = -m_2 l_1 l_{c2}\sin q_2(\dot q_1+\dot q_2) \\
    C_{21} &= m_2 l_1 l_{c2}\sin q_2\,\dot q_1,\quad C_{22} = 0 \\
    g_1 &= (m_1 l_{c1} + m_2 l_1) g\sin q_1 + m_2 l_{c2} g \sin(q_1+q_2),\quad g_2 = m_2 l_{c2} g\sin(q_1+q_2)

Angles are measured from the downward vertical (the arm hangs at q = 0 when
gravity acts); setting ``g = 0`` gives a horizontal-plane arm.

The kernels below work on a packed parameter vector (see :data:`P_*` indices)
with explicit scalar algebra; small-array numpy inside ``@njit`` is ~27x slower.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from .._validate import nonnegative, positive
from ..sim.components import Robot
from ..sim.layout import (D_C11, D_C12, D_C21, D_C22, D_G1, D_G2, D_KIN, D_M11, D_M12, D_M22, K_J11, K_J12, K_J21,
                          K_J22, K_PX, K_PY)
from ..sim.safety import WorkspaceLimits

# Packed parameter vector layout (derived constants, so the kernels do no redundant work).
P_A1 = 0  # m1 lc1^2 + m2 (l1^2 + lc2^2) + I1 + I2            [kg m^2]
P_A2 = 1  # m2 l1 lc2                                          [kg m^2]
P_A3 = 2  # m2 lc2^2 + I2                                      [kg m^2]
P_B1 = 3  # (m1 lc1 + m2 l1) g                                 [N m]
P_B2 = 4  # m2 lc2 g                                           [N m]
P_L1 = 5  # l1                                                 [m]
P_L2 = 6  # l2                                                 [m]
N_PARAMS = 7

#: Plant state layout: x = [q1, q2, qd1, qd2].
NX = 4


@dataclass(frozen=True)
class Arm2Params:
    """Physical parameters of the planar 2-link arm. SI units.

    Defaults are Cao et al. 2021 §3 (the paper prints the inertias as
    "J1 = 0.2083 kg/m^2"; the unit is kg m^2 and they enter M as I1, I2).
    """

    m1: float = field(default=1.0, metadata={"unit": "kg", "source": "Cao 2021 §3"})
    m2: float = field(default=0.5, metadata={"unit": "kg", "source": "Cao 2021 §3"})
    l1: float = field(default=1.0, metadata={"unit": "m", "source": "Cao 2021 §3"})
    l2: float = field(default=0.6, metadata={"unit": "m", "source": "Cao 2021 §3"})
    lc1: float = field(default=0.5, metadata={"unit": "m", "source": "Cao 2021 §3"})
    lc2: float = field(default=0.3, metadata={"unit": "m", "source": "Cao 2021 §3"})
    I1: float = field(default=0.2083, metadata={"unit": "kg m^2", "source": "Cao 2021 §3 (J1)"})
    I2: float = field(default=0.0540, metadata={"unit": "kg m^2", "source": "Cao 2021 §3 (J2)"})
    g: float = field(default=9.8, metadata={"unit": "m/s^2", "source": "Cao 2021 §3; 0 = horizontal plane"})

    def __post_init__(self):
        for name in ("m1", "m2", "l1", "l2"):
            positive(name, getattr(self, name))
        for name in ("lc1", "lc2", "I1", "I2", "g"):
            nonnegative(name, getattr(self, name))
        if self.lc1 > self.l1:
            raise ValueError(f"lc1 must be <= l1 ({self.l1}), got {self.lc1}")
        if self.lc2 > self.l2:
            raise ValueError(f"lc2 must be <= l2 ({self.l2}), got {self.lc2}")

    def packed(self) -> np.ndarray:
        """The kernel parameter vector, shape (N_PARAMS,)."""
        p = np.empty(N_PARAMS)
        p[P_A1] = self.m1 * self.lc1**2 + self.m2 * (self.l1**2 + self.lc2**2) + self.I1 + self.I2
        p[P_A2] = self.m2 * self.l1 * self.lc2
        p[P_A3] = self.m2 * self.lc2**2 + self.I2
        p[P_B1] = (self.m1 * self.lc1 + self.m2 * self.l1) * self.g
        p[P_B2] = self.m2 * self.lc2 * self.g
        p[P_L1] = self.l1
        p[P_L2] = self.l2
        return p


# ---------------------------------------------------------------------------
# Kernels. ``mcg`` writes M, C, G into ``out`` in the engine's dynamics layout
# (aan.sim.layout.DYN: [M11, M12, M22, C11, C12, C21, C22, G1, G2, ...]).
# ---------------------------------------------------------------------------
N_MCG = D_G2 + 1


@nb.njit(cache=True, inline="always")
def _mcg_trig(p, s1, c1, s2, c2, v1, v2, out):
    """M, C, G from sin/cos of q1 and q2; returns sin(q1 + q2) = s1 c2 + c1 s2 (the gravity's, reused)."""
    a2 = p[P_A2]
    out[D_M11] = p[P_A1] + 2.0 * a2 * c2
    out[D_M12] = p[P_A3] + a2 * c2
    out[D_M22] = p[P_A3]
    h = a2 * s2
    out[D_C11] = -h * v2
    out[D_C12] = -h * (v1 + v2)
    out[D_C21] = h * v1
    out[D_C22] = 0.0
    s12 = s1 * c2 + c1 * s2  # sin(q1 + q2): two sincos per evaluation instead of four trig calls
    out[D_G1] = p[P_B1] * s1 + p[P_B2] * s12
    out[D_G2] = p[P_B2] * s12
    return s12


@nb.njit(cache=True, inline="always")
def mcg(p, q1, q2, v1, v2, out):
    """M(q), C(q, q̇), G(q) of the arm, packed into ``out`` (length 9)."""
    c1 = np.cos(q1)
    s1 = np.sin(q1)
    c2 = np.cos(q2)
    s2 = np.sin(q2)
    _mcg_trig(p, s1, c1, s2, c2, v1, v2, out)


@nb.njit(cache=True, inline="always")
def _kin_trig(p, s1, c1, s12, c12, out, o):
    l1 = p[P_L1]
    l2 = p[P_L2]
    out[o + K_PX] = l1 * s1 + l2 * s12
    out[o + K_PY] = -l1 * c1 - l2 * c12
    out[o + K_J11] = l1 * c1 + l2 * c12
    out[o + K_J12] = l2 * c12
    out[o + K_J21] = l1 * s1 + l2 * s12
    out[o + K_J22] = l2 * s12


@nb.njit(cache=True, inline="always")
def planar_kinematics(p, q1, q2, out, o):
    """End point [m] and Jacobian [m/rad] of the two links at (q1, q2), angles from the downward
    vertical (:meth:`Arm2.forward_kinematics`), into out[o:] in the layout aan.sim.layout.KIN."""
    s1 = math.sin(q1)
    c1 = math.cos(q1)
    s12 = math.sin(q1 + q2)
    c12 = math.cos(q1 + q2)
    _kin_trig(p, s1, c1, s12, c12, out, o)


@nb.njit(cache=True, inline="always")
def dynamics_kinematics(p, x, d):
    """:func:`dynamics` and :func:`planar_kinematics` at the state into d[D_KIN:] from one pair of sincos
    (Han 2023's law needs both every stage): sin/cos(q1 + q2) by the angle-sum identities, so the end point
    and Jacobian equal :func:`planar_kinematics`'s to rounding (a few ulp), not bit for bit."""
    q1 = x[0]
    q2 = x[1]
    c1 = np.cos(q1)
    s1 = np.sin(q1)
    c2 = np.cos(q2)
    s2 = np.sin(q2)
    s12 = _mcg_trig(p, s1, c1, s2, c2, x[2], x[3], d)
    c12 = c1 * c2 - s1 * s2
    _kin_trig(p, s1, c1, s12, c12, d, D_KIN)


@nb.njit(cache=True, inline="always")
def dynamics(p, x, d):
    """The engine's per-stage dynamics cache: ``d`` = :func:`mcg` at the state x = [q, q̇]."""
    mcg(p, x[0], x[1], x[2], x[3], d)


@nb.njit(cache=True, inline="always")
def plant_deriv(p, x, u, tau_h, w, dx):
    """ẋ for x = [q, q̇] under control torque ``u`` and interaction torque ``tau_h``, eq. (1).

    ``w`` holds :func:`dynamics` (M, C, G) at x, computed once per RK4 stage by the engine.
    Solves M q̈ = u + τ_h − C q̇ − G by explicit 2x2 algebra.
    """
    r1 = u[0] + tau_h[0] - w[D_C11] * x[2] - w[D_C12] * x[3] - w[D_G1]
    r2 = u[1] + tau_h[1] - w[D_C21] * x[2] - w[D_C22] * x[3] - w[D_G2]
    det = w[D_M11] * w[D_M22] - w[D_M12] * w[D_M12]
    dx[0] = x[2]
    dx[1] = x[3]
    dx[2] = (w[D_M22] * r1 - w[D_M12] * r2) / det
    dx[3] = (w[D_M11] * r2 - w[D_M12] * r1) / det


@nb.njit(cache=True)
def momentum(p, x, w, out):
    """Generalized momentum p = M(q) q̇ (Cao 2021 eq. (17)); uses ``w`` as scratch."""
    mcg(p, x[0], x[1], x[2], x[3], w)
    out[0] = w[D_M11] * x[2] + w[D_M12] * x[3]
    out[1] = w[D_M12] * x[2] + w[D_M22] * x[3]


class Arm2(Robot):
    """The planar 2-link plant: parameters, kinematics and compiled dynamics kernels.

    Examples
    --------
    >>> arm = Arm2()
    >>> M, C, G = arm.dynamics([1.0, 0.0], [0.0, 0.0])
    """

    n_dof = 2
    nx = NX
    state_names = ("q1", "q2", "qd1", "qd2")
    offers = frozenset({"dynamics", "kinematics"})
    sensor_limits_default = (50.0, 200.0)  # |q| [rad], |q̇| [rad/s]
    #: Cao 2021's arm is a generic planar chain without joint stops; its §3.4 mAAN transient turns q₁ to
    #: 11 rad and no reproduction exceeds 3 rad/s. Four turns either way and 50 rad/s flag a runaway.
    workspace_limits = WorkspaceLimits((-8 * math.pi,) * 2, (8 * math.pi,) * 2, (50.0, 50.0),
                                       source="assumption: no joint stops in Cao 2021; 4 turns, 50 rad/s")

    def __init__(self, params: Arm2Params | None = None):
        self.params = params if params is not None else Arm2Params()

    def __repr__(self):
        return f"Arm2({self.params!r})"

    def packed(self) -> np.ndarray:
        return self.params.packed()

    @property
    def kernel(self):
        """The compiled plant derivative ``plant_deriv(p, x, u, tau_h, d, dx)``."""
        return plant_deriv

    @property
    def dynamics_kernel(self):
        """``dynamics(p, x, d)``: M, C, G at x packed as in :func:`mcg` (shared per RK4 stage)."""
        return dynamics

    @property
    def kinematics_kernel(self):
        """:func:`planar_kinematics` (end point and Jacobian, angles from the downward vertical)."""
        return planar_kinematics

    @property
    def dynamics_kinematics_kernel(self):
        """:func:`dynamics_kinematics`: the dynamics and the kinematics at the state from one set of trig."""
        return dynamics_kinematics

    #: entries of ``packed()`` that the dynamics kernel reads (a controller model has these)
    n_model_params = N_PARAMS

    # -- numpy-level helpers (not for the hot loop) --------------------------
    def dynamics(self, q, qd):
        """Return M (2,2), C (2,2), G (2,) at (q, q̇)."""
        q = np.asarray(q, float)
        qd = np.asarray(qd, float)
        out = np.empty(N_MCG)
        mcg(self.packed(), q[0], q[1], qd[0], qd[1], out)
        M = np.array([[out[D_M11], out[D_M12]], [out[D_M12], out[D_M22]]])
        C = np.array([[out[D_C11], out[D_C12]], [out[D_C21], out[D_C22]]])
        return M, C, out[D_G1:D_G2 + 1].copy()

    def mass_matrix_derivative(self, q, qd):
        """Ṁ(q, q̇) in closed form (for the skew-symmetry check, Property 1)."""
        q = np.asarray(q, float)
        qd = np.asarray(qd, float)
        a2 = self.packed()[P_A2]
        s2 = np.sin(q[1])
        return np.array([[-2 * a2 * s2 * qd[1], -a2 * s2 * qd[1]], [-a2 * s2 * qd[1], 0.0]])

    def forward_kinematics(self, q) -> np.ndarray:
        """End-point position [x, y] in m; angles from the downward vertical. ``q`` (..., 2)."""
        q = np.asarray(q, float)
        l1, l2 = self.params.l1, self.params.l2
        a = q[..., 0]
        b = q[..., 0] + q[..., 1]
        return np.stack([l1 * np.sin(a) + l2 * np.sin(b), -l1 * np.cos(a) - l2 * np.cos(b)], axis=-1)

    def jacobian(self, q) -> np.ndarray:
        """Geometric Jacobian ∂x/∂q, shape (..., 2, 2)."""
        q = np.asarray(q, float)
        l1, l2 = self.params.l1, self.params.l2
        a = q[..., 0]
        b = q[..., 0] + q[..., 1]
        J = np.empty(q.shape[:-1] + (2, 2))
        J[..., 0, 0] = l1 * np.cos(a) + l2 * np.cos(b)
        J[..., 0, 1] = l2 * np.cos(b)
        J[..., 1, 0] = l1 * np.sin(a) + l2 * np.sin(b)
        J[..., 1, 1] = l2 * np.sin(b)
        return J

    def energy(self, x) -> float:
        """Kinetic + potential energy [J] of state x = [q, q̇] (potential zero at q = 0)."""
        x = np.asarray(x, float)
        M, _, _ = self.dynamics(x[:2], x[2:])
        p = self.params
        pot = (p.m1 * p.lc1 + p.m2 * p.l1) * p.g * (1 - np.cos(x[0])) + p.m2 * p.lc2 * p.g * (1 - np.cos(x[0] + x[1]))
        return 0.5 * x[2:] @ M @ x[2:] + pot
