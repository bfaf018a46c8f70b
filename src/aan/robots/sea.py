r"""Planar 2-link arm driven by series elastic actuators (Han, Wang & Yu 2023, §II).

Dynamics, eq. (2), with the motor inertia J that the printed second line drops:

.. math::
    M(q)\ddot q + C(q,\dot q)\dot q + G(q) &= K(\theta - q) + \tau_h \\
    J\ddot\theta + K(\theta - q) &= u

and the SEA-level "fast" loop of eq. (9), part of the actuator here:

.. math:: u = u_r - K_\text{fast}(\dot\theta - \dot q)

so the plant's input is the robot-level command u_r (what the controller and the
safety stage see). The motor torque u is saturated at the actuator's nominal
torque, 10.21 N m at the joint (§II: 92.9 mN m x 2π/p x r).

With q held still, eq. (10) gives the boundary layer
:math:`J\ddot z + K_\text{fast}\dot z + K z = K(u_r - J\ddot q)` for the spring
deflection: natural frequency :math:`\omega_n = \sqrt{k/J}` = 13.7 rad/s and
damping ratio :math:`\zeta = k_\text{fast} / (2\sqrt{kJ})`. The paper's
k_fast = 0.2 gives ζ = 0.047 (envelope time constant 2J/k_fast = 1.56 s: the
"fast" mode is not fast); ζ = 0.7 needs k_fast ≈ 3.0 and critical damping 4.29.
The default is the paper-literal value's well-damped counterpart,
:data:`K_FAST_DEFAULT` = 3.0; ``k_fast=0.2`` is :data:`K_FAST_PAPER`.

**Torque-feedback inner loop** (``inner_loop="torque"``, the usual SEA practice): the
motor tracks a desired spring torque τ_d = u_r with a PD loop on the measured spring
torque τ_s = K(θ − q),

.. math:: u = \tau_d + K_t(\tau_d - \tau_s) - D_t(\dot\theta - \dot q)

— the torque-feedback form u = τ_d + K_T(τ_d − τ) − K_S τ̇ of Albu-Schäffer, Ott & Hirzinger
(2007, *Int. J. Robot. Res.* 26(1)) and Ott et al. (2008, *IEEE Trans. Robot.* 24(2)), whose K_T
scales the motor inertia the links feel down to J/(1 + K_t); the torque-derivative damping
K_S τ̇_s is written D_t(θ̇ − q̇) (D_t = K_S k). Closing the loop on the measured spring force
is the principle of the SEA (Pratt & Williamson 1995, IROS). With q held still the spring deflection z = θ − q obeys
:math:`J\ddot z + D_t\dot z + (1+K_t)k z = (1+K_t)u_r`: natural frequency
:math:`\sqrt{(1+K_t)k/J}`, damping ratio :math:`D_t/(2\sqrt{(1+K_t)kJ})`, static gain 1
from τ_d to τ_s; with q moving, the quasi-steady spring torque is u_r − J q̈/(1 + K_t),
so the reduced model, eq. (20), has M + J/(1 + K_t) (:attr:`SEAParams.apparent_inertia`).
Defaults: K_t = 3 (the boundary layer twice as fast as the bare SEA, 27.4 rad/s, and
the motor inertia felt by the links a quarter of J; more would ask the 1 ms loop and the
10.21 N m motor for more than a simulation should promise) and D_t for ζ = 0.7, as the
velocity loop's default. Eq. (9) is the special case K_t = 0, D_t = k_fast; both loops
run through the same kernel: u = (1 + K_t)u_r − K_t K(θ − q) − D(θ̇ − q̇).

State layout: x = [q1, q2, q̇1, q̇2, θ1, θ2, θ̇1, θ̇2] (q and q̇ first, as every plant).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from .._validate import choice, nonnegative, positive
from ..sim.safety import WorkspaceLimits
from ..sim.components import Robot
from ..sim.layout import D_C11, D_C12, D_C21, D_C22, D_G1, D_G2, D_M11, D_M12, D_M22
from .arm2 import N_MCG, N_PARAMS, Arm2, Arm2Params, dynamics_kinematics, mcg, planar_kinematics

#: Han 2023 Table I links; no inertias or centres of mass are given, so the links are
#: taken as uniform rods (lc = l/2, I = m l²/12) in a horizontal plane (g = 0).
HAN_LINKS = Arm2Params(m1=1.1, m2=0.4, l1=0.37, l2=0.285, lc1=0.185, lc2=0.1425,
                       I1=1.1 * 0.37**2 / 12, I2=0.4 * 0.285**2 / 12, g=0.0)

K_FAST_PAPER = 0.2     # Han 2023 §IV: unstable with this plant (see module docstring)
K_FAST_DEFAULT = 3.0   # ζ ≈ 0.70 for k = 29.4 N m/rad, J = 0.1562 kg m²
K_T_DEFAULT = 3.0      # torque loop: boundary layer 2 ω_n, apparent motor inertia J/4
INNER_LOOPS = ("velocity", "torque")

# packed layout: arm2 packed (N_PARAMS) | k | J | damping of θ̇ − q̇ (k_fast or d_t) | u_max | K_t
P_K = N_PARAMS
P_J = N_PARAMS + 1
P_KFAST = N_PARAMS + 2
P_UMAX = N_PARAMS + 3
P_KT = N_PARAMS + 4
N_PACKED = N_PARAMS + 5
NX = 8


@dataclass(frozen=True)
class SEAParams:
    """Series elastic actuator of Han 2023 (Table I) and its inner loop, per joint. SI units.

    ``inner_loop="velocity"`` is eq. (9) with gain ``k_fast`` (the default);
    ``inner_loop="torque"`` is the spring-torque loop u = u_r + k_t(u_r − τ_s) − d_t(θ̇ − q̇)
    (module docstring), with ``d_t = None`` meaning damping ratio 0.7.
    """

    k: float = field(default=29.4, metadata={"unit": "N m/rad", "source": "Han 2023 Table I (k_l r²)"})
    J: float = field(default=0.1562, metadata={"unit": "kg m^2", "source": "Han 2023 Table I (J_SEA)"})
    k_fast: float = field(default=K_FAST_DEFAULT,
                          metadata={"unit": "N m s/rad", "source": "eq. (9); paper 0.2 (unstable), default ζ≈0.7"})
    torque_limit: float = field(default=10.21, metadata={"unit": "N m", "source": "Han 2023 §II nominal torque"})
    inner_loop: str = field(default="velocity", metadata={"source": "velocity: eq. (9); torque: Albu-Schäffer "
                                                          "et al. 2007 / Ott et al. 2008"})
    k_t: float = field(default=K_T_DEFAULT, metadata={"unit": "-", "source": "torque loop: a documented choice"})
    d_t: float | None = field(default=None, metadata={"unit": "N m s/rad", "source": "torque loop: ζ = 0.7"})

    def __post_init__(self):
        positive("k", self.k)
        positive("J", self.J)
        nonnegative("k_fast", self.k_fast)
        positive("torque_limit", self.torque_limit)
        choice("inner_loop", self.inner_loop, INNER_LOOPS)
        nonnegative("k_t", self.k_t)
        if self.d_t is None:
            object.__setattr__(self, "d_t", 2.0 * 0.7 * math.sqrt((1.0 + self.k_t) * self.k * self.J))
        else:
            object.__setattr__(self, "d_t", nonnegative("d_t", self.d_t))

    @property
    def loop_gains(self) -> tuple[float, float]:
        """(K_t, D) of the common form u = (1 + K_t)u_r − K_t k(θ − q) − D(θ̇ − q̇): (0, k_fast) for eq. (9)."""
        return (0.0, self.k_fast) if self.inner_loop == "velocity" else (self.k_t, self.d_t)

    @property
    def natural_frequency(self) -> float:
        """ω = √((1 + K_t)k/J) of the boundary layer [rad/s] (√(k/J) for eq. (9))."""
        kt, _ = self.loop_gains
        return math.sqrt((1.0 + kt) * self.k / self.J)

    @property
    def damping_ratio(self) -> float:
        """ζ = D / (2√((1 + K_t)kJ)) of the boundary layer (k_fast / (2√(kJ)) for eq. (9))."""
        kt, dd = self.loop_gains
        return dd / (2.0 * math.sqrt((1.0 + kt) * self.k * self.J))

    @property
    def apparent_inertia(self) -> float:
        """Motor inertia in the reduced model, eq. (20): J for eq. (9), J/(1 + K_t) for the torque loop."""
        kt, _ = self.loop_gains
        return self.J / (1.0 + kt)

    @staticmethod
    def k_fast_for(zeta: float, k: float = 29.4, J: float = 0.1562) -> float:
        """The k_fast giving damping ratio ``zeta``: 2ζ√(kJ)."""
        return 2.0 * zeta * math.sqrt(k * J)


@nb.njit(cache=True, inline="always")
def sea_dynamics(p, x, d):
    """Link M, C, G at x (the rigid-body part; mcg layout)."""
    mcg(p, x[0], x[1], x[2], x[3], d)


@nb.njit(cache=True, inline="always")
def motor_input(p, x, u_r, j):
    """(motor input u of eqs. (2)/(9) after the torque limit [N m], spring torque K(θ − q) [N m]) of joint j.

    u = (1 + K_t) u_r − K_t τ_s − D (θ̇ − q̇); eq. (9) has K_t = 0 (and then u = u_r − k_fast(θ̇ − q̇) exactly).
    """
    z = p[P_K] * (x[4 + j] - x[j])
    kt = p[P_KT]
    m = u_r[j] + kt * (u_r[j] - z) - p[P_KFAST] * (x[6 + j] - x[2 + j])
    umax = p[P_UMAX]
    return min(max(m, -umax), umax), z


@nb.njit(cache=True, inline="always")
def sea_signals(p, x, u_r, d, out):
    """The motor inputs u₁, u₂ of eqs. (2)/(9) and the spring torques (``SEAArm2.signal_names``)."""
    for j in range(2):
        m, z = motor_input(p, x, u_r, j)
        out[j] = m
        out[2 + j] = z


@nb.njit(cache=True, inline="always")
def sea_deriv(p, x, u_r, tau_h, d, dx):
    """ẋ of eq. (2) with the inner loop (eq. (9) or the torque loop); ``d`` = link dynamics at x."""
    J = p[P_J]
    m1, z1 = motor_input(p, x, u_r, 0)
    m2, z2 = motor_input(p, x, u_r, 1)
    r1 = z1 + tau_h[0] - d[D_C11] * x[2] - d[D_C12] * x[3] - d[D_G1]
    r2 = z2 + tau_h[1] - d[D_C21] * x[2] - d[D_C22] * x[3] - d[D_G2]
    det = d[D_M11] * d[D_M22] - d[D_M12] * d[D_M12]
    dx[0] = x[2]
    dx[1] = x[3]
    dx[2] = (d[D_M22] * r1 - d[D_M12] * r2) / det
    dx[3] = (d[D_M11] * r2 - d[D_M12] * r1) / det
    dx[4] = x[6]
    dx[5] = x[7]
    dx[6] = (m1 - z1) / J
    dx[7] = (m2 - z2) / J


class SEAArm2(Robot):
    """The SEA-driven 2-link arm: links (:class:`Arm2Params`) plus one SEA per joint."""

    n_dof = 2
    nx = NX
    state_names = ("q1", "q2", "qd1", "qd2", "th1", "th2", "thd1", "thd2")
    offers = frozenset({"dynamics", "kinematics"})
    #: the motor inputs of eqs. (2)/(9) (after the torque limit) and the spring torques K(θ − q) [N m]
    signal_names = ("motor_u1", "motor_u2", "spring_tau1", "spring_tau2")
    n_model_params = N_PARAMS
    #: a human upper limb braced to the arm: one turn either way and 4π rad/s (720 °/s, several times the
    #: fastest reaching) are far past any stop or speed of it; the reproductions stay within
    #: q₁ ∈ [2.0, 2.6], q₂ ∈ [−1.8, −1.7] rad and 0.5 rad/s
    workspace_limits = WorkspaceLimits((-2 * math.pi,) * 2, (2 * math.pi,) * 2, (4 * math.pi,) * 2,
                                       source="assumption: a braced human arm; 1 turn, 720 °/s")

    def __init__(self, links: Arm2Params | None = None, sea: SEAParams | None = None):
        self.links = links if links is not None else HAN_LINKS
        self.sea = sea if sea is not None else SEAParams()

    def __repr__(self):
        return f"SEAArm2(links={self.links!r}, sea={self.sea!r})"

    def packed(self) -> np.ndarray:
        s = self.sea
        kt, dd = s.loop_gains
        return np.concatenate([self.links.packed(), [s.k, s.J, dd, s.torque_limit, kt]])

    @property
    def kernel(self):
        return sea_deriv

    @property
    def dynamics_kernel(self):
        return sea_dynamics

    @property
    def kinematics_kernel(self):
        """The links' :func:`aan.robots.arm2.planar_kinematics`."""
        return planar_kinematics

    @property
    def dynamics_kinematics_kernel(self):
        """The links' :func:`aan.robots.arm2.dynamics_kinematics` (:func:`sea_dynamics` is the links' M, C, G)."""
        return dynamics_kinematics

    @property
    def signals_kernel(self):
        """:func:`sea_signals`."""
        return sea_signals

    @property
    def torque_limits(self) -> tuple[float, float]:
        """|u| the motors deliver per joint [N m] (Table I)."""
        return (self.sea.torque_limit, self.sea.torque_limit)

    def forward_kinematics(self, q) -> np.ndarray:
        """End point [x, y] [m] of the links (:meth:`aan.robots.Arm2.forward_kinematics`)."""
        return Arm2(self.links).forward_kinematics(q)

    def jacobian(self, q) -> np.ndarray:
        """∂x/∂q of the links, (..., 2, 2)."""
        return Arm2(self.links).jacobian(q)

    def initial_state(self, q0: np.ndarray, qd0: np.ndarray, packed: np.ndarray) -> np.ndarray:
        """[q, q̇, θ, θ̇] at rest in the springs: θ = q + G(q)/k (preloaded against gravity), θ̇ = q̇."""
        B = q0.shape[0]
        x = np.zeros((B, NX))
        x[:, :2] = q0
        x[:, 2:4] = qd0
        d = np.empty(N_MCG)
        for b in range(B):
            mcg(packed[b], q0[b, 0], q0[b, 1], 0.0, 0.0, d)
            x[b, 4:6] = q0[b] + d[D_G1:D_G2 + 1] / packed[b, P_K]
        x[:, 6:8] = qd0
        return x

    def energy(self, x) -> float:
        """Link kinetic + potential, motor kinetic and spring energy [J] (passive without u and the inner loop)."""
        x = np.asarray(x, float)
        E_links = Arm2(self.links).energy(x[:4])
        s = self.sea
        return E_links + 0.5 * s.J * float(x[6:8] @ x[6:8]) + 0.5 * s.k * float((x[4:6] - x[:2]) @ (x[4:6] - x[:2]))
