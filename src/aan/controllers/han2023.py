r"""Han, Wang & Yu 2023: interaction-evaluation AAN for an SEA-driven arm (robot level, eqs. (21)–(33)).

Han's sign: e = q_d − q (Cao's is the opposite; the conversion happens here and
nowhere else). The sliding vector is ε = ė + λe (the text's "e = ė + λe" is a typo).

Control law, eqs. (21)–(22), with the robust term acting on ε:

.. math::
    u_r = (M+J)\ddot q_\text{ref} + C\dot q_\text{ref} + G + K(t)e + D(t)\dot e + \tau(t) + L_i\varepsilon,
    \quad \dot q_\text{ref} = \dot q_d + \lambda e,\ \ddot q_\text{ref} = \ddot q_d + \lambda\dot e .

Iterative learning, eq. (30), solved exactly for the current value (K(t) is on both
sides), with diagonal Q:

.. math:: (I + (1+\gamma_i)Q_K)\,K(t) = K(t-T) + Q_K\,\varepsilon e^T

and likewise D with ėᵀ and τ with ε; all zero in the first period (eq. (31)). With
Q = 50/10/20 the update is ~98 % the current instant's εeᵀ: an instantaneous
nonlinear gain rather than learning across operations (τ(t) acts as a gain of
≈ 0.95 on ε at γ = 0, growing toward 20 as γ → −1). The weight of the previous operation's
profile is the memory factor 1/(1 + (1+γ)Q) (:func:`memory_factor`): 0.0196 for Q = 50, so
after one operation 2 % of the profile is left. Smaller rates carry memory: the named
preset ``LEARNING_RATES["memory"]`` (the paper's rates / 100, Q = 0.5/0.1/0.2, memory
factors 0.67/0.91/0.83 at γ = 0) makes X(t) a filtered sum of the operations' targets that
converges, for a repeating target, to target/(1 + γ) (the same level the paper's rates
reach within one instant).

Interaction evaluation, eqs. (24)–(27): the handle force F = J(q)^{-T} τ_h is
projected on the reference velocity's direction and its normal; where the
reference speed vanishes (at the targets) the last defined direction is kept
(the current leg's). r_i is the trial mean of F_∥; r_i^vertical the trial mean of
|F_⊥| by default (on a round trip the normal flips, so the signed mean cancels a
constant lateral pull), or of F_⊥ (``vertical="signed"``).

Adaptation between operations: L_i = L_{i−1}(1 + η) with η from eq. (50) (eq. (29)'s
first row is a typo), γ_i = (1+ζ)(1+γ_{i−1}) − 1 with ζ from eq. (51); both clamped to
configured bounds, each clamp counted.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba as nb
import numpy as np

from .._validate import ConfigError, choice, finite, pair, positive
from ..sim.components import Adapter, Controller, zdot_none
from ..sim.layout import (D_C11, D_C12, D_C21, D_C22, D_G1, D_G2, D_KIN, D_KIN_REF, D_M11, D_M12, D_M22, K_J11,
                          K_J12, K_J21, K_J22, K_PX, K_PY, Layout)

# controller parameter layout (one row per robot)
PARAMS = Layout("han2023.params")
O_LAM = PARAMS.field("lam", unit="1/s", doc="λ")
O_J = PARAMS.field("J", unit="kg m^2", doc="motor inertia in the model (M + J), eq. (20)")
O_L = PARAMS.field("L", 2, unit="N m s/rad", doc="robust gain L_i (diagonal)")
O_LEARN = PARAMS.field("learn", doc="1.0 after the first period (eq. (31))")
O_QK = PARAMS.field("Q_K", 2, doc="learning rate of K (diagonal)")
O_QD = PARAMS.field("Q_D", 2, doc="learning rate of D (diagonal)")
O_QT = PARAMS.field("Q_tau", 2, doc="learning rate of τ (diagonal)")
O_GAMMA = PARAMS.field("gamma", doc="forgetting factor γ_i")
N_PC = PARAMS.freeze().size
# learned profile per grid sample
PROFILE = Layout("han2023.profile")
F_K = PROFILE.field("K", 4, unit="N m/rad", doc="K(t), row-major")
F_D = PROFILE.field("D", 4, unit="N m s/rad", doc="D(t), row-major")
F_TAU = PROFILE.field("tau", 2, unit="N m", doc="τ(t)")
N_PROFILE = PROFILE.freeze().size
# scratch: the last defined unit tangent of the reference path (held where the reference stops)
SCRATCH = Layout("han2023.scratch")
W_TANGENT = SCRATCH.field("tangent", 2, doc="unit tangent [t_x, t_y] of the reference path")
SCRATCH.freeze()
SIGNALS = ("e1", "e2", "eps1", "eps2", "cart_err", "F_par", "F_perp", "F_perp_abs", "u_sq",
           "K11", "K22", "D11", "D22", "tau1", "tau2")


#: Named learning-rate sets (Q_K, Q_D, Q_τ, diagonal): Han 2023 §IV, and rates that carry
#: memory across operations (the paper's / 100; see the module docstring)
LEARNING_RATES = {
    "paper": {"Q_K": (50.0, 50.0), "Q_D": (10.0, 10.0), "Q_tau": (20.0, 20.0)},
    "memory": {"Q_K": (0.5, 0.5), "Q_D": (0.1, 0.1), "Q_tau": (0.2, 0.2)},
}


def memory_factor(gamma, Q):
    """Weight of X(t − T) in the exact update of eq. (30): 1/(1 + (1+γ)Q); the current target's is Q times it."""
    return 1.0 / (1.0 + (1.0 + np.asarray(gamma, float)) * np.asarray(Q, float))


@nb.njit(cache=True, inline="always")
def _learn(prev, q, g, target):
    """Exact solution of X = X_prev + q (target − (1+g) X): X = (X_prev + q·target)/(1 + (1+g) q)."""
    return (prev + q * target) / (1.0 + (1.0 + g) * q)


@nb.njit(cache=True, inline="always")
def han_law(pc, pst, t, trial, x, oz, r, tau_meas, prof_prev, d, u, sig, pout, w):
    lam = pc[O_LAM]
    J = pc[O_J]
    e1 = r[0] - x[0]
    e2 = r[1] - x[1]
    ed1 = r[2] - x[2]
    ed2 = r[3] - x[3]
    eps1 = ed1 + lam * e1
    eps2 = ed2 + lam * e2
    vr1 = r[2] + lam * e1
    vr2 = r[3] + lam * e2
    ar1 = r[4] + lam * ed1
    ar2 = r[5] + lam * ed2
    # u_ref = (M + J) q̈_ref + C q̇_ref + G
    u1 = (d[D_M11] + J) * ar1 + d[D_M12] * ar2 + d[D_C11] * vr1 + d[D_C12] * vr2 + d[D_G1]
    u2 = d[D_M12] * ar1 + (d[D_M22] + J) * ar2 + d[D_C21] * vr1 + d[D_C22] * vr2 + d[D_G2]
    # learned impedance, eq. (30) solved exactly; zero in the first period, eq. (31)
    if pc[O_LEARN] > 0.5:
        g = pc[O_GAMMA]
        qk1 = pc[O_QK]
        qk2 = pc[O_QK + 1]
        qd1 = pc[O_QD]
        qd2 = pc[O_QD + 1]
        K11 = _learn(prof_prev[F_K], qk1, g, eps1 * e1)
        K12 = _learn(prof_prev[F_K + 1], qk1, g, eps1 * e2)
        K21 = _learn(prof_prev[F_K + 2], qk2, g, eps2 * e1)
        K22 = _learn(prof_prev[F_K + 3], qk2, g, eps2 * e2)
        D11 = _learn(prof_prev[F_D], qd1, g, eps1 * ed1)
        D12 = _learn(prof_prev[F_D + 1], qd1, g, eps1 * ed2)
        D21 = _learn(prof_prev[F_D + 2], qd2, g, eps2 * ed1)
        D22 = _learn(prof_prev[F_D + 3], qd2, g, eps2 * ed2)
        T1 = _learn(prof_prev[F_TAU], pc[O_QT], g, eps1)
        T2 = _learn(prof_prev[F_TAU + 1], pc[O_QT + 1], g, eps2)
    else:
        K11 = K12 = K21 = K22 = 0.0
        D11 = D12 = D21 = D22 = 0.0
        T1 = T2 = 0.0
    u1 += K11 * e1 + K12 * e2 + D11 * ed1 + D12 * ed2 + T1 + pc[O_L] * eps1
    u2 += K21 * e1 + K22 * e2 + D21 * ed1 + D22 * ed2 + T2 + pc[O_L + 1] * eps2
    u[0] = u1
    u[1] = u2
    pout[F_K] = K11
    pout[F_K + 1] = K12
    pout[F_K + 2] = K21
    pout[F_K + 3] = K22
    pout[F_D] = D11
    pout[F_D + 1] = D12
    pout[F_D + 2] = D21
    pout[F_D + 3] = D22
    pout[F_TAU] = T1
    pout[F_TAU + 1] = T2
    # interaction evaluation, eqs. (24)-(25), with the robot's planar kinematics (the engine fills
    # d[D_KIN:] at q and d[D_KIN_REF:] at q_d; the force split and |error| do not depend on the frame)
    J11 = d[D_KIN + K_J11]
    J12 = d[D_KIN + K_J12]
    J21 = d[D_KIN + K_J21]
    J22 = d[D_KIN + K_J22]
    det = J11 * J22 - J12 * J21
    # F = J^{-T} τ_h
    Fx = (J22 * tau_meas[0] - J21 * tau_meas[1]) / det
    Fy = (-J12 * tau_meas[0] + J11 * tau_meas[1]) / det
    # reference Cartesian velocity J(q_d) q̇_d and position error
    vx = d[D_KIN_REF + K_J11] * r[2] + d[D_KIN_REF + K_J12] * r[3]
    vy = d[D_KIN_REF + K_J21] * r[2] + d[D_KIN_REF + K_J22] * r[3]
    speed = np.sqrt(vx * vx + vy * vy)
    if speed > 1e-9:
        w[W_TANGENT] = vx / speed
        w[W_TANGENT + 1] = vy / speed
    tx = w[W_TANGENT]
    ty = w[W_TANGENT + 1]
    F_par = Fx * tx + Fy * ty
    F_perp = -Fx * ty + Fy * tx
    ex = d[D_KIN + K_PX] - d[D_KIN_REF + K_PX]
    ey = d[D_KIN + K_PY] - d[D_KIN_REF + K_PY]
    sig[0] = e1
    sig[1] = e2
    sig[2] = eps1
    sig[3] = eps2
    sig[4] = np.sqrt(ex * ex + ey * ey)
    sig[5] = F_par
    sig[6] = F_perp
    sig[7] = abs(F_perp)
    sig[8] = u1 * u1 + u2 * u2
    sig[9] = K11
    sig[10] = K22
    sig[11] = D11
    sig[12] = D22
    sig[13] = T1
    sig[14] = T2


def eta_rate(r) -> np.ndarray:
    """η of eq. (50): 0 for |r| ≤ 1, −0.2 for 1 < r ≤ 3, +0.2 for −3 ≤ r < −1, 2 for |r| > 3."""
    r = np.asarray(r, float)
    a = np.abs(r)
    # (np.where, not np.select: this runs before every operation, and select costs ~15 µs on a few values)
    return np.where(a <= 1.0, 0.0, np.where(a <= 3.0, np.where(r > 0.0, -0.2, 0.2), 2.0))


def zeta_rate(r_v) -> np.ndarray:
    """ζ of eq. (51): 0 for 0.1 ≤ |r_v| ≤ 0.5, −0.2 above 0.5, +0.2 below 0.1."""
    a = np.abs(np.asarray(r_v, float))
    return np.where(a > 0.5, -0.2, np.where(a < 0.1, 0.2, 0.0))


@dataclass(frozen=True)
class HanGains:
    """Gains of Han 2023 §IV (λ, L₀, Q_K, Q_D, Q_τ) and the adaptation bounds.

    The learning rates default to the paper's; :meth:`with_rates` takes a named set of
    :data:`LEARNING_RATES` (``"memory"``: rates that carry the profile across operations).
    The paper gives no bounds on L or γ; the defaults here (L ∈ [0.5, 3], γ ∈
    [−0.5, 0.99]) are the independent simulation's stable set for a heavy passive
    patient; the scenarios replace them by bounds derived from the linearized closed
    loop (:func:`derive_bounds`).
    """

    lam: float = field(default=10.0, metadata={"unit": "1/s", "source": "Han 2023 §IV"})
    L0: tuple = field(default=(2.0, 2.0), metadata={"unit": "N m s/rad", "source": "Han 2023 §IV"})
    Q_K: tuple = field(default=(50.0, 50.0), metadata={"source": "Han 2023 §IV"})
    Q_D: tuple = field(default=(10.0, 10.0), metadata={"source": "Han 2023 §IV"})
    Q_tau: tuple = field(default=(20.0, 20.0), metadata={"source": "Han 2023 §IV"})
    gamma0: float = field(default=0.0, metadata={"source": "not given; 0 worked in an independent simulation"})
    L_bounds: tuple = (0.5, 3.0)
    gamma_bounds: tuple = (-0.5, 0.99)
    vertical: str = "abs"

    def __post_init__(self):
        positive("lam", self.lam)
        for name in ("L0", "Q_K", "Q_D", "Q_tau"):
            object.__setattr__(self, name, pair(name, getattr(self, name)))
        finite("gamma0", self.gamma0)
        lo, hi = (float(b) for b in self.L_bounds)
        if not 0 < lo <= hi:
            raise ConfigError(f"L_bounds must satisfy 0 < lo <= hi, got {self.L_bounds}")
        glo, ghi = (float(b) for b in self.gamma_bounds)
        if not -1 < glo <= ghi < 1:
            raise ConfigError(f"gamma_bounds must lie in (-1, 1) with lo <= hi, got {self.gamma_bounds}")
        if not glo <= self.gamma0 <= ghi:
            raise ConfigError(f"gamma0 ({self.gamma0}) must lie within gamma_bounds {self.gamma_bounds}")
        choice("vertical", self.vertical, ("abs", "signed"))

    @classmethod
    def with_rates(cls, rates: str, **kwargs) -> "HanGains":
        """Gains with the learning rates of ``LEARNING_RATES[rates]`` (``"paper"`` or ``"memory"``)."""
        choice("learning_rates", rates, tuple(LEARNING_RATES))
        clash = sorted(set(kwargs) & {"Q_K", "Q_D", "Q_tau"})
        if clash:
            raise ConfigError(f"{clash[0]}: give either learning_rates={rates!r} or explicit rates, not both")
        return cls(**LEARNING_RATES[rates], **kwargs)


class _HanAdapter(Adapter):
    def __init__(self, ctrl, batch):
        super().__init__(ctrl, batch)
        g = ctrl.gains
        L0 = np.tile(np.asarray(g.L0, float), (batch, 1))
        # operation 1 runs with L0: within the bounds like every later L (a clamp is counted)
        self.L = np.clip(L0, *g.L_bounds)
        self.eta = np.zeros(batch)  # η_i of eq. (28) (cumulative)
        self.gamma = np.full(batch, g.gamma0)
        self.clamps_L = np.any(self.L != L0, axis=1).astype(float)
        self.clamps_gamma = np.zeros(batch)

    def before_trial(self, i, history):
        g = self.ctrl.gains
        r_t = np.zeros(self.batch)
        r_v = np.zeros(self.batch)
        if i > 0:
            s = history[-1]
            r_t = s.get("mean", "F_par")[:, 0]
            r_v = s.get("mean", "F_perp_abs" if g.vertical == "abs" else "F_perp")[:, 0]
            L = self.L * (1.0 + eta_rate(r_t))[:, None]
            Lc = np.clip(L, *g.L_bounds)
            self.clamps_L += np.any(Lc != L, axis=1)
            self.L = Lc
            L0 = np.asarray(g.L0)
            self.eta = self.L[:, 0] / L0[0] - 1.0
            gam = (1.0 + zeta_rate(r_v)) * (1.0 + self.gamma) - 1.0
            gc = np.clip(gam, *g.gamma_bounds)
            self.clamps_gamma += gc != gam
            self.gamma = gc
        pc = np.tile(self.ctrl.base_params(), (self.batch, 1))
        pc[:, O_L:O_L + 2] = self.L
        pc[:, O_GAMMA] = self.gamma
        pc[:, O_LEARN] = 1.0 if i > 0 else 0.0
        return pc, {"L1": self.L[:, 0].copy(), "L2": self.L[:, 1].copy(), "gamma": self.gamma.copy(),
                    "eta": self.eta.copy(), "r_tangential_prev": r_t, "r_vertical_prev": r_v,
                    "clamps_L": self.clamps_L.copy(), "clamps_gamma": self.clamps_gamma.copy()}


class HanController(Controller):
    """Robot-level AAN controller of Han 2023 (eqs. (21)–(33)) for an SEA-driven arm.

    Parameters
    ----------
    gains : HanGains
    model : packed-parameter object of the robot's kind (``.packed()``), or None
        The controller's model of the links; default (None) the robot's own parameters. The Han
        scenarios pass Han's Table I links (:data:`aan.robots.sea.HAN_LINKS`), which do not know the
        subject's hand mass.
    J : float
        Motor inertia in the reduced model (M + J), eq. (20) [kg m²].
    """

    n_profile = N_PROFILE
    adapter_type = _HanAdapter
    kernels = (han_law, zdot_none)
    signal_names = SIGNALS
    needs = frozenset({"kinematics"})
    scratch = SCRATCH

    def __init__(self, *, gains: HanGains | None = None, model=None, J: float = 0.1562):
        self.gains = gains if gains is not None else HanGains()
        self.model = model
        self.J = positive("J", J)

    def __repr__(self):
        return f"HanController(gains={self.gains!r})"

    def result_meta(self) -> dict:
        """What the metrics must know of this controller (copied into ``SimulationResult.meta``): the
        r^vertical reading of eq. (27), so that the reported factor is the one the adapter used."""
        return {"vertical": self.gains.vertical}

    def base_params(self) -> np.ndarray:
        g = self.gains
        pc = np.zeros(N_PC)
        pc[O_LAM] = g.lam
        pc[O_J] = self.J
        pc[O_L:O_L + 2] = g.L0
        pc[O_QK:O_QK + 2] = g.Q_K
        pc[O_QD:O_QD + 2] = g.Q_D
        pc[O_QT:O_QT + 2] = g.Q_tau
        pc[O_GAMMA] = g.gamma0
        return pc


def tau_gain(gamma: float, Q_tau) -> float:
    """Effective gain of the learned τ(t) on ε when τ(t−T) ≈ 0: max_j Q_j / (1 + (1 + γ) Q_j)."""
    q = np.asarray(Q_tau, float)
    return float(np.max(q / (1.0 + (1.0 + gamma) * q)))


def stability_scan(robot, patient, reference, controller: "HanController", L_values, *, t: float | None = None):
    """Largest real part of the linearized closed loop's eigenvalues for each robust gain L (both joints).

    Learning is off, so L stands for the effective gain L + τ-gain of the learned term.
    The loop is linearized on the reference at ``t`` (default: a quarter period, mid-path of
    the first leg) with the SEA springs at the robot state (the Jacobian does not depend on
    the spring preload: the SEA is linear).
    """
    from ..sim.linearize import closed_loop_rhs, max_real_eigenvalue

    t = reference.period / 4 if t is None else float(t)
    q, qd, _ = reference.joint([t])
    x = np.r_[q[0], qd[0], q[0], qd[0]]
    out = []
    for L in L_values:
        pc = controller.base_params()
        pc[O_L:O_L + 2] = L
        pc[O_LEARN] = 0.0
        out.append(max_real_eigenvalue(closed_loop_rhs(robot, patient, reference, controller, pc), t, x))
    return np.asarray(out)


def derive_bounds(robot, patient, reference, controller: "HanController", *, margin: float = 1.0,
                  gamma_floor: float = -0.5, L_floor_fraction: float = 0.25,
                  L_grid=np.linspace(0.05, 12.0, 240)):
    """Adaptation bounds from the linearized loop (the paper gives none).

    * ``L_eff_max``: the largest effective gain on a grid whose loop has all eigenvalues'
      real parts below −``margin`` [1/s] (and every smaller grid gain too);
    * γ ∈ [``gamma_floor``, 0.99]: ``gamma_floor`` is a documented choice; it fixes the
      largest τ-gain Q_τ/(1 + (1 + γ)Q_τ);
    * L ∈ [L_floor_fraction · L₀, L_eff_max − τ-gain(γ_floor)].

    Returns a dict with the bounds and the scan (for the report).
    """
    L_grid = np.asarray(L_grid, float)
    re = stability_scan(robot, patient, reference, controller, L_grid)
    ok = re < -margin
    if not ok[0]:
        raise ConfigError(f"the linearized loop is not stable with margin {margin} 1/s even at L = {L_grid[0]}: "
                          f"largest real part {re[0]:.2f} 1/s (check k_fast and the human model)")
    last = int(np.argmin(ok)) - 1 if not ok.all() else len(L_grid) - 1
    L_eff_max = float(L_grid[last])
    g = controller.gains
    L_max = L_eff_max - tau_gain(gamma_floor, g.Q_tau)
    L_min = L_floor_fraction * float(min(g.L0))
    if L_max <= L_min:
        raise ConfigError(f"no stable range of L: L_eff_max {L_eff_max:.2f} − τ-gain at γ = {gamma_floor} "
                          f"leaves {L_max:.2f} <= floor {L_min:.2f}")
    return {"L_bounds": (L_min, L_max), "gamma_bounds": (gamma_floor, 0.99), "L_eff_max": L_eff_max,
            "margin": margin, "L_grid": L_grid, "max_real": re}
