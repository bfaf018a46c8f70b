r"""Cao, Cheng, Yang & Dong 2021: iterative AAN stiffness law with an interaction factor.

*Iterative assist-as-needed control with interaction factor for rehabilitation
robots*, Sci. China Tech. Sci. 64:836–846, doi:10.1007/s11431-020-1671-6.

Control law, eq. (3) (reference-velocity form, see :mod:`aan.controllers.impedance`)
or eq. (25) with the momentum observer's estimate τ̂_i subtracted.

Stiffness law, eq. (7):

.. math::
    \mathrm{vec}\,K(t) = c_i\left[\mathrm{vec}(s s^T) + w_{i-1}\,\mathrm{vec}\,K(t-T)\right],
    \qquad c_i = \frac{1-w_i}{(1+\gamma-w_i)\,w_i},

evaluated at every RK4 stage with the *current* s and the previous trial's stored
profile K(t−T) (read at the same phase, linearly interpolated at half steps).

Interaction factor (the sigmoid after eq. (4), and §3.4): fixed, from the mean
interaction torque of the previous trial, or from its motion error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from .._validate import ConfigError, choice, finite, in_open_interval, matrix, positive
from ..observers.momentum import N_PACKED as N_OBS, NZ as NZ_OBS, Z_TAU, MomentumObserver, observer_deriv
from ..sim.components import Adapter, Controller, TrialSummary
from ..sim.layout import Layout
from .impedance import IMPEDANCE_SIGNALS, impedance_signals, impedance_torque


def sigmoid(x):
    """σ(x) = 1 / (1 + e^{−x}), computed without overflow."""
    x = np.asarray(x, float)
    return np.where(x >= 0, 1.0 / (1.0 + np.exp(-np.abs(x))), np.exp(-np.abs(x)) / (1.0 + np.exp(-np.abs(x))))


# ---------------------------------------------------------------------------
# Interaction factors w_i (strategies; plain Python, evaluated once per trial)
# ---------------------------------------------------------------------------
class InteractionFactor:
    """Strategy for w_i ∈ (0, 1). ``first(B)`` gives w_1; ``update(summary)`` gives w_{i+1}."""

    def first(self, batch: int) -> np.ndarray:
        raise NotImplementedError

    def update(self, summary: TrialSummary) -> np.ndarray:
        raise NotImplementedError


@dataclass(frozen=True)
class FixedFactor(InteractionFactor):
    """w_i ≡ w (Cao 2021 §3.1 uses 0.4 and 0.6)."""

    w: float = 0.4

    def __post_init__(self):
        in_open_interval("interaction_factor", self.w, 0.0, 1.0)

    def first(self, batch):
        return np.full(batch, self.w)

    def update(self, summary):
        return np.full(summary.mean.shape[0], self.w)


@dataclass(frozen=True)
class TorqueFactor(InteractionFactor):
    r"""w_i = σ(τ̄_{i−1} − τ*) from the mean measured interaction torque of the previous trial.

    τ̄ is reduced to a scalar by ``reduce``: ``"norm"`` (Euclidean norm of the
    trial-mean torque vector, default) or ``"joint1"``. The paper's torques act on
    joint 1 only, where the two agree. For the first trial, with no previous trial,
    w_1 = σ(0 − τ*) unless ``w_first`` is given (the paper does not say).
    """

    tau_star: float = 4.0
    reduce: str = "norm"
    w_first: float | None = None

    def __post_init__(self):
        finite("tau_star", self.tau_star)
        choice("reduce", self.reduce, ("norm", "joint1"))
        if self.w_first is not None:
            in_open_interval("w_first", self.w_first, 0.0, 1.0)

    def first(self, batch):
        w = sigmoid(-self.tau_star) if self.w_first is None else self.w_first
        return np.full(batch, float(w))

    def update(self, summary):
        tau = summary.get("mean", "tau_h1", "tau_h2")
        tbar = np.linalg.norm(tau, axis=1) if self.reduce == "norm" else tau[:, 0]
        return sigmoid(tbar - self.tau_star)


@dataclass(frozen=True)
class ErrorFactor(InteractionFactor):
    r"""w_i = σ(r̄_{i−1} − r*) from the previous trial's motion error (Cao 2021 §3.4).

    ``signal`` selects r̄:

    * ``"s_norm_mean"`` (default, the law as written): the trial mean of ‖s‖;
    * ``"e_norm_mean"``: the trial mean of the position error ‖q_e‖;
    * ``"q1_end"``: joint 1's *position* at the previous trial's end. This is not an
      error, but it is the only signal that reproduces the published §3.4 numbers
      [1.513, 1.666, 1.348, 1.131]; it is offered as a named reproduction option.

    The paper does not give w_1; its §3.4 trial-1 error (1.513) equals the w = 0.4
    trial of §3.1, so ``w_first`` defaults to 0.4.
    """

    r_star: float = 0.8
    signal: str = "s_norm_mean"
    w_first: float = 0.4

    def __post_init__(self):
        finite("r_star", self.r_star)
        choice("signal", self.signal, ("s_norm_mean", "e_norm_mean", "q1_end"))
        in_open_interval("w_first", self.w_first, 0.0, 1.0)

    def first(self, batch):
        return np.full(batch, self.w_first)

    def update(self, summary):
        if self.signal == "q1_end":
            r = summary.get("final", "q1")[:, 0]
        else:
            r = summary.get("mean", {"s_norm_mean": "s_norm", "e_norm_mean": "e_norm"}[self.signal])[:, 0]
        return sigmoid(r - self.r_star)


# ---------------------------------------------------------------------------
# Kernels
# ---------------------------------------------------------------------------
# controller parameter layout (one row per robot)
PARAMS = Layout("cao2021.params")
O_C = PARAMS.field("c", doc="c_i of eq. (7)")
O_WPREV = PARAMS.field("w_prev", doc="w_{i-1}")
O_PREV_S = PARAMS.field("prev_s", doc="1.0: s from the previous trial at the same phase (ILC reading)")
O_OBS = PARAMS.field("observer_on", doc="1.0: observer compensation, eq. (25)")
O_OBS_P = PARAMS.field("observer", N_OBS, doc="packed observer (L, A)")
N_PC = PARAMS.freeze().size
# learned profile per grid sample: K11, K12, K22 (K is symmetric to the bit: eq. (7) adds s sᵀ
# to a symmetric K₀), then s1, s2 only for the previous-trial reading of s
PROFILE = Layout("cao2021.profile")
F_K11 = PROFILE.field("K11", unit="N m/rad")
F_K12 = PROFILE.field("K12", unit="N m/rad")
F_K22 = PROFILE.field("K22", unit="N m/rad")
N_PROFILE_K = PROFILE.size
F_S = PROFILE.field("s", 2, unit="rad/s", doc="s of the trial (only for s_source='previous')")
N_PROFILE_KS = PROFILE.freeze().size
SIGNALS = IMPEDANCE_SIGNALS + ("tau_hat1", "tau_hat2")
#: index in ``sig`` of τ̂ (after the impedance signals)
S_TAU_HAT = len(IMPEDANCE_SIGNALS)


@nb.njit(cache=True, inline="always")
def cao_law(pc, pst, t, trial, x, oz, r, tau_meas, kprev, d, u, sig, pout, w):
    """Eq. (7) stiffness and eq. (3)/(25) torque at one instant.

    ``d`` holds the controller model's M, C, G at x (engine-computed, see the kernel
    ABI in :mod:`aan.sim.kernel`); the observer states, if any, are x[oz:oz+4].
    """
    qe1 = x[0] - r[0]
    qe2 = x[1] - r[1]
    ve1 = x[2] - r[2]
    ve2 = x[3] - r[3]
    s1 = ve1 + qe1
    s2 = ve2 + qe2
    c = pc[O_C]
    wp = pc[O_WPREV]
    prev_s = pc[O_PREV_S] > 0.5
    if prev_s:
        a1 = kprev[F_S]
        a2 = kprev[F_S + 1]
    else:
        a1 = s1
        a2 = s2
    K11 = c * (a1 * a1 + wp * kprev[F_K11])
    K12 = c * (a1 * a2 + wp * kprev[F_K12])
    K21 = K12
    K22 = c * (a2 * a2 + wp * kprev[F_K22])
    th1 = 0.0
    th2 = 0.0
    if pc[O_OBS] > 0.5:
        th1 = x[oz + Z_TAU]
        th2 = x[oz + Z_TAU + 1]
    impedance_torque(d, r, qe1, qe2, ve1, ve2, K11, K12, K21, K22, th1, th2, 1.0, u)
    pout[F_K11] = K11
    pout[F_K12] = K12
    pout[F_K22] = K22
    if prev_s:
        pout[F_S] = s1
        pout[F_S + 1] = s2
    impedance_signals(sig, qe1, qe2, ve1, ve2, K11, K12, K21, K22)
    sig[S_TAU_HAT] = th1
    sig[S_TAU_HAT + 1] = th2


@nb.njit(cache=True, inline="always")
def cao_zdot(pc, pst, x, oz, u, d, dx, w):
    """Observer states' derivative, written to dx[oz:oz+4] (eq. (21))."""
    if pc[O_OBS] > 0.5:
        observer_deriv(pc, O_OBS_P, x, oz, u, d, dx)


def stiffness_coefficient(w_i, gamma):
    """c_i = (1 − w_i) / ((1 + γ − w_i) w_i) of eq. (7)."""
    w_i = np.asarray(w_i, float)
    return (1.0 - w_i) / ((1.0 + gamma - w_i) * w_i)


def stiffness_update(s, K_prev, w_i, w_prev, gamma):
    """Eq. (7) in numpy for one instant: K = c_i [s sᵀ + w_{i−1} K(t−T)] (reference for tests)."""
    s = np.asarray(s, float)
    return stiffness_coefficient(w_i, gamma) * (np.outer(s, s) + w_prev * np.asarray(K_prev, float))


class _CaoAdapter(Adapter):
    def __init__(self, ctrl, batch):
        super().__init__(ctrl, batch)
        self.base = ctrl.base_params()
        self.w_prev = None

    def before_trial(self, i, history):
        f = self.ctrl.factor
        w = f.first(self.batch) if i == 0 else f.update(history[-1])
        w = np.clip(np.asarray(w, float), 1e-9, 1 - 1e-9)
        w_prev = w if self.w_prev is None else self.w_prev  # w_0 = w_1
        c = stiffness_coefficient(w, self.ctrl.gamma)
        pc = np.broadcast_to(self.base, (self.batch, N_PC)).copy()
        pc[:, O_C] = c
        pc[:, O_WPREV] = w_prev
        self.w_prev = w
        return pc, {"w": w, "c": c}


class CaoController(Controller):
    """The iterative AAN controller of Cao 2021 (eqs. (3), (7), optionally (25)).

    Parameters
    ----------
    factor : InteractionFactor
        How w_i is chosen each trial (:class:`FixedFactor`, :class:`TorqueFactor`,
        :class:`ErrorFactor`).
    gamma : float
        Forgetting factor γ > 0 of eq. (5) (paper: 0.01).
    stiffness_initial : scalar or (2, 2)
        K₀, the profile used as K(t − T) in the first trial. The text says K(0) = 0,
        but Lemma 1 needs K₀ symmetric positive definite, §3.4 says the initial
        stiffness is the unit matrix, and the published §3.1 numbers follow from
        K₀ = I (closed form: c₁s³ + c₁w₀s = τ gives 1.5127). Default I.
    s_source : {"current", "previous"}
        ``current`` (default, reproduces the paper): s in eq. (7) is the present
        state's. ``previous``: the iterative-learning reading, s taken from the
        previous trial at the same phase (zero in the first trial). With K₀ = 0 that
        reading gives K ≡ 0 in trial 1, so the plant has no feedback and drifts.
    observer : MomentumObserver or None
        Enables eq. (25): τ̂_i from the momentum observer is subtracted.
    model : packed-parameter object of the robot's kind (``.packed()``), or None
        The controller's model of the robot (M, C, G); default (None) the robot's own
        parameters, an exact model (Cao 2021 §3 assumes one).

    Notes
    -----
    w_0 = w_1 for the first trial (eq. (7) needs w_{i−1}).
    """

    adapter_type = _CaoAdapter
    kernels = (cao_law, cao_zdot)
    signal_names = SIGNALS

    def __init__(self, *, factor: InteractionFactor | None = None, gamma: float = 0.01,
                 stiffness_initial=1.0, s_source: str = "current",
                 observer: MomentumObserver | None = None, model=None):
        self.factor = factor if factor is not None else FixedFactor(0.4)
        if not isinstance(self.factor, InteractionFactor):
            raise ConfigError(f"factor must be an InteractionFactor, got {type(factor).__name__}")
        self.gamma = positive("gamma", gamma)
        K0 = matrix("stiffness_initial", stiffness_initial, 2)
        if np.abs(K0 - K0.T).max() > 1e-12 * max(1.0, np.abs(K0).max()):
            raise ConfigError(f"stiffness_initial must be symmetric (Lemma 1), got {K0.tolist()}")
        if np.linalg.eigvalsh(K0).min() < 0:
            raise ConfigError(f"stiffness_initial must be positive semi-definite, got {K0.tolist()}")
        self.stiffness_initial = K0
        self.s_source = choice("s_source", s_source, ("current", "previous"))
        self.n_profile = N_PROFILE_KS if s_source == "previous" else N_PROFILE_K
        self.observer = observer
        self.model = model
        self.nz = NZ_OBS if observer is not None else 0

    def __repr__(self):
        return (f"CaoController(factor={self.factor!r}, gamma={self.gamma}, "
                f"stiffness_initial={self.stiffness_initial.tolist()}, s_source={self.s_source!r}, "
                f"observer={self.observer!r})")

    def initial_profile(self, batch):
        K0 = self.stiffness_initial
        prof = np.zeros((batch, self.n_profile))
        prof[:, F_K11] = K0[0, 0]
        prof[:, F_K12] = K0[0, 1]
        prof[:, F_K22] = K0[1, 1]
        return prof

    def initial_z(self, x_plant, z_prev, model_d):
        if self.observer is None:
            return np.zeros((x_plant.shape[0], 0))
        return self.observer.initial_z(model_d, x_plant, z_prev)

    def base_params(self) -> np.ndarray:
        pc = np.zeros(N_PC)
        pc[O_PREV_S] = 1.0 if self.s_source == "previous" else 0.0
        if self.observer is not None:
            pc[O_OBS] = 1.0
            pc[O_OBS_P:] = self.observer.packed()
        return pc


