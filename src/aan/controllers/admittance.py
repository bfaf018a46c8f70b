r"""Admittance control, the baseline of Xu et al. 2023 (after Li et al. 2017).

An admittance model turns the measured interaction torque into an offset of the
reference, which a position loop tracks:

.. math::
    M_d\ddot x_a + D_d\dot x_a + K_d x_a = \tau_h,\qquad q_d = q_d^* + x_a ,

per joint, with no trajectory deformation and no gain modification (Xu 2023 §5).
The position loop is the same Slotine–Li tracking law as the proposed controller
(same Λ and K_D, so the same position-loop bandwidth) without the −τ̂_h
feed-forward: an admittance controller lets the human's torque move the robot
through the admittance, it does not cancel it.

"The admittance parameters were regulated while responding to the subjects'
biological actions" (§5): here D_d and K_d are scaled per task by
(1 − κ ā), with ā the previous task's EMG activity level per joint, as the caller
defines it (more activation, more compliance), and floored at ``min_scale``. The
Xu scenarios pass the task's EMG relative to the subject's EMG when walking the
task alone, an EMG estimate of its participation.

Internal states (integrated by the engine): z = [x_a1, x_a2, ẋ_a1, ẋ_a2].
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba as nb
import numpy as np

from .._validate import ConfigError, nonnegative, pair
from ..sim._stack import stack_array
from ..sim.components import Adapter, Controller
from ..sim.layout import Layout
from .tracking import N_TRACK, TRACK_E, TRACK_QT, TRACK_TAU, slotine_li

PARAMS = Layout("admittance.params")
O_LAM = PARAMS.field("lam", 2, unit="1/s", doc="Λ")
O_KD = PARAMS.field("KD", 2, unit="N m s/rad", doc="K_D of the position loop")
O_MD = PARAMS.field("Md", 2, unit="kg m^2", doc="admittance inertia M_d")
O_DD = PARAMS.field("Dd", 2, unit="N m s/rad", doc="admittance damping D_d")
O_KDD = PARAMS.field("Kd", 2, unit="N m/rad", doc="admittance stiffness K_d")
N_PC = PARAMS.freeze().size
#: admittance states x[oz:oz+4]: offset x_a (2) and its rate v_a (2)
STATES = Layout("admittance.states")
Z_XA = STATES.field("x_a", 2, unit="rad")
Z_VA = STATES.field("v_a", 2, unit="rad/s")
NZ = STATES.freeze().size
SCRATCH = Layout("admittance.scratch")
W_TH = SCRATCH.field("tau_h", 2, unit="N m", doc="τ_h of the stage, from the law to zdot")
SCRATCH.freeze()
SIGNALS = ("qd_des1", "qd_des2", "phi1", "phi2", "qt1", "qt2", "e1", "e2", "abs_tau_h1", "abs_tau_h2",
           "abs_dd1", "abs_dd2", "epud_num1", "epud_num2", "u_sq", "abs_qt1", "abs_qt2")


@nb.njit(cache=True, inline="always")
def admittance_law(pc, pst, t, trial, x, oz, r, tau_meas, prof_prev, d, u, sig, pout, w):
    track = stack_array(N_TRACK)
    xa1 = x[oz + Z_XA]
    xa2 = x[oz + Z_XA + 1]
    va1 = x[oz + Z_VA]
    va2 = x[oz + Z_VA + 1]
    aa1 = (tau_meas[0] - pc[O_DD] * va1 - pc[O_KDD] * xa1) / pc[O_MD]
    aa2 = (tau_meas[1] - pc[O_DD + 1] * va2 - pc[O_KDD + 1] * xa2) / pc[O_MD + 1]
    qd1 = r[0] + xa1
    qd2 = r[1] + xa2
    slotine_li(pc[O_LAM], pc[O_LAM + 1], pc[O_KD], pc[O_KD + 1], d, x, qd1, qd2, r[2] + va1, r[3] + va2,
               r[4] + aa1, r[5] + aa2, track)
    u[0] = track[TRACK_TAU]
    u[1] = track[TRACK_TAU + 1]
    w[W_TH] = tau_meas[0]
    w[W_TH + 1] = tau_meas[1]
    sig[0] = qd1
    sig[1] = qd2
    sig[2] = xa1
    sig[3] = xa2
    sig[4] = track[TRACK_QT]
    sig[5] = track[TRACK_QT + 1]
    sig[6] = track[TRACK_E]
    sig[7] = track[TRACK_E + 1]
    sig[8] = abs(tau_meas[0])
    sig[9] = abs(tau_meas[1])
    sig[10] = abs(xa1)
    sig[11] = abs(xa2)
    sig[12] = abs(tau_meas[0] * xa1)
    sig[13] = abs(tau_meas[1] * xa2)
    sig[14] = track[TRACK_TAU] * track[TRACK_TAU] + track[TRACK_TAU + 1] * track[TRACK_TAU + 1]
    sig[15] = abs(track[TRACK_QT])
    sig[16] = abs(track[TRACK_QT + 1])


@nb.njit(cache=True, inline="always")
def admittance_zdot(pc, pst, x, oz, u, d, dx, w):
    """ẋ_a = v, v̇ = (τ_h − D_d v − K_d x_a)/M_d, with τ_h from the law of the same stage."""
    for j in range(2):
        xa = x[oz + Z_XA + j]
        va = x[oz + Z_VA + j]
        dx[oz + Z_XA + j] = va
        dx[oz + Z_VA + j] = (w[W_TH + j] - pc[O_DD + j] * va - pc[O_KDD + j] * xa) / pc[O_MD + j]


@dataclass(frozen=True)
class AdmittanceGains:
    """Admittance baseline gains. SI units; tuned once by the rule in the module docstring.

    M_d, D_d, K_d: a critically damped joint admittance of 2 Hz natural frequency
    (K_d = M_d ω², D_d = 2 M_d ω) with M_d = 1 kg m², so 10 N m of interaction
    gives a 0.063 rad steady offset. Li et al. 2017 regulate these parameters with
    EMG; their values are not given in Xu 2023.
    """

    lam: tuple = field(default=(5.0, 5.0), metadata={"unit": "1/s", "source": "same as the proposed controller"})
    KD: tuple = field(default=(20.0, 20.0), metadata={"unit": "N m s/rad", "source": "same as the proposed K_D,0"})
    Md: tuple = field(default=(1.0, 1.0), metadata={"unit": "kg m^2", "source": "choice"})
    Dd: tuple = field(default=(2.0 * 2 * np.pi * 2.0,) * 2, metadata={"unit": "N m s/rad", "source": "ζ = 1"})
    Kd: tuple = field(default=((2 * np.pi * 2.0) ** 2,) * 2, metadata={"unit": "N m/rad", "source": "ω = 2 Hz"})
    emg_gain: float = field(default=0.5, metadata={"source": "κ of the EMG regulation"})
    min_scale: float = field(default=0.2, metadata={"source": "floor on the EMG scaling"})

    def __post_init__(self):
        for name in ("lam", "KD", "Md", "Dd", "Kd"):
            object.__setattr__(self, name, pair(name, getattr(self, name)))
        nonnegative("emg_gain", self.emg_gain)
        if not 0.0 < self.min_scale <= 1.0:
            raise ConfigError(f"min_scale must lie in (0, 1], got {self.min_scale}")


class _AdmittanceAdapter(Adapter):
    def before_trial(self, i, history):
        g = self.ctrl.gains
        scale = np.ones((self.batch, 2))
        if self.ctrl.activation_level is not None and i > 0:
            a = np.asarray(self.ctrl.activation_level(i - 1), float)
            scale = np.clip(1.0 - g.emg_gain * np.broadcast_to(a, (self.batch, 2)), g.min_scale, 1.0)
        pc = np.tile(self.ctrl.base_params(), (self.batch, 1))
        pc[:, O_DD:O_DD + 2] *= scale
        pc[:, O_KDD:O_KDD + 2] *= scale
        return pc, {"admittance_scale1": scale[:, 0].copy(), "admittance_scale2": scale[:, 1].copy()}


class AdmittanceController(Controller):
    """Admittance control with EMG-regulated admittance (Xu 2023's baseline).

    Parameters
    ----------
    model : robot-like object with ``packed()``, or None
        The position loop's model (M̂, Ĉ, Ĝ, f̂); None: the robot's own parameters.
    gains : AdmittanceGains
    activation_level : callable(i) -> (B, 2) or None
        EMG activity level per joint of task ``i`` (≥ 0; 1 = full participation; the
        scenario's EMG chain); ``None`` keeps the admittance fixed.
    """

    nz = NZ
    adapter_type = _AdmittanceAdapter
    kernels = (admittance_law, admittance_zdot)
    signal_names = SIGNALS
    scratch = SCRATCH

    def __init__(self, *, model=None, gains: AdmittanceGains | None = None, activation_level=None):
        self.model = model
        self.gains = gains if gains is not None else AdmittanceGains()
        self.activation_level = activation_level

    def __repr__(self):
        return f"AdmittanceController(gains={self.gains!r})"

    def base_params(self) -> np.ndarray:
        g = self.gains
        return np.concatenate([g.lam, g.KD, g.Md, g.Dd, g.Kd])


