"""Explanations of each deviation from the paper, and the small extra analyses behind them."""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq

from ..controllers.cao2021 import stiffness_coefficient
from ..metrics import trial_metrics
from ..patients import CaoPiecewiseTorque
from ..scenarios import get
from .cells import status_text
from .xu2023 import ASSUMPTIONS, CALIBRATION_NOTE

NOTES = {
    "cao2021/3.1": """
* **Eq. (3) typo.** The printed law multiplies C by (q̇_d − q̇_e); only the reference velocity
  q̇_r = q̇_d − q_e (and q̈_r = q̈_d − q̇_e) closes to eq. (8), M ṡ + C s + K s = τ_i. That form is used.
* **K₀ = I, not 0.** §3 says K(0) = [0, 0; 0, 0], but Lemma 1 needs K₀ SPD, §3.4 says both initial
  stiffness matrices are the unit matrix, and the published errors follow from K₀ = I: at the trial end
  ṡ = 0 and K s = τ, so with eq. (7) s₁(T) solves c s³ + c w (τ/s_prev) s = τ, whose roots
  (table below) are the paper's numbers to 3 decimals. With K₀ = 0 the first trial would give
  s ≈ (τ/c)^{1/3} = 1.596 instead of 1.513 (table below).
* **w₀ = w₁** in the first trial (eq. (7) needs w_{i−1}).
* **Mean K.** The diagonal of the trial-4 mean is within 3.2 % (K₁₁) and 1.4 % (K₂₂) of the paper.
  The off-diagonal (ours 0.026, paper 0.155) depends on the start-of-trial transient of s₂, which the
  paper does not specify well enough (it gives neither the averaging window nor the solver output
  grid); K stays symmetric to machine precision, as eq. (7) requires.
* **Torque limit.** The paper has none; the safety stage saturates at 1000 N m. It does not bind in the
  paper's 4 trials (peak |τ_c| ≈ 380 N m, at the start of trial 4 with w = 0.4); the peak grows by
  ≈ 90 N m per trial, so with more trials it binds from trial 12 (w = 0.4; w = 0.6 peaks lower).
""",
    "cao2021/3.2": """
* **Profile.** The printed formula, with the factor ⌊t/T⌋ + 1 and t the time within the trial, has
  trial means 1.75, 3.0, 4.25, 5.5 N m. The paper lists 2.988, 4.231, 5.475, 6.719: exactly what the
  same formula gives with the factor ⌊t/T⌋ + 2 *and* sampled every 0.05 s including both endpoints
  (the discrete mean of a triangle sampled that way is 100/201 of its height, not 1/2; see the table
  below). The printed formula is the default; `torque_factor_offset=2` runs the paper's.
* **τ\\* and w₁ are not given.** τ\\* = 4 N m is placed between the trial means so that the law's
  behaviour is visible: w grows with the mean torque, the stiffness rises in trial 2 (w₂ small) and
  falls once the mean torque approaches and exceeds τ\\*, as the paper describes. w₁ = σ(0) = 0.5
  (no information before the first trial). These are choices, not fits. No (τ\\*, w₁) on a grid
  (τ\\* ∈ [1, 7] N m, w₁ ∈ [0.1, 0.9], both offsets) reproduces the paper's per-trial errors: the best
  leaves a summed squared mismatch of ≈ 0.2 rad² over the 8 error components, missing both the paper's
  trial-2 dip (0.460) and its trial-4 rise (1.167). §3.2 is therefore reproduced in trend only: the error
  falls and K rises while the torque is below τ\\*, then the error grows and K falls.
* **Numerical stiffness.** A small w makes c_i large (c ≈ 1/w) and K large. With w₁ = σ(−τ\\*) (mean
  torque 0 before trial 1) and τ\\* ≥ 3 N m, K reaches ~10⁵ and RK4 at 1 ms is unstable (at 0.25 ms the
  same run converges): the engine flags such a trial as diverged and the safety stage holds the
  command; that is why w₁ is not taken as σ(−τ\\*).
""",
    "cao2021/3.3": """
* **Eq. (18) sign.** With eq. (1), ṗ = Cᵀq̇ − G + τ_c + τ_i; the printed "u − τ_i" would make τ̂
  converge to −τ_i. The corrected sign is used, and −G is part of u.
* **Eq. (25) typo.** It needs q̈_d (not q̇_d) in the M term; the reference-velocity form of eq. (3) is used.
* **Observer design not given.** A, Q_τ and R_e are not stated. Defaults: A = 0 (random-walk
  torque), Q_τ = 100 I, R_e = 0.01 I, i.e. observer poles at ω = (Q_τ/R_e)^{1/4} = 10 rad/s with
  damping 1/√2; τ̂ is carried across trial resets and p̂ is re-initialised to the measured momentum.
  With that observer the error is essentially zero (the estimate converges within ~0.5 s of a 10 s
  trial). The paper's errors (0.094, 0.032, 0.013, 0.002) imply a much slower observer. The sweep below
  shows no single bandwidth reproduces the paper's sequence; what does reproduce is the claim: far
  smaller errors and a lower K₁₁ than eq. (3) alone.
""",
    "cao2021/3.4": """
* **r̄ of the error-driven factor.** The law as written, w_i = σ(r̄_{i−1} − r*) with r̄ the trial-mean
  ‖s‖, gives the first table. The published numbers [1.513, 1.666, 1.348, 1.131] follow only if the
  signal is *joint 1's position q₁ at the previous trial's end* (≈ 1 + s₁(T)) instead of an error:
  the second table (`error_signal=q1_end`), within 1e-3 of the paper. w₁ = 0.4: the paper does not give
  it, and its trial-1 error 1.513 is the w = 0.4 trial of §3.1.
* **mAAN torque law.** Eq. (31) as printed, M(q̈_d + q̇_e) + C(q̇_d + q_e) + g − K s, closes to
  M q̈_e + (K − M) q̇_e + K q_e ≈ 0 near rest: unstable while K ⪯ M (K₁ = I). The passivity form of
  Pehlivan et al. 2016 (same reference velocity as eq. (3)) is the default; the printed form is
  available as `mann_law=printed` (extra table below): its trial 1 is indeed erratic, like the paper's
  [6.832, −0.640] which is no steady state.
* **mAAN gain update.** The printed exponent sign(r* − r̄_{k−1}) *inverts* the ratio when the error is
  above r*, so the step grows without bound as the error approaches r* (with the default signal, K
  jumps to > 100 in trial 3). The paper's own trials 2 → 3 (K unchanged, error 0.966 twice) need the
  ratio < 1 there, which the exponent +1 ("converging") gives: the default. The ratio is 1 in the first
  update (no r̄_{k−2}), its numerator and denominator are floored at 1e-6 (the printed law divides by
  zero when r̄_{k−2} = r*), and 1 + x is floored at 1e-3 so K stays positive definite. r̄ is the trial
  mean of ‖q_e‖ ("the mean value of the motion errors"); the paper's final K = 12.501·I corresponds to
  a steady-state error of exactly r* = 0.8 (`mann_error_signal=e_norm_end` reproduces 12.501).
* **The fully literal reading** (printed law, printed exponent, r̄ = trial-mean ‖s‖; last row but one
  of the table below) ends where the paper ends, s = 0.800 and K = 12.503·I against 12.501·I, through a
  different path (trial 1 is unstable, trials 2–3 give 0.664 instead of 0.966). It is kept as an option,
  not the default, because it rests on a loop that is unstable while K ⪯ M.
* **Comparison.** In every reading the proposed law ends far more compliant (mean K₁₁ ≈ 9–11 and
  K₂₂ < 1 against K = 12.5–14.6 · I for mAAN).
""",
    "han2023/case1": """
Every assumption of these runs (Cases I–III and, with the additions listed there, the subjects):

* **Links.** Table I masses and lengths; no inertias or centres of mass are given: uniform rods
  (lc = l/2, I = m l²/12), horizontal plane (g = 0).
* **SEA.** Eq. (2) with J (the printed second line drops it); k = 29.4 N m/rad, J = 0.1562 kg m²; motor torque
  saturated at 10.21 N m. **Fast loop** k_fast = 3 (ζ ≈ 0.7) instead of the paper's 0.2 (ζ = 0.047, a 1.56 s
  envelope): with 0.2 the loop is unstable from the first operation even without learning
  (largest real part > 0 at every L, tested).
* **Torque inner loop** (option `inner_loop=torque`, not the default): the motor tracks τ_d = u_r with
  u = τ_d + K_t(τ_d − τ_s) − D_t(θ̇ − q̇) on the measured spring torque τ_s = k(θ − q), the torque-feedback
  form of Albu-Schäffer, Ott & Hirzinger (2007) and Ott et al. (2008) (the SEA principle of Pratt &
  Williamson 1995); K_t = 3, D_t = 6.0 N m s/rad (ζ = 0.7). It doubles the boundary layer's frequency
  (√(1 + K_t)·13.7 = 27.4 rad/s) and divides the motor inertia the links feel by 1 + K_t, so the controller's
  eq. (20) model takes J/(1 + K_t). For the Case I limb it widens the stable range of L (derived effective-gain
  limit 7.45 instead of 6.00, so L ≤ 5.63 instead of 4.18); the adaptation drives L to that bound and the
  last-four error falls to 11.5 mm instead of 13.9 (table below). Held at eq. (9)'s bound it gives 13.8 mm:
  the gain is the wider stable range, not better tracking at the same gains. Without a human it is *less*
  stable than eq. (9) (unstable from L = 1.26 instead of 1.44): the bare links are light (M₂₂ ≈ 0.011 kg m²
  against J = 0.156), so while the boundary layer speeds up by √(1 + K_t) the robot-level rate
  L/(M + J/(1 + K_t)) speeds up by nearly 1 + K_t, and the time-scale separation that eq. (20) rests on is
  lost. Eq. (9) stays the default: it is the paper's structure.
* **Task.** A = (−0.10, 0.42) m, B = (0.10, 0.42) m, one operation = one 4 s round trip A → B → A with 0.3 s
  cosine velocity blends, elbow up (the paper gives none of these); operations run back to back (no reset).
* **Human.** Eq. (3) around the intention; passive: rest posture at A, K_h = (10, 6) N m/rad,
  D_h = (3, 2) N m s/rad, 2 kg of limb at the handle (lumped into the plant; the measured force is the
  viscoelastic part, see `patients/human.py`).
* **Controller.** λ = 10, L₀ = 2, Q = 50/10/20 as in the paper; γ₀ = 0 (not given); the implicit solution of
  eq. (30); r^vertical from the mean of |F⊥| (the signed mean cancels a constant lateral pull on a round trip).
* **Learning rates.** Solved exactly, eq. (30) is X(t) = m X(t − T) + m Q target with the memory factor
  m = 1/(1 + (1 + γ)Q). With the paper's Q = 50/10/20, m = 0.020/0.091/0.048 at γ = 0: 2–9 % of the previous
  operation survives, so K, D and τ are an instantaneous nonlinear gain of the current error (τ ≈ 0.95 ε at
  γ = 0, 1.82 ε at γ = −0.5), not learning across operations. The option `learning_rates=memory`
  (Q = 0.5/0.1/0.2, the paper's / 100) keeps m = 0.67/0.91/0.83: the profile carries over (tested sample by
  sample against the closed form). Both share the same periodic fixed point: X(t) = X(t − T) in eq. (30) gives
  X = target/(1 + γ) whatever Q, so the rates decide how fast the profile gets there, not where. In Case I
  (table below) the memory rates lower the error more slowly (30.4 mm over the first four operations against
  23.4 mm) and, held at the same L bound, end at the same 13.9 mm; with their own derived bound they end
  lower (11.6 mm) only because that bound is higher: the linearization sees their small instantaneous τ-gain
  (0.18 instead of 1.82), while the carried profile is a feedforward within an operation whose convergence
  across operations is a learning-convergence question the frozen-time linearization does not answer.
* **Bounds.** Not in the paper. From the linearized closed loop at mid-path: the largest effective gain
  L + Q_τ/(1 + (1 + γ)Q_τ) whose eigenvalues keep real parts below −1 1/s; γ ≥ −0.5 (a documented choice);
  L ≥ 0.25 L₀. Both rules hit their bounds within 5 operations (clamps counted above).
* **Metric.** Eq. (52) is a time mean of the Euclidean distance (not an RMS); both are reported. Eq. (53)'s
  energy ∫(u₁² + u₂²) dt is that of the robot-level command *as applied*, after the safety stage's
  saturation and rate limit (`energy`; the tables use it): a loop that saturates cannot report energy it
  never applied. The literal reading, the SEA's motor input u of eqs. (2)/(9), is its own column
  (`energy_motor`, in the JSON and Parquet outputs).
* **Cases II and III** (`han2023/case2`, `case3`) use the same model: Case II a positive human with 5 N
  pulses normal to the path (0.2 s, at 1 s and 3 s of each operation; the paper gives no numbers); Case III the
  schedule passive → positive → active → positive → passive, 6 operations each, bounds derived with the
  passive human of the first operation. In Case III the energy per operation is highest in the passive
  phases, as in the paper's Fig. 8(b): the active human here aims 0.3 s ahead along the path, so it does
  work along the path instead of being resisted.
* **Our linearization against the issue's.** The issue's independent scan (−4.7, −2.4, +0.7 at L = 1, 2, 4;
  k_fast = 3, passive, mid-path) is reproduced to ±0.05 by this same loop with the issue's *light* limb
  (1.75 kg, K_h = (3, 2), D_h = (0.8, 0.5): −4.72, −2.40, +0.74; tested), not with the heavy limb that Case I uses
  (2 kg, K_h = (10, 6), D_h = (3, 2)), which gives −4.26, −4.62, −2.35. The difference is the limb's
  viscoelasticity: the passive human, e_h = q_rest − q and ė_h = −q̇, enters the linearized loop as joint
  stiffness K_h and damping D_h, and the heavier D_h moves the loss of stability from L = 3.4 to L = 8.2 (without
  K_h and D_h the Case I limb loses it at L = 2.3). The other candidates do not explain it: the point of the
  path and the linearized state (the reference with θ = q; the SEA is linear, so its preload does not enter)
  change the values by at most 0.13 (t = 0–3 s); a controller model that knows the limb's 2 kg gives −2.11,
  −2.54, −1.36; the learned τ(t) as an extra gain shifts the curve by 0.95 in L at γ = 0 (−4.69, −3.36,
  −1.65), while K(t) and D(t) are quadratic in the error and vanish in a linearization. The derived bounds
  use the configured (heavy) human, as the issue asks; nothing was tuned to match.
""",
    "han2023/case2": "Assumptions as listed under `han2023/case1`; the pulses are a documented choice.",
    "han2023/case3": "Assumptions as listed under `han2023/case1`; 6 operations per phase is a documented choice.",
    "han2023/subjects": """
Assumptions beyond those of `han2023/case1`:

* **Limb at the handle:** forearm + hand mass fractions of Winter (2009, Table 4.1: 0.016 + 0.006 of body
  mass) times the Table II body mass (1.0–1.9 kg).
* **Traits** (seed 2023): elbow/shoulder stiffness U(6, 12)·(1, 0.6) N m/rad and damping U(2, 4)·(1, 0.66)
  N m s/rad; Subjects 1–4 stay passive, Subject 5 changes level at random every operation, Subjects 6–8
  follow the robot after 6–10 operations (the paper's description of its subjects).
* **Brace** 90°–120° as a stiff (50 N m/rad), damped (2 N m s/rad) limit on the interior elbow angle
  π − |q₂|, the human's elbow taken as the robot's.
* **Bounds:** each subject's derived bounds, the tightest of them used for all.
* **Statistics:** one-way ANOVA and Tukey's HSD (scipy.stats) between the first four and the last four
  operations; with two groups both give the same p-value.
* **Against the paper:** Subjects 1–4 reproduce "less error, more robot effort"; Subjects 6–8 improve their
  error clearly, but their effort does not fall significantly here (it did in the paper); Subject 5's
  effort falls here, where the paper's rose.
""",
}


def _md_table(header, rows):
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def closed_form_steady_states(w: float, gamma: float, tau: float, trials: int, K0: float = 1.0):
    """Trial-end s₁ from Cao's balance c s³ + c w_{i−1} K_prev(T) s = τ with K_prev(T) = τ/s_{i−1}."""
    c = float(stiffness_coefficient(w, gamma))
    out = []
    kprev = K0
    for _ in range(trials):
        s = brentq(lambda x: c * x**3 + c * w * kprev * x - tau, 1e-9, 1e3, xtol=1e-14)
        out.append(s)
        kprev = tau / s
    return out


def _extra_31():
    rows = []
    for w in (0.4, 0.6):
        cf = closed_form_steady_states(w, 0.01, 10.0, 4)
        m = trial_metrics(get("cao2021/3.1").runs({"interaction_factor": w})[0].execute())
        rows += [(w, i + 1, f"{cf[i]:.5f}", _num(m[i], ".5f", "error_end", 0),
                  status_text(m[i]) if m[i]["error_end"] is None else f"{abs(cf[i] - m[i]['error_end'][0]):.1e}")
                 for i in range(4)]
    t1 = _md_table(("w", "trial", "closed form s₁(T)", "simulated s₁(T)", "|diff|"), rows)
    rows2 = []
    for src, K0 in (("current", 1.0), ("current", 0.0), ("previous", 1.0), ("previous", 0.0)):
        res = get("cao2021/3.1").runs({"s_source": src, "stiffness_initial": K0, "trials": 2})[0].execute()
        m = trial_metrics(res)
        qe_max = np.nanmax(np.abs(res.traces[0, 0, :, 0] - 1.0))
        rows2.append((src, K0, _fmt_trial(m[0]), f"{qe_max:.2f}", _fmt_trial(m[1])))
    t2 = _md_table(("s in eq. (7)", "K₀", "trial-1 s(T)", "trial-1 max |q_e1| [rad]", "trial-2 s(T)"), rows2)
    return ("**Closed-form check** (steady state of eq. (8) with eq. (7), constant τ = 10 N m):\n\n" + t1 +
            "\n\n**Reading of s in eq. (7).** `s_source=previous` is the iterative-learning reading (s from the "
            "previous trial at the same phase; zero in trial 1). With K₀ = 0 it has K ≡ 0 in trial 1, so "
            "nothing but the feedforward acts against τ_i and the arm drifts: q_e grows without bound "
            "during the trial (until the arm leaves its workspace, where the run stops: a trial with a status "
            "instead of numbers). The paper's numbers follow from the current-state reading:\n\n" + t2)


def _fmt(v):
    return "[" + ", ".join(f"{x:.3f}" for x in v) + "]"


def _fmt_trial(m, key="error_end"):
    """A trial's vector ``key`` in the tables below, or its status when the trial failed."""
    return _fmt(m[key]) if m.get(key) is not None else status_text(m)


def _num(m, fmt, *path):
    """``m[path...]`` formatted, or the trial's status when it failed."""
    v = m
    for p in path:
        v = None if v is None else v[p]
    return status_text(m) if v is None else format(v, fmt)


def _extra_32():
    rows = []
    t_cont = np.arange(0, 10.0 + 1e-12, 1e-3)
    t_disc = np.linspace(0, 10.0, 201)
    for off in (1.0, 2.0):
        p = CaoPiecewiseTorque(offset=off)
        for i in range(4):
            rows.append((off, i + 1, f"{p.profile(t_cont[:-1], i)[:, 0].mean():.3f}",
                         f"{p.profile(t_disc, i)[:, 0].mean():.3f}",
                         ["2.988", "4.231", "5.475", "6.719"][i]))
    t1 = _md_table(("offset", "trial", "mean, continuous", "mean, 0.05 s samples incl. endpoints", "paper"), rows)
    rows2 = []
    for ts in (3.0, 3.5, 4.0, 5.0):
        res = get("cao2021/3.2").runs({"tau_star": ts})[0].execute()
        m = trial_metrics(res)
        rows2.append((ts, " ".join(_num(r, ".3f", "w") for r in m),
                      " ".join(_num(r, ".3f", "error_end", 0) for r in m),
                      " ".join(_num(r, ".2f", "stiffness_mean", 0, 0) for r in m), int(res.diverged.sum())))
    t2 = _md_table(("τ* [N m]", "w per trial", "s₁(T) per trial", "mean K₁₁ per trial", "diverged trials"), rows2)
    return ("**Trial means of the §3.2 profile:**\n\n" + t1 + "\n\n**Sensitivity to τ\\*** (offset 1, w₁ = 0.5):\n\n"
            + t2)


def _extra_33():
    rows = []
    for om in (0.2, 0.3, 0.5, 1.0, 10.0):
        R = 1.0 if om < 5 else 0.01
        res = get("cao2021/3.3").runs({"observer_Q": om**4 * R, "observer_R": R})[0].execute()
        m = trial_metrics(res)
        rows.append((om, " ".join(_num(r, ".3f", "error_end", 0) for r in m),
                     _num(m[-1], ".3f", "stiffness_mean", 0, 0)))
    rows.append(("paper", "0.094 0.032 0.013 0.002", "2.923"))
    return "**Observer bandwidth sweep** (ω = (Q_τ/R_e)^{1/4} [rad/s]):\n\n" + _md_table(
        ("ω", "s₁(T) per trial", "trial-4 mean K₁₁"), rows)


def _extra_34():
    rows = []
    for law, exp, sig in (("passivity", "converging", "e_norm_mean"), ("passivity", "converging", "e_norm_end"),
                          ("passivity", "printed", "e_norm_mean"), ("printed", "converging", "e_norm_mean"),
                          ("printed", "printed", "s_norm_mean")):
        runs = get("cao2021/3.4").runs({"mann_law": law, "mann_exponent": exp, "mann_error_signal": sig})
        res = runs[1].execute()
        m = trial_metrics(res)
        rows.append((law, exp, sig, " ".join(_fmt_trial(r) for r in m), _num(m[-1], ".3f", "stiffness_mean", 0, 0)))
    rows.append(("paper", "", "", "[6.832, -0.640] [0.966, 0] [0.966, 0] [0.800, 0]", "12.501"))
    return "**mAAN readings:**\n\n" + _md_table(("law", "exponent", "r̄", "s(T) per trial", "trial-4 K₁₁"), rows)


def _han_case1(overrides, L_bounds=None):
    """Run Case I with ``overrides``; optionally with other L bounds. Returns (run, result, metrics)."""
    from dataclasses import replace

    from ..controllers.han2023 import HanController

    sc = get("han2023/case1")
    run, = sc.runs({"record_every": 0, **overrides})
    if L_bounds is not None:
        c = run.controller
        run.controller = HanController(gains=replace(c.gains, L_bounds=tuple(L_bounds)), model=c.model, J=c.J)
    res = run.execute()
    return run, res, sc.trial_metrics(res)


def _failed(rows):
    """The first failed row of ``rows``, or ``None``."""
    return next((r for r in rows if r.get("status", "ok") != "ok"), None)


def _mean_of(m, key, sl, fmt=".2f", scale=1.0):
    """Mean of ``key`` over the rows ``m[sl]``, formatted; a failed row's status instead."""
    bad = _failed(m[sl])
    return status_text(bad) if bad is not None else format(np.mean([r[key] for r in m[sl]]) * scale, fmt)


def _mm(m, sl):
    return _mean_of(m, "cartesian_error_mean", sl, scale=1e3)


def _extra_han_case1():
    from ..controllers.han2023 import LEARNING_RATES, HanController, memory_factor, stability_scan, tau_gain
    from ..patients import ConstantTorque, ImpedanceHuman, limb_loaded_links
    from ..robots import HAN_LINKS, SEAArm2, SEAParams
    from ..trajectories import RoundTripReaching

    ref = RoundTripReaching()
    passive = ImpedanceHuman(ref, level="passive")
    L_scan = (1.0, 2.0, 4.0, 6.0, 8.0)
    L_none = (0.5, 1.0, 2.0)
    ops = (1, 2, 4, 8, 12, 16, 24, 32)

    # (1) inner loops: boundary layer, linearized margins, Case I
    rows = []
    vel_bounds = None
    for label, ov in (("velocity, eq. (9), k_fast = 3", {}), ("torque, K_t = 3, D_t for ζ = 0.7",
                                                              {"inner_loop": "torque"})):
        sea = SEAParams(inner_loop=ov.get("inner_loop", "velocity"))
        ctrl = HanController(model=HAN_LINKS, J=sea.apparent_inertia)  # Table I links, as in the scenarios
        re = stability_scan(SEAArm2(limb_loaded_links(HAN_LINKS, 2.0), sea), passive, ref, ctrl, L_scan)
        re0 = stability_scan(SEAArm2(HAN_LINKS, sea), ConstantTorque([0.0, 0.0]), ref, ctrl, L_none)
        run, res, m = _han_case1(ov)
        b = run.info["bounds"]
        vel_bounds = b["L_bounds"] if vel_bounds is None else vel_bounds
        _, _, m_same = _han_case1(ov, L_bounds=vel_bounds)
        kt, dd = sea.loop_gains
        rows.append((label, f"{kt:g} / {dd:.2f}", f"{sea.natural_frequency:.1f} / {sea.damping_ratio:.2f}",
                     f"{sea.apparent_inertia:.4f}", " ".join(f"{x:.2f}" for x in re),
                     " ".join(f"{x:.2f}" for x in re0), f"{b['L_eff_max']:.2f} → L ≤ {b['L_bounds'][1]:.2f}",
                     f"{_mm(m, slice(0, 4))} → {_mm(m, slice(-4, None))}", _num(m[-1], ".2f", "L", 0),
                     _mean_of(m, "energy", slice(-4, None)), int(res.diverged.sum()),
                     f"{_mm(m_same, slice(-4, None))}"))
    t1 = _md_table(("inner loop", "K_t / D [N m s/rad]", "ω [rad/s] / ζ", "J in eq. (20) [kg m²]",
                    f"max Re λ, Case I limb, L = {', '.join(f'{x:g}' for x in L_scan)}",
                    f"max Re λ, no human, L = {', '.join(f'{x:g}' for x in L_none)}", "derived L_eff max",
                    "Case I error first 4 → last 4 [mm]", "last L", "energy, last 4", "diverged",
                    "last 4 [mm] with eq. (9)'s L bound"), rows)

    # (2) learning rates: memory factor and Case I
    rows2 = []
    paper_bounds = None
    for label, ov, lb in (("paper (Q = 50/10/20)", {}, None), ("memory (Q = 0.5/0.1/0.2)", {"learning_rates": "memory"},
                                                              None),
                          ("memory, with the paper rates' L bound", {"learning_rates": "memory"}, "paper")):
        rates = LEARNING_RATES[ov.get("learning_rates", "paper")]
        run, res, m = _han_case1(ov, L_bounds=paper_bounds if lb == "paper" else None)
        if paper_bounds is None:
            paper_bounds = run.info["bounds"]["L_bounds"]
        Lb = run.controller.gains.L_bounds
        mf = "; ".join(f"{float(memory_factor(g, rates[k][0])):.3f}" for g in (0.0, -0.5)
                       for k in ("Q_tau",))
        rows2.append((label, "/".join(f"{float(memory_factor(0.0, rates[k][0])):.3f}" for k in ("Q_K", "Q_D", "Q_tau")),
                      mf, f"{tau_gain(-0.5, rates['Q_tau']):.2f}", f"{Lb[1]:.2f}",
                      " ".join(status_text(m[i - 1]) if m[i - 1]["cartesian_error_mean"] is None
                               else f"{m[i - 1]['cartesian_error_mean'] * 1e3:.1f}" for i in ops),
                      f"{_mm(m, slice(0, 4))} → {_mm(m, slice(-4, None))}",
                      f"{_mean_of(m, 'energy', slice(0, 4))} → {_mean_of(m, 'energy', slice(-4, None))}",
                      int(res.diverged.sum())))
    t2 = _md_table(("learning rates", "memory factor K/D/τ at γ = 0", "memory factor of τ at γ = 0; −0.5",
                    "τ-gain on ε at γ = −0.5", "L upper bound",
                    f"error [mm] at operations {', '.join(map(str, ops))}", "first 4 → last 4 [mm]",
                    "energy first 4 → last 4", "diverged"), rows2)

    # (3) the linearization against ours
    light = ImpedanceHuman(ref, level="passive", K_h=(3.0, 2.0), D_h=(0.8, 0.5))
    heavy_arm = SEAArm2(limb_loaded_links(HAN_LINKS, 2.0), SEAParams())
    light_arm = SEAArm2(limb_loaded_links(HAN_LINKS, 1.75), SEAParams())
    L3 = np.array([1.0, 2.0, 4.0])

    def table_i():
        """Han's law with Table I links as its model (without the limb), as in the scenarios."""
        return HanController(model=HAN_LINKS)

    variants = [
        ("the issue's independent simulation", None),
        ("ours: Case I limb (2 kg, K_h = (10, 6), D_h = (3, 2)), model without the limb",
         (heavy_arm, passive, table_i(), L3)),
        ("same, the controller's model includes the 2 kg", (heavy_arm, passive, HanController(model=heavy_arm.links),
                                                            L3)),
        ("same, the learned τ(t) as extra gain (γ = 0: +0.95)", (heavy_arm, passive, table_i(),
                                                                 L3 + tau_gain(0.0, (20.0, 20.0)))),
        ("Case I limb without K_h, D_h (mass only)", (heavy_arm, ImpedanceHuman(ref, level="passive", K_h=(0, 0),
                                                                                D_h=(0, 0)), table_i(), L3)),
        ("**light limb (1.75 kg, K_h = (3, 2), D_h = (0.8, 0.5))**", (light_arm, light, table_i(), L3)),
    ]
    rows3 = []
    for label, args in variants:
        re = [-4.7, -2.4, 0.7] if args is None else stability_scan(args[0], args[1], ref, args[2], args[3])
        rows3.append((label, *(f"{x:+.2f}" for x in re)))
    t3 = _md_table(("linearized loop (k_fast = 3, passive, mid-path)", "L = 1", "L = 2", "L = 4"), rows3)
    return ("**Inner loops compared** (Case I limb: 2 kg, K_h = (10, 6), D_h = (3, 2); linearized at mid-path with "
            "learning off; Case I runs with each loop's own derived bounds):\n\n" + t1 +
            "\n\n**Learning rates compared** (Case I, velocity loop; the L upper bound is derived as "
            "L_eff max − τ-gain(γ = −0.5), so the memory rates get a higher one: the last row holds it at the "
            "paper rates' value to separate the two effects):\n\n" + t2 +
            "\n\n**Linearization: the issue's numbers against ours** (largest real part [1/s]):\n\n" + t3)


EXTRA_ANALYSES = {"cao2021/3.1": _extra_31, "cao2021/3.2": _extra_32, "cao2021/3.3": _extra_33,
                  "cao2021/3.4": _extra_34, "han2023/case1": _extra_han_case1}


#: notes several sections share, stated once per report: anchor -> (scenario id prefix, title ("" for none),
#: text); :func:`aan.report.render.shared_note_lines` states each after the first section whose id starts with
#: the prefix, and the sections link to the anchor
SHARED_NOTES = {
    "xu2023-emg-calibration": ("xu2023/", "EMG calibration (every `xu2023/*` section).", CALIBRATION_NOTE),
    "xu2023-assumptions": ("xu2023/", "", ASSUMPTIONS),
}
