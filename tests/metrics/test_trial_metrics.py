"""Cao 2021 per-trial metrics (aan.metrics.trial): each key reads its own statistic of its own signal.

The oracle is a hand-built result whose mean, RMS and final tables hold different numbers for every signal
(no simulation): a key that read the wrong statistic or the wrong column would report another number.
"""

from __future__ import annotations

import numpy as np
import pytest

from aan.metrics import stiffness_mean, trial_metrics
from aan.sim import SimOptions, TrialSummary
from aan.sim.result import SimulationResult
from aan.sim.safety import COUNTER_NAMES

NAMES = ("s1", "s2", "tau_h1", "tau_h2", "K11", "K12", "K21", "K22")


def _result(B=2, trials=2):
    """Signal k of robot b in trial i: mean 100 i + 10 b + k, rms that + 0.25, final that + 0.5."""
    summaries = []
    for i in range(trials):
        base = 100.0 * i + 10.0 * np.arange(B)[:, None] + np.arange(len(NAMES))[None, :]
        summaries.append(TrialSummary(i, NAMES, base, base + 0.25, base + 0.5, np.zeros((B, 4))))
    records = [{"w": np.array([0.4, 0.6]) + i, "c": np.array([1.5, 2.5]) + i} for i in range(trials)]
    opts = SimOptions(dt=0.1, trial_period=1.0, trials=trials)
    return SimulationResult(names=NAMES, time=np.zeros(0), traces=np.zeros((0, B, 0, len(NAMES))), trace_trials=(),
                            summaries=summaries, records=records,
                            counters=np.zeros((trials, B, len(COUNTER_NAMES)), dtype=np.int64),
                            counter_names=COUNTER_NAMES, kernel_status=np.zeros((trials, B), dtype=np.int64),
                            samples=np.full((trials, B), opts.steps_per_trial + 1), options=opts)


@pytest.mark.parametrize("robot", [0, 1])
def test_each_key_reads_its_statistic_and_signal(robot):
    res = _result()
    rows = trial_metrics(res, robot=robot)
    for i, row in enumerate(rows):
        b = 100.0 * i + 10.0 * robot
        assert row["trial"] == i + 1 and row["status"] == "ok"
        assert row["error_end"] == [b + 0.5, b + 1.5]          # final s1, s2
        assert row["error_mean"] == [b + 0.0, b + 1.0]         # mean s1, s2
        assert row["error_rms"] == [b + 0.25, b + 1.25]        # rms s1, s2
        assert row["interaction_mean"] == [b + 2.0, b + 3.0]   # mean τ_h1, τ_h2
        assert row["stiffness_mean"] == [[b + 4.0, b + 5.0], [b + 6.0, b + 7.0]]  # row-major K11 K12 / K21 K22
        assert row["w"] == pytest.approx(0.4 + 0.2 * robot + i) and row["c"] == pytest.approx(1.5 + robot + i)
        assert row["saturations"] == 0 and row["diverged"] is False
    K = stiffness_mean(res)
    assert K.shape == (2, 2, 2, 2)
    np.testing.assert_array_equal(K[1, 1], [[114.0, 115.0], [116.0, 117.0]])
