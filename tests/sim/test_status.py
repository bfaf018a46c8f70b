"""A failed robot never reports a number that looks like a result.

Oracles: the stop time of an out-of-workspace trial is the first crossing of the bound in an
independent run without the check (same kernel path up to the crossing, so the same samples);
statuses follow from the counters and kernel codes by their definitions; Parquet is read back with
pyarrow alone.
"""

import json
import math

import numpy as np
import pyarrow.parquet as pq
import pytest

from aan._validate import ConfigError
from aan.controllers import CaoController, FixedFactor
from aan.metrics import trial_metrics
from aan.patients import ConstantTorque
from aan.robots import Arm2, HipKneeRobot, SEAArm2
from aan.sim import SafetyConfig, SimOptions, simulate
from aan.sim.result import STATUSES
from aan.sim.safety import WorkspaceLimits
from aan.trajectories import Setpoint

OPT = SimOptions(dt=1e-3, trial_period=2.0, trials=3, record_every=1)


def cao(q0=(3.0, 2.0), safety=SafetyConfig(torque_limit=(1000.0, 1000.0)), options=OPT):
    return simulate(Arm2(), ConstantTorque([10.0, 0.0]), Setpoint([1.0, 0.0]),
                    CaoController(factor=FixedFactor(0.4)), q0=q0, qd0=[1.0, 0.0], options=options, safety=safety)


def test_out_of_workspace_stops_at_the_first_crossing():
    """q1 starts at 3 rad and overshoots to ≈3.0126 rad at first; a bound at 3.005 rad is crossed then."""
    free = cao(safety=SafetyConfig(torque_limit=(1000.0, 1000.0), workspace="off"))
    q1 = free.signal("q1", 0)
    k = int(np.argmax(q1 > 3.005))
    assert k > 0 and q1[k - 1] <= 3.005 < q1[k]
    ws = WorkspaceLimits((-10.0, -10.0), (3.005, 10.0), (50.0, 50.0))
    res = cao(safety=SafetyConfig(torque_limit=(1000.0, 1000.0), workspace=ws))
    assert res.status_name(0) == "out_of_workspace"
    assert not res.diverged.any()
    assert int(res.samples[0, 0]) == k  # samples 0 … k−1 were logged; the step to k crossed
    np.testing.assert_array_equal(res.signal("q1", 0)[:k], q1[:k])
    assert np.isnan(res.signal("q1", 0)[k:]).all()
    f = res.fault()
    assert f == {"status": "out_of_workspace", "trial": 1, "time": pytest.approx(k * 1e-3)}
    # later trials follow a fault: no result either
    assert [res.status_name(i) for i in range(3)] == ["out_of_workspace", "after_fault", "after_fault"]
    assert not res.valid.any() and not res.robot_valid.any()


def test_default_workspace_never_binds_on_the_paper_run_and_catches_a_runaway():
    ok = cao()
    assert ok.valid.all() and ok.fault() is None
    assert all(r["status"] == "ok" and r["error_end"] is not None for r in trial_metrics(ok))
    # 1e308 is finite: not "diverged", but no device gets there
    bad = cao(q0=(1e308, 1e308))
    assert bad.status_name(0) == "out_of_workspace"
    rows = trial_metrics(bad)
    assert all(r["error_end"] is None and r["stiffness_mean"] is None and r["w"] is None for r in rows)
    assert rows[0]["stopped"]["trial"] == 1
    json.dumps(rows, allow_nan=False)


def test_held_robot_has_no_result():
    """q1 = 3 rad is beyond a 2.5 rad sensor limit: the controller is never in charge (held)."""
    res = cao(safety=SafetyConfig(torque_limit=(1000.0, 1000.0), position_limit=2.5, workspace="off"))
    assert res.counters[0, 0, 0] > 0  # sensor holds
    assert res.status_name(0) == "held"
    assert not res.diverged.any() and res.kernel_status.max() == 0
    rows = trial_metrics(res)
    assert rows[0]["status"] == "held" and rows[0]["error_end"] is None
    assert rows[0]["sensor_holds"] > 0  # the counters say what happened
    assert rows[0]["stopped"] == {"status": "held", "trial": 1, "time": None}  # ran to the end, held


def test_batch_counts_and_parquet_status_column(tmp_path):
    """Three robots, the middle one runs away: counts exclude it; the table's numbers for it are null."""
    res = cao(q0=[[3.0, 2.0], [1e308, 1e308], [2.5, 1.0]])
    assert res.summary_counts() == {"robots": 3, "ok": 2, "diverged": 0, "out_of_workspace": 1, "held": 0,
                                                  "protective_stop": 0}
    assert res.robot_valid.tolist() == [True, False, True]
    path = tmp_path / "t.parquet"
    res.to_parquet(path, metadata={"note": "x"})
    t = pq.read_table(path)
    rows = t.to_pylist()
    assert len(rows) == 9
    for r in rows:
        if r["robot"] == 1:
            assert r["status"] in ("out_of_workspace", "after_fault")
            assert r["mean_q1"] is None and r["final_s1"] is None
        else:
            assert r["status"] == "ok" and math.isfinite(r["mean_q1"])
            assert r["stopped_time"] is None
    assert rows[1]["stopped_time"] == pytest.approx(1e-3)
    prov = json.loads(t.schema.metadata[b"aan"])
    assert prov["note"] == "x" and prov["batch_size"] == 3
    assert prov["packages"]["numpy"] == np.__version__
    assert prov["options"]["trial_period"] == 2.0 and prov["safety"]["workspace"] == "robot"
    assert set(prov["aan"]) == {"version", "commit", "dirty"}


def test_statuses_are_documented_and_ordered():
    assert STATUSES[0] == "ok"
    assert set(STATUSES) == {"ok", "diverged", "out_of_workspace", "held", "after_fault", "protective_stop"}


@pytest.mark.parametrize("robot", [Arm2(), SEAArm2(), HipKneeRobot()])
def test_every_robot_declares_a_workspace(robot):
    ws = robot.workspace_limits
    assert ws.n_dof == robot.n_dof and ws.source
    p = SafetyConfig().workspace_packed(robot)
    assert p.shape == (3 * robot.n_dof,) and np.isfinite(p).all()
    assert np.isinf(SafetyConfig(workspace="off").workspace_packed(robot)).all()


@pytest.mark.parametrize("kw, field", [
    (dict(position_lo=(0.0, 0.0), position_hi=(0.0, 1.0), velocity=(1.0, 1.0)), "joint 1"),
    (dict(position_lo=(0.0, 0.0), position_hi=(1.0, 1.0), velocity=(1.0, -1.0)), "velocity bound of joint 2"),
    (dict(position_lo=(0.0,), position_hi=(1.0, 1.0), velocity=(1.0, 1.0)), "one entry per joint"),
    (dict(position_lo=(0.0, -math.inf), position_hi=(1.0, 1.0), velocity=(1.0, 1.0)), "finite"),
])
def test_workspace_validation(kw, field):
    with pytest.raises(ConfigError, match=field):
        WorkspaceLimits(**kw)
    with pytest.raises(ConfigError, match="workspace"):
        SafetyConfig(workspace="none")
