"""Per-operation metrics of Han 2023 (eqs. (52)–(53)) from a run's trial summaries.

* ``cartesian_error_mean``: eq. (52) as printed, (1/T)∫‖p − p_d‖ dt — a time mean of the
  Euclidean distance (the paper calls it "RMSE"; it is not a root mean square) [m];
* ``cartesian_rms``: the true RMS of that distance [m];
* ``energy``: eq. (53), J_i = ∫(u₁² + u₂²) dt over the operation [N² m² s] (u = robot-level command);
* ``r_tangential``, ``r_vertical``: the evaluation factors of eqs. (26)–(27) of this operation [N];
* ``L``, ``gamma``, ``eta``: the adaptation state used in this operation.
"""

from __future__ import annotations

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
            "energy": float(s.get("mean", "u_sq")[robot, 0] * T),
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
