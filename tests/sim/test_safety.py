"""The safety stage: no non-finite or out-of-range command can leave it.

The fuzz loop runs the compiled Cao law and the compiled stage (sensor guard →
law → non-finite guard → rate limit → saturation, the order of the engine's
``evaluate``) over ≥ 2·10⁵ random sensor states, including NaN, ±inf, ±1e300,
huge and boundary values, and random previous-trial stiffness profiles. The
oracles are computed independently in numpy from the inputs: which sensor
states are invalid, which raw commands are non-finite, and the clipped commands.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import pytest

from aan._validate import ConfigError
from aan.controllers import CaoController, FixedFactor
from aan.controllers.cao2021 import O_C, O_WPREV, SIGNALS, cao_law
from aan.patients import ConstantTorque
from aan.robots import Arm2
from aan.robots.arm2 import dynamics as arm_dynamics
from aan.sim import SafetyConfig, SafetyStage, SimOptions, simulate
from aan.sim.safety import (C_COMMAND_HOLD, C_RATE_LIMITED, C_SATURATED, C_SENSOR_HOLD, hold_command,
                            limit_command, sensors_ok)
from aan.sim.layout import N_DYN
from aan.trajectories import Setpoint

PST = np.zeros(1)  # cao_law's (empty) static block

N_FUZZ = 200_000
LIMITS = dict(torque_limit=(50.0, 30.0), position_limit=10.0, velocity_limit=50.0, torque_sensor_limit=100.0)


@nb.njit(cache=False)
def fuzz_loop(PC, pm, ps, X, TAU, KP, dt, U, RAW, counters):
    """The engine's per-evaluation sequence, one random sensor state per iteration."""
    nu = 2
    u = np.zeros(2)
    u_last = np.zeros(2)
    sig = np.zeros(len(SIGNALS))  # the law writes every one of its signals
    pout = np.zeros(6)
    w = np.zeros(1)
    d = np.zeros(N_DYN)
    r = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    for i in range(X.shape[0]):
        x = X[i]
        th = TAU[i]
        arm_dynamics(pm, x, d)  # the engine evaluates the dynamics first, whatever the sensors say
        if sensors_ok(ps, nu, x, 2, th):
            cao_law(PC[i], PST, 0.0, 0.0, x, 4, r, th, KP[i], d, u, sig, pout, w)
            RAW[i, 0] = u[0]
            RAW[i, 1] = u[1]
        else:
            counters[C_SENSOR_HOLD] += 1
            hold_command(ps, nu, u_last, u)
            RAW[i, 0] = math.nan
            RAW[i, 1] = math.nan
        limit_command(ps, nu, u, u_last, dt, counters)
        U[i, 0] = u[0]
        U[i, 1] = u[1]
        u_last[0] = u[0]
        u_last[1] = u[1]


def abnormal_values(rng, n, limit):
    """NaN, ±inf, ±1e300, huge, exactly the limit, and the next float beyond it."""
    pool = np.array([np.nan, np.inf, -np.inf, 1e300, -1e300, limit, -limit,
                     np.nextafter(limit, np.inf), -np.nextafter(limit, np.inf), 5e-324])
    pick = pool[rng.integers(0, pool.size, n)]
    huge = rng.choice([-1.0, 1.0], n) * 10.0 ** rng.uniform(3, 250, n)
    return np.where(rng.random(n) < 0.7, pick, huge)


def fuzz_inputs(rng, n, cfg):
    def column(n, scale, limit, p_bad):
        v = rng.normal(0.0, scale, n)
        bad = rng.random(n) < p_bad
        v[bad] = abnormal_values(rng, bad.sum(), limit)
        return v

    X = np.stack([column(n, 3.0, cfg.position_limit, 0.06), column(n, 3.0, cfg.position_limit, 0.06),
                  column(n, 20.0, cfg.velocity_limit, 0.06), column(n, 20.0, cfg.velocity_limit, 0.06)], axis=1)
    TAU = np.stack([column(n, 30.0, cfg.torque_sensor_limit, 0.06) for _ in range(2)], axis=1)
    KP = rng.normal(0.0, 5.0, (n, 6))
    badk = rng.random((n, 6)) < 0.03
    KP[badk] = rng.choice([np.nan, np.inf, -np.inf, 1e300, -1e300, 1e308], badk.sum())
    PC = np.broadcast_to(CaoController().base_params(), (n, CaoController().base_params().size)).copy()
    w_i = rng.uniform(1e-3, 1 - 1e-3, n)
    PC[:, O_C] = (1 - w_i) / ((1.01 - w_i) * w_i)
    PC[:, O_WPREV] = rng.uniform(1e-3, 1 - 1e-3, n)
    return PC, np.ascontiguousarray(X), np.ascontiguousarray(TAU), KP


def sensors_valid_np(X, TAU, cfg):
    with np.errstate(invalid="ignore"):
        ok = (np.isfinite(X).all(axis=1) & np.isfinite(TAU).all(axis=1)
              & (np.abs(X[:, :2]) <= cfg.position_limit).all(axis=1)
              & (np.abs(X[:, 2:]) <= cfg.velocity_limit).all(axis=1)
              & (np.abs(TAU) <= cfg.torque_sensor_limit).all(axis=1))
    return ok


@pytest.mark.parametrize("seed, hold, rate", [(11, "last", math.inf), (12, "zero", math.inf), (13, "last", 2000.0),
                                              (14, "zero", 500.0)])
def test_fuzz_every_command_is_finite_and_bounded(seed, hold, rate):
    rng = np.random.default_rng(seed)
    cfg = SafetyConfig(hold=hold, rate_limit=rate, **LIMITS)
    ps = cfg.packed(2)
    lim = np.array(cfg.torque_limit)
    dt = 1e-3
    PC, X, TAU, KP = fuzz_inputs(rng, N_FUZZ, cfg)
    U = np.full((N_FUZZ, 2), np.nan)
    RAW = np.full((N_FUZZ, 2), np.nan)
    counters = np.zeros(4, dtype=np.int64)
    fuzz_loop(PC, Arm2().packed(), ps, X, TAU, KP, dt, U, RAW, counters)

    valid = sensors_valid_np(X, TAU, cfg)
    raw_bad = valid & ~np.isfinite(RAW).all(axis=1)
    # the fuzz really exercises every branch
    assert 0.3 * N_FUZZ < valid.sum() < 0.9 * N_FUZZ
    assert raw_bad.sum() > 100
    assert (valid & (np.abs(RAW) > lim).any(axis=1)).sum() > 100

    # 1. what reaches the plant is finite and within the torque limits
    assert np.isfinite(U).all()
    assert np.all(np.abs(U) <= lim)
    # 2. holds = invalid sensor states + non-finite raw commands (counted independently)
    assert counters[C_SENSOR_HOLD] == (~valid).sum()
    assert counters[C_COMMAND_HOLD] == raw_bad.sum()
    assert counters[C_SENSOR_HOLD] + counters[C_COMMAND_HOLD] == (~valid).sum() + raw_bad.sum()
    # 3. hold semantics and untouched in-range commands
    U_prev = np.vstack([[0.0, 0.0], U[:-1]])
    held = ~valid | raw_bad
    if math.isinf(rate):
        target = np.where(held[:, None], 0.0 if hold == "zero" else U_prev, np.clip(RAW, -lim, lim))
        np.testing.assert_array_equal(U, target)
        pre = np.where(held[:, None], 0.0, RAW)
        assert counters[C_SATURATED] == (np.abs(pre) > lim).any(axis=1).sum()
        assert counters[C_RATE_LIMITED] == 0
    else:
        # 4. rate limit: |Δu| ≤ rate · dt at every evaluation
        assert np.all(np.abs(U - U_prev) <= rate * dt * (1 + 1e-12))
        assert counters[C_RATE_LIMITED] > 0


# ---------------------------------------------------------------------------
# SafetyStage, the Python wrapper
# ---------------------------------------------------------------------------
X_OK = [1.0, 0.0, 0.0, 0.0]
T_OK = [0.0, 0.0]


def test_stage_docstring_example_and_counts():
    stage = SafetyStage(SafetyConfig(torque_limit=(10.0, 10.0)), nu=2)
    np.testing.assert_array_equal(stage.filter([float("nan"), 0.0], X_OK, T_OK, dt=1e-3), [0.0, 0.0])
    assert stage.counts == {"sensor_holds": 0, "command_holds": 1, "saturations": 0, "rate_limited": 0,
                            "protective_stop": 0}


@pytest.mark.parametrize("hold", ["last", "zero"])
def test_stage_holds_on_bad_sensors(hold):
    stage = SafetyStage(SafetyConfig(torque_limit=(10.0, 10.0), hold=hold))
    np.testing.assert_array_equal(stage.filter([5.0, -3.0], X_OK, T_OK, 1e-3), [5.0, -3.0])
    expected = [5.0, -3.0] if hold == "last" else [0.0, 0.0]
    for x, t in [([np.nan, 0, 0, 0], T_OK), ([0, 0, np.inf, 0], T_OK), (X_OK, [0.0, -np.inf]),
                 ([101.0, 0, 0, 0], T_OK), ([0, 0, 0, 1001.0], T_OK), (X_OK, [1e4 * (1 + 1e-15), 0.0])]:
        np.testing.assert_array_equal(stage.filter([7.0, 7.0], x, t, 1e-3), expected)
        if hold == "zero":
            stage.filter([5.0, -3.0], X_OK, T_OK, 1e-3)
    assert stage.counts["sensor_holds"] == 6


def test_stage_sensor_limits_are_inclusive():
    cfg = SafetyConfig(position_limit=2.0, velocity_limit=3.0, torque_sensor_limit=4.0)
    stage = SafetyStage(cfg)
    assert stage.sensors_ok([2.0, -2.0, 3.0, -3.0], [4.0, -4.0])
    assert not stage.sensors_ok([np.nextafter(2.0, 3.0), 0, 0, 0], [0, 0])
    assert not stage.sensors_ok([0, 0, 0, -np.nextafter(3.0, 4.0)], [0, 0])
    assert not stage.sensors_ok([0, 0, 0, 0], [np.nextafter(4.0, 5.0), 0])


def test_stage_saturates_per_joint():
    stage = SafetyStage(SafetyConfig(torque_limit=(10.0, 3.0)))
    np.testing.assert_array_equal(stage.filter([500.0, -500.0], X_OK, T_OK, 1e-3), [10.0, -3.0])
    np.testing.assert_array_equal(stage.filter([-9.0, 2.5], X_OK, T_OK, 1e-3), [-9.0, 2.5])
    np.testing.assert_array_equal(stage.filter([1e300, -np.inf], X_OK, T_OK, 1e-3), [-9.0, 2.5])  # inf: hold
    assert stage.counts == {"sensor_holds": 0, "command_holds": 1, "saturations": 1, "rate_limited": 0,
                            "protective_stop": 0}


def test_stage_rate_limit_ramps_at_rate(rng):
    rate, dt = 100.0, 1e-3
    stage = SafetyStage(SafetyConfig(torque_limit=(1000.0, 1000.0), rate_limit=rate))
    outs = [stage.filter([1.0, -0.45], X_OK, T_OK, dt) for _ in range(12)]
    k = np.arange(1, 13)
    np.testing.assert_allclose([o[0] for o in outs], np.minimum(k * rate * dt, 1.0), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose([o[1] for o in outs], -np.minimum(k * rate * dt, 0.45), rtol=1e-12, atol=1e-15)
    # random commands, random budgets: the step never exceeds rate · budget
    last = stage.u_last.copy()
    for _ in range(2000):
        h = rng.uniform(1e-4, 1e-2)
        u = stage.filter(rng.normal(0, 50, 2), X_OK, T_OK, h)
        assert np.all(np.abs(u - last) <= rate * h * (1 + 1e-12))
        last = u
    assert stage.counts["rate_limited"] > 1000


def test_stage_rejects_wrong_shape():
    with pytest.raises(ValueError, match="u_raw"):
        SafetyStage(SafetyConfig()).filter([1.0, 2.0, 3.0], X_OK, T_OK, 1e-3)


@pytest.mark.parametrize("kw, field", [
    ({"torque_limit": (0.0, 1.0)}, r"torque_limit\[0\]"),
    ({"torque_limit": (1.0, -2.0)}, r"torque_limit\[1\]"),
    ({"torque_limit": (1.0, math.inf)}, r"torque_limit\[1\]"),
    ({"torque_limit": (math.nan,)}, r"torque_limit\[0\]"),
    ({"rate_limit": 0.0}, "rate_limit"),
    ({"rate_limit": -5.0}, "rate_limit"),
    ({"rate_limit": math.nan}, "rate_limit"),
    ({"position_limit": 0.0}, "position_limit"),
    ({"velocity_limit": -1.0}, "velocity_limit"),
    ({"torque_sensor_limit": math.nan}, "torque_sensor_limit"),
    ({"torque_sensor_limit": math.inf}, "torque_sensor_limit"),
    ({"hold": "brake"}, "hold"),
])
def test_config_rejects_bad_values_naming_the_field(kw, field):
    with pytest.raises(ConfigError, match="^" + field):
        SafetyConfig(**kw)


def test_config_packing():
    np.testing.assert_array_equal(SafetyConfig(torque_limit=5.0).packed(3)[:3], [5.0, 5.0, 5.0])
    p = SafetyConfig(torque_limit=(1.0, 2.0), rate_limit=3.0, position_limit=4.0, velocity_limit=5.0,
                     torque_sensor_limit=6.0, hold="zero").packed(2)
    np.testing.assert_array_equal(p, [1, 2, 3, 4, 5, 6, 1, 0, 0, 0])  # ..., hold_zero, stop_on_fault, B (2)
    p = SafetyConfig(torque_limit=(1.0, 2.0), on_fault="stop", stop_reaction="damping", damping=(7.0, 8.0)).packed(2)
    np.testing.assert_array_equal(p[-3:], [1, 7, 8])
    p = SafetyConfig(on_fault="stop", damping=(7.0, 8.0)).packed(2)  # a zero reaction packs B = 0
    np.testing.assert_array_equal(p[-3:], [1, 0, 0])
    with pytest.raises(ConfigError, match="torque_limit"):
        SafetyConfig(torque_limit=(1.0, 2.0, 3.0)).packed(2)


# ---------------------------------------------------------------------------
# the stage inside the engine
# ---------------------------------------------------------------------------
def engine_run(safety, T=1.0, control="continuous"):
    ctrl = CaoController(factor=FixedFactor(0.4))
    return simulate(Arm2(), ConstantTorque([10.0, 0.0]), Setpoint([1.0, 0.0]), ctrl, q0=[3, 2], qd0=[1, 0],
                    options=SimOptions(trial_period=T, trials=1, record_every=1, control=control), safety=safety)


def test_engine_rate_limit_bounds_every_step():
    rate = 200.0
    res = engine_run(SafetyConfig(torque_limit=(1000.0, 1000.0), rate_limit=rate))
    dt = res.options.dt
    for j in ("u1", "u2"):
        u = res.signal(j, 0)
        assert np.all(np.abs(np.diff(u)) <= rate * dt * (1 + 1e-12))
    assert res.counters[0, 0, C_RATE_LIMITED] > 0
    # the first command starts from zero
    assert np.all(np.abs([res.signal("u1", 0)[0], res.signal("u2", 0)[0]]) <= rate * dt * (1 + 1e-12))


def test_engine_sensor_guard_zero_hold():
    """Where the velocity reading is beyond its limit, the logged command is exactly the zero hold."""
    lim = 1.5  # the transient from q̇(0) = [1, 0] peaks just above 1.5 rad/s, so both regimes occur
    res = engine_run(SafetyConfig(torque_limit=(1000.0, 1000.0), velocity_limit=lim, hold="zero"))
    v = np.stack([res.signal("qd1", 0), res.signal("qd2", 0)], axis=1)
    u = np.stack([res.signal("u1", 0), res.signal("u2", 0)], axis=1)
    out = (np.abs(v) > lim).any(axis=1)
    assert out.sum() > 10 and (~out).sum() > 10
    np.testing.assert_array_equal(u[out], 0.0)
    assert np.all(np.abs(u[~out]).max(axis=1) > 0)
    assert res.counters[0, 0, C_SENSOR_HOLD] >= out.sum()
    assert all(np.isfinite(s.mean).all() for s in res.summaries)
