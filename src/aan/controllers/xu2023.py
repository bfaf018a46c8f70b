r"""Xu et al. 2023: trajectory deformation plus an AAN controller with feedback-gain modification (§3–4).

Control law, eq. (17) read in the Slotine–Li form. With q̃ = q − q_d and the sliding
variable e = q̃̇ + Λq̃ (eq. (16)):

.. math::
    \tau_{act} = \hat M\ddot q_r + \hat C\dot q_r + \hat G + \hat f - \hat\tau_h - K_D e,
    \qquad \dot q_r = \dot q_d - \Lambda\tilde q,\ \ddot q_r = \ddot q_d - \Lambda\dot{\tilde q}.

Written literally, eq. (17) (M̂ė + Ĉe + ... ) contains q̈ through ė and does not lead
to the closed loop eq. (37); the form above does: M ė + C e + K_D e = τ_h − τ̂_h +
(model mismatch), which is eq. (37) with τ_d the total disturbance.

Desired trajectory, eqs. (9)–(13): q_d = q_d* + Φ, with Φ = μ δ H β τ_h(t_i) on
deformation windows [t_i, t_i + p]. With β = 1 the window's shape is fixed,
h = δ H 1 [1/(N m)·rad with the explicit gain], so Φ(t) = c h(t − t_i) with the
scalar c = gain · μ · τ_h(t_i) latched at the window start. Windows are the
flexion and extension phases of each joint's reference (four updates per gait
cycle, §5), precomputed from the reference; a task is ``cycles`` gait cycles.

The assistance level μ = τ_h/τ̂_h is ill-posed pointwise (τ̂_h crosses zero in
gait). The default reading is per window: μ = clip(mean|τ_h| / max(mean|τ_req|,
floor), 0, 1) over the joint's previous window, with τ_req the torque the subject
would need to do the task alone (inverse dynamics of the leg on the reference),
and the direction from sign τ_h(t_i).

Between tasks, eqs. (21)–(22), per joint:

.. math::
    K_{D,i+1} = (1+\omega_i)K_{D,i},\quad
    \omega_i = \frac{u_{i-1}-u_i}{\tau^{exp}}\left(\frac{u_i}{u_{i-1}}\right)^{\operatorname{sign}(u_{i-1}-u_i)}\omega_{nom},
    \quad u_i = \frac{\overline{|\tau_h|}_i}{\overline{|\tau_{req}|}_i}

with τ^exp read as a dimensionless expected change of participation (0.1) rather
than a torque (30 N m leaves K_D still within 0.1 %), u floored at ``u_floor`` (the
law divides by u_{i−1}), ω clamped inside (−1, 1) and K_D kept ≥ ``KD_min``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from .._validate import ConfigError, choice, nonnegative, pair, positive
from ..observers.momentum import NZ as NZ_OBS, Z_TAU, MomentumObserver, observer_deriv
from ..sim._stack import stack_array
from ..sim.components import Adapter, Controller, zdot_none
from ..sim.layout import Layout
from ..sim.tables import table_cell
from ..trajectories.deformation import DeformationShape, deformation_eval, phase_windows
from .tracking import N_TRACK, TRACK_E, TRACK_QT, TRACK_TAU, slotine_li

# ---------------------------------------------------------------------------
# Layouts. The per-robot row pc holds the gains; the static block pst (one for the batch) holds the
# window table, the deformation shapes and the estimator's block (muscle tables, observer gains).
# ---------------------------------------------------------------------------
PARAMS = Layout("xu2023.params")
O_LAM = PARAMS.field("lam", 2, unit="1/s", doc="Λ")
O_KD = PARAMS.field("KD", 2, unit="N m s/rad", doc="K_D (diagonal)")
O_COMP = PARAMS.field("compensation", doc="weight on −τ̂_h (1 = eq. (17), 0 = no compensation)")
O_DEFORM = PARAMS.field("deformation", doc="1.0: deformation on")
O_GAIN = PARAMS.field("compliance_gain", unit="rad/(N m)", doc="per unit of δH1")
O_FLOOR = PARAMS.field("mu_floor", unit="N m", doc="μ floor on mean|τ_req|")
O_MU_MODE = PARAMS.field("mu_mode", doc="0 windowed, 1 pointwise (paper-literal), 2 fixed μ = 1")
O_DELTA = PARAMS.field("delta", unit="s", doc="δ")
O_NWIN = PARAMS.field("n_windows", doc="number of deformation windows")
O_EST = PARAMS.field("estimate_offset", doc="offset of the estimator's block in the static block")
N_PC = PARAMS.freeze().size
MU_MODES = {"window": 0, "pointwise": 1, "one": 2}

#: one row of the window table
WINDOW = Layout("xu2023.window")
WF_JOINT = WINDOW.field("joint")
WF_T0 = WINDOW.field("t_start", unit="s")
WF_N = WINDOW.field("n_points", doc="points of the deformation shape")
WF_SHAPE = WINDOW.field("shape_offset", doc="offset of the shape in the static block")
WF_REQ = WINDOW.field("mean_required", unit="N m", doc="mean|τ_req| over the window")
WIN_W = WINDOW.freeze().size
MAX_WIN = 16
STATIC = Layout("xu2023.static")
S_WIN = STATIC.field("windows", MAX_WIN * WIN_W, doc="MAX_WIN rows of WINDOW")
S_SHAPES = STATIC.freeze().size   # the shapes, then the estimator's block, follow

# persistent per-trial memory in the scratch row w (zeroed at every trial start)
SCRATCH = Layout("xu2023.scratch")
W_C = SCRATCH.field("c", 2, doc="latched c per joint")
W_TI = SCRATCH.field("t_start", 2, unit="s", doc="window start per joint")
W_WIN = SCRATCH.field("window", 2, doc="current window index + 1 per joint (0 = none yet)")
W_SUM = SCRATCH.field("sum_abs_tau_h", 2, unit="N m", doc="Σ|τ_h| over the current window")
W_CNT = SCRATCH.field("count", 2, doc="samples in it")
W_MU = SCRATCH.field("mu", 2, doc="μ in use per joint")
W_LAST_T = SCRATCH.field("last_t", unit="s", doc="last time a sample was accumulated (+1 so 0 means none)")
W_PREV_MEAN = SCRATCH.field("prev_mean", 2, unit="N m", doc="mean|τ_h| of the previous window")
W_PREV_REQ = SCRATCH.field("prev_required", 2, unit="N m", doc="mean|τ_req| of the previous window")
SCRATCH.freeze()

SIGNALS = ("qd_des1", "qd_des2", "phi1", "phi2", "qt1", "qt2", "e1", "e2", "tau_hat1", "tau_hat2",
           "abs_tau_h1", "abs_tau_h2", "abs_dd1", "abs_dd2", "epud_num1", "epud_num2", "mu1", "mu2",
           "u_sq", "abs_qt1", "abs_qt2")


# ---------------------------------------------------------------------------
# Human-torque estimates τ̂_h used by the law: est(pst, off, t, trial, x, oz, out), reading their
# block of the static block pst from ``off`` on; ``trial`` is the task index, x[oz:] the
# controller's states (an observer's). An estimate declares ``kernel``, ``packed()`` and, when it
# has states, ``nz``, ``zdot`` (as a controller's zdot) and ``initial_z(model_d, x, z_prev)``.
# ---------------------------------------------------------------------------
@nb.njit(cache=True, inline="always")
def _no_estimate(pst, off, t, trial, x, oz, out):
    out[0] = 0.0
    out[1] = 0.0


#: header of a tabulated estimate's block: [dt, n], then τ1 (n), τ2 (n)
TABLE = Layout("xu2023.estimate_table")
T_DT = TABLE.field("dt", unit="s")
T_N = TABLE.field("n", doc="samples per joint")
T_DATA = TABLE.freeze().size


@nb.njit(cache=True, inline="always")
def _tabulated_estimate(pst, off, t, trial, x, oz, out):
    """Linear interpolation of a torque table [dt, n, τ1..., τ2...] at time t (held at the ends)."""
    n = int(pst[off + T_N])
    i, a = table_cell(t, pst[off + T_DT], n)
    o = off + T_DATA
    out[0] = (1 - a) * pst[o + i] + a * pst[o + 1 + i]
    out[1] = (1 - a) * pst[o + n + i] + a * pst[o + 1 + n + i]


@nb.njit(cache=True, inline="always")
def _observer_estimate(pst, off, t, trial, x, oz, out):
    """τ̂_h = the momentum observer's τ̂ (its states x[oz:oz+4])."""
    out[0] = x[oz + Z_TAU]
    out[1] = x[oz + Z_TAU + 1]


@nb.njit(cache=True, inline="always")
def _observer_zdot(pc, pst, x, oz, u, d, dx, w):
    """The observer of :class:`ObserverEstimate`, its gains at pst[pc[O_EST]:] (Cao 2021 eq. (21))."""
    observer_deriv(pst, int(pc[O_EST]), x, oz, u, d, dx)


class NoEstimate:
    """τ̂_h ≡ 0 (no human-torque compensation)."""

    kernel = staticmethod(_no_estimate)

    def packed(self) -> np.ndarray:
        return np.zeros(0)


class ObserverEstimate:
    """τ̂_h from the generalized-momentum Kalman observer (Cao 2021 §2.3) instead of EMG.

    For a patient without muscles (no EMG), the observer estimates the torque the patient
    applies from the robot's own motion and command; on a robot with friction it subtracts
    the friction model (:func:`aan.observers.momentum.observer_deriv`). None of the papers
    combines Xu's law with this observer.
    """

    kernel = staticmethod(_observer_estimate)
    zdot = staticmethod(_observer_zdot)
    nz = NZ_OBS

    def __init__(self, observer: MomentumObserver | None = None):
        self.observer = observer if observer is not None else MomentumObserver()

    def __repr__(self):
        return f"ObserverEstimate({self.observer!r})"

    def packed(self) -> np.ndarray:
        return self.observer.packed()

    def initial_z(self, model_d, x_plant, z_prev):
        return self.observer.initial_z(model_d, x_plant, z_prev)


class TabulatedEstimate:
    """τ̂_h(t) from a table sampled every ``dt`` over the trial, shape (n, 2) [N m]."""

    kernel = staticmethod(_tabulated_estimate)

    def __init__(self, dt: float, table):
        self.dt = positive("estimate dt", dt)
        tab = np.asarray(table, float)
        if tab.ndim != 2 or tab.shape[1] != 2 or tab.shape[0] < 2:
            raise ConfigError(f"estimate table must have shape (n >= 2, 2), got {tab.shape}")
        if not np.all(np.isfinite(tab)):
            raise ConfigError("estimate table must be finite")
        self.table = tab

    def packed(self) -> np.ndarray:
        head = np.zeros(T_DATA)
        head[T_DT] = self.dt
        head[T_N] = self.table.shape[0]
        return np.concatenate([head, self.table[:, 0], self.table[:, 1]])


# ---------------------------------------------------------------------------
# The law
# ---------------------------------------------------------------------------
@nb.njit(cache=True, inline="always")
def deformation_update(pc, pst, t, tau_meas, tau_hat, w, phi):
    """Deformation Φ, Φ̇, Φ̈ per joint at t (written to phi[0:6] as [Φ1, Φ2, Φ̇1, Φ̇2, Φ̈1, Φ̈2]).

    The windows and shapes are in the static block ``pst``; keeps the window state in the
    scratch row w (persistent over the trial);
    ``tau_hat`` is the estimator's τ̂_h(t), used by the pointwise (paper-literal) μ only.
    """
    for k in range(6):
        phi[k] = 0.0
    nwin = int(pc[O_NWIN])
    delta = pc[O_DELTA]
    new_sample = t + 1.0 > w[W_LAST_T] + 1e-12
    if new_sample:
        w[W_LAST_T] = t + 1.0
    for j in range(2):
        if new_sample:
            w[W_SUM + j] += abs(tau_meas[j])
            w[W_CNT + j] += 1.0
        # the window of joint j containing t (windows do not overlap per joint)
        found = -1
        for k in range(nwin):
            o = S_WIN + k * WIN_W
            if int(pst[o + WF_JOINT]) == j:
                ts = pst[o + WF_T0]
                p = (pst[o + WF_N] - 1.0) * delta
                if ts <= t + 1e-12 and t < ts + p - 1e-12:
                    found = k
                    break
        if found < 0:
            continue
        o = S_WIN + found * WIN_W
        if int(w[W_WIN + j]) != found + 1:
            # entering a new window: close the previous one, set μ, latch c = gain μ τ_h(t_i)
            if w[W_CNT + j] > 0.0:
                w[W_PREV_MEAN + j] = w[W_SUM + j] / w[W_CNT + j]
            w[W_SUM + j] = 0.0
            w[W_CNT + j] = 0.0
            mode = int(pc[O_MU_MODE])
            req_prev = w[W_PREV_REQ + j]
            if mode == 0:
                mu = w[W_PREV_MEAN + j] / max(req_prev, pc[O_FLOOR]) if w[W_WIN + j] > 0.0 else 0.0
                mu = min(max(mu, 0.0), 1.0)
            elif mode == 1:
                # paper-literal μ = τ_h(t_i)/τ̂_h(t_i): unbounded where τ̂_h crosses zero
                den = tau_hat[j]
                if abs(den) < 1e-9:
                    den = 1e-9 if den >= 0.0 else -1e-9
                mu = tau_meas[j] / den
            else:
                mu = 1.0
            w[W_MU + j] = mu
            w[W_PREV_REQ + j] = pst[o + WF_REQ]
            w[W_TI + j] = pst[o + WF_T0]
            w[W_WIN + j] = found + 1.0
            w[W_C + j] = pc[O_GAIN] * mu * tau_meas[j]
        n = int(pst[o + WF_N])
        so = int(pst[o + WF_SHAPE])
        s = t - w[W_TI + j]
        c = w[W_C + j]
        h, hd, hdd = deformation_eval(pst, so, n, delta, s)
        phi[j] = c * h
        phi[2 + j] = c * hd
        phi[4 + j] = c * hdd


def make_law(estimate_kernel, row: bool = False):
    """The compiled Xu law for one τ̂_h estimator kernel (cached, so the trial kernel is reused).

    ``row=True``: a *row estimator* (one with ``row_width``), whose per-robot block follows the law's own
    parameters in the robot's row pc (at :data:`N_PC`) and whose batch-wide block is in the static block at
    pc[O_EST]; its kernel is ``est(pc, N_PC, pst, off, t, trial, x, oz, out)``. Used for patients that differ
    per robot within one batch (a cohort's muscle patients: each robot's EMG-derived activations).
    """
    return _make_law(estimate_kernel, bool(row))


@functools.lru_cache(maxsize=None)
def _make_law(estimate_kernel, row: bool):
    if row:
        @nb.njit(cache=False, inline="always")
        def xu_law_row(pc, pst, t, trial, x, oz, r, tau_meas, prof_prev, d, u, sig, pout, w):
            th = stack_array(2)
            estimate_kernel(pc, N_PC, pst, int(pc[O_EST]), t, trial, x, oz, th)
            _xu_law_body(pc, pst, t, x, r, tau_meas, d, u, sig, w, th)

        law = xu_law_row
    else:
        @nb.njit(cache=False, inline="always")
        def xu_law(pc, pst, t, trial, x, oz, r, tau_meas, prof_prev, d, u, sig, pout, w):
            th = stack_array(2)
            estimate_kernel(pst, int(pc[O_EST]), t, trial, x, oz, th)
            _xu_law_body(pc, pst, t, x, r, tau_meas, d, u, sig, w, th)

        law = xu_law
    # how a generated loop module rebuilds this law, so its loop is cached on disk (aan.sim.kernel.FACTORY_ATTR)
    law.__aan_factory__ = ("aan.controllers.xu2023:make_law", (estimate_kernel, bool(row)))
    return law


@nb.njit(cache=True, inline="always")
def _xu_law_body(pc, pst, t, x, r, tau_meas, d, u, sig, w, th):
    """The law once τ̂_h (``th``) is known, eq. (17) with the deformation (§3) and the law's signals; shared
    by both estimator paths of :func:`make_law` (inlined: the same arithmetic as one function)."""
    phi = stack_array(6)
    track = stack_array(N_TRACK)
    if pc[O_DEFORM] > 0.5:
        deformation_update(pc, pst, t, tau_meas, th, w, phi)
    else:
        for k in range(6):
            phi[k] = 0.0
    qd1 = r[0] + phi[0]
    qd2 = r[1] + phi[1]
    slotine_li(pc[O_LAM], pc[O_LAM + 1], pc[O_KD], pc[O_KD + 1], d, x, qd1, qd2, r[2] + phi[2],
               r[3] + phi[3], r[4] + phi[4], r[5] + phi[5], track)
    comp = pc[O_COMP]
    u1 = track[TRACK_TAU] - comp * th[0]
    u2 = track[TRACK_TAU + 1] - comp * th[1]
    qt1 = track[TRACK_QT]
    qt2 = track[TRACK_QT + 1]
    e1 = track[TRACK_E]
    e2 = track[TRACK_E + 1]
    u[0] = u1
    u[1] = u2
    sig[0] = qd1
    sig[1] = qd2
    sig[2] = phi[0]
    sig[3] = phi[1]
    sig[4] = qt1
    sig[5] = qt2
    sig[6] = e1
    sig[7] = e2
    sig[8] = th[0]
    sig[9] = th[1]
    sig[10] = abs(tau_meas[0])
    sig[11] = abs(tau_meas[1])
    sig[12] = abs(phi[0])
    sig[13] = abs(phi[1])
    sig[14] = abs(tau_meas[0] * phi[0])
    sig[15] = abs(tau_meas[1] * phi[1])
    sig[16] = w[W_MU]
    sig[17] = w[W_MU + 1]
    sig[18] = u1 * u1 + u2 * u2
    sig[19] = abs(qt1)
    sig[20] = abs(qt2)


# ---------------------------------------------------------------------------
# Configuration and the controller object
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class XuGains:
    """Gains of the Xu 2023 controller and its adaptation (§4–5). SI units.

    The paper gives δ = 0.01 s and β = 1 only; every other value is a documented choice.
    """

    lam: tuple = field(default=(5.0, 5.0), metadata={"unit": "1/s", "source": "choice (Λ unstated)"})
    KD0: tuple = field(default=(20.0, 20.0), metadata={"unit": "N m s/rad", "source": "choice; Fig. 7 starts near 20"})
    compensation: float = field(default=1.0, metadata={"source": "eq. (17): weight on −τ̂_h (0 = none)"})
    deformation: bool = True
    delta: float = field(default=0.01, metadata={"unit": "s", "source": "Xu 2023 §5"})
    norm: str = field(default="2", metadata={"source": "‖G‖ unstated; spectral norm"})
    compliance_gain: float = field(default=1.0, metadata={"unit": "rad/(N m) per unit of δH1",
                                                           "source": "explicit factor of eq. (10)"})
    mu_mode: str = field(default="window", metadata={"source": "μ per window (pointwise is ill-posed)"})
    mu_floor: float = field(default=1.0, metadata={"unit": "N m", "source": "choice"})
    adapt: bool = True
    tau_exp: float = field(default=0.1, metadata={"source": "eq. (22) read as a dimensionless expected change"})
    omega_nom: float = field(default=0.5, metadata={"source": "choice"})
    omega_max: float = field(default=0.9, metadata={"source": "|ω| < 1 (paper); clamp"})
    u_floor: float = field(default=0.02, metadata={"source": "floor on participation u (the law divides by it)"})
    KD_min: float = field(default=1.0, metadata={"unit": "N m s/rad", "source": "keeps K_D positive definite"})
    e_star: float = field(default=0.1, metadata={"unit": "rad", "source": "e*, maximum allowable error (unstated)"})

    def __post_init__(self):
        for name in ("lam", "KD0"):
            object.__setattr__(self, name, pair(name, getattr(self, name)))
        nonnegative("compensation", self.compensation)
        positive("delta", self.delta)
        choice("norm", self.norm, ("2", "fro", "max"))
        nonnegative("compliance_gain", self.compliance_gain)
        choice("mu_mode", self.mu_mode, tuple(MU_MODES))
        positive("mu_floor", self.mu_floor)
        positive("tau_exp", self.tau_exp)
        nonnegative("omega_nom", self.omega_nom)
        if not 0.0 < self.omega_max < 1.0:
            raise ConfigError(f"omega_max must lie in (0, 1), got {self.omega_max}")
        positive("u_floor", self.u_floor)
        positive("KD_min", self.KD_min)
        positive("e_star", self.e_star)


def gain_change_rate(u_prev, u_cur, *, tau_exp: float, omega_nom: float, u_floor: float, omega_max: float):
    """ω_i of eq. (22) with u floored and ω clamped to ±omega_max. Returns (ω, clamped)."""
    up = np.maximum(np.asarray(u_prev, float), u_floor)
    uc = np.maximum(np.asarray(u_cur, float), u_floor)
    diff = up - uc
    omega = diff / tau_exp * (uc / up) ** np.sign(diff) * omega_nom
    clipped = np.clip(omega, -omega_max, omega_max)
    return clipped, clipped != omega


def task_windows(reference, cycles: int, delta: float, samples: int = 4000):
    """Deformation windows [(joint, t_start, duration)] of a task of ``cycles`` gait cycles.

    The flexion and extension phases of each joint (two per joint, four updates per gait
    cycle, §5; :func:`aan.trajectories.deformation.phase_windows`) repeated over the task; a
    window that straddles the task's start or end is left undeformed, so Φ vanishes at
    the task boundaries.
    """
    T = reference.period
    t = np.arange(samples) * (T / samples)
    q, qd, _ = reference.joint(t)
    out = []
    for c in range(cycles):
        for w in phase_windows(q, T, delta=delta, qdot=qd):
            t0 = c * T + w.start
            if t0 + w.duration <= cycles * T + 1e-9:
                out.append((w.joint, t0, w.duration))
    return sorted(out, key=lambda x: (x[1], x[0]))


class _XuAdapter(Adapter):
    def __init__(self, ctrl, batch):
        super().__init__(ctrl, batch)
        g = ctrl.gains
        self.KD = np.tile(np.asarray(g.KD0, float), (batch, 1))
        self.omega = np.zeros((batch, 2))
        self.clamps = np.zeros(batch)
        self.req = ctrl.mean_required()
        self.base = ctrl.base_params()
        # a row estimator's per-robot block (e.g. each robot's EMG-derived activations) for each trial
        self.est = ctrl.estimate.adapter(batch) if ctrl.row_estimate else None

    def participation(self, summary) -> np.ndarray:
        """u_i = mean|τ_h| / mean|τ_req| per joint, (B, 2)."""
        return summary.get("mean", "abs_tau_h1", "abs_tau_h2") / np.maximum(self.req, 1e-12)

    def before_trial(self, i, history):
        g = self.ctrl.gains
        u_cur = np.zeros((self.batch, 2))
        if len(history) >= 1:
            u_cur = self.participation(history[-1])
        if g.adapt and len(history) >= 2:
            u_prev = self.participation(history[-2])
            omega, clamped = gain_change_rate(u_prev, u_cur, tau_exp=g.tau_exp, omega_nom=g.omega_nom,
                                              u_floor=g.u_floor, omega_max=g.omega_max)
            KD = (1.0 + omega) * self.KD
            KDc = np.maximum(KD, g.KD_min)
            self.clamps += np.any(clamped | (KDc != KD), axis=1)
            self.KD = KDc
            self.omega = omega
        pc = np.tile(self.base, (self.batch, 1))
        pc[:, O_KD:O_KD + 2] = self.KD
        rec = {"KD1": self.KD[:, 0].copy(), "KD2": self.KD[:, 1].copy(), "omega1": self.omega[:, 0].copy(),
               "omega2": self.omega[:, 1].copy(), "u1_prev": u_cur[:, 0].copy(), "u2_prev": u_cur[:, 1].copy(),
               "clamps": self.clamps.copy()}
        if self.est is not None:
            rows, est_rec = self.est.before_trial(i, history)
            pc = np.concatenate([pc, np.asarray(rows, float)], axis=1)
            rec.update(est_rec)
        return pc, rec


class XuController(Controller):
    """Trajectory deformation + AAN with feedback-gain modification (Xu 2023 §3–4).

    Parameters
    ----------
    model : robot-like object with ``packed()`` (e.g. a :class:`~aan.robots.HipKneeRobot`), or None
        The controller's model of robot + leg (M̂, Ĉ, Ĝ, f̂); a mismatch with the plant is the
        paper's model uncertainty. None: the robot's own parameters (an exact model).
    reference : a reference with ``joint(t) -> (q, q̇, q̈)`` and ``period``
        The task trajectory q_d* (the deformation windows come from it).
    required_torque : callable(t) -> (n, 2)
        τ_req, the torque the subject needs to do the task alone [N m] (for μ and u_i).
    estimate : NoEstimate | TabulatedEstimate | ObserverEstimate | MuscleEstimate | a row estimator
        Source of τ̂_h in eq. (17): the EMG-driven estimate in the paper
        (:class:`aan.patients.MuscleEstimate`); the momentum observer for a patient without EMG.
    gains : XuGains
    """

    adapter_type = _XuAdapter
    signal_names = SIGNALS

    scratch = SCRATCH

    def __init__(self, *, model=None, reference, required_torque, estimate=None, gains: XuGains | None = None,
                 cycles: int = 1):
        self.model = model
        self.reference = reference
        if not isinstance(cycles, (int, np.integer)) or cycles < 1:
            raise ConfigError(f"cycles (gait cycles per task) must be an integer >= 1, got {cycles!r}")
        self.cycles = int(cycles)
        self.required_torque = required_torque
        self.estimate = estimate if estimate is not None else NoEstimate()
        self.nz = int(getattr(self.estimate, "nz", 0))
        self.gains = gains if gains is not None else XuGains()
        self._windows = self._window_block()

    def __repr__(self):
        return f"XuController(gains={self.gains!r}, estimate={type(self.estimate).__name__})"

    def __getstate__(self):
        # what static_packed and mean_required keep is rebuilt on first use (a sweep's workers get the
        # controller without a second copy of the muscle tables)
        state = self.__dict__.copy()
        state.pop("_static_kept", None)
        state.pop("_required_kept", None)
        return state

    @property
    def row_estimate(self) -> bool:
        """True for a row estimator (per-robot block in the row, built per trial by its own adapter)."""
        return bool(getattr(self.estimate, "row_width", 0))

    @property
    def kernels(self):
        zdot = getattr(self.estimate, "zdot", None) if self.nz else None
        law = make_law(self.estimate.kernel, row=True) if self.row_estimate else make_law(self.estimate.kernel)
        return law, (zdot if zdot is not None else zdot_none)

    def initial_z(self, x_plant, z_prev, model_d):
        if not self.nz:
            return np.zeros((x_plant.shape[0], 0))
        return self.estimate.initial_z(model_d, x_plant, z_prev)

    @property
    def task_period(self) -> float:
        """Duration of one task (trial) [s]: ``cycles`` reference periods."""
        return self.cycles * self.reference.period

    def windows(self):
        """The deformation windows [(joint, t_start, duration)] of one task."""
        return task_windows(self.reference, self.cycles, self.gains.delta)

    def _window_block(self) -> np.ndarray:
        """The window table and the shapes (the static block up to the estimator's block)."""
        g = self.gains
        wins = self.windows() if g.deformation else []
        if len(wins) > MAX_WIN:
            raise ConfigError(f"the reference has {len(wins)} deformation windows; at most {MAX_WIN} are supported")
        table = np.zeros(S_SHAPES)
        shapes = []
        off = S_SHAPES
        for k, (j, t0, p) in enumerate(wins):
            shape = DeformationShape(p, g.delta, norm=g.norm)
            n = shape.n
            tt = t0 + np.arange(n) * g.delta
            req = float(np.mean(np.abs(self.required_torque(tt)[:, j])))
            row = S_WIN + k * WIN_W
            table[row + WF_JOINT] = j
            table[row + WF_T0] = t0
            table[row + WF_N] = n
            table[row + WF_SHAPE] = off
            table[row + WF_REQ] = req
            shapes.append(shape.packed())
            off += 3 * n
        self._n_windows = len(wins)
        return np.concatenate([table] + shapes)

    def static_packed(self) -> np.ndarray:
        """Windows, shapes and the estimator's block (muscle tables), shared by the batch.

        Kept while the windows and the estimator's block are the same arrays: the block holds the muscle tables
        (about 2.7 MB for a subject), and copying it cost ~2 ms of every ``simulate`` call."""
        est = self.estimate.packed()
        kept = getattr(self, "_static_kept", None)
        if kept is None or kept[0] is not self._windows or kept[1] is not est:
            kept = self._static_kept = (self._windows, est, np.concatenate([self._windows, est]))
        return kept[2]

    def base_params(self) -> np.ndarray:
        g = self.gains
        head = np.zeros(N_PC)
        head[O_LAM:O_LAM + 2] = g.lam
        head[O_KD:O_KD + 2] = g.KD0
        head[O_COMP] = g.compensation
        head[O_DEFORM] = 1.0 if g.deformation else 0.0
        head[O_GAIN] = g.compliance_gain
        head[O_FLOOR] = g.mu_floor
        head[O_MU_MODE] = MU_MODES[g.mu_mode]
        head[O_DELTA] = g.delta
        head[O_NWIN] = self._n_windows
        head[O_EST] = self._windows.shape[0]
        return head

    def mean_required(self, dt: float = 1e-3) -> np.ndarray:
        """Trial mean of |τ_req| per joint [N m] (the denominator of u_i).

        Kept for the same ``required_torque``, task period and ``dt`` (evaluating the reference's splines cost
        ~4 ms of every ``simulate`` call)."""
        key = (self.required_torque, self.task_period, float(dt))
        kept = getattr(self, "_required_kept", None)
        if kept is None or kept[0][0] is not key[0] or kept[0][1:] != key[1:]:
            t = np.arange(0.0, self.task_period + 0.5 * dt, dt)
            kept = self._required_kept = (key, np.mean(np.abs(self.required_torque(t)), axis=0))
        return kept[1].copy()


