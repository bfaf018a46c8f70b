r"""The Slotine–Li tracking law shared by Xu 2023's controller and its admittance baseline.

With :math:`\tilde q = q - q_d` and the sliding variable :math:`e = \dot{\tilde q} + \Lambda\tilde q`
(Xu 2023 eq. (16)), the reference velocity :math:`\dot q_r = \dot q_d - \Lambda\tilde q` gives

.. math::  \tau = \hat M(q)\ddot q_r + \hat C(q,\dot q)\dot q_r + \hat G(q) + \hat f(\dot q) - K_D e,

the model-based part of Xu 2023 eq. (17) (Slotine & Li 1987). :math:`\hat f` is the robot's
friction torque (:data:`aan.sim.layout.D_F1`); on a robot without friction the engine's cache
holds 0 there, so the law is the same on every robot.
"""

from __future__ import annotations

import numba as nb

from ..sim.layout import D_C11, D_C12, D_C21, D_C22, D_F1, D_F2, D_G1, D_G2, D_M11, D_M12, D_M22

#: entries of :func:`slotine_li`'s output row
TRACK_TAU = 0    # τ (2) [N m]
TRACK_QT = 2     # q̃ = q − q_d (2) [rad]
TRACK_E = 4      # e = q̃̇ + Λq̃ (2) [rad/s]
N_TRACK = 6


@nb.njit(cache=True, inline="always")
def slotine_li(l1, l2, kd1, kd2, d, x, qd1, qd2, vd1, vd2, ad1, ad2, out):
    """Tracking torque M̂q̈_r + Ĉq̇_r + Ĝ + f̂ − K_D e (d = model dynamics at x, aan.sim.layout.DYN).

    Λ = diag(l1, l2) [1/s], K_D = diag(kd1, kd2) [N m s/rad]; (qd, vd, ad) the desired position,
    velocity and acceleration. Writes out = [τ1, τ2, q̃1, q̃2, e1, e2] (``TRACK_*`` offsets).
    """
    qt1 = x[0] - qd1
    qt2 = x[1] - qd2
    qtd1 = x[2] - vd1
    qtd2 = x[3] - vd2
    e1 = qtd1 + l1 * qt1
    e2 = qtd2 + l2 * qt2
    vr1 = vd1 - l1 * qt1
    vr2 = vd2 - l2 * qt2
    ar1 = ad1 - l1 * qtd1
    ar2 = ad2 - l2 * qtd2
    out[TRACK_TAU] = (d[D_M11] * ar1 + d[D_M12] * ar2 + d[D_C11] * vr1 + d[D_C12] * vr2 + d[D_G1] + d[D_F1]
                      - kd1 * e1)
    out[TRACK_TAU + 1] = (d[D_M12] * ar1 + d[D_M22] * ar2 + d[D_C21] * vr1 + d[D_C22] * vr2 + d[D_G2] + d[D_F2]
                          - kd2 * e2)
    out[TRACK_QT] = qt1
    out[TRACK_QT + 1] = qt2
    out[TRACK_E] = e1
    out[TRACK_E + 1] = e2
