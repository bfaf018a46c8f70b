"""The safety supervisor: triggers, stop reactions, latching, limiters, and a fault-injection property test.

Every numerical expectation is computed here (by hand or with numpy), never with the supervisor's helpers.
The period is 1/1024 s so that rate bounds such as 1024 N m/s x period = 1 N m are exact in binary.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aan._validate import ConfigError
from aan.rt.limits import RtLimits
from aan.rt.supervisor import Supervisor, TransitionError
from aan.rt.types import FLAG_FAULT, FLAG_RESET, FLAG_SAFE, Event, Sample, State

P = 1.0 / 1024  # control period [s]
NAN, INF = math.nan, math.inf


def limits(**kw) -> RtLimits:
    """2-DOF test limits: soft ±1, hard ±2 rad, |q̇| <= 3 rad/s, |u| <= 10 N m, 1 N m per cycle, |τ| <= 50 N m."""
    d = dict(position_soft_lo=(-1.0, -1.0), position_soft_hi=(1.0, 1.0), position_hard_lo=(-2.0, -2.0),
             position_hard_hi=(2.0, 2.0), velocity_max=(3.0, 3.0), torque_max=(10.0, 10.0),
             torque_rate_max=(1024.0, 1024.0), interaction_max=(50.0, 50.0), stale_periods=3,
             overrun_budget=2, overrun_window=5, source="test",
             # these tests feed readings that jump between cycles; the jump check has tests of its own
             # (tests/rt/test_plausibility.py)
             sensor_jump_factor=math.inf)
    d.update(kw)
    return RtLimits(**d)


class Feed:
    """Samples with a sequence number that advances by one per call."""

    def __init__(self):
        self.seq = 0

    def __call__(self, q=(0.0, 0.0), qd=(0.0, 0.0), tau=(0.0, 0.0), flags=0, t_host=0.0, extra=(), advance=True):
        if advance:
            self.seq += 1
        x = np.array(list(q) + list(qd) + list(extra), dtype=float)
        return Sample(self.seq, self.seq * P, 0, x, np.array(tau, dtype=float), flags, t_host)


def running(lim=None) -> Supervisor:
    sup = Supervisor(lim or limits(), 2, P)
    sup.arm(0.0)
    sup.start(0.0)
    return sup


def cycle(sup, k, sample, u_raw=(0.0, 0.0), overrun=False):
    """One runner cycle at host time k * P: the law's output is passed only when check_inputs allowed it."""
    now = k * P
    ok = sup.check_inputs(now, sample)
    u = sup.command(now, np.asarray(u_raw, float) if ok else None, sample)
    sup.end_cycle(now, overrun)
    return ok, u


def run_until_stop(sup, samples_and_raw, overruns=None):
    """Cycle through (sample, u_raw) pairs; return (index of the first cycle that ends not RUNNING, oks, us)."""
    oks, us = [], []
    for k, (s, u) in enumerate(samples_and_raw):
        ok, out = cycle(sup, k, s, u, overrun=bool(overruns and overruns[k]))
        oks.append(ok)
        us.append(out)
        if sup.state is not State.RUNNING:
            return k, oks, us
    return None, oks, us


# ---------------------------------------------------------------------------------------------------- triggers
def sequence(bad_at: int, bad: dict, n: int = 10, good: dict | None = None):
    feed = Feed()
    return [(feed(**(bad if k == bad_at else (good or {}))), (1.0, -1.0)) for k in range(n)]


@pytest.mark.parametrize("bad, cause", [
    (dict(q=(NAN, 0.0)), "non-finite sensor: q of joint 1 is nan"),
    (dict(qd=(0.0, INF)), "non-finite sensor: qd of joint 2 is inf"),
    (dict(tau=(0.0, -INF)), "non-finite sensor: tau_meas of joint 2 is -inf"),
    (dict(extra=(0.0, NAN)), "non-finite sensor: x[5] is nan"),
    (dict(q=(0.0, 2.001)), "hard position limit: joint 2 q = 2.001 rad outside [-2, 2]"),
    (dict(q=(-2.5, 0.0)), "hard position limit: joint 1"),
    (dict(qd=(-3.01, 0.0)), "velocity limit: joint 1 |qd| = 3.01 rad/s > 3"),
    (dict(tau=(0.0, 50.5)), "interaction torque limit: joint 2 |tau_meas| = 50.5 N m > 50"),
])
def test_input_trigger_stops_in_the_same_cycle(bad, cause):
    sup = running()
    k, oks, us = run_until_stop(sup, sequence(6, bad))
    assert k == 6
    assert oks == [True] * 6 + [False]
    assert sup.state is State.PROTECTIVE_STOP
    ev = sup.events[-1]
    assert (ev.from_state, ev.to_state, ev.t) == ("RUNNING", "PROTECTIVE_STOP", 6 * P)
    assert ev.cause.startswith(cause)
    np.testing.assert_array_equal(us[6], [0.0, 0.0])  # zero reaction at once, although the last was ±1
    assert sup.counters["stops"] == 1


@pytest.mark.parametrize("ok_sample", [dict(q=(2.0, -2.0)), dict(qd=(3.0, -3.0)), dict(tau=(-50.0, 50.0))])
def test_values_on_the_limit_are_not_violations(ok_sample):
    sup = running()
    k, oks, _ = run_until_stop(sup, sequence(3, ok_sample))
    assert k is None and all(oks)


def test_stale_none_samples_tolerated_for_k_cycles_then_stop():
    sup = running()  # stale_periods = 3
    feed = Feed()
    seq = [(feed(), (0.0, 0.0))] * 1 + [(None, (0.0, 0.0))] * 5
    k, oks, _ = run_until_stop(sup, seq)
    assert k == 4  # misses at cycles 1, 2, 3 tolerated, the 4th (cycle 4) stops
    assert oks == [True, False, False, False, False]
    assert sup.events[-1].cause == "stale input: no new sample for 4 cycles (stale_periods = 3)"


def test_stale_seq_not_advancing():
    sup = running()
    feed = Feed()
    seq = [(feed(), (0.0, 0.0))] + [(feed(advance=False), (0.0, 0.0)) for _ in range(5)]
    k, oks, _ = run_until_stop(sup, seq)
    assert k == 4 and oks == [True, False, False, False, False]
    assert "no new sample for 4 cycles" in sup.events[-1].cause


def test_a_fresh_sample_clears_the_miss_count():
    sup = running()
    feed = Feed()
    seq = []
    for _ in range(50):  # 3 misses, then a fresh sample, forever: never stale
        seq += [(feed(), (0.0, 0.0)), (None, None), (None, None), (None, None)]
    k, oks, _ = run_until_stop(sup, seq)
    assert k is None and sum(oks) == 50 and sup.counters["missed_samples"] == 150


def test_stale_by_host_time():
    sup = running()  # k = 3: older than 3 periods is stale
    feed = Feed()
    now = 5 * P
    assert sup.check_inputs(now, feed(t_host=now - 2.9 * P))
    sup.command(now, np.zeros(2), None)
    sup.end_cycle(now, False)
    assert not sup.check_inputs(now, feed(t_host=now - 3.1 * P))
    assert sup.state is State.PROTECTIVE_STOP and sup.events[-1].cause.startswith("stale input: sample received")


def test_device_fault_flag_goes_to_fault_in_the_same_cycle():
    sup = running()
    k, oks, us = run_until_stop(sup, sequence(2, dict(flags=FLAG_FAULT)))
    assert k == 2 and oks[-1] is False and sup.state is State.FAULT
    assert sup.events[-1].cause == "device fault: the device reports FLAG_FAULT"
    np.testing.assert_array_equal(us[-1], [0.0, 0.0])
    assert sup.counters["faults"] == 1 and sup.counters["stops"] == 0


def test_device_fault_flag_faults_from_idle_too():
    sup = Supervisor(limits(), 2, P)
    assert not sup.check_inputs(0.0, Feed()(flags=FLAG_FAULT))
    assert sup.state is State.FAULT


def test_flag_safe_tolerated_for_k_cycles():
    sup = running()
    feed = Feed()
    seq = [(feed(flags=FLAG_SAFE), (0.0, 0.0)) for _ in range(6)]
    k, oks, _ = run_until_stop(sup, seq)
    assert k == 3 and oks == [True, True, True, False]
    assert sup.events[-1].cause.startswith("device safe reaction: FLAG_SAFE for 4 cycles")


def test_wrong_sized_sample_is_a_fault_and_its_qd_is_not_trusted():
    sup = running(limits(stop_reaction="damping", damping=(2.0, 2.0)))
    s = Sample(1, 0.0, 0, np.ones(6), np.zeros(3))  # 3 joints: x[2:4] is not this robot's q̇
    assert not sup.check_inputs(0.0, s)
    assert sup.state is State.FAULT and sup.events[-1].cause.startswith("config mismatch")
    np.testing.assert_array_equal(sup.command(0.0, None, s), [0.0, 0.0])


def test_device_fault_reaction_is_damping_from_its_sample():
    sup = running(limits(stop_reaction="damping", damping=(2.0, 2.0)))
    s = Feed()(qd=(1.0, -0.5), flags=FLAG_FAULT)
    assert not sup.check_inputs(0.0, s)
    np.testing.assert_array_equal(sup.command(0.0, None, s), [-2.0, 1.0])


def test_wrong_shaped_command_is_a_fault():
    sup = running()
    s = Feed()()
    assert sup.check_inputs(0.0, s)
    np.testing.assert_array_equal(sup.command(0.0, np.ones(3), s), [0.0, 0.0])
    assert sup.state is State.FAULT and "controller returned shape (3,)" in sup.events[-1].cause


@pytest.mark.parametrize("raw, cause", [
    ((NAN, 0.0), "non-finite command: the controller's u of joint 1 is nan"),
    ((0.0, -INF), "non-finite command: the controller's u of joint 2 is -inf"),
])
def test_non_finite_command_stops_in_the_same_cycle(raw, cause):
    sup = running()
    feed = Feed()
    seq = [(feed(), (3.0, 3.0)) for _ in range(4)] + [(feed(), raw)]
    k, oks, us = run_until_stop(sup, seq)
    assert k == 4 and oks == [True] * 5  # the inputs were fine; the command stopped it
    assert sup.events[-1].cause == cause
    np.testing.assert_array_equal(us[-1], [0.0, 0.0])


def test_torque_trip():
    sup = running(limits(torque_trip=(20.0, INF)))
    feed = Feed()
    seq = [(feed(), (20.0, 1e9)) for _ in range(3)] + [(feed(), (-20.5, 0.0))]
    k, _, us = run_until_stop(sup, seq)
    assert k == 3
    assert sup.events[-1].cause == "torque trip: the controller's |u| of joint 1 = 20.5 N m > torque_trip 20"
    np.testing.assert_array_equal(us[2], [3.0, 3.0])  # within trip: rate-limited from 0 by 1 N m per cycle


def test_torque_rate_trip_between_consecutive_raw_commands():
    # 2048 N m/s * P = 2 N m between consecutive raw commands
    sup = running(limits(torque_rate_trip=(2048.0, 2048.0)))
    feed = Feed()
    raws = [(0.0, 0.0), (2.0, 0.0), (4.0, -2.0), (6.0, -4.0), (8.5, -4.0)]
    k, _, _ = run_until_stop(sup, [(feed(), r) for r in raws])
    assert k == 4
    assert sup.events[-1].cause.startswith("torque rate trip: the controller's u of joint 1 changed by 2.5 N m")


def test_first_raw_command_after_start_is_not_rate_tripped():
    sup = running(limits(torque_rate_trip=(2048.0, 2048.0)))
    k, _, _ = run_until_stop(sup, [(Feed()(), (9.0, -9.0))])
    assert k is None


def test_overrun_budget_in_a_sliding_window():
    # budget 2 in a window of 5: overruns at cycles 0, 1, 5, 6 never put 3 in any 5 consecutive cycles;
    # the one at cycle 9 does (cycles 5..9)
    sup = running()
    feed = Feed()
    ovr = [1, 1, 0, 0, 0, 1, 1, 0, 0, 1, 0, 0]
    naive = next(i for i in range(len(ovr)) if sum(ovr[max(0, i - 4): i + 1]) > 2)
    assert naive == 9
    k, _, _ = run_until_stop(sup, [(feed(), (0.0, 0.0)) for _ in ovr], overruns=ovr)
    assert k == 9
    assert sup.events[-1].cause == "overrun budget: 3 deadline overruns in the last 5 cycles > 2"
    assert sup.counters["overruns"] == 5


def test_overrun_stop_takes_effect_in_the_next_cycle():
    sup = running()
    feed = Feed()
    outs = []
    for k, o in enumerate([1, 1, 1, 0]):
        ok, u = cycle(sup, k, feed(), (5.0, 5.0), overrun=bool(o))
        outs.append((ok, u.tolist(), sup.state))
    assert outs[2] == (True, [3.0, 3.0], State.PROTECTIVE_STOP)  # the command of the cycle has already left
    assert outs[3] == (False, [0.0, 0.0], State.PROTECTIVE_STOP)


def test_trip_and_fault_requests():
    sup = running()
    feed = Feed()
    cycle(sup, 0, feed(), (5.0, 5.0))
    sup.trip(0.5, "operator e-stop")
    assert sup.state is State.PROTECTIVE_STOP and sup.events[-1] == Event(0.5, "RUNNING", "PROTECTIVE_STOP",
                                                                            "trip: operator e-stop")
    np.testing.assert_array_equal(sup.command(0.5, np.array([5.0, 5.0]), feed()), [0.0, 0.0])
    sup.fault(0.6, "controller raised ZeroDivisionError")
    assert sup.state is State.FAULT and sup.events[-1].from_state == "PROTECTIVE_STOP"
    sup.trip(0.7, "again")  # no transition out of FAULT
    assert sup.state is State.FAULT and "trip: again" in sup.notes[-1].cause


def test_trip_in_ready_latches_and_in_idle_does_nothing():
    sup = Supervisor(limits(), 2, P)
    sup.trip(0.0, "e-stop")
    assert sup.state is State.IDLE and len(sup.events) == 0
    sup.arm(0.0)
    sup.trip(0.1, "e-stop")
    assert sup.state is State.PROTECTIVE_STOP
    with pytest.raises(TransitionError, match="start needs READY"):
        sup.start(0.2)


def test_violations_outside_running_do_not_transition():
    sup = Supervisor(limits(), 2, P)
    sup.arm(0.0)
    assert not sup.check_inputs(0.0, Feed()(q=(NAN, 0.0)))
    assert sup.state is State.READY
    for _ in range(10):
        assert not sup.check_inputs(0.0, None)
    assert sup.state is State.READY


def test_construction_errors():
    with pytest.raises(ConfigError, match="config mismatch: the limits have 2 joints, the robot 3"):
        Supervisor(limits(), 3, P)
    with pytest.raises(ConfigError, match="heartbeat_timeout"):
        Supervisor(limits(heartbeat_timeout=0.001), 2, 0.002)
    with pytest.raises(ConfigError, match="period"):
        Supervisor(limits(), 2, 0.0)


# ---------------------------------------------------------------------------------------------------- reactions
def test_zero_reaction_is_not_a_hold():
    sup = running()
    feed = Feed()
    for k in range(8):
        _, u = cycle(sup, k, feed(), (5.0, -4.0))
    np.testing.assert_array_equal(u, [5.0, -4.0])  # the last command; a hold would repeat it
    _, u = cycle(sup, 8, feed(qd=(3.5, 0.0)), (5.0, -4.0))
    assert sup.state is State.PROTECTIVE_STOP
    np.testing.assert_array_equal(u, [0.0, 0.0])
    np.testing.assert_array_equal(sup.last_command, [0.0, 0.0])


def test_damping_reaction_exact_and_clipped():
    lim = limits(stop_reaction="damping", damping=(2.0, 3.0), velocity_max=(100.0, 100.0))
    sup = running(lim)
    feed = Feed()
    for k in range(8):
        _, u = cycle(sup, k, feed(), (5.0, -4.0))
    s = feed(qd=(0.5, -1.25), tau=(60.0, 0.0))  # interaction limit → stop
    _, u = cycle(sup, 8, s, (5.0, -4.0))
    assert sup.state is State.PROTECTIVE_STOP
    np.testing.assert_array_equal(u, [-1.0, 3.75])  # -B q̇, not the held (5, -4)
    _, u = cycle(sup, 9, feed(qd=(7.0, -4.0)), (5.0, -4.0))
    np.testing.assert_array_equal(u, [-10.0, 10.0])  # -14 and 12, clipped to ±10
    _, u = cycle(sup, 10, feed(qd=(NAN, 1.0)), (5.0, -4.0))
    np.testing.assert_array_equal(u, [0.0, 0.0])  # a non-finite q̇: zero torque in every joint
    _, u = cycle(sup, 11, None, (5.0, -4.0))
    np.testing.assert_array_equal(u, [0.0, 0.0])  # no sample: zero torque


def test_damping_reaction_in_ready_and_the_start_ramp():
    lim = limits(stop_reaction="damping", damping=(2.0, 2.0))
    sup = Supervisor(lim, 2, P)
    sup.arm(0.0)
    feed = Feed()
    _, u = cycle(sup, 0, feed(qd=(1.5, 0.0)), (9.0, 9.0))
    np.testing.assert_array_equal(u, [-3.0, 0.0])
    sup.start(P)
    outs = [cycle(sup, k, feed(qd=(1.5, 0.0)), (9.0, 9.0))[1].tolist() for k in range(1, 4)]
    assert outs == [[-2.0, 1.0], [-1.0, 2.0], [0.0, 3.0]]  # ramps from the READY reaction, 1 N m per cycle


def test_missing_sample_while_running_ramps_towards_the_reaction_not_a_hold():
    sup = running()
    feed = Feed()
    for k in range(6):
        _, u = cycle(sup, k, feed(), (5.0, -5.0))
    np.testing.assert_array_equal(u, [5.0, -5.0])
    ok, u = cycle(sup, 6, None, (5.0, -5.0))
    assert not ok and sup.state is State.RUNNING
    np.testing.assert_array_equal(u, [4.0, -4.0])  # neither the hold (5, -5) nor a jump
    assert sup.counters["skipped"] == 1


# ---------------------------------------------------------------------------------------------------- latching
def test_stop_is_latched_and_reset_needs_a_reason():
    sup = running()
    feed = Feed()
    cycle(sup, 0, feed(q=(NAN, 0.0)))
    assert sup.state is State.PROTECTIVE_STOP
    for k in range(1, 1001):
        ok, u = cycle(sup, k, feed(), (3.0, 3.0))
        assert not ok and u.tolist() == [0.0, 0.0]
    assert sup.state is State.PROTECTIVE_STOP and len(sup.events) == 3  # arm, start, stop
    for bad in ("", "   ", None):
        with pytest.raises(TransitionError, match="non-empty reason"):
            sup.reset(2.0, bad)
    with pytest.raises(TransitionError, match="start needs READY"):
        sup.start(2.0)
    assert sup.state is State.PROTECTIVE_STOP
    sup.reset(2.0, "therapist checked the sensor cable")
    assert sup.state is State.READY
    assert sup.events[-1] == Event(2.0, "PROTECTIVE_STOP", "READY", "reset: therapist checked the sensor cable")
    with pytest.raises(TransitionError, match="reset refused: the supervisor is READY"):
        sup.reset(2.1, "again")
    sup.start(2.2)
    assert sup.state is State.RUNNING
    assert cycle(sup, 2000, feed(), (3.0, 3.0))[0]
    with pytest.raises(TransitionError, match="reset refused: the supervisor is RUNNING"):
        sup.reset(2.3, "no")


def test_fault_is_latched_and_reset_leads_to_idle():
    sup = running()
    sup.fault(1.0, "controller raised")
    feed = Feed()
    for k in range(1000):
        assert not cycle(sup, k, feed(), (3.0, 3.0))[0]
    assert sup.state is State.FAULT
    with pytest.raises(TransitionError, match="start needs READY"):
        sup.start(2.0)
    sup.reset(2.0, "controller fixed")
    assert sup.state is State.IDLE
    with pytest.raises(TransitionError, match="reset refused: the supervisor is IDLE"):
        sup.reset(2.0, "x")
    with pytest.raises(TransitionError, match="start needs READY"):
        sup.start(2.0)
    sup.arm(2.1)
    sup.start(2.2)
    assert [e.to_state for e in sup.events] == ["READY", "RUNNING", "FAULT", "IDLE", "READY", "RUNNING"]


def test_arm_refused_outside_idle():
    sup = running()
    with pytest.raises(TransitionError, match="arm needs IDLE"):
        sup.arm(0.0)


# ---------------------------------------------------------------------------------------------------- limiters
def test_soft_limits_remove_only_the_outward_component():
    sup = running(limits(torque_rate_max=(1e9, 1e9)))  # no rate limiting in this test
    feed = Feed()
    cases = [  # (q, raw, expected)
        ((1.2, 0.0), (4.0, 4.0), (0.0, 4.0)),  # joint 1 beyond soft_hi: pushing further out removed
        ((1.2, 0.0), (-4.0, 4.0), (-4.0, 4.0)),  # pushing back in is kept
        ((-1.5, 1.0), (-4.0, 4.0), (0.0, 4.0)),  # joint 1 beyond soft_lo; joint 2 exactly on soft_hi: inside
        ((-1.5, 1.0001), (4.0, 4.0), (4.0, 0.0)),
        ((0.0, -1.9), (-12.0, -12.0), (-10.0, 0.0)),  # saturation applies after the soft limit
    ]
    for k, (q, raw, expected) in enumerate(cases):
        ok, u = cycle(sup, k, feed(q=q), raw)
        assert ok and u.tolist() == list(expected), k
    assert sup.state is State.RUNNING
    assert sup.counters["soft_limited"] == 4


def test_soft_limit_note_once_per_excursion():
    sup = running(limits(torque_rate_max=(1e9, 1e9)))
    feed = Feed()
    qs = [0.0, 1.1, 1.2, 1.3, 0.5, 1.05, 1.06, -1.2, -1.3]
    for k, q in enumerate(qs):
        cycle(sup, k, feed(q=(q, 0.0)), (1.0, 1.0))
    notes = [n.cause for n in sup.notes if n.cause.startswith("soft position limit")]
    assert len(notes) == 3
    assert notes[0].startswith("soft position limit: joint 1 q = 1.1 rad above 1")
    assert notes[2].startswith("soft position limit: joint 1 q = -1.2 rad below -1")
    assert all(n.from_state == n.to_state == "RUNNING" for n in sup.notes)
    assert [e.to_state for e in sup.events] == ["READY", "RUNNING"]  # notes are not transitions


def test_rate_limiter_exact_values():
    sup = running()  # 1 N m per cycle, |u| <= 10
    feed = Feed()
    raws = [(5.0, -2.5)] * 6 + [(-5.0, 0.25)] * 4 + [(0.5, 0.25)]
    outs = [cycle(sup, k, feed(), r)[1].tolist() for k, r in enumerate(raws)]
    assert outs == [[1.0, -1.0], [2.0, -2.0], [3.0, -2.5], [4.0, -2.5], [5.0, -2.5], [5.0, -2.5],
                    [4.0, -1.5], [3.0, -0.5], [2.0, 0.25], [1.0, 0.25], [0.5, 0.25]]
    assert sup.counters["rate_limited"] == 8  # cycles 0-3 and 6-9


def test_saturation_exact_values():
    sup = running(limits(torque_max=(2.5, 10.0)))
    feed = Feed()
    raws = [(1e6, -1e6)] * 4 + [(-7.0, 40.0)] * 2
    outs = [cycle(sup, k, feed(), r)[1].tolist() for k, r in enumerate(raws)]
    assert outs == [[1.0, -1.0], [2.0, -2.0], [2.5, -3.0], [2.5, -4.0], [1.5, -3.0], [0.5, -2.0]]
    assert sup.counters["saturations"] == 2


def test_rate_bound_holds_exactly_in_floating_point():
    # a rate whose per-cycle step is not exact in binary; many steps far from zero
    period = 1e-3
    lim = limits(torque_rate_max=(777.7, 123.4567), torque_max=(1e4, 1e4), interaction_max=(1e5, 1e5))
    sup = Supervisor(lim, 2, period)
    sup.arm(0.0)
    sup.start(0.0)
    d = np.array([777.7 * period, 123.4567 * period])
    feed = Feed()
    last = np.zeros(2)
    for k in range(3000):
        ok = sup.check_inputs(k * period, s := feed())
        u = sup.command(k * period, np.array([1e4, -1e4]) if (k // 700) % 2 == 0 else np.array([-1e4, 1e4]), s)
        sup.end_cycle(k * period, False)
        assert ok and np.all(np.abs(u - last) <= d), k
        last = u


# ---------------------------------------------------------------------------------------------------- property test
#
# The fuzz driver draws every random number up front, runs the supervisor the way a runner does, records what
# left it, and then checks the invariants on every cycle with vectorised numpy oracles computed here from the
# limits alone. The transitions are checked as they happen (only a valid reset leaves a latched state).
LATCHED = (State.PROTECTIVE_STOP, State.FAULT)
REASONS = ["operator checked the arm", "", "   ", None]


def fuzz(lim: RtLimits, period: float, rng: np.random.Generator, cycles: int) -> dict:
    n = lim.n_dof
    N = cycles
    tmax = np.array(lim.torque_max)
    d = np.array(lim.torque_rate_max) * period
    hlo, hhi = np.array(lim.position_hard_lo), np.array(lim.position_hard_hi)
    slo, shi = np.array(lim.position_soft_lo), np.array(lim.position_soft_hi)
    vmax, imax, trip = np.array(lim.velocity_max), np.array(lim.interaction_max), np.array(lim.torque_trip)
    B = np.array(lim.damping)
    k_stale = lim.stale_periods

    # ---- the sensor stream: mostly inside the hard limits, sometimes not; NaN/inf; flags; stale stamps
    Q = rng.uniform(slo - 0.9 * (slo - hlo), shi + 0.9 * (hhi - shi), (N, n))
    QD = rng.uniform(-0.95, 0.95, (N, n)) * vmax
    TAU = rng.uniform(-0.95, 0.95, (N, n)) * imax
    rows, cols = np.arange(N), rng.integers(n, size=N)
    e = rng.random(N)
    bad = rng.choice([NAN, INF, -INF], N)
    Q[rows[e < 0.001], cols[e < 0.001]] = bad[e < 0.001]
    m = (e >= 0.001) & (e < 0.002)
    QD[rows[m], cols[m]] = bad[m]
    m = (e >= 0.002) & (e < 0.003)
    TAU[rows[m], cols[m]] = bad[m]
    m = (e >= 0.003) & (e < 0.0045)  # beyond a hard position limit (just or far)
    side = rng.random(N) < 0.5
    far = rng.uniform(1e-9, 1.0, N)
    Q[rows[m], cols[m]] = np.where(side, hhi[cols] + far, hlo[cols] - far)[m]
    m = (e >= 0.0045) & (e < 0.006)
    QD[rows[m], cols[m]] = (rng.choice([-1.0, 1.0], N) * rng.uniform(1.0000001, 10.0, N) * vmax[cols])[m]
    m = (e >= 0.006) & (e < 0.0075)
    TAU[rows[m], cols[m]] = (rng.choice([-1.0, 1.0], N) * rng.uniform(1.0000001, 3.0, N) * imax[cols])[m]
    FLAGS = np.zeros(N, dtype=int)
    FLAGS[(e >= 0.0075) & (e < 0.0078)] |= FLAG_FAULT
    FLAGS[(e >= 0.01) & (e < 0.03)] |= FLAG_SAFE
    FLAGS[(e >= 0.03) & (e < 0.032)] |= FLAG_RESET
    for s0 in np.flatnonzero(rng.random(N) < 0.001):  # bursts: the device keeps its own safe reaction
        FLAGS[s0: s0 + int(rng.integers(1, k_stale + 4))] |= FLAG_SAFE
    X = np.concatenate([Q, QD], axis=1)
    stamped = rng.random(N) < 0.02
    age = rng.uniform(0.0, 1.5 * k_stale * period, N)
    kind = rng.random(N)  # < 0.02: none received, < 0.03: the seq does not advance
    outage = rng.random(N) < 0.002
    outage_len = rng.integers(1, k_stale + 4, N)

    # ---- the law's output: smooth, sometimes jumping, huge or non-finite
    t = np.arange(N)[:, None]
    RAW = tmax * (1.2 * np.sin(2 * np.pi * t / rng.uniform(50, 400, n) + rng.uniform(0, 6, n))
                  + 0.02 * rng.standard_normal((N, n)))
    c = rng.random(N)
    RAW[rows[c < 0.002], cols[c < 0.002]] = bad[c < 0.002]
    m = (c >= 0.002) & (c < 0.004)
    RAW[m] = rng.choice([-1.0, 1.0], (int(m.sum()), n)) * 1e12
    m = (c >= 0.004) & (c < 0.01)
    RAW[m] += (rng.choice([-1.0, 1.0], (N, n)) * rng.uniform(0, 5, (N, n)) * tmax)[m]
    drop_garbage = rng.random(N) < 0.5  # when the law was not called: pass None, or garbage that must be ignored
    overrun = rng.random(N) < 0.01
    op = rng.random(N)
    reason_i = rng.choice(4, N, p=[0.7, 0.1, 0.1, 0.1])

    # ---- records
    U = np.empty((N, n))
    PASSED = np.full((N, n), NAN)
    present = np.zeros(N, bool)
    fresh_seq = np.zeros(N, bool)
    ok_rec = np.zeros(N, bool)
    run_before = np.zeros(N, bool)  # RUNNING when check_inputs was called
    after_check = [None] * N
    run_after = np.zeros(N, bool)  # RUNNING right after command()
    stats = {"valid_resets": 0, "refused": 0}

    sup = Supervisor(lim, n, period)
    seq = 0
    gap = 0

    def guard(before: State, op_name: str):
        after = sup.state
        if before in LATCHED and after is not before:
            assert (op_name == "reset" and (before, after) in ((State.PROTECTIVE_STOP, State.READY),
                                                               (State.FAULT, State.IDLE))) \
                or (before is State.PROTECTIVE_STOP and after is State.FAULT and op_name in ("fault", "check")), \
                (op_name, before, after)

    for k in range(N):
        now = k * period
        # -- requests between cycles: recover often (so RUNNING is common), and call things in the wrong state
        before = sup.state
        r = op[k]
        name = None
        if r > 0.97:
            name = ("reset", "start", "arm")[int((r - 0.97) / 0.01) % 3]
        elif before in LATCHED and r < 0.15:
            name = "reset"
        elif before is State.READY and r < 0.3:
            name = "start"
        elif before is State.IDLE and r < 0.3:
            name = "arm"
        elif 0.5 < r < 0.5005:
            name = "trip"
        elif 0.6 < r < 0.6002:
            name = "fault"
        if name == "reset":
            reason = REASONS[reason_i[k]]
            valid = isinstance(reason, str) and reason.strip() != "" and before in LATCHED
            try:
                sup.reset(now, reason)
                assert valid
                stats["valid_resets"] += 1
            except TransitionError:
                assert not valid and sup.state is before
                stats["refused"] += 1
        elif name in ("start", "arm"):
            need = State.READY if name == "start" else State.IDLE
            try:
                getattr(sup, name)(now)
                assert before is need
            except TransitionError:
                assert before is not need and sup.state is before
                stats["refused"] += 1
        elif name == "trip":
            sup.trip(now, "random e-stop")
            want = State.PROTECTIVE_STOP if before in (State.RUNNING, State.READY) else before
            assert sup.state is want
        elif name == "fault":
            sup.fault(now, "random internal error")
            assert sup.state is State.FAULT
        if name:
            guard(before, name)

        # -- the sample
        if outage[k]:
            gap = int(outage_len[k])
        if gap > 0 or kind[k] < 0.02:
            gap = max(gap - 1, 0)
            sample = None
        else:
            if FLAGS[k] & FLAG_RESET:
                seq = int(rng.integers(0, max(seq, 1)))  # a restarted device: the seq goes back
                fresh_seq[k] = True
            elif kind[k] >= 0.03 or seq == 0:
                seq += 1
                fresh_seq[k] = True
            th = now - age[k] if stamped[k] else 0.0
            sample = Sample(seq, now, 0, X[k], TAU[k], int(FLAGS[k]), th)
            present[k] = True

        before = sup.state
        run_before[k] = before is State.RUNNING
        ok = sup.check_inputs(now, sample)
        ok_rec[k] = ok
        guard(before, "check")
        after_check[k] = sup.state

        # -- the command
        if ok or not drop_garbage[k]:
            passed = RAW[k]
            PASSED[k] = passed
        else:
            passed = None
        before = sup.state
        u = sup.command(now, passed, sample)
        guard(before, "command")
        U[k] = u
        run_after[k] = sup.state is State.RUNNING

        before = sup.state
        sup.end_cycle(now, bool(overrun[k]))
        guard(before, "end")

    # ================= the invariants, on every cycle, from the limits alone
    # 1. what leaves is finite and saturated
    assert U.shape == (N, n) and U.dtype == np.float64
    assert np.all(np.isfinite(U))
    assert np.all(np.abs(U) <= tmax)
    # 2. consecutive commands while RUNNING respect the rate limit (exactly, in floating point)
    both = run_after[1:] & run_after[:-1]
    assert np.all(np.abs(U[1:] - U[:-1])[both] <= d)
    # 3. outside RUNNING the command is the stop reaction: zero, or -B q̇ clipped (zero without a finite q̇)
    qd_ok = present & np.all(np.isfinite(QD), axis=1)
    if lim.stop_reaction == "zero":
        R = np.zeros((N, n))
    else:
        R = np.where(qd_ok[:, None], np.clip(-B * np.where(np.isfinite(QD), QD, 0.0), -tmax, tmax), 0.0)
    stopped = ~run_after
    np.testing.assert_array_equal(U[stopped], R[stopped])
    # 4. the sample oracle: accepted inputs are valid and fresh; invalid ones while RUNNING stop in the cycle
    valid = (np.all(np.isfinite(X), axis=1) & np.all(np.isfinite(TAU), axis=1)
             & np.all((Q >= hlo) & (Q <= hhi), axis=1) & np.all(np.abs(QD) <= vmax, axis=1)
             & np.all(np.abs(TAU) <= imax, axis=1) & (FLAGS & FLAG_FAULT == 0))
    assert np.all(~ok_rec | (run_before & present & valid & fresh_seq))
    latched_after = np.array([s in LATCHED for s in after_check])
    assert np.all(latched_after[run_before & present & ~valid])
    fault_flag = present & (FLAGS & FLAG_FAULT != 0)
    assert all(after_check[i] is State.FAULT for i in np.flatnonzero(fault_flag))
    assert not np.any(ok_rec & ~present)
    # 5. a raw command that is non-finite or beyond the trip limit never passes
    trips = ok_rec & (np.any(~np.isfinite(PASSED), axis=1) | np.any(np.abs(np.nan_to_num(PASSED)) > trip, axis=1))
    assert not np.any(run_after[trips])
    # 6. every RUNNING command: soft limits on the target, rate limit from the last command, saturation
    idx = np.flatnonzero(run_after)
    idx = idx[idx > 0]
    prev = U[idx - 1]
    target = np.where(ok_rec[idx, None], PASSED[idx], R[idx])
    q = np.where(present[idx, None], Q[idx], 0.0)
    target = np.where(q > shi, np.minimum(target, 0.0), np.where(q < slo, np.maximum(target, 0.0), target))
    expect = np.clip(np.clip(target, prev - d, prev + d), -tmax, tmax)
    np.testing.assert_allclose(U[idx], expect, rtol=0, atol=1e-12 * max(1.0, float(tmax.max())))
    # 7. the event log is a consistent chain ending in the current state
    evs = sup.events
    assert all(a.to_state == b.from_state for a, b in zip(evs, evs[1:]))
    assert evs[-1].to_state == sup.state.value if evs else sup.state is State.IDLE
    assert sup.counters["stops"] == sum(ev.to_state == "PROTECTIVE_STOP" for ev in evs)
    assert sup.counters["faults"] == sum(ev.to_state == "FAULT" for ev in evs)
    stats.update(running=int(run_after.sum()), stopped=int(stopped.sum()), ok=int(ok_rec.sum()),
                 causes=sorted({ev.cause.split(":")[0] for ev in evs}), rate_checked=int(both.sum()))
    return stats


def test_fuzz_seeded_1e5_cycles():
    lim = RtLimits(position_soft_lo=(-1.0, -0.5), position_soft_hi=(1.0, 2.0), position_hard_lo=(-1.2, -0.7),
                   position_hard_hi=(1.3, 2.2), velocity_max=(4.0, 6.0), torque_max=(20.0, 12.0),
                   torque_rate_max=(3000.0, 1500.0), torque_trip=(28.0, INF), torque_rate_trip=(INF, 6000.0),
                   interaction_max=(40.0, 25.0), stale_periods=2, overrun_budget=3, overrun_window=40,
                   stop_reaction="damping", damping=(3.0, 5.0), source="fuzz",
                   sensor_jump_factor=INF)  # the stream jumps at random; the oracle does not model that check
    stats = fuzz(lim, 1e-3, np.random.default_rng(20240601), 100_000)
    # the run exercised both regimes and every trigger
    assert stats["running"] > 50_000 and stats["stopped"] > 5_000 and stats["valid_resets"] > 100, stats
    assert stats["rate_checked"] > 50_000
    for cause in ("non-finite sensor", "stale input", "hard position limit", "velocity limit",
                  "interaction torque limit", "device fault", "device safe reaction", "non-finite command",
                  "torque trip", "torque rate trip", "overrun budget", "trip", "reset"):
        assert cause in stats["causes"], (cause, stats["causes"])


@settings(max_examples=100, deadline=None)
@given(seed=st.integers(0, 2**32 - 1),
       n=st.integers(1, 3),
       tmax=st.floats(0.5, 200.0),
       rate=st.floats(10.0, 1e5),
       trip=st.sampled_from([None, 1.1, 3.0]),
       reaction=st.sampled_from(["zero", "damping"]),
       damping=st.floats(0.01, 50.0),
       k=st.integers(1, 5),
       period=st.sampled_from([1e-3, 2.5e-4, 1.0 / 1024, 3e-3]))
def test_fuzz_hypothesis(seed, n, tmax, rate, trip, reaction, damping, k, period):
    rng = np.random.default_rng(seed)
    tm = tuple(tmax * rng.uniform(0.5, 1.5, n))
    lim = RtLimits(position_soft_lo=(-1.0,) * n, position_soft_hi=(1.0,) * n, position_hard_lo=(-1.5,) * n,
                   position_hard_hi=(1.5,) * n, velocity_max=(5.0,) * n, torque_max=tm,
                   torque_rate_max=tuple(rate * rng.uniform(0.5, 1.5, n)),
                   torque_trip=None if trip is None else tuple(trip * t for t in tm),
                   interaction_max=(30.0,) * n, stale_periods=k, heartbeat_timeout=0.02, sensor_jump_factor=INF,
                   overrun_budget=2, overrun_window=20, stop_reaction=reaction,
                   damping=tuple(damping * rng.uniform(0.5, 1.5, n)), source="hypothesis")
    fuzz(lim, period, rng, 1000)
