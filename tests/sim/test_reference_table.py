"""The tabulated reference (engine._reference_tables): where the reference row (and the row its kinematics read)
is one for the batch, the loop reads r and the kinematics at r from one table filled on the RK4 stages' times.

Oracle: the same runs with the tables off (``REFERENCE_TABLE_MAX_BYTES = 0``, the loop evaluates them), which
must agree bit for bit: the table holds the kernels' own values at the stages' own times. A table filled at
a wrong time (a stage's t + dt/2 for t + dt, a row off by one) changes the results in the last bits at least.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import aan.sim.engine as engine
from aan.controllers import HanController, ImpedanceController
from aan.patients import HumanCohort, ImpedanceHuman
from aan.robots import HAN_LINKS, Arm2, SEAArm2
from aan.sim import SafetyConfig, SimOptions, simulate
from aan.trajectories import RoundTripReaching, Setpoint

REF = RoundTripReaching(period=0.4, blend=0.1)
OPTS = SimOptions(dt=1e-3, trial_period=0.4, trials=3, reset=False, record_every=7, record_trials="all",
                  parallel=False)
SAFETY = SafetyConfig(torque_limit=(30.0, 30.0))


def _han(B=1, per_robot_plants=False, model=HAN_LINKS, options=OPTS):
    robot = SEAArm2()
    human = ImpedanceHuman(REF, level="positive")
    ctrl = HanController(model=model)
    q0, qd0, _ = REF.joint([0.0])
    params = None
    if per_robot_plants:
        params = np.tile(robot.packed(), (B, 1))
        params[:, 0] *= np.linspace(1.0, 1.2, B)  # one plant row per robot
    return dict(robot=robot, patient=human, reference=REF, controller=ctrl,
                q0=np.tile(q0[0], (B, 1)), qd0=qd0[0], options=options, safety=SAFETY, robot_params=params)


def _pair(monkeypatch, **kw):
    """(with tables, without tables) of one run."""
    a = simulate(**kw)
    with monkeypatch.context() as m:
        m.setattr(engine, "REFERENCE_TABLE_MAX_BYTES", 0)
        b = simulate(**kw)
    return a, b


def _assert_bit_equal(a, b):
    assert a.names == b.names
    for sa, sb in zip(a.summaries, b.summaries, strict=True):
        for f in ("mean", "rms", "final", "x_end"):
            np.testing.assert_array_equal(getattr(sa, f), getattr(sb, f), err_msg=f"trial {sa.index}: {f}")
    np.testing.assert_array_equal(a.traces, b.traces)
    np.testing.assert_array_equal(a.counters, b.counters)


def _tables(kw):
    """What the engine would pass for this run: (rtab rows, ktab rows)."""
    robot, ctrl = kw["robot"], kw["controller"]
    rows = {"robot": np.atleast_2d(robot.packed() if kw["robot_params"] is None else kw["robot_params"]),
            "reference": np.atleast_2d(kw["reference"].packed())}
    pm = ctrl.model_packed()
    pm = rows["robot"][:, :robot.n_model_params] if pm is None else np.atleast_2d(pm)
    shared = np.all(pm == rows["robot"][:, :robot.n_model_params], axis=1)
    B = np.atleast_2d(kw["q0"]).shape[0]
    rt, kt = engine._reference_tables(robot, kw["reference"], ctrl, rows, pm, shared,
                                      kw["options"].steps_per_trial, B * kw["options"].trials,
                                      simd=kw["options"].simd)
    return rt.shape[0], kt.shape[0]


def test_han_loop_reads_both_tables_and_matches_evaluating_them(monkeypatch):
    """Han's law reads J(q_d) and p(q_d) every stage: with the model's links (one row), both tables are used."""
    kw = _han()
    assert _tables(kw) == (OPTS.steps_per_trial + 1,) * 2
    a, b = _pair(monkeypatch, **kw)
    assert np.all(a.kernel_status == 0)
    _assert_bit_equal(a, b)


def test_per_robot_plants_with_an_exact_model_evaluate_the_kinematics_but_read_r(monkeypatch):
    """Each robot's kinematics read its own plant row (model = plant): no kinematics table, r still shared."""
    kw = _han(B=3, per_robot_plants=True, model=None)
    assert _tables(kw) == (OPTS.steps_per_trial + 1, 1)
    a, b = _pair(monkeypatch, **kw)
    _assert_bit_equal(a, b)


@pytest.mark.slow
def test_zoh_control_reads_the_tables_only_where_it_evaluates(monkeypatch):
    """(slow: ~19 s of compiling a zoh SEA loop that no other CI test needs)"""
    kw = _han(B=2, options=replace(OPTS, control="zoh", control_period=2e-3))
    a, b = _pair(monkeypatch, **kw)
    _assert_bit_equal(a, b)


def test_when_the_engine_evaluates_the_reference_in_the_loop():
    base = _han()
    assert _tables({**base, "options": replace(OPTS, trials=1)}) == (1, 1)       # one robot, one trial
    assert _tables({**base, "options": replace(OPTS, simd=True)}) == (1, 1)      # the lanes loop evaluates r
    per_robot = RoundTripReaching(period=0.4, blend=0.1)
    per_robot.packed = lambda: np.tile(REF.packed(), (2, 1))                     # one reference row per robot
    assert _tables({**base, "reference": per_robot, "q0": np.zeros((2, 2))}) == (1, 1)
    cao = dict(robot=Arm2(), reference=Setpoint([1.0, 0.0]), controller=ImpedanceController(K=20.0, D=4.0),
               robot_params=None, q0=np.zeros(2), options=OPTS)
    assert _tables(cao) == (1, 1)                                                # a constant: not worth it


def test_a_trial_too_long_for_the_table_budget_evaluates_in_the_loop(monkeypatch):
    kw = _han()
    width = 3 * 2 + 6  # r (q_d, q̇_d, q̈_d) and the kinematics (p, J) of a 2-DOF arm
    need = (OPTS.steps_per_trial + 1) * 3 * width * 8
    monkeypatch.setattr(engine, "REFERENCE_TABLE_MAX_BYTES", need)
    assert _tables(kw)[0] > 1
    monkeypatch.setattr(engine, "REFERENCE_TABLE_MAX_BYTES", need - 1)
    assert _tables(kw) == (1, 1)


@pytest.mark.parametrize("parallel", [False, pytest.param(True, marks=pytest.mark.slow)])
def test_cohort_of_humans_on_one_reference(monkeypatch, parallel):
    """Per-robot patient rows (a cohort of limbs, some passive, some leading the reference) on one reference:
    both tables, bit for bit (the parallel build is slow-marked: ~40 s of compiling an SEA loop)."""
    B = 6
    humans = [ImpedanceHuman(REF, level=("passive", "positive", "active")[b % 3], K_h=(5.0 + b, 3.0 + b))
              for b in range(B)]
    kw = _han(B=B, options=replace(OPTS, parallel=parallel))
    kw["patient"] = HumanCohort(humans)
    assert _tables(kw) == (OPTS.steps_per_trial + 1,) * 2
    a, b = _pair(monkeypatch, **kw)
    _assert_bit_equal(a, b)
