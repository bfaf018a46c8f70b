r"""Generalized-momentum Kalman force observer (Cao et al. 2021 §2.3, eqs. (17)–(24)).

With p = M(q) q̇ (eq. (17)) and the dynamics of eq. (1),

.. math::  \dot p = C^T(q,\dot q)\dot q - G(q) + \tau_c + \tau_i = u + \tau_i,
           \qquad u = C^T\dot q - G + \tau_c .

On a robot with joint friction f(q̇) (one that offers ``"friction"``, e.g. the hip–knee
robot), :math:`u = C^T\dot q - G - f + \tau_c`, so τ̂ estimates the interaction torque and
not the friction; on the others f = 0 and u is Cao's.

(Eq. (18) prints ``u − τ_i`` and ``u = C^T q̇ + τ_c``: with eq. (1) as written the
interaction torque enters with a plus sign and −G belongs in u; the sign is fixed
here so the estimate converges to +τ_i.)

The interaction torque is modelled as :math:`\dot\tau_i = A\tau_i + w_\tau`,
:math:`w_\tau\sim N(0, Q_\tau)` (eq. (19)), giving the augmented system (eq. (20))

.. math::
    \dot x = A_e x + B_e u + [0; w_\tau],\quad y = C_e x + v,\qquad
    A_e = \begin{bmatrix}0 & I\\ 0 & A\end{bmatrix},\;
    B_e = \begin{bmatrix}I\\0\end{bmatrix},\; C_e = [I\;\; 0],

and the continuous-time Kalman filter :math:`\dot{\hat x} = A_e\hat x + B_e u + L(y - C_e\hat x)`
(eq. (21)) with :math:`L = P C_e^T R_e^{-1}` (eq. (22)), P solving the filter ARE
:math:`A_e P + P A_e^T - P C_e^T R_e^{-1} C_e P + Q_e = 0`, :math:`Q_e = \mathrm{diag}(0, Q_\tau)`
(eq. (23)). The estimate is :math:`\hat\tau_i = [0\; I]\hat x` (eq. (24)).

The paper gives no A, Q_τ or R_e. The defaults (A = 0, a random-walk torque
model; Q_τ = 100 I, R_e = 0.01 I) place the observer poles at a natural
frequency ω = (Q_τ/R_e)^{1/4} = 10 rad/s with damping 1/√2 per joint, well above
the closed loop's own bandwidth (~1 rad/s at K ≈ I).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba as nb
import numpy as np

from .._validate import matrix, spd
from ..sim.layout import D_C11, D_C12, D_C21, D_C22, D_F1, D_F2, D_G1, D_G2, D_M11, D_M12, D_M22, Layout

#: observer states, x[oz:oz+NZ]
STATES = Layout("momentum_observer.states")
Z_P = STATES.field("p_hat", 2, unit="N m s", doc="estimated generalized momentum p̂")
Z_TAU = STATES.field("tau_hat", 2, unit="N m", doc="estimated interaction torque τ̂")
NZ = STATES.freeze().size
#: packed parameters (inside a controller's row from an offset o)
PACKED = Layout("momentum_observer.params")
O_L = PACKED.field("L", 8, doc="Kalman gain L, 4x2 row-major (eq. (22))")
O_A = PACKED.field("A", 4, unit="1/s", doc="torque model A, 2x2 row-major (eq. (19))")
N_PACKED = PACKED.freeze().size


@dataclass(frozen=True)
class MomentumObserver:
    """Kalman momentum observer design (Cao 2021 eqs. (19)–(23)).

    Attributes
    ----------
    A : (2, 2)
        Interaction-torque model matrix of eq. (19) [1/s] (0 = random walk).
    Q_tau : (2, 2) SPD
        Process-noise intensity of the torque model [(N m)^2 / s].
    R_e : (2, 2) SPD
        Momentum measurement-noise intensity [(N m s)^2 s].
    carry_estimate : bool
        Keep τ̂ across a trial reset (p̂ is always re-initialised to the measured
        momentum, since the plant state jumps at the reset).
    """

    A: object = field(default=0.0, metadata={"unit": "1/s", "source": "not given in Cao 2021; random walk"})
    Q_tau: object = field(default=100.0, metadata={"unit": "(N m)^2/s", "source": "not given; ω = 10 rad/s"})
    R_e: object = field(default=0.01, metadata={"unit": "(N m s)^2 s", "source": "not given; ω = 10 rad/s"})
    carry_estimate: bool = True

    def __post_init__(self):
        object.__setattr__(self, "A", matrix("observer A", self.A, 2))
        object.__setattr__(self, "Q_tau", spd("observer Q_tau", self.Q_tau, 2))
        object.__setattr__(self, "R_e", spd("observer R_e", self.R_e, 2))

    def augmented(self):
        """(A_e, C_e, Q_e) of eqs. (20) and (23), with the sign of eq. (18) corrected."""
        n = 2
        Ae = np.zeros((2 * n, 2 * n))
        Ae[:n, n:] = np.eye(n)
        Ae[n:, n:] = self.A
        Ce = np.hstack([np.eye(n), np.zeros((n, n))])
        Qe = np.zeros((2 * n, 2 * n))
        Qe[n:, n:] = self.Q_tau
        return Ae, Ce, Qe

    def riccati(self) -> np.ndarray:
        """P of eq. (23), by ``scipy.linalg.solve_continuous_are`` on the dual (filter) problem."""
        import scipy.linalg  # on use: importing scipy.linalg costs ~0.15 s of every process's start-up

        Ae, Ce, Qe = self.augmented()
        return scipy.linalg.solve_continuous_are(Ae.T, Ce.T, Qe, self.R_e)

    def gain(self) -> np.ndarray:
        """Kalman gain L = P C_eᵀ R_e⁻¹ (eq. (22)), shape (4, 2)."""
        _, Ce, _ = self.augmented()
        return self.riccati() @ Ce.T @ np.linalg.inv(self.R_e)

    def error_poles(self) -> np.ndarray:
        """Eigenvalues of A_e − L C_e (all in the open left half-plane for a valid design)."""
        Ae, Ce, _ = self.augmented()
        return np.linalg.eigvals(Ae - self.gain() @ Ce)

    def packed(self) -> np.ndarray:
        return np.concatenate([self.gain().ravel(), self.A.ravel()])

    def initial_z(self, model_d: np.ndarray, x_plant: np.ndarray, z_prev: np.ndarray | None) -> np.ndarray:
        """Observer state at a trial start: p̂ = measured M(q)q̇, τ̂ = 0 or carried over.

        ``model_d`` is the controller model's dynamics at x_plant, (B, N_DYN) (aan.sim.layout.DYN).
        """
        B = x_plant.shape[0]
        z = np.zeros((B, NZ))
        d = np.atleast_2d(model_d)
        v1, v2 = x_plant[:, 2], x_plant[:, 3]
        z[:, Z_P] = d[:, D_M11] * v1 + d[:, D_M12] * v2
        z[:, Z_P + 1] = d[:, D_M12] * v1 + d[:, D_M22] * v2
        if z_prev is not None and self.carry_estimate:
            z[:, Z_TAU:Z_TAU + 2] = z_prev[:, Z_TAU:Z_TAU + 2]
        return z


@nb.njit(cache=True, inline="always")
def observer_deriv(p, o, x, oz, tau_c, w, dx):
    """Observer right-hand side, eq. (21), for z = [p̂, τ̂] = x[oz:oz+4], into dx[oz:oz+4].

    ``p[o:o+12]`` is the packed observer (L, A; :data:`PACKED`), x[:4] the measured [q, q̇],
    ``tau_c`` the applied command and ``w`` the controller model's dynamics at x
    (aan.sim.layout.DYN; the friction entries are 0 on a robot without friction).
    """
    v1 = x[2]
    v2 = x[3]
    p1 = w[D_M11] * v1 + w[D_M12] * v2
    p2 = w[D_M12] * v1 + w[D_M22] * v2
    # u = Cᵀ q̇ − G − f + τ_c
    u1 = w[D_C11] * v1 + w[D_C21] * v2 - w[D_G1] - w[D_F1] + tau_c[0]
    u2 = w[D_C12] * v1 + w[D_C22] * v2 - w[D_G2] - w[D_F2] + tau_c[1]
    e1 = p1 - x[oz + Z_P]
    e2 = p2 - x[oz + Z_P + 1]
    t1 = x[oz + Z_TAU]
    t2 = x[oz + Z_TAU + 1]
    L = o + O_L
    A = o + O_A
    dx[oz + Z_P] = u1 + t1 + p[L] * e1 + p[L + 1] * e2
    dx[oz + Z_P + 1] = u2 + t2 + p[L + 2] * e1 + p[L + 3] * e2
    dx[oz + Z_TAU] = p[A] * t1 + p[A + 1] * t2 + p[L + 4] * e1 + p[L + 5] * e2
    dx[oz + Z_TAU + 1] = p[A + 2] * t1 + p[A + 3] * t2 + p[L + 6] * e1 + p[L + 7] * e2
