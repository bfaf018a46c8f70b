"""Safety stage and workspace check: what the mutation run (docs/mutation.md) found untested.

* WorkspaceLimits validation: more velocity bounds than position bounds, lo > hi;
* the workspace check: the lower position bound, joint 2's velocity bound on its own, and a
  velocity bound that differs from the position bounds (each decides the answer alone);
* a workspace with fewer joints than the robot;
* the rate limiter counts a command that falls too fast, not only one that rises too fast;
* SafetyConfig's defaults as packed.

Oracles by hand from the documented layouts: WorkspaceLimits.packed() = [q_lo (n), q_hi (n),
|q̇|_max (n)] and SafetyConfig.packed(nu) = [u_max (nu), rate, q_lim, q̇_lim, τ_lim, hold_zero].
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from aan._validate import ConfigError
from aan.robots import Arm2
from aan.sim import SafetyConfig
from aan.sim.safety import C_RATE_LIMITED, WorkspaceLimits, inside_workspace, limit_command


@pytest.mark.parametrize("velocity", [(1.0, 1.0, 1.0), (1.0,)])
def test_workspace_needs_as_many_velocity_bounds_as_position_bounds(velocity):
    with pytest.raises(ConfigError, match="one entry per joint"):
        WorkspaceLimits((-1.0, -1.0), (1.0, 1.0), velocity)


def test_workspace_rejects_lo_above_hi():
    with pytest.raises(ConfigError, match="joint 1"):
        WorkspaceLimits((1.0,), (-1.0,), (1.0,))


# joint bounds: q1 in [-1, 1], q2 in [-2, 2], |q̇1| <= 3, |q̇2| <= 4
PW = WorkspaceLimits((-1.0, -2.0), (1.0, 2.0), (3.0, 4.0)).packed()


@pytest.mark.parametrize("x, inside", [
    ([0.0, 0.0, 0.0, 0.0], True),
    ([-1.0, 2.0, 3.0, -4.0], True),     # every bound is inclusive
    ([-1.5, 0.0, 0.0, 0.0], False),     # q1 below its lower bound
    ([0.0, -2.5, 0.0, 0.0], False),     # q2 below its lower bound
    ([0.0, 0.0, 0.0, 4.5], False),      # only q̇2 beyond its bound
    ([0.0, 0.0, 2.5, 0.0], True),       # q̇1 = 2.5: within 3 (beyond q1's position bound 1: not the bound)
    ([0.0, 0.0, 3.5, 0.0], False),      # q̇1 beyond 3
])
def test_inside_workspace_each_bound_alone(x, inside):
    assert PW.tolist() == [-1.0, -2.0, 1.0, 2.0, 3.0, 4.0]
    assert inside_workspace(PW, np.array(x), 2) is inside


def test_workspace_with_fewer_joints_than_the_robot_is_an_error():
    cfg = SafetyConfig(workspace=WorkspaceLimits((-1.0,), (1.0,), (1.0,)))
    with pytest.raises(ConfigError, match="joints"):
        cfg.workspace_packed(Arm2())


def test_rate_limit_counts_a_command_falling_too_fast():
    ps = SafetyConfig(torque_limit=(100.0, 100.0), rate_limit=10.0).packed(2)
    u_last = np.zeros(2)
    u = np.array([-5.0, 0.0])
    counters = np.zeros(4, dtype=np.int64)
    limit_command(ps, 2, u, u_last, 0.01, counters)   # |Δu| <= 10 N m/s x 0.01 s = 0.1 N m
    assert u.tolist() == [-0.1, 0.0]
    assert counters[C_RATE_LIMITED] == 1
    # a change within the bound is not counted
    u_last = u.copy()
    u = np.array([-0.15, 0.05])
    limit_command(ps, 2, u, u_last, 0.01, counters)
    assert u.tolist() == [-0.15, 0.05]
    assert counters[C_RATE_LIMITED] == 1


def test_safety_config_defaults_packed():
    p = SafetyConfig().packed(2)
    assert p.tolist() == [200.0, 200.0, math.inf, 100.0, 1000.0, 1e4, 0.0, 0.0, 0.0, 0.0]


def test_rate_limit_below_one_is_valid():
    assert SafetyConfig(rate_limit=0.5).packed(2)[2] == 0.5


def test_empty_torque_limit_cannot_be_packed():
    with pytest.raises(ConfigError, match="torque_limit"):
        SafetyConfig(torque_limit=()).packed(2)


def test_workspace_needs_as_many_upper_as_lower_bounds():
    with pytest.raises(ConfigError, match="one entry per joint"):
        WorkspaceLimits((-1.0, -1.0, -1.0), (1.0, 1.0), (1.0, 1.0))


def test_the_limit_objects_are_frozen():
    """The packed rows are derived from the attributes: a limit changed after packing would disagree."""
    assert SafetyConfig.__dataclass_params__.frozen and WorkspaceLimits.__dataclass_params__.frozen


def test_there_is_one_counter_per_counter_name():
    from aan.sim.safety import COUNTER_NAMES, N_COUNTERS

    assert N_COUNTERS == len(COUNTER_NAMES) == 5


@pytest.mark.parametrize("nu", [1, 3])
def test_sensor_guard_reads_each_limit_from_its_slot_for_any_number_of_commands(nu):
    """packed(nu) = [u_max (nu), rate, q_lim, q̇_lim, τ_lim, hold]: with nu ≠ 2 a mis-indexed limit differs."""
    from aan.sim.safety import sensors_ok

    ps = SafetyConfig(torque_limit=(50.0,) * nu, position_limit=3.0, velocity_limit=7.0,
                      torque_sensor_limit=11.0).packed(nu)
    th = np.zeros(1)
    assert sensors_ok(ps, nu, np.array([2.9, 6.9]), 1, th)
    assert not sensors_ok(ps, nu, np.array([3.1, 0.0]), 1, th)     # position above q_lim
    assert not sensors_ok(ps, nu, np.array([0.0, 7.1]), 1, th)     # velocity above q̇_lim
    assert sensors_ok(ps, nu, np.array([0.0, 0.0]), 1, np.array([10.9]))
    assert not sensors_ok(ps, nu, np.array([0.0, 0.0]), 1, np.array([11.1]))  # torque above τ_lim
