"""The simulation safety stage's latched protective stop (SafetyConfig(on_fault="stop")): a fault never holds
the last command; the stop reaction (zero, or −B q̇ within the saturation) stays for the rest of the run."""

import math

import numpy as np
import pytest

from aan._validate import ConfigError
from aan.controllers import ImpedanceController
from aan.patients import ConstantTorque
from aan.robots import Arm2
from aan.sim import SimOptions, simulate
from aan.sim.result import STATUSES
from aan.sim.safety import C_STOPPED, SafetyConfig, SafetyStage
from aan.trajectories import Setpoint

# zoh: the sensors are checked at the grid points only, so the first recorded violation is where the stop latches
OPTS = SimOptions(dt=1e-3, trial_period=1.0, trials=2, record_every=1, parallel=False, control="zoh")


def _run(safety):
    # a PD toward a far set-point: the arm speeds up past the velocity limit after a while
    return simulate(Arm2(), ConstantTorque([0.0, 0.0]), Setpoint([1.2, 0.3]), ImpedanceController(K=80.0, D=4.0),
                    q0=[0.0, 0.0], qd0=[0.0, 0.0], options=OPTS, safety=safety)


def _first_violation(res, vlim):
    qd = res.traces[0, 0, :, 2:4]
    k = int(np.flatnonzero(np.any(np.abs(qd) > vlim, axis=1))[0])
    return k


def test_stop_gives_zero_torque_from_the_fault_on_and_stays_latched():
    vlim = 1.0
    res = _run(SafetyConfig(velocity_limit=vlim, on_fault="stop"))
    k = _first_violation(res, vlim)
    assert 10 < k < 900  # the oracle: the fault happens inside the first trial
    u = res.traces[:, 0, :, 6:8]
    assert np.all(u[0, k:] == 0.0)  # from the faulty sample on, zero torque, exactly
    assert np.any(u[0, :k] != 0.0)  # before it the controller was in charge
    assert np.all(u[1] == 0.0)  # latched into the next trial, although it starts at rest (no fault there)
    assert [STATUSES[s] for s in res.status[:, 0]] == ["protective_stop", "protective_stop"]
    assert res.counters[0, 0, C_STOPPED] == 1 and res.counters[1, 0, C_STOPPED] == 1


def test_hold_is_todays_behaviour_and_differs_from_the_stop():
    vlim = 1.0
    res = _run(SafetyConfig(velocity_limit=vlim))  # on_fault="hold", hold="last"
    k = _first_violation(res, vlim)
    u = res.traces[0, 0, :, 6:8]
    assert np.all(u[k] == u[k - 1]) and np.any(u[k] != 0.0)  # the last command held: what a stop must not do
    # holding the torque drove the arm on until it left its workspace (which outranks "held")
    assert STATUSES[res.status[0, 0]] == "out_of_workspace" and res.counters[0, 0, 0] > 0


def test_damping_reaction_is_minus_B_qdot_within_the_saturation():
    vlim, B, lim = 1.0, (3.0, 100.0), 2.0
    res = _run(SafetyConfig(velocity_limit=vlim, on_fault="stop", stop_reaction="damping", damping=B,
                            torque_limit=(lim, lim)))
    tr = res.traces[0, 0]
    k = _first_violation(res, vlim)
    expect = np.clip(-np.asarray(B) * tr[k:, 2:4], -lim, lim)  # independent of the kernel
    assert np.array_equal(tr[k:, 6:8], expect + 0.0)
    assert np.any(np.abs(expect) == lim)  # the clip was exercised


def test_safety_stage_wrapper_latches():
    st = SafetyStage(SafetyConfig(torque_limit=(5.0, 5.0), on_fault="stop", stop_reaction="damping", damping=2.0))
    assert list(st.filter([1.0, 1.0], [0, 0, 0.5, 0.5], [0, 0], dt=1e-3)) == [1.0, 1.0]
    u = st.filter([1.0, 1.0], [math.nan, 0, 0.5, 0.5], [0, 0], dt=1e-3)
    assert st.stopped and list(u) == [-1.0, -1.0]
    for _ in range(100):  # perfect inputs never clear it
        u = st.filter([1.0, 1.0], [0, 0, 4.0, -4.0], [0, 0], dt=1e-3)
    assert st.stopped and list(u) == [-5.0, 5.0]
    st2 = SafetyStage(SafetyConfig(on_fault="stop"))
    assert list(st2.filter([math.inf, 0.0], [0, 0, 1.0, 1.0], [0, 0], dt=1e-3)) == [0.0, 0.0] and st2.stopped


@pytest.mark.parametrize("kw, msg", [({"on_fault": "pause"}, "on_fault"),
                                     ({"stop_reaction": "damping"}, "damping > 0"),
                                     ({"damping": (-1.0,)}, "damping")])
def test_config_errors(kw, msg):
    with pytest.raises(ConfigError, match=msg):
        SafetyConfig(**kw)
