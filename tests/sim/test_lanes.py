"""The batch-vectorised loop (``SimOptions(simd=True)``, :mod:`aan.sim._loop_lanes`) against the reference loop.

Oracles:

* its sin/cos (:func:`aan.sim._lanes.sincos_vec`) against libm's, in ulps;
* a lanes copy of a kernel (:func:`aan.sim._lanes.lane_kernel`) against the kernel itself, and its machine
  code: no call to libm's sin/cos is left;
* a cohort against the reference loop: statuses, counters and sample counts equal; every per-trial mean, RMS
  and final value within 1e-9 of the reference, relative to that signal's size in the cohort (as
  tests/sim/test_fastmath.py); traces too;
* robots that meet a fault, saturation, a rate limit or divergence: the reference loop re-runs them, so their
  results are the reference loop's **bit for bit**, and so are their counters and statuses.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numba as nb
import numpy as np
import pytest

from aan._validate import ConfigError
from aan.controllers import CaoController, TorqueFactor
from aan.patients import ConstantTorque
from aan.robots import Arm2
from aan.sim import SafetyConfig, SimOptions, simulate
from aan.sim._lanes import lane_kernel, sincos_vec
from aan.trajectories import Setpoint

REL = 1e-9


@nb.njit
def _sincos_many(x):
    s = np.empty_like(x)
    c = np.empty_like(x)
    for i in range(x.size):
        s[i], c[i] = sincos_vec(x[i])
    return s, c


def _ulps(a, b):
    return np.abs(a - b) / np.spacing(np.maximum(np.abs(b), np.finfo(float).tiny))


@pytest.mark.parametrize("bound", [math.pi / 4, 10.0, 1e3, 1e5])
def test_sincos_is_within_two_ulp_of_libm(bound):
    rng = np.random.default_rng(int(bound * 7))
    x = rng.uniform(-bound, bound, 200_000)
    s, c = _sincos_many(x)
    assert _ulps(s, np.sin(x)).max() <= 2.0
    assert _ulps(c, np.cos(x)).max() <= 2.0


def test_sincos_at_quadrant_edges_and_non_finite_inputs():
    k = np.arange(-40, 41)
    x = np.concatenate([k * math.pi / 4, k * math.pi / 2 + 1e-12, [0.0, -0.0, 1e-300]])
    s, c = _sincos_many(x)
    # absolute error at the zeros of sin/cos (relative error there has no meaning)
    assert np.max(np.abs(s - np.sin(x))) <= 4 * np.finfo(float).eps
    assert np.max(np.abs(c - np.cos(x))) <= 4 * np.finfo(float).eps
    s, c = _sincos_many(np.array([np.nan, np.inf, -np.inf]))
    assert np.isnan(s).all() and np.isnan(c).all()


def test_lane_copy_of_a_kernel_matches_it_and_calls_no_libm():
    from aan.robots.arm2 import dynamics
    from aan.sim.layout import N_DYN

    copy = lane_kernel(dynamics)
    assert copy is not dynamics and lane_kernel(dynamics) is copy  # one copy per kernel

    @nb.njit
    def run(f, p, X):
        out = np.zeros((X.shape[0], N_DYN))
        for i in range(X.shape[0]):
            f(p, X[i], out[i])
        return out

    rng = np.random.default_rng(0)
    X = rng.uniform(-3.0, 3.0, (500, 4))
    p = Arm2().packed()
    ref, got = run(dynamics, p, X), run(copy, p, X)
    scale = np.max(np.abs(ref), axis=0) + 1e-300
    assert np.max(np.abs(got - ref) / scale) <= 1e-14

    @nb.njit
    def one(p, x, d):
        copy(p, x, d)

    one(p, X[0], np.zeros(N_DYN))
    llvm = "\n".join(one.inspect_llvm().values())
    assert "@llvm.fma.f64" in llvm
    assert not any(f"@{f}(" in llvm or f"@llvm.{f}.f64" in llvm for f in ("sin", "cos"))


def _cohort(B, seed=3):
    rng = np.random.default_rng(seed)
    torque = rng.uniform(-15.0, 15.0, (B, 2))
    q0 = rng.uniform(-0.5, 0.5, (B, 2)) + [1.0, 0.0]
    args = (Arm2(), ConstantTorque(torque), Setpoint([1.0, 0.0]),
            CaoController(factor=TorqueFactor(tau_star=4.0, w_first=0.4)))
    return args, q0


def _compare(ref, lanes):
    assert np.array_equal(ref.kernel_status, lanes.kernel_status)
    assert np.array_equal(ref.counters, lanes.counters)
    assert np.array_equal(ref.samples, lanes.samples)
    for s, f in zip(ref.summaries, lanes.summaries):
        scale = np.max(np.abs(s.rms), axis=0) + 1e-300
        for a, b in ((s.mean, f.mean), (s.rms, f.rms), (s.final, f.final)):
            err = np.max(np.abs(a - b), axis=0) / scale
            worst = int(np.argmax(err))
            assert err[worst] <= REL, f"trial {s.index}: {s.names[worst]} differs by {err[worst]:.2e} of its size"
    if ref.traces.size:
        scale = np.nanmax(np.abs(ref.traces), axis=(0, 1, 2)) + 1e-300
        assert np.array_equal(np.isnan(ref.traces), np.isnan(lanes.traces))
        assert np.nanmax(np.abs(ref.traces - lanes.traces) / scale) <= REL


@pytest.mark.slow
def test_cao_cohort_lanes_loop_is_the_reference_loop_to_rounding():
    """20 robots (two whole chunks of 8 and a tail of 4), learned profiles over 3 trials, traces and the task
    signals kept (slow: the lanes loop compiles in ~30-60 s on a cold cache, and the CI suite is at its time
    budget)."""
    args, q0 = _cohort(20)
    opts = SimOptions(trial_period=2.0, trials=3, record_every=10, parallel=False, task_signals=True)
    kw = dict(q0=q0, qd0=[1.0, 0.0], safety=SafetyConfig(torque_limit=(1000.0, 1000.0)))
    ref = simulate(*args, options=opts, **kw)
    lanes = simulate(*args, options=replace(opts, simd=True), **kw)
    _compare(ref, lanes)
    assert lanes.meta["provenance"]["options"]["simd"] is True


def test_robots_that_meet_the_safety_stage_or_diverge_are_the_reference_loops_bit_for_bit():
    """Saturation and a rate limit (counted by the lanes loop), a velocity limit that some robots exceed (a
    sensor fault: latched stop, re-run by the reference loop) and one robot that leaves the workspace; learned
    profiles and traces. In CI (~30 s of compiling the serial lanes loop): the lanes loop's one check there."""
    args, q0 = _cohort(20, seed=5)
    q0[7] = [1.0, 0.0]
    qd0 = np.zeros((20, 2))
    qd0[7] = [1e200, 0.0]  # leaves the workspace (or overflows) in the first step
    safety = SafetyConfig(torque_limit=(15.0, 15.0), rate_limit=2000.0, velocity_limit=3.0, on_fault="stop")
    opts = SimOptions(trial_period=1.0, trials=2, record_every=5, parallel=False)
    ref = simulate(*args, q0=q0, qd0=qd0, options=opts, safety=safety)
    lanes = simulate(*args, q0=q0, qd0=qd0, options=replace(opts, simd=True), safety=safety)
    _compare(ref, lanes)
    # a robot's trial is re-run when it stopped (the stop latches into the later trials) or left the workspace
    rerun = [(ref.counters[i][:, 4] > 0) | (ref.kernel_status[i] > 0) for i in range(2)]
    assert 0 < rerun[0].sum() < 19, "the check needs both re-run and lanes-finished robots"
    assert ref.kernel_status[0][7] > 0
    # robots the lanes loop finished itself, with saturation and rate limiting that it counted
    assert ref.counters[0][~rerun[0], 2].max() > 0 and ref.counters[0][~rerun[0], 3].max() > 0
    # trials with the same inputs as the reference's: the first, and a later one of a robot re-run in every
    # trial before it (else its learned profile came from the lanes loop, equal to rounding only)
    same = rerun[0].copy()
    for i, (s, f) in enumerate(zip(ref.summaries, lanes.summaries)):
        same &= rerun[i]
        for a, b in ((s.mean, f.mean), (s.rms, f.rms), (s.final, f.final), (s.x_end, f.x_end)):
            assert np.array_equal(a[same], b[same])
        assert np.array_equal(ref.traces[i, same], lanes.traces[i, same], equal_nan=True)


def test_simd_option_is_checked():
    with pytest.raises(ConfigError, match="simd must be True or False"):
        SimOptions(simd=1)
    with pytest.raises(ConfigError, match="continuous control only"):
        SimOptions(simd=True, control="zoh")


def test_the_engine_names_the_loops_arguments_as_the_loops_do():
    """``simulate`` builds the loops' arguments by name (``LOOP_ARGS``) and re-runs a robot's rows by name: the
    names are run_trial's parameters in both loop sources (read from the files, not from numba), the lanes
    loop's being the reference loop's without the reference tables."""
    import ast
    from pathlib import Path

    import aan.sim.engine as engine

    def params(file):
        tree = ast.parse(Path(engine.__file__).with_name(file).read_text(encoding="utf-8"))
        fn = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "run_trial")
        return tuple(a.arg for a in fn.args.args)

    assert params("_loop.py") == engine.LOOP_ARGS
    assert params("_loop_lanes.py") == engine.LANES_ARGS == engine.LOOP_ARGS[:engine._N_LANES_ARGS]
    assert set(engine.OUT_ARGS) <= set(engine.ROW_ARGS) <= set(engine.LANES_ARGS)
    assert "pst" not in engine.ROW_ARGS and "pw" not in engine.ROW_ARGS   # one for the batch
    assert engine.LOOP_ARGS[engine._STATUS] == "status"
