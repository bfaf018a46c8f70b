"""Per-operation metrics of Han 2023 (eqs. (52)–(53)) from a run's trial summaries.

* ``cartesian_error_mean``: eq. (52) as printed, (1/T)∫‖p − p_d‖ dt — a time mean of the
  Euclidean distance (the paper calls it "RMSE"; it is not a root mean square) [m];
* ``cartesian_rms``: the true RMS of that distance [m];
* ``energy``: eq. (53), J_i = ∫(u₁² + u₂²) dt over the operation [N² m² s], u the robot-level command as
  applied: after the safety stage's saturation and rate limit (the law's own output can exceed what the
  stage lets through: with a 10.21 N m limit at most 2 · 10.21² · T can be applied);
* ``energy_motor``: the same integral of the SEA's motor input u of eqs. (2)/(9) (the literal reading of
  "u" in eq. (53); recorded by the SEA arm as ``motor_u1``, ``motor_u2``; ``None`` on a robot without it);
* ``r_tangential``, ``r_vertical``: the evaluation factors of eqs. (26)–(27) of this operation [N];
* ``L``, ``gamma``, ``eta``: the adaptation state used in this operation.

Per subject of a cohort (``han2023/subjects``), :func:`subject_statistics` compares the first 4 with the last 4
operations (means, one-way ANOVA and Tukey HSD); :func:`subjects_summary` is what ``aan run --json`` adds.
"""

from __future__ import annotations

import numpy as np

from ..sim.result import SimulationResult
from .trial import mark_status


def han_trial_metrics(result: SimulationResult, robot: int = 0) -> list[dict]:
    T = result.options.trial_period
    vertical = result.meta.get("vertical", "abs")
    rows = []
    for i, s in enumerate(result.summaries):
        rec = result.records[i]
        rows.append({
            "trial": i + 1,
            "cartesian_error_mean": float(s.get("mean", "cart_err")[robot, 0]),
            "cartesian_rms": float(s.get("rms", "cart_err")[robot, 0]),
            "energy": float((s.get("rms", "u1", "u2")[robot] ** 2).sum() * T),
            "energy_motor": (float((s.get("rms", "motor_u1", "motor_u2")[robot] ** 2).sum() * T)
                             if "motor_u1" in s.names else None),
            "r_tangential": float(s.get("mean", "F_par")[robot, 0]),
            "r_vertical": float(s.get("mean", "F_perp_abs" if vertical == "abs" else "F_perp")[robot, 0]),
            "L": [float(rec["L1"][robot]), float(rec["L2"][robot])],
            "gamma": float(rec["gamma"][robot]),
            "eta": float(rec["eta"][robot]),
            "clamps_L": int(rec["clamps_L"][robot]),
            "clamps_gamma": int(rec["clamps_gamma"][robot]),
            "diverged": bool(result.diverged[i, robot]),
            **{n: int(result.counters[i, robot, j]) for j, n in enumerate(result.counter_names)},
        })
    return mark_status(rows, result, robot)


def subject_statistics(result) -> list[dict]:
    """Per subject (robot of the batch): first-4 / last-4 means of the Cartesian error [m] and the effort
    [N² m² s], each with one-way ANOVA and Tukey HSD p-values; ``holds`` counts the safety stage's holds. A
    subject whose run failed has ``None`` for every statistic, with ``status`` and ``stopped``."""
    from scipy import stats

    rows = []
    for b in range(result.batch_size):
        fault = result.fault(b)
        if fault is not None:
            # a subject whose run failed has no statistics: it is excluded and says why
            rows.append({"subject": b + 1, **{f"{q}_{k}": None for q in ("error", "effort")
                                               for k in ("first4", "last4", "p_anova", "p_tukey")},
                         "status": fault["status"], "stopped": fault,
                         "diverged": bool(result.diverged[:, b].any()),
                         "holds": int(result.counters[:, b, :2].sum())})
            continue
        m = han_trial_metrics(result, robot=b)
        e = np.array([r["cartesian_error_mean"] for r in m])
        E = np.array([r["energy"] for r in m])
        row = {"subject": b + 1}
        for name, x in (("error", e), ("effort", E)):
            first, last = x[:4], x[-4:]
            row[f"{name}_first4"] = float(first.mean())
            row[f"{name}_last4"] = float(last.mean())
            same = np.allclose(first, last, rtol=0, atol=1e-15) or (np.ptp(first) == 0 and np.ptp(last) == 0)
            row[f"{name}_p_anova"] = 1.0 if same else float(stats.f_oneway(first, last).pvalue)
            row[f"{name}_p_tukey"] = 1.0 if same else float(stats.tukey_hsd(first, last).pvalue[0, 1])
        row["status"] = "ok"
        row["diverged"] = bool(result.diverged[:, b].any())
        row["holds"] = int(result.counters[:, b, :2].sum())
        rows.append(row)
    return rows


def subjects_summary(results) -> dict:
    """``aan run han2023/subjects --json``: per-subject statistics beside the trials of subject 1.

    ``results``: ``{run name: (run, result, metrics)}`` of the one cohort run. Returns ``{"subjects": rows of
    :func:`subject_statistics`, "subjects_excluded": how many subjects failed}``."""
    (_, res, _), = results.values()
    rows = subject_statistics(res)
    return {"subjects": rows, "subjects_excluded": sum(r["status"] != "ok" for r in rows)}
