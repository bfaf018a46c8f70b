"""The fast build (``SimOptions(fastmath=True)``) against the strict reference build, on cohorts.

Oracle: the strict build of the same loop (the papers' reproductions use it). The fast build may differ by
rounding only: every per-trial mean, RMS and final value of every signal within 1e-9 of the strict one,
relative to that signal's size in the cohort (its largest RMS over the robots; signals that settle at zero
have no relative digits of their own); statuses equal. The builds must also *differ* somewhere, or the
flags did not reach the inlined kernels and the comparison would prove nothing.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from aan.controllers import CaoController, TorqueFactor
from aan.patients import ConstantTorque
from aan.robots import Arm2
from aan.sim import SafetyConfig, SimOptions, simulate
from aan.sim.kernel import FASTMATH_FLAGS
from aan.trajectories import Setpoint

REL = 1e-9


def _compare(strict, fast):
    assert np.array_equal(strict.status, fast.status)
    differs = False
    for s, f in zip(strict.summaries, fast.summaries):
        scale = np.max(np.abs(s.rms), axis=0) + 1e-300
        for a, b in ((s.mean, f.mean), (s.rms, f.rms), (s.final, f.final)):
            err = np.max(np.abs(a - b), axis=0) / scale
            worst = int(np.argmax(err))
            assert err[worst] <= REL, f"trial {s.index}: {s.names[worst]} differs by {err[worst]:.2e} of its size"
            differs |= not np.array_equal(a, b)
    assert differs, "the fast build equals the strict one bit for bit: the flags did not take effect"


def test_flags_never_assume_finite_values():
    """nnan/ninf (in numba's fastmath=True) would let LLVM fold the loop's isfinite check away."""
    assert set(FASTMATH_FLAGS) == {"contract", "nsz", "arcp"}


def test_cao_cohort_fast_build_is_the_strict_one_to_rounding():
    rng = np.random.default_rng(3)
    B = 64
    torque = rng.uniform(-15.0, 15.0, (B, 2))
    q0 = rng.uniform(-0.5, 0.5, (B, 2)) + [1.0, 0.0]
    # the serial loop: it compiles ~2.6x sooner, and the robots' results are the parallel loop's (test_batch.py)
    opts = SimOptions(trial_period=2.0, trials=3, record_every=0, record_trials="none", parallel=False)
    args = (Arm2(), ConstantTorque(torque), Setpoint([1.0, 0.0]),
            CaoController(factor=TorqueFactor(tau_star=4.0, w_first=0.4)))
    kw = dict(q0=q0, qd0=[1.0, 0.0], safety=SafetyConfig(torque_limit=(1000.0, 1000.0)))
    strict = simulate(*args, options=opts, **kw)
    fast = simulate(*args, options=replace(opts, fastmath=True), **kw)
    _compare(strict, fast)


@pytest.mark.slow
def test_han_cohort_fast_build_is_the_strict_one_to_rounding():
    """Han case 1 (SEA arm, learning and adaptation on), a cohort of start postures (slow: ~80 s of compiling
    two parallel SEA loops on a cold cache; CI keeps Cao's)."""
    from aan.scenarios import get

    run, = get("han2023/case1").runs({"operations": 3, "record_every": 0})
    rng = np.random.default_rng(4)
    q0 = np.asarray(run.q0, float) + rng.uniform(-0.05, 0.05, (16, 2))
    opts = replace(run.options, parallel=True, record_trials="none")
    kw = dict(q0=q0, qd0=run.qd0, safety=run.safety)
    strict = simulate(run.robot, run.patient, run.reference, run.controller, options=opts, **kw)
    fast = simulate(run.robot, run.patient, run.reference, run.controller, options=replace(opts, fastmath=True),
                    **kw)
    _compare(strict, fast)


@pytest.mark.slow
def test_xu_fast_build_is_the_strict_one_to_rounding():
    """Xu subject 1: muscles (exp, sqrt) in the subject and the EMG estimate, deformation and gain adaptation."""
    from aan.scenarios import get

    run, = get("xu2023/subject1").runs({"participation": "[0.5, 0.5]", "cycles": 1, "record_every": 10})
    q0 = np.tile(np.asarray(run.q0, float), (4, 1)) + np.linspace(-0.02, 0.02, 4)[:, None]
    opts = replace(run.options, parallel=True, record_every=0, record_trials="none")
    kw = dict(q0=q0, qd0=run.qd0, safety=run.safety)
    strict = simulate(run.robot, run.patient, run.reference, run.controller, options=opts, **kw)
    fast = simulate(run.robot, run.patient, run.reference, run.controller, options=replace(opts, fastmath=True),
                    **kw)
    _compare(strict, fast)


def test_fastmath_option_is_checked():
    from aan._validate import ConfigError

    with pytest.raises(ConfigError, match="fastmath must be True or False"):
        SimOptions(fastmath="yes")
