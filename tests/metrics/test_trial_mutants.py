"""Per-trial metrics: what the mutation run (docs/mutation.md) found untested in aan.metrics.trial.

* the default robot of ``trial_metrics`` and ``mark_status`` is robot 0 (the scenario registry
  calls both without ``robot``), also in a batch of two whose robots differ;
* every record key except ``w`` becomes a float column, including keys that sort after "w".

The oracle is a hand-built result (no simulation): signal k of robot b in trial i has mean
100 i + 10 b + k, so robot 0's numbers are 100 i + k and robot 1's are 100 i + 10 + k.
"""

from __future__ import annotations

import numpy as np

from aan.metrics import trial_metrics
from aan.metrics.trial import mark_status
from aan.sim import SimOptions, TrialSummary
from aan.sim.result import SimulationResult
from aan.sim.safety import COUNTER_NAMES

NAMES = ("s1", "s2", "tau_h1", "tau_h2")


def _result(kernel_status):
    trials, B = kernel_status.shape
    summaries = []
    for i in range(trials):
        base = 100.0 * i + 10.0 * np.arange(B)[:, None] + np.arange(len(NAMES))[None, :]
        summaries.append(TrialSummary(i, NAMES, base, base + 0.25, base + 0.5, np.zeros((B, 4))))
    # keys on both sides of "w" in sort order
    records = [{"w": np.array([0.4, 0.6]), "alpha": np.array([1.0, 2.0]), "zeta": np.array([3.0, 4.0])}
               for _ in range(trials)]
    opts = SimOptions(dt=0.1, trial_period=1.0, trials=trials)
    return SimulationResult(names=NAMES, time=np.zeros(0), traces=np.zeros((0, B, 0, len(NAMES))), trace_trials=(),
                            summaries=summaries, records=records,
                            counters=np.zeros((trials, B, len(COUNTER_NAMES)), dtype=np.int64),
                            counter_names=COUNTER_NAMES, kernel_status=kernel_status,
                            samples=np.full((trials, B), opts.steps_per_trial + 1), options=opts)


def test_default_robot_is_robot_zero_of_a_batch_of_two():
    rows = trial_metrics(_result(np.zeros((2, 2), dtype=np.int64)))
    assert [r["error_mean"] for r in rows] == [[0.0, 1.0], [100.0, 101.0]]   # robot 0, not robot 1 (10, 11)
    assert [r["w"] for r in rows] == [0.4, 0.4]


def test_every_record_key_but_w_is_a_column_whatever_its_name():
    row = trial_metrics(_result(np.zeros((1, 2), dtype=np.int64)), robot=1)[0]
    assert row["w"] == 0.6
    assert row["alpha"] == 2.0 and row["zeta"] == 4.0   # "zeta" sorts after "w"


def test_mark_status_default_robot_is_robot_zero():
    # robot 1 diverged in trial 1 (kernel status 1), robot 0 ran fine
    res = _result(np.array([[0, 1]], dtype=np.int64))
    rows = mark_status([{"trial": 1, "error_end": 1.5}], res)
    assert rows[0]["status"] == "ok" and rows[0]["error_end"] == 1.5
    # the same row for robot 1 has no result: the test tells the two robots apart
    rows1 = mark_status([{"trial": 1, "error_end": 1.5}], res, 1)
    assert rows1[0]["status"] == "diverged" and rows1[0]["error_end"] is None
