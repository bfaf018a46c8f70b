"""Han 2023 per-operation metrics: what the mutation run (docs/mutation.md) found untested in
aan.metrics.han: the 1-based ``trial`` numbers and the default robot (robot 0 of a batch of two).

Oracle: a hand-built result (no simulation) in which signal k of robot b in trial i has mean
100 i + 10 b + k and RMS that + 0.25, so robot 0's numbers are 100 i + k.
"""

from __future__ import annotations

import numpy as np
import pytest

from aan.metrics import han_trial_metrics
from aan.sim import SimOptions, TrialSummary
from aan.sim.result import SimulationResult
from aan.sim.safety import COUNTER_NAMES

NAMES = ("cart_err", "u1", "u2", "F_par", "F_perp_abs", "F_perp", "motor_u1", "motor_u2")


def _result(trials=2, B=2):
    summaries = []
    for i in range(trials):
        base = 100.0 * i + 10.0 * np.arange(B)[:, None] + np.arange(len(NAMES))[None, :]
        summaries.append(TrialSummary(i, NAMES, base, base + 0.25, base + 0.5, np.zeros((B, 4))))
    rec = {"L1": np.array([1.0, 2.0]), "L2": np.array([3.0, 4.0]), "gamma": np.array([0.5, 0.6]),
           "eta": np.array([0.1, 0.2]), "clamps_L": np.array([0, 1]), "clamps_gamma": np.array([0, 2])}
    opts = SimOptions(dt=0.1, trial_period=2.0, trials=trials)
    return SimulationResult(names=NAMES, time=np.zeros(0), traces=np.zeros((0, B, 0, len(NAMES))), trace_trials=(),
                            summaries=summaries, records=[rec] * trials,
                            counters=np.zeros((trials, B, len(COUNTER_NAMES)), dtype=np.int64),
                            counter_names=COUNTER_NAMES, kernel_status=np.zeros((trials, B), dtype=np.int64),
                            samples=np.full((trials, B), opts.steps_per_trial + 1), options=opts)


def test_trials_are_numbered_from_one_and_the_default_robot_is_robot_zero():
    rows = han_trial_metrics(_result())
    assert [r["trial"] for r in rows] == [1, 2]
    assert [r["cartesian_error_mean"] for r in rows] == [0.0, 100.0]      # robot 0: 100 i + 0
    assert [r["cartesian_rms"] for r in rows] == [0.25, 100.25]
    # ∫(u₁² + u₂²) dt of the applied command: (RMS(u₁)² + RMS(u₂)²) T with RMS = 100 i + k + 0.25, T = 2 s
    assert [r["energy"] for r in rows] == [pytest.approx((1.25 ** 2 + 2.25 ** 2) * 2),
                                           pytest.approx((101.25 ** 2 + 102.25 ** 2) * 2)]
    # the SEA's motor input (signals 6, 7)
    assert [r["energy_motor"] for r in rows] == [pytest.approx((6.25 ** 2 + 7.25 ** 2) * 2),
                                                 pytest.approx((106.25 ** 2 + 107.25 ** 2) * 2)]
    assert [r["r_tangential"] for r in rows] == [3.0, 103.0]
    assert rows[0]["L"] == [1.0, 3.0] and rows[0]["gamma"] == 0.5 and rows[0]["clamps_gamma"] == 0
