r"""The passivity-based impedance law shared by Cao 2021 eq. (3)/(25) and the mAAN baseline.

With :math:`q_e = q - q_d` and :math:`s = \dot q_e + q_e` (Cao 2021 eq. (2)),

.. math::
    \tau_c = -K s + M(q)\ddot q_r + C(q,\dot q)\dot q_r + G(q) - \hat\tau_i,
    \qquad \dot q_r = \dot q_d - q_e,\quad \ddot q_r = \ddot q_d - \dot q_e .

Only this reference-velocity form closes to :math:`M\dot s + Cs + Ks = \tau_i - \hat\tau_i`
(Cao eq. (8)/(26)); eq. (3) as printed multiplies C by :math:`\dot q_d - \dot q_e` and
eq. (25) multiplies M by :math:`\dot q_d`, both typos.

The kernels take scalars and write into ``u``: slices or array temporaries in
the per-stage path cost atomic reference counting in numba.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .._validate import ConfigError, matrix
from ..sim.components import Adapter, Controller, zdot_none
from ..sim.layout import D_C11, D_C12, D_C21, D_C22, D_G1, D_G2, D_M11, D_M12, D_M22, Layout


@nb.njit(cache=True, inline="always")
def impedance_torque(d, r, qe1, qe2, ve1, ve2, K11, K12, K21, K22, comp1, comp2, sign, u):
    """u = −K s + M q̈_r + C q̇_r + G − comp with q̇_r = q̇_d − sign·q_e, q̈_r = q̈_d − sign·q̇_e.

    ``d`` holds the controller model's M, C, G at the current state
    (:data:`aan.sim.layout.DYN`); ``r`` = [q_d, q̇_d, q̈_d]. ``sign`` = 1 is
    the passivity form; −1 gives the sign-flipped reference of Cao's printed eq. (31).
    """
    s1 = ve1 + qe1
    s2 = ve2 + qe2
    vr1 = r[2] - sign * qe1
    vr2 = r[3] - sign * qe2
    ar1 = r[4] - sign * ve1
    ar2 = r[5] - sign * ve2
    u[0] = (-(K11 * s1 + K12 * s2) + d[D_M11] * ar1 + d[D_M12] * ar2 + d[D_C11] * vr1 + d[D_C12] * vr2 + d[D_G1]
            - comp1)
    u[1] = (-(K21 * s1 + K22 * s2) + d[D_M12] * ar1 + d[D_M22] * ar2 + d[D_C21] * vr1 + d[D_C22] * vr2 + d[D_G2]
            - comp2)


#: signals written by :func:`impedance_signals`, first in every impedance controller's list
IMPEDANCE_SIGNALS = ("s1", "s2", "s_norm", "e_norm", "K11", "K12", "K21", "K22")


@nb.njit(cache=True, inline="always")
def impedance_signals(sig, qe1, qe2, ve1, ve2, K11, K12, K21, K22):
    """sig[:8] = [s1, s2, ‖s‖, ‖q_e‖, K11, K12, K21, K22]."""
    s1 = ve1 + qe1
    s2 = ve2 + qe2
    sig[0] = s1
    sig[1] = s2
    sig[2] = math.sqrt(s1 * s1 + s2 * s2)
    sig[3] = math.sqrt(qe1 * qe1 + qe2 * qe2)
    sig[4] = K11
    sig[5] = K12
    sig[6] = K21
    sig[7] = K22


# ---------------------------------------------------------------------------------------------
# A plain joint impedance (PD) with gravity compensation: the fixed-gain baseline of any robot
# ---------------------------------------------------------------------------------------------
PD_PARAMS = Layout("impedance.pd_params")
O_PD_K = PD_PARAMS.field("K", 4, unit="N m/rad", doc="stiffness, 2x2 row-major")
O_PD_D = PD_PARAMS.field("D", 4, unit="N m s/rad", doc="damping, 2x2 row-major")
O_PD_G = PD_PARAMS.field("gravity", doc="1.0: add the model's G(q)")
N_PD = PD_PARAMS.freeze().size
PD_SIGNALS = ("e1", "e2", "e_norm")


@nb.njit(cache=True, inline="always")
def pd_law(pc, pst, t, trial, x, oz, r, tau_meas, prof_prev, d, u, sig, pout, w):
    """u = −K (q − q_d) − D (q̇ − q̇_d) + Ĝ(q): a spring-damper about the reference, gravity cancelled.

    At rest at a set-point under a constant patient torque τ_h the error is K⁻¹τ_h on every robot
    (friction vanishes at rest; an SEA's inner loop has static gain 1).
    """
    e1 = x[0] - r[0]
    e2 = x[1] - r[1]
    v1 = x[2] - r[2]
    v2 = x[3] - r[3]
    g = pc[O_PD_G]
    u[0] = -(pc[O_PD_K] * e1 + pc[O_PD_K + 1] * e2) - (pc[O_PD_D] * v1 + pc[O_PD_D + 1] * v2) + g * d[D_G1]
    u[1] = -(pc[O_PD_K + 2] * e1 + pc[O_PD_K + 3] * e2) - (pc[O_PD_D + 2] * v1 + pc[O_PD_D + 3] * v2) + g * d[D_G2]
    sig[0] = e1
    sig[1] = e2
    sig[2] = math.sqrt(e1 * e1 + e2 * e2)


class _FixedAdapter(Adapter):
    """The same parameter row in every trial."""

    def before_trial(self, i, history):
        return np.tile(self.ctrl.params(), (self.batch, 1)), {}


class ImpedanceController(Controller):
    """Fixed joint impedance with gravity compensation: u = −K q̃ − D q̃̇ + Ĝ(q).

    The no-adaptation baseline every AAN method is compared with; it needs only M, C, G of the
    robot, so it runs on every robot.

    Parameters
    ----------
    K : scalar or (2, 2)
        Joint stiffness [N m/rad] (a scalar c means c·I).
    D : scalar or (2, 2)
        Joint damping [N m s/rad].
    gravity : bool
        Cancel the model's gravity torque Ĝ(q) (default True).
    model : packed-parameter object, or None
        The controller's model of the robot; None: the robot's own parameters.
    """

    signal_names = PD_SIGNALS
    adapter_type = _FixedAdapter
    kernels = (pd_law, zdot_none)

    def __init__(self, *, K=50.0, D=10.0, gravity: bool = True, model=None):
        self.K = matrix("K", K, 2)
        self.D = matrix("D", D, 2)
        if np.linalg.eigvalsh(0.5 * (self.K + self.K.T)).min() <= 0:
            raise ConfigError(f"K must be positive definite, got {self.K.tolist()}")
        if np.linalg.eigvalsh(0.5 * (self.D + self.D.T)).min() < 0:
            raise ConfigError(f"D must be positive semi-definite, got {self.D.tolist()}")
        self.gravity = bool(gravity)
        self.model = model

    def __repr__(self):
        return f"ImpedanceController(K={self.K.tolist()}, D={self.D.tolist()}, gravity={self.gravity})"

    def params(self) -> np.ndarray:
        pc = np.zeros(N_PD)
        pc[O_PD_K:O_PD_K + 4] = self.K.ravel()
        pc[O_PD_D:O_PD_D + 4] = self.D.ravel()
        pc[O_PD_G] = 1.0 if self.gravity else 0.0
        return pc
