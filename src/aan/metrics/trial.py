"""Per-trial metrics in the papers' terms, computed from a run's trial summaries.

Cao 2021 reports, per trial ("iteration"):

* ``error_end``: the filtered tracking error s at the trial's end (what the paper
  calls the "tracking errors" of each iteration) [rad];
* ``error_mean`` / ``error_rms``: mean and RMS of s over the trial [rad];
* ``stiffness_mean``: the trial mean of every element of K (2x2) [N m/rad];
* ``interaction_mean``: the trial mean of the interaction torque [N m];
* ``w``: the interaction factor used in the trial.

Means are sample means over the step grid including both endpoints.

A trial in which the robot failed (status ``diverged``, ``out_of_workspace``, ``held`` or
``after_fault``, see :data:`aan.sim.result.STATUSES`) has no result: :func:`mark_status` sets its
numbers to ``None`` and says where the robot stopped. Every metrics function here applies it.
"""

from __future__ import annotations

import numpy as np

from ..sim.result import STATUSES, SimulationResult

#: keys a failed trial keeps: what happened, not what it measured
BOOKKEEPING = frozenset({"trial", "robot", "subject", "status", "stopped", "diverged", "safety_events",
                         "sensor_holds", "command_holds", "saturations", "rate_limited"})


def mark_status(rows: list[dict], result: SimulationResult, robot: int = 0) -> list[dict]:
    """Add ``status`` to each per-trial row and blank the numbers of failed trials.

    For a row of a trial whose status is not ``ok``, every value except the bookkeeping keys
    (:data:`BOOKKEEPING`) becomes ``None`` and ``stopped`` gives ``{"status", "trial", "time"}`` of the
    robot's first failure (``time`` [s] within that trial, ``None`` if that trial ran to its end).
    Rows are changed in place and returned; applying it twice changes nothing.
    """
    st = result.status
    fault = result.fault(robot)
    for row in rows:
        i = row["trial"] - 1
        name = STATUSES[int(st[i, robot])]
        row["status"] = name
        if name != "ok":
            for k in row:
                if k not in BOOKKEEPING:
                    row[k] = None
            row["stopped"] = fault
    return rows


def trial_metrics(result: SimulationResult, robot: int = 0) -> list[dict]:
    """One dict per trial for one robot of the batch (JSON-ready lists and floats)."""
    names = result.names
    have_K = all(n in names for n in ("K11", "K12", "K21", "K22"))
    rows = []
    for i, s in enumerate(result.summaries):
        row = {
            "trial": i + 1,
            "error_end": s.get("final", "s1", "s2")[robot].tolist(),
            "error_mean": s.get("mean", "s1", "s2")[robot].tolist(),
            "error_rms": s.get("rms", "s1", "s2")[robot].tolist(),
            "interaction_mean": s.get("mean", "tau_h1", "tau_h2")[robot].tolist(),
        }
        if have_K:
            row["stiffness_mean"] = s.get("mean", "K11", "K12", "K21", "K22")[robot].reshape(2, 2).tolist()
        rec = result.records[i]
        row["w"] = float(rec["w"][robot]) if "w" in rec else None
        for k, v in rec.items():
            if k != "w":
                row[k] = float(v[robot])
        row["diverged"] = bool(result.diverged[i, robot])
        row.update({n: int(result.counters[i, robot, j]) for j, n in enumerate(result.counter_names)})
        rows.append(row)
    return mark_status(rows, result, robot)


def stiffness_mean(result: SimulationResult) -> np.ndarray:
    """Trial means of K, shape (trials, B, 2, 2)."""
    return result.stat("mean", "K11", "K12", "K21", "K22").reshape(result.n_trials, result.batch_size, 2, 2)
