r"""Joint torques of the EMG-driven musculoskeletal model (Xu et al. 2023, eqs. (2)-(5)).

.. math::
    \tau_j = \sum_{m=1}^{M} F_{mt,m}\,\bigl(-\partial l_{mt,m}/\partial q_j\bigr),
    \qquad j \in \{\text{hip flexion}, \text{knee flexion}\},

over *all* muscles, positive = flexion. A muscle that shortens as the joint flexes
(r = ∂l/∂q < 0) adds flexion torque, one that lengthens adds extension torque, so the
sum is eq. (5)'s |Σ τ_agonist| − |Σ τ_antagonist| without fixed agonist/antagonist
lists (which change sign with posture for some muscles). The printed eq. (5) writes
τ_i = F r with the moment arm's sign left implicit; here the sign is explicit.

Because the tendon is rigid and v_max does not depend on activation
(:mod:`aan.musculo.hill`), the force is affine in activation at a fixed state:
τ = B(q, q̇) a + τ_p(q, q̇), with B [N m] the torque per unit activation (∝ α) and
τ_p the passive torque. :meth:`MuscleModel.torque_matrix` returns both;
:meth:`MuscleModel.activations_for_torque` (static optimisation, for virtual
subjects) and :class:`aan.musculo.calibration.EMGTorqueEstimator` (eq. (6)) use it.

Passive torque (``passive``)
----------------------------
* ``"fibre"``: the fibres' passive elements F_pe of eq. (2), scaled by α as printed:
  τ_p = α Σ F_pe (−∂l/∂q). With rigid tendons these are 16-28× the measured passive
  hip moments at hip flexion with the knee straight (see :mod:`aan.musculo.passive`).
* ``"joint"``: the fibres' F_pe are off and the passive moment of all passive
  structures is the measured one of Riener & Edrich 1999
  (:func:`aan.musculo.passive.riener_edrich_1999`), times ``passive_scale``, not
  scaled by α (it is not a muscle force).
* ``"none"``: no passive torque.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from scipy.optimize import lsq_linear

from .._validate import ConfigError, choice, finite, positive
from ..sim._stack import stack_array
from ..sim.layout import Layout
from .channels import CHANNELS, channel_matrix
from .geometry import (MAX_GEOMETRY_MUSCLES, MuscleGeometry, geometry_eval, geometry_eval_split,
                       load_geometry)
from .hill import _TINY, mtu_force_parts
from .parameters import MuscleParameters
from .passive import nb_riener_edrich_1999, riener_edrich_1999

__all__ = ["MuscleModel", "muscle_torque", "MUSCLE_HEADER", "MUSCLE_STRIDE", "PASSIVE_MODES"]

#: Header and per-muscle row of :meth:`MuscleModel.packed_muscles`.
HEADER = Layout("musculo.muscles_header")
H_M = HEADER.field("n_muscles")
H_GAMMA = HEADER.field("gamma", doc="γ of the force-length curve (Thelen 2003)")
H_KPE = HEADER.field("k_pe", doc="passive exponential shape")
H_EPS0 = HEADER.field("eps0", doc="passive strain at F0")
H_AF = HEADER.field("A_f", doc="force-velocity shape")
H_FLEN = HEADER.field("f_len", doc="maximum lengthening force / F0")
H_PASSIVE = HEADER.field("passive_mode", doc="index in PASSIVE_MODES")
H_PASSIVE_SCALE = HEADER.field("passive_scale", doc="weight of the joint passive moment (mode 'joint')")
MUSCLE_HEADER = HEADER.freeze().size
ROW = Layout("musculo.muscle_row")
R_F0 = ROW.field("F0", unit="N")
R_L0 = ROW.field("l0", unit="m")
R_LTS = ROW.field("l_ts", unit="m")
R_H = ROW.field("h", unit="m", doc="l0 sin φ0")
R_VMAX = ROW.field("v_max", unit="m/s")
R_PHI0 = ROW.field("phi0", unit="rad")
MUSCLE_STRIDE = ROW.freeze().size
#: Passive-torque modes and their codes in the packed header (``H_PASSIVE``).
PASSIVE_MODES = ("fibre", "joint", "none")


@nb.njit(cache=True, inline="always")
def muscle_torque(pg, pm, q_hip, q_knee, qd_hip, qd_knee, act, alpha, tau_out, l_scr, r_scr):
    """Hip and knee flexion torques [N m] of all muscles; compiled, no allocation.

    Parameters
    ----------
    pg : (P,) float64
        Packed geometry (:meth:`MuscleGeometry.packed`, see :func:`geometry_eval`; its table's stride is
        :func:`aan.musculo.geometry.packed_stride`).
    pm : (Q,) float64
        Packed muscles (:meth:`MuscleModel.packed_muscles`): header
        ``[M, γ, k_PE, ε0, A_f, f_len, passive mode, passive scale]`` (``MUSCLE_HEADER`` = 8;
        mode = index in :data:`PASSIVE_MODES`), then the parameters as columns over the muscles
        (structure of arrays): parameter f of muscle m at ``8 + f M + m``, f in the order
        ``[F0 [N], l0 [m], l_ts [m], h = l0 sin φ0 [m], v_max [m/s], φ0 [rad]]`` (:data:`ROW`).
    q_hip, q_knee, qd_hip, qd_knee : float
        Joint angles [rad] and velocities [rad/s], flexion positive.
    act : (M,) float64
        Muscle activations (not clipped; ≥ 0 expected).
    alpha : float
        Scale factor α of eq. (2) (the muscle forces; not the joint passive moment of mode 1).
    tau_out : (2,) float64
        Written: [τ_hip, τ_knee] [N m], flexion positive.
    l_scr : (M,) float64, r_scr : (2 M,) float64
        Scratch for the geometry (overwritten: l_mt [m], moment arms [m], hip then knee:
        :func:`aan.musculo.geometry.geometry_eval_split`).

    Notes
    -----
    Each muscle's force is the arithmetic of :func:`aan.musculo.hill.nb_mtu_force_parts`, operation for
    operation (so the same number, bit for bit; tested), written as three passes over the muscles so that
    the compiler can vectorise two of them:

    1. the fibre state, f_V and the exponent of f_L, branch-free (each branch's value is computed and the
       right one selected), over parameter columns;
    2. the exponentials (``exp``, and ``expm1`` for the fibres' passive force), one call per muscle: no
       vector ``exp`` is available to numba (it has had no SVML since 0.62);
    3. the forces, then the two torque sums in muscle order (a sequential sum, as before).

    The first pass vectorises only where the compiled caller uses ``error_model="numpy"``, as the
    simulator's trial loops do: with numba's default error model every division checks for a zero divisor.
    """
    geometry_eval_split(pg, q_hip, q_knee, l_scr, r_scr)
    M = int(pm[H_M])
    Mu = np.uint64(M)  # unsigned indices: no negative-index wraparound, so the loops vectorise
    gamma = pm[H_GAMMA]
    k_pe = pm[H_KPE]
    eps0 = pm[H_EPS0]
    A_f = pm[H_AF]
    f_len = pm[H_FLEN]
    mode = int(pm[H_PASSIVE])
    # f_V's lengthening constant, as nb_force_velocity computes it (c f_len ṽ = (c f_len) ṽ)
    c_len = (2.0 + 2.0 / A_f) / (f_len - 1.0)
    c_len_f = c_len * f_len
    o_f0 = np.uint64(MUSCLE_HEADER + R_F0 * M)
    o_l0 = np.uint64(MUSCLE_HEADER + R_L0 * M)
    o_lts = np.uint64(MUSCLE_HEADER + R_LTS * M)
    o_h = np.uint64(MUSCLE_HEADER + R_H * M)
    o_vmax = np.uint64(MUSCLE_HEADER + R_VMAX * M)
    e_act = stack_array(MAX_GEOMETRY_MUSCLES)  # exponent of f_L, then f_L, then the force
    f_vel = stack_array(MAX_GEOMETRY_MUSCLES)
    cos_p = stack_array(MAX_GEOMETRY_MUSCLES)
    l_nrm = stack_array(MAX_GEOMETRY_MUSCLES)
    for m in range(Mu):  # 1. fibre state (nb_fibre), f_V (nb_force_velocity), f_L's exponent
        x = l_scr[m] - pm[o_lts + m]
        x = 0.0 if x < 0.0 else x
        h = pm[o_h + m]
        lm = math.sqrt(x * x + h * h)
        tiny = lm < _TINY
        c = 0.0 if tiny else x / lm
        vm = 0.0 if tiny else c * (r_scr[m] * qd_hip + r_scr[Mu + m] * qd_knee)
        lm = _TINY if tiny else lm
        ln = lm / pm[o_l0 + m]
        d = ln - 1.0
        e_act[m] = -d * d / gamma
        v = vm / pm[o_vmax + m]
        shorten = (1.0 + v) / (1.0 - v / A_f)
        lengthen = (1.0 + c_len_f * v) / (1.0 + c_len * v)
        f_vel[m] = 0.0 if v <= -1.0 else (shorten if v <= 0.0 else lengthen)
        cos_p[m] = c
        l_nrm[m] = ln
    for m in range(Mu):  # 2. the exponentials (scalar calls)
        e_act[m] = math.exp(e_act[m])
    if mode == 0:
        # F = α (a F_a + F_p), F_p = F0 f_PE c (nb_passive_force_length)
        den = math.expm1(k_pe)
        for m in range(Mu):
            ln = l_nrm[m]
            f_pe = 0.0 if ln <= 1.0 else math.expm1(k_pe * (ln - 1.0) / eps0) / den
            fa = pm[o_f0 + m] * e_act[m] * f_vel[m] * cos_p[m]
            fp = pm[o_f0 + m] * f_pe * cos_p[m]
            e_act[m] = alpha * (act[m] * fa + 1.0 * fp)
    else:
        # no fibre passive force: skip its exponentials (F = α (a F_a + 0 · F_p), the same number)
        for m in range(Mu):  # 3. the forces
            fa = pm[o_f0 + m] * e_act[m] * f_vel[m] * cos_p[m]
            e_act[m] = alpha * (act[m] * fa + 0.0)
    t0 = 0.0
    t1 = 0.0
    for m in range(Mu):  # the sums, in muscle order
        t0 -= e_act[m] * r_scr[m]
        t1 -= e_act[m] * r_scr[Mu + m]
    if mode == 1:
        mh, mk = nb_riener_edrich_1999(q_hip, q_knee, 0.0)
        t0 += pm[H_PASSIVE_SCALE] * mh
        t1 += pm[H_PASSIVE_SCALE] * mk
    tau_out[0] = t0
    tau_out[1] = t1


def _joint_array(name, x):
    a = np.asarray(x, float)
    if a.ndim == 1 and a.shape == (2,):
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != 2:
        raise ConfigError(f"{name} must have shape (T, 2), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"{name} must be finite")
    return a


class MuscleModel:
    """The EMG-driven torque model: MyoLeg geometry + Hill muscles + EMG channel map.

    Parameters
    ----------
    geometry : MuscleGeometry, optional
        Default :func:`load_geometry()` (disk cache or MuJoCo).
    parameters : MuscleParameters, optional
        Default :meth:`MuscleParameters.default` for the geometry's muscles.
    channels : tuple of str
        EMG channel names (default :data:`CHANNELS`, the paper's 9 electrodes).
    passive : {"fibre", "joint", "none"}
        Passive torque model (module docstring); default ``"fibre"`` (eq. (2) as printed).
    passive_scale : float
        Factor on the ``"joint"`` passive moment (a subject stiffer or laxer than the
        published mean); ignored otherwise.
    """

    def __init__(self, geometry: MuscleGeometry | None = None, parameters: MuscleParameters | None = None,
                 channels=CHANNELS, passive: str = "fibre", passive_scale: float = 1.0):
        self.geometry = load_geometry() if geometry is None else geometry
        if not isinstance(self.geometry, MuscleGeometry):
            raise ConfigError(f"geometry must be a MuscleGeometry, got {type(self.geometry).__name__}")
        self.parameters = (MuscleParameters.default(self.geometry.muscles) if parameters is None
                           else parameters)
        if not isinstance(self.parameters, MuscleParameters):
            raise ConfigError(f"parameters must be MuscleParameters, got {type(self.parameters).__name__}")
        if self.parameters.names != self.geometry.muscles:
            raise ConfigError(f"parameters.names {self.parameters.names} differ from the geometry's "
                              f"muscles {self.geometry.muscles}")
        self.channels = tuple(channels)
        self.channel_map = channel_matrix(self.muscles, self.channels)
        self.passive = choice("passive", passive, PASSIVE_MODES)
        self.passive_scale = positive("passive_scale", passive_scale)

    def __repr__(self):
        return (f"MuscleModel(muscles={len(self.muscles)}, channels={len(self.channels)}, grid={self.geometry.grid}, "
                f"passive={self.passive!r})")

    @property
    def muscles(self) -> tuple:
        return self.geometry.muscles

    @property
    def n_muscles(self) -> int:
        return len(self.muscles)

    @property
    def n_channels(self) -> int:
        return len(self.channels)

    # ------------------------------------------------------------------ packing
    def packed_geometry(self) -> np.ndarray:
        """Packed geometry for :func:`geometry_eval` / :func:`muscle_torque`."""
        return self.geometry.packed()

    def packed_muscles(self) -> np.ndarray:
        """Packed Hill parameters for :func:`muscle_torque`: the header, then one column of M values per
        parameter of :data:`ROW` (structure of arrays; layout in :func:`muscle_torque`'s docstring)."""
        p, k = self.parameters, self.parameters.constants
        out = np.zeros(MUSCLE_HEADER + MUSCLE_STRIDE * p.n_muscles)
        for o, v in ((H_M, p.n_muscles), (H_GAMMA, k.gamma), (H_KPE, k.k_pe), (H_EPS0, k.eps0), (H_AF, k.A_f),
                     (H_FLEN, k.f_len), (H_PASSIVE, PASSIVE_MODES.index(self.passive)),
                     (H_PASSIVE_SCALE, self.passive_scale)):
            out[o] = v
        cols = np.zeros((MUSCLE_STRIDE, p.n_muscles))  # structure of arrays: one column per parameter
        for o, v in ((R_F0, p.F0), (R_L0, p.l0), (R_LTS, p.l_ts), (R_H, p.thickness), (R_VMAX, p.vmax),
                     (R_PHI0, p.phi0)):
            cols[o] = v
        out[MUSCLE_HEADER:] = cols.ravel()
        return out

    # ------------------------------------------------------------------ numpy API
    def muscle_activations(self, act) -> np.ndarray:
        """Muscle activations (T, M) from (T, M) muscle or (T, C) channel activations."""
        a = np.asarray(act, float)
        if a.ndim == 1:
            a = a[None, :]
        if a.ndim != 2 or a.shape[1] not in (self.n_muscles, self.n_channels):
            raise ConfigError(f"activations must have shape (T, {self.n_muscles}) (muscles) or "
                              f"(T, {self.n_channels}) (channels {self.channels}), got {np.shape(act)}")
        if not np.all(np.isfinite(a)):
            raise ConfigError("activations must be finite")
        if np.any(a < 0):
            raise ConfigError(f"activations must be >= 0, got min {a.min()!r}")
        if a.shape[1] == self.n_channels and self.n_channels != self.n_muscles:
            a = a @ self.channel_map.T
        return a

    def state(self, q, qd):
        """Geometry along a trajectory: l_mt (T, M) [m], r (T, M, 2) [m], l̇_mt (T, M) [m/s]."""
        q, qd = _joint_array("q", q), _joint_array("qd", qd)
        if q.shape != qd.shape:
            raise ConfigError(f"q and qd must have the same shape, got {q.shape} and {qd.shape}")
        l, r = self.geometry.evaluate(q[:, 0], q[:, 1])
        ldot = r[..., 0] * qd[:, 0:1] + r[..., 1] * qd[:, 1:2]
        return l, r, ldot

    def joint_passive_torque(self, q) -> np.ndarray:
        """The passive moment not carried by the fibres (T, 2) [N m]: Riener & Edrich 1999 × ``passive_scale``
        for ``passive="joint"``, zero otherwise. It does not scale with α."""
        q = _joint_array("q", q)
        if self.passive != "joint":
            return np.zeros_like(q)
        return self.passive_scale * riener_edrich_1999(q)

    def torque_matrix(self, q, qd, alpha: float = 1.0):
        """Affine torque model τ = B a + τ_p at each sample.

        Parameters
        ----------
        q, qd : (T, 2)
            Joint angles [rad] and velocities [rad/s], [hip, knee], flexion positive.
        alpha : float
            Scale factor α of eq. (2) (multiplies B and the fibres' passive torque).

        Returns
        -------
        B : (T, 2, M) [N m]
            Joint torque per unit muscle activation.
        tau_p : (T, 2) [N m]
            Passive joint torque (a = 0): α × the fibres' (``passive="fibre"``) or
            :meth:`joint_passive_torque` (``"joint"``).
        """
        alpha = finite("alpha", alpha)
        l, r, ldot = self.state(q, qd)
        fa, fp = mtu_force_parts(l, ldot, self.parameters)
        B = -alpha * np.moveaxis(r, 2, 1) * fa[:, None, :]
        if self.passive == "fibre":
            tau_p = -alpha * np.einsum("tmj,tm->tj", r, fp)
        else:
            tau_p = self.joint_passive_torque(q)
        return B, tau_p

    def muscle_forces(self, q, qd, act, alpha: float = 1.0) -> np.ndarray:
        """F_mt (T, M) [N] of eq. (2) (F_pe only with ``passive="fibre"``)."""
        alpha = finite("alpha", alpha)
        a = self.muscle_activations(act)
        l, r, ldot = self.state(q, qd)
        if a.shape[0] != l.shape[0]:
            raise ConfigError(f"activations have {a.shape[0]} samples, q has {l.shape[0]}")
        fa, fp = mtu_force_parts(l, ldot, self.parameters)
        return alpha * (a * fa + (fp if self.passive == "fibre" else 0.0))

    def torque(self, q, qd, act, alpha: float = 1.0) -> np.ndarray:
        """Hip and knee flexion torques (T, 2) [N m] (eq. (5) over all muscles).

        Parameters
        ----------
        q, qd : (T, 2)
            Joint angles [rad] and velocities [rad/s].
        act : (T, M) or (T, C)
            Muscle activations, or channel activations mapped by :attr:`channel_map`.
        alpha : float
            Scale factor α of eq. (2).
        """
        B, tau_p = self.torque_matrix(q, qd, alpha)
        a = self.muscle_activations(act)
        if a.shape[0] != B.shape[0]:
            raise ConfigError(f"activations have {a.shape[0]} samples, q has {B.shape[0]}")
        return np.einsum("tjm,tm->tj", B, a) + tau_p

    def activations_for_torque(self, q, qd, tau_target, *, alpha: float = 1.0, level: str = "muscle",
                               residual_weight: float = 1e4, upper: float = 1.0, method: str = "dual"):
        r"""Static optimisation: activations that produce ``tau_target`` with least Σ a².

        Per sample, :math:`\min_{0 \le a \le u} \sum a^2 + w \lVert B a + \tau_p - \tau^* \rVert^2`
        (a strictly convex QP; B, τ_p from :meth:`torque_matrix`).

        ``method="bvls"`` solves each sample as the bounded least-squares problem
        :math:`[\sqrt w B;\ I]\, a \approx [\sqrt w (\tau^* - \tau_p);\ 0]` with
        ``scipy.optimize.lsq_linear(method="bvls")`` (~0.2-0.4 ms per sample).
        ``method="dual"`` (default) solves the same QP through its 2-D dual,
        :math:`\min_\lambda \lVert\lambda\rVert^2/(2w) + \sum_m \psi(B_m^\top\lambda) - b^\top\lambda`,
        :math:`a = \Pi_{[0,u]}(B^\top\lambda)`, by a semismooth Newton iteration with
        exact line search, vectorised over samples (the dual is a piecewise-quadratic,
        strongly convex function of 2 variables; T = 10⁴ samples take ~0.5 s against
        ~2-4 s for bvls); samples that do not converge in 60 iterations fall back to
        bvls. For reachable targets both give the same activations (tested to 1e-7);
        for unreachable ones (saturation: the residual term dominates Σ a² and the
        minimiser is nearly degenerate) the dual's objective is not larger than bvls's
        and it satisfies the KKT conditions (tested). Check the returned torque when
        targets may be out of reach.

        Parameters
        ----------
        q, qd, tau_target : (T, 2)
            Joint angles [rad], velocities [rad/s], target torques [N m].
        alpha : float
            Scale factor α of eq. (2).
        level : {"muscle", "channel"}
            Optimise the M muscle activations, or the C channel activations (muscle
            activations constrained to ``channel_map @ a_channel``).
        residual_weight : float
            w [1/(N m)²]; large values enforce the torque.
        upper : float
            Upper activation bound (1 = maximal activation).
        method : {"dual", "bvls"}

        Returns
        -------
        a : (T, M) or (T, C)
        """
        level = choice("level", level, ("muscle", "channel"))
        method = choice("method", method, ("dual", "bvls"))
        w = positive("residual_weight", residual_weight)
        upper = positive("upper", upper)
        tau_target = _joint_array("tau_target", tau_target)
        B, tau_p = self.torque_matrix(q, qd, alpha)
        if tau_target.shape[0] != B.shape[0]:
            raise ConfigError(f"tau_target has {tau_target.shape[0]} samples, q has {B.shape[0]}")
        if level == "channel":
            B = B @ self.channel_map
        b = tau_target - tau_p
        if method == "dual":
            a, todo = _box_qp_dual(B, b, w, upper)
        else:
            a, todo = np.zeros((B.shape[0], B.shape[2])), np.arange(B.shape[0])
        if todo.size:
            a[todo] = _box_qp_bvls(B[todo], b[todo], w, upper)
        return np.clip(a, 0.0, upper)


def _box_qp_bvls(B, b, w, upper):
    """min Σa² + w|B a − b|², 0 ≤ a ≤ upper, per sample, by lsq_linear(bvls)."""
    T, _, n = B.shape
    sw = np.sqrt(w)
    lhs = np.zeros((2 + n, n))
    lhs[2:] = np.eye(n)
    rhs = np.zeros(2 + n)
    a = np.empty((T, n))
    for t in range(T):
        lhs[:2] = sw * B[t]
        rhs[:2] = sw * b[t]
        a[t] = lsq_linear(lhs, rhs, bounds=(0.0, upper), method="bvls").x
    return a


def _box_qp_dual(B, b, w, upper, iters=60, tol=1e-8):
    """Same QP via its dual in λ ∈ R², vectorised semismooth Newton with exact line search.

    The dual φ(λ) = |λ|²/(2w) + Σ_m ψ(B_mᵀλ) − bᵀλ, ψ(s) = ∫Π_[0,u](s) ds, is strongly
    convex and piecewise quadratic; its gradient F(λ) = λ/w + B Π(Bᵀλ) − b is
    piecewise linear. Each iteration takes the Newton direction of the current piece
    and the exact minimiser of φ along it (the 1-D derivative is piecewise linear
    with kinks where a muscle enters or leaves its bounds).
    Returns (a (T, n), indices of samples that did not converge).
    """
    T, _, n = B.shape
    eye = np.eye(2)
    scale = 1.0 + np.abs(b).max(axis=1)
    lam = np.linalg.solve(np.einsum("tim,tjm->tij", B, B) + eye / w, b[..., None])[..., 0]
    for _ in range(iters):
        s = np.einsum("tjm,tj->tm", B, lam)
        a = np.clip(s, 0.0, upper)
        F = lam / w + np.einsum("tjm,tm->tj", B, a) - b
        act = np.abs(F).max(axis=1) > tol * scale
        if not act.any():
            break
        idx = np.flatnonzero(act)
        Bi, si, li, bi = B[idx], s[idx], lam[idx], b[idx]
        free = ((si > 0.0) & (si < upper)).astype(float)
        J = np.einsum("tim,tm,tjm->tij", Bi, free, Bi) + eye / w
        d = -np.linalg.solve(J, F[idx][..., None])[..., 0]
        lam[idx] = li + _exact_step(Bi, bi, li, si, d, w, upper)[:, None] * d
    s = np.einsum("tjm,tj->tm", B, lam)
    a = np.clip(s, 0.0, upper)
    F = lam / w + np.einsum("tjm,tm->tj", B, a) - b
    done = np.abs(F).max(axis=1) <= tol * scale
    return a, np.flatnonzero(~done)


def _exact_step(B, b, lam, s, d, w, upper):
    """argmin_t≥0 φ(λ + t d) for each sample (g(t) = dφ/dt is piecewise linear, increasing)."""
    c = np.einsum("tjm,tj->tm", B, d)
    with np.errstate(divide="ignore", invalid="ignore"):
        kinks = np.concatenate([-s / c, (upper - s) / c], axis=1)
    kinks[~np.isfinite(kinks) | (kinks <= 0.0)] = np.inf
    kinks.sort(axis=1)
    last = np.where(np.isfinite(kinks), kinks, 0.0).max(axis=1)
    pts = np.concatenate([np.zeros((len(s), 1)), kinks, (last + 2.0)[:, None]], axis=1)
    pts = np.where(np.isfinite(pts), pts, (last + 1.0)[:, None])
    dd = np.einsum("tj,tj->t", d, d) / w
    base = np.einsum("tj,tj->t", d, lam) / w - np.einsum("tj,tj->t", b, d)
    proj = np.clip(s[:, None, :] + pts[..., None] * c[:, None, :], 0.0, upper)
    g = base[:, None] + pts * dd[:, None] + np.einsum("tm,tkm->tk", c, proj)
    pos = g >= 0.0
    k = np.where(pos.any(axis=1), pos.argmax(axis=1), pts.shape[1] - 1)
    k = np.maximum(k, 1)
    rows = np.arange(len(s))
    t0, t1 = pts[rows, k - 1], pts[rows, k]
    g0, g1 = g[rows, k - 1], g[rows, k]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(g1 > g0, t0 - g0 * (t1 - t0) / (g1 - g0), t1)
    return np.where(np.isfinite(t) & (t > 0.0), t, 1.0)
