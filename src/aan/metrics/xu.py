r"""Evaluation metrics of Xu et al. 2023, Section 5, eqs. (23)–(25), and normalised EMG (Table 1).

All functions take sampled signals with **time on the last axis** and any leading batch axes
(e.g. (robots, joints, samples)), and return one value per leading index (a float for 1-D input).
Inputs must be finite; bad shapes or settings raise :class:`aan._validate.ConfigError`.

* :func:`dimensionless_squared_jerk` — eq. (23), DSJ = ∫ q⃛² dt · (t_b − t_a)⁵ / q_max²
  (Hogan & Sternad 2009). The paper prints q̈ but defines it as the third derivative; the
  third derivative is used. Jerk by a Savitzky–Golay filter (see :func:`jerk`); q_max is the
  peak-to-peak range of q by default (see ``amplitude``). DSJ is invariant to scaling the
  amplitude and the duration of a movement (what "dimensionless" means): the tests check both.
* :func:`energy_per_unit_distance` — eq. (24), EPUD = Σ|τ_h Δd| / Σ|Δd| [N·m], Δd the deviation
  of the desired trajectory from the reference at each sample. With Σ|Δd| = 0 (no deformation
  at all) the ratio is 0/0: **0.0 is returned**, meaning "no deformation, no energy spent on it".
* :func:`rmse` — eq. (25), √(mean (q − q_d)²) per joint [rad].
* :func:`normalized_emg` — the "normalized EMG values" of Table 1 (the paper gives no formula):
  per channel, the trial mean of the EMG envelope divided by that channel's MVC envelope; per
  joint, the mean over the joint's channels (channels may serve several joints: the paper lists
  rectus femoris, biceps femoris and semimembranosus for both hip and knee).

From a run of the ``xu2023/*`` scenarios (the controller's recorded signals):

* :func:`xu_trial_metrics` — per task, the metrics above in the report's terms;
* :func:`table1_summary` — Table 1: their means per method over subjects, repetitions and tasks.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from scipy.signal import savgol_filter

from .._validate import ConfigError, choice, positive

__all__ = ["jerk", "dimensionless_squared_jerk", "energy_per_unit_distance", "rmse", "normalized_emg",
           "AMPLITUDES", "xu_trial_metrics", "table1_summary"]

AMPLITUDES = ("range", "half_range", "excursion")


def _signal(name: str, x, min_samples: int = 1) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim == 0:
        raise ConfigError(f"{name} must be an array with time on the last axis, got a scalar")
    if a.shape[-1] < min_samples:
        raise ConfigError(f"{name} needs at least {min_samples} samples on its last axis, got {a.shape[-1]}")
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"{name} must be finite")
    return a


def _out(x):
    return float(x) if np.ndim(x) == 0 else x


def _check_window(window, polyorder):
    if isinstance(polyorder, bool) or not isinstance(polyorder, (int, np.integer)) or polyorder < 3:
        raise ConfigError(f"polyorder must be an integer >= 3 (a third derivative), got {polyorder!r}")
    if (isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window <= polyorder
            or window % 2 == 0):
        raise ConfigError(f"window must be an odd integer > polyorder ({polyorder}), got {window!r}")
    return int(window), int(polyorder)


def jerk(q, dt: float, *, window: int = 7, polyorder: int = 5) -> np.ndarray:
    """Third time derivative of uniformly sampled q by a Savitzky–Golay filter [unit/s³].

    Each sample's jerk is the third derivative of the degree-``polyorder`` least-squares
    polynomial through the ``window`` samples around it (``scipy.signal.savgol_filter(deriv=3,
    mode="interp")``; the first and last window/2 samples use the polynomial fitted to the
    first/last window). With the defaults (7 samples, degree 5) it is exact for polynomials of
    degree <= 5 — a minimum-jerk profile is one — and its error on a sinusoid of angular
    frequency ω is O((ω dt)²) relative. Rounding adds up to about 200·ε·max|q|/dt³ (ε = 2.2e-16;
    measured 30–170 on minimum-jerk movements; ~4e-5 rad/s³ for |q| ~ 1 rad at dt = 1 ms). Lengthen
    ``window`` for noisy measurements.

    Parameters
    ----------
    q : array_like (..., n)
        Samples, time on the last axis (n >= window).
    dt : float
        Sample spacing [s].
    window : int
        Odd number of samples of each local fit, > polyorder.
    polyorder : int
        Degree of the local polynomial, >= 3.
    """
    window, polyorder = _check_window(window, polyorder)
    q = _signal("q", q, window)
    dt = positive("dt", dt)
    return savgol_filter(q, window, polyorder, deriv=3, delta=dt, axis=-1, mode="interp")


def dimensionless_squared_jerk(q, dt: float, *, amplitude: str = "range", window: int = 7,
                               polyorder: int = 5):
    """Dimensionless squared jerk, eq. (23): ∫_{t_a}^{t_b} q⃛² dt · (t_b − t_a)⁵ / q_max².

    Parameters
    ----------
    q : array_like (..., n)
        Trajectory samples at t_a + k·dt, k = 0..n−1 (time on the last axis) [rad].
    dt : float
        Sample spacing [s]; t_b − t_a = (n − 1)·dt.
    amplitude : {"range", "half_range", "excursion"}
        Definition of q_max ("the maximum amplitude of the trajectory"):
        "range" (default) max q − min q — for a point-to-point movement the distance travelled,
        Hogan & Sternad's amplitude, and invariant to offsets and to where a cycle starts;
        "half_range" (max q − min q)/2 — the amplitude A of a sinusoid;
        "excursion" max |q − q(t_a)|.
    window, polyorder : int
        Savitzky–Golay settings of :func:`jerk`.

    Returns
    -------
    float or ndarray (...)
        DSJ (dimensionless). ∫ is the trapezoidal rule over the samples.

    Raises
    ------
    ConfigError
        If q_max = 0 (a constant trajectory has no defined DSJ).
    """
    amplitude = choice("amplitude", amplitude, AMPLITUDES)
    j = jerk(q, dt, window=window, polyorder=polyorder)
    q = np.asarray(q, dtype=float)
    duration = (q.shape[-1] - 1) * float(dt)
    if amplitude == "excursion":
        qmax = np.abs(q - q[..., :1]).max(axis=-1)
    else:
        qmax = np.ptp(q, axis=-1) * (0.5 if amplitude == "half_range" else 1.0)
    if np.any(qmax == 0.0):
        raise ConfigError("q has zero amplitude (constant trajectory): DSJ is undefined")
    integral = np.trapezoid(j * j, dx=float(dt), axis=-1)
    return _out(integral * duration ** 5 / qmax ** 2)


def energy_per_unit_distance(tau_h, delta_d):
    """Energy per unit distance, eq. (24): Σ_j |τ_h(t_j) Δd(t_j)| / Σ_j |Δd(t_j)| [N·m].

    Parameters
    ----------
    tau_h : array_like (..., n)
        Interaction torque at the samples [N·m].
    delta_d : array_like (..., n)
        Deviation of the desired trajectory from the reference, q_d − q_d* [rad], same shape
        (or broadcastable).

    Returns
    -------
    float or ndarray (...)
        EPUD; 0.0 where Σ|Δd| = 0 (no deformation; the 0/0 is defined as 0, never NaN).
    """
    tau = _signal("tau_h", tau_h)
    dd = _signal("delta_d", delta_d)
    try:
        tau, dd = np.broadcast_arrays(tau, dd)
    except ValueError:
        raise ConfigError(f"tau_h {tau.shape} and delta_d {dd.shape} must have broadcastable shapes") from None
    num = np.abs(tau * dd).sum(axis=-1)
    den = np.abs(dd).sum(axis=-1)
    return _out(np.where(den > 0.0, num / np.where(den > 0.0, den, 1.0), 0.0))


def rmse(q, q_d):
    """Root mean square error, eq. (25): √((1/N) Σ_j (q(t_j) − q_d(t_j))²) [rad].

    ``q`` (actual) and ``q_d`` (desired) have time on the last axis and broadcastable shapes;
    one value per leading index (e.g. per joint for (joints, samples)).
    """
    q = _signal("q", q)
    qd = _signal("q_d", q_d)
    try:
        e = q - qd
    except ValueError:
        raise ConfigError(f"q {q.shape} and q_d {qd.shape} must have broadcastable shapes") from None
    return _out(np.sqrt(np.mean(e * e, axis=-1)))


def normalized_emg(envelope, mvc, joint_channels):
    """Normalised EMG per joint: mean over the joint's channels of mean_t(envelope_c) / MVC_c.

    Parameters
    ----------
    envelope : array_like (..., C, n)
        Processed EMG envelopes of C channels over a trial (time on the last axis), >= 0.
    mvc : array_like (C,) or (..., C)
        Envelope of each channel at maximum voluntary contraction (same unit), > 0.
    joint_channels : sequence of sequences of int, or mapping name -> sequence of int
        Channel indices of each joint (a channel may belong to several joints).

    Returns
    -------
    ndarray (..., J) for a sequence, or dict name -> float/ndarray (...) for a mapping
        Dimensionless (1 = the trial-mean envelope equals MVC).
    """
    env = _signal("envelope", envelope)
    if env.ndim < 2:
        raise ConfigError(f"envelope must have shape (..., channels, samples), got {env.shape}")
    if np.any(env < 0.0):
        raise ConfigError("envelope must be >= 0 (a rectified, filtered EMG envelope)")
    n_ch = env.shape[-2]
    m = np.asarray(mvc, dtype=float)
    if m.ndim == 0 or m.shape[-1] != n_ch:
        raise ConfigError(f"mvc must have {n_ch} channels on its last axis, got shape {m.shape}")
    if not np.all(np.isfinite(m)) or np.any(m <= 0.0):
        raise ConfigError("mvc must be finite and > 0")
    named = isinstance(joint_channels, Mapping)
    groups = list(joint_channels.values()) if named else list(joint_channels)
    if not groups:
        raise ConfigError("joint_channels must name at least one joint")
    idx = []
    for g in groups:
        gi = np.asarray(g)
        if gi.ndim != 1 or gi.size == 0 or not np.issubdtype(gi.dtype, np.integer):
            raise ConfigError(f"each joint needs a non-empty list of integer channel indices, got {g!r}")
        if gi.min() < 0 or gi.max() >= n_ch:
            raise ConfigError(f"channel indices must lie in [0, {n_ch}), got {gi.tolist()}")
        idx.append(gi)
    try:
        per_channel = env.mean(axis=-1) / m
    except ValueError:
        raise ConfigError(f"mvc {m.shape} does not broadcast against the channels {env.shape[:-1]}") from None
    values = [per_channel[..., gi].mean(axis=-1) for gi in idx]
    if named:
        return {k: _out(v) for k, v in zip(joint_channels.keys(), values)}
    return np.stack(values, axis=-1)


def xu_trial_metrics(result) -> list[dict]:
    """Per task of robot 0 of an ``xu2023/*`` run (one dict per task, JSON-ready):

    * ``rmse`` [rad]: eq. (25) against the controller's desired trajectory, per joint;
    * ``error_mean`` [rad]: task mean of |q − q_d|; ``interaction_mean`` [N m]: task mean of |τ_h|;
    * ``epud`` [N m]: eq. (24) from the task means of |τ_h Δd| and |Δd| (0 without deformation);
    * ``dsj`` [-]: eq. (23) of the recorded desired trajectory (``None`` if the task was not recorded or failed);
    * ``KD1``, ``KD2`` [N m s/rad], ``omega1``, ``omega2`` [-], ``u1_prev``, ``u2_prev`` [-],
      ``admittance_scale1``, ``admittance_scale2`` [-]: the adaptation values the controller records, where it does;
    * ``normalized_emg`` [-]: per joint, from the run's ``meta["normalized_emg"]`` (``None`` without it);
    * ``diverged``, ``safety_events``.
    """
    out = []
    emg = result.meta.get("normalized_emg")
    dt_rec = result.options.dt * result.options.record_every
    for i, s in enumerate(result.summaries):
        rms = s.get("rms", "qt1", "qt2")[0]
        m = {"trial": i + 1, "rmse": rms.tolist(),
             "error_mean": s.get("mean", "abs_qt1", "abs_qt2")[0].tolist(),
             "interaction_mean": s.get("mean", "abs_tau_h1", "abs_tau_h2")[0].tolist()}
        num = s.get("mean", "epud_num1", "epud_num2")[0]
        den = s.get("mean", "abs_dd1", "abs_dd2")[0]
        m["epud"] = np.where(den > 0, num / np.maximum(den, 1e-300), 0.0).tolist()
        if i in result.trace_trials and result.valid[i, 0]:  # a failed task's trace stops (NaN after it)
            qd = np.stack([result.signal("qd_des1", i), result.signal("qd_des2", i)])
            m["dsj"] = dimensionless_squared_jerk(qd, dt_rec).tolist()
        else:
            m["dsj"] = None
        for key in ("KD1", "KD2", "omega1", "omega2", "u1_prev", "u2_prev", "admittance_scale1",
                    "admittance_scale2"):
            if key in result.records[i]:
                m[key] = float(result.records[i][key][0])
        m["normalized_emg"] = None if emg is None else list(emg[i])
        m["diverged"] = bool(result.diverged[i].any())
        m["safety_events"] = int(result.counters[i].sum())
        out.append(m)
    return out


def table1_summary(results) -> dict:
    """Table 1's shape: means over subjects, repetitions and tasks, per method and joint.

    ``results``: ``{run name: (run, result, per-task metrics)}``; each run names its method in
    ``run.meta["method"]``. A run whose robot failed (diverged, out of workspace, held) is no sample: it is
    left out of the means and counted in ``runs_excluded``. Returns ``{"methods": {method: {"dsj", "epud",
    "rmse", "normalized_emg"}: per-joint means}, "runs_excluded": {method: count}}``.
    """
    acc, excluded = {}, {}
    for run, res, metrics in results.values():
        method = run.meta["method"]
        d = acc.setdefault(method, {"dsj": [], "epud": [], "rmse": [], "normalized_emg": []})
        excluded.setdefault(method, 0)
        if not res.robot_valid.all():
            excluded[method] += 1
            continue
        for m in metrics:
            for k in d:
                if m.get(k) is not None:
                    d[k].append(m[k])
    return {"methods": {meth: {k: np.mean(np.asarray(v, float), axis=0).tolist() for k, v in d.items() if v}
                        for meth, d in acc.items()},
            "runs_excluded": excluded}
