r"""Minimal assist-as-needed (mAAN) baseline as used by Cao et al. 2021, eq. (31).

Pehlivan, Losey & O'Malley, *Minimal assist-as-needed controller for upper limb
robotic rehabilitation*, IEEE T-RO 32(1):113–124, 2016; Cao 2021 §3.4 replaces
the original's state observer by the true state.

Control law. Eq. (31) as printed, :math:`M(\ddot q_d + \dot q_e) + C(\dot q_d + q_e) + g - K_k s`,
closes to :math:`M(\ddot q_e - \dot q_e) + C(\dot q_e - q_e) = -K_k s + \tau_i`, which feeds the
position error back with the wrong sign (the q_e dynamics are unstable). The
passivity form used by mAAN — the same reference velocity as eq. (3),
:math:`\dot q_r = \dot q_d - q_e` — is implemented:

.. math:: \tau_u = M\ddot q_r + C\dot q_r + g - K_k s,

so that :math:`M\dot s + Cs + K_k s = \tau_i` and the ultimate bound is
:math:`\|s\| \le \|\tau_i\| / \lambda_{\min}(K_k)`.

Gain update between trials (eq. (31)):

.. math::
    K_k = (1 + x_{k-1}) K_{k-1},\qquad
    x_{k-1} = \frac{\bar r_{k-1} - r^*}{r^*}
              \left(\frac{|\bar r_{k-1} - r^*|}{|\bar r_{k-2} - r^*|}\right)^{\operatorname{sign}(r^* - \bar r_{k-1})}.

The printed ratio blows up when :math:`\bar r_{k-2} = r^*` and is undefined in the
first update (no :math:`\bar r_{k-2}`). Here the ratio is taken as 1 in the first
update, its denominator and numerator are floored at ``ratio_floor`` (so the ratio
is finite and positive), and :math:`1 + x` is floored at ``min_growth`` so the gain
stays positive definite.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from .._validate import choice, matrix, positive
from ..sim.components import Adapter, Controller, zdot_none
from ..sim.layout import Layout
from .impedance import IMPEDANCE_SIGNALS, impedance_signals, impedance_torque

PARAMS = Layout("pehlivan2016.params")
O_K = PARAMS.field("K", 4, unit="N m/rad", doc="K_k of the trial, 2x2 row-major")
O_PRINTED = PARAMS.field("printed", doc="1.0: the printed signs of Cao's eq. (31) reference")
N_PC = PARAMS.freeze().size
ERROR_SIGNALS = {"s_norm_end": ("final", "s_norm"), "s_norm_mean": ("mean", "s_norm"),
                 "s_norm_rms": ("rms", "s_norm"), "e_norm_mean": ("mean", "e_norm"),
                 "e_norm_end": ("final", "e_norm")}
SIGNALS = IMPEDANCE_SIGNALS


@nb.njit(cache=True, inline="always")
def mann_law(pc, pst, t, trial, x, oz, r, tau_meas, kprev, d, u, sig, pout, w):
    """u = M q̈_r + C q̇_r + g − K_k s with K_k fixed in the trial (``pc[O_PRINTED]`` > 0.5: printed signs)."""
    qe1 = x[0] - r[0]
    qe2 = x[1] - r[1]
    ve1 = x[2] - r[2]
    ve2 = x[3] - r[3]
    K11 = pc[O_K]
    K12 = pc[O_K + 1]
    K21 = pc[O_K + 2]
    K22 = pc[O_K + 3]
    sign = -1.0 if pc[O_PRINTED] > 0.5 else 1.0
    impedance_torque(d, r, qe1, qe2, ve1, ve2, K11, K12, K21, K22, 0.0, 0.0, sign, u)
    impedance_signals(sig, qe1, qe2, ve1, ve2, K11, K12, K21, K22)


def growth_factor(r_prev, r_prev2, r_star, *, exponent="printed", ratio_floor=1e-6, min_growth=1e-3):
    """1 + x_{k−1} of eq. (31), guarded. ``r_prev2`` may be None (first update). Arrays (B,)."""
    r_prev = np.asarray(r_prev, float)
    d1 = r_prev - r_star
    if r_prev2 is None:
        ratio = np.ones_like(r_prev)
    else:
        num = np.maximum(np.abs(d1), ratio_floor)
        den = np.maximum(np.abs(np.asarray(r_prev2, float) - r_star), ratio_floor)
        power = np.sign(r_star - r_prev) if exponent == "printed" else 1.0
        ratio = (num / den) ** power
    x = d1 / r_star * ratio
    return np.maximum(1.0 + x, min_growth)


class _MannAdapter(Adapter):
    def __init__(self, ctrl, batch):
        super().__init__(ctrl, batch)
        self.K = np.broadcast_to(ctrl.gain_initial, (batch, 2, 2)).copy()
        self.errors: list[np.ndarray] = []

    def _error(self, summary):
        stat, name = ERROR_SIGNALS[self.ctrl.error_signal]
        return summary.get(stat, name)[:, 0]

    def before_trial(self, i, history):
        c = self.ctrl
        growth = np.ones(self.batch)
        if i > 0:
            self.errors.append(self._error(history[-1]))
            r2 = self.errors[-2] if len(self.errors) >= 2 else None
            growth = growth_factor(self.errors[-1], r2, c.r_star, exponent=c.exponent, ratio_floor=c.ratio_floor,
                                   min_growth=c.min_growth)
            self.K = self.K * growth[:, None, None]
        pc = np.empty((self.batch, N_PC))
        pc[:, O_K:O_K + 4] = self.K.reshape(self.batch, 4)
        pc[:, O_PRINTED] = 1.0 if c.law == "printed" else 0.0
        return pc, {"gain_growth": growth, "K11_trial": self.K[:, 0, 0].copy()}


class MinimalAANController(Controller):
    """mAAN baseline: fixed gain within a trial, multiplicative update between trials.

    Parameters
    ----------
    r_star : float
        Allowable motion error r* (Cao 2021 §3.4: 0.8).
    gain_initial : scalar or (2, 2)
        K₁ (Cao 2021 §3.4: the unit matrix).
    error_signal : {"s_norm_end", "s_norm_mean", "s_norm_rms"}
        Which trial statistic is r̄ ("the mean value of the motion errors"; the
        paper's numbers are steady-state errors at trial end, see docs/reproduction.md).
    """

    n_profile = 0
    adapter_type = _MannAdapter
    kernels = (mann_law, zdot_none)
    signal_names = SIGNALS

    def __init__(self, *, r_star: float = 0.8, gain_initial=1.0, error_signal: str = "s_norm_end",
                 law: str = "passivity", exponent: str = "printed", ratio_floor: float = 1e-6, min_growth: float = 1e-3,
                 model=None):
        self.r_star = positive("r_star", r_star)
        self.gain_initial = matrix("gain_initial", gain_initial, 2)
        self.error_signal = choice("error_signal", error_signal, ERROR_SIGNALS)
        self.law = choice("law", law, ("passivity", "printed"))
        self.exponent = choice("exponent", exponent, ("printed", "converging"))
        self.ratio_floor = positive("ratio_floor", ratio_floor)
        self.min_growth = positive("min_growth", min_growth)
        self.model = model  # None: the robot's own parameters (an exact model)

    def __repr__(self):
        return f"MinimalAANController(r_star={self.r_star}, error_signal={self.error_signal!r})"


