"""Every injected fault leads to its specified reaction within its stated time (docs/rt.md, "Faults").

Deterministic parts run in lockstep in this process (the cycle is the clock); the device watchdog runs
``serve`` on a scripted clock and link; the rest runs real time against a device process on loopback, with
reaction times counted in cycles or in the device's own time, never asserted against the wall clock."""

import math

import numpy as np
import pytest

from aan.rt import protocol as P
from aan.rt.device import serve
from aan.rt.faults import SensorFault
from aan.rt.runner import Runner, RunnerOptions
from aan.rt.setup import controller_for_run, device_for_run, limits_for_run, one_robot, scenario_run
from aan.rt.supervisor import Supervisor
from aan.rt.types import FLAG_SAFE, Sample, State

SETS = {"trials": 1, "trial_period": 1.0}
T_FAULT = 0.5  # s


@pytest.fixture(scope="module")
def run():
    return scenario_run("cao2021/3.1", SETS)


def lockstep(run, device, **limits):
    ctl = controller_for_run(run)
    sup = Supervisor(limits_for_run(run, **limits), run.robot.n_dof, ctl.period)
    q0, qd0 = one_robot(run)
    rr = Runner(device, ctl, sup, RunnerOptions(period=ctl.period, mode="lockstep", read_timeout=1e-3, retries=0),
                trials=1, q0=q0, qd0=qd0).run()
    return rr, sup


def fault_cycle(rr):
    """The first logged cycle whose sample is at or after the fault's time."""
    return int(np.flatnonzero(rr.log.column("t_dev") >= T_FAULT - 1e-12)[0])


def stop_cycle(rr):
    st = rr.log.column("state")
    return int(np.flatnonzero(st == list(State).index(State.PROTECTIVE_STOP))[0])


def test_nan_sensor_stops_in_the_same_cycle_with_zero_torque(run):
    rr, sup = lockstep(run, device_for_run(run, sensor_faults=[SensorFault("nan", T_FAULT)]))
    k = fault_cycle(rr)
    assert stop_cycle(rr) == k and sup.state is State.PROTECTIVE_STOP
    assert sup.events[-1].cause.startswith("non-finite sensor")
    u = rr.log.data[k:rr.log.n, -2:]
    assert np.all(u == 0.0)  # the stop reaction (zero), never the last command
    assert np.any(rr.log.data[k - 1, -2:] != 0.0)  # which was not zero
    assert not rr.log.column("law_called")[k:].any()  # the law never saw the NaN
    assert rr.trials[0]["status"] == "protective_stop" and rr.summaries == []  # not adapted on, not a result


def test_damping_reaction_after_a_spike(run):
    rr, sup = lockstep(run, device_for_run(run, sensor_faults=[SensorFault("spike", T_FAULT, magnitude=0.5)]),
                       stop_reaction="damping", damping=(4.0, 4.0))
    k = fault_cycle(rr)
    assert stop_cycle(rr) == k and sup.events[-1].cause.startswith("implausible sensor jump")
    qd = np.stack([rr.log.column("x_qd1"), rr.log.column("x_qd2")], axis=1)[k:]
    lim = np.array(run.safety.torque_limit)
    np.testing.assert_array_equal(rr.log.data[k:rr.log.n, -2:], np.clip(-4.0 * qd, -lim, lim) + 0.0)


def test_stuck_sensor_stops_after_stale_periods(run):
    k_stale = 3
    rr, sup = lockstep(run, device_for_run(run, sensor_faults=[SensorFault("stuck", T_FAULT)]),
                       stale_periods=k_stale)
    k = fault_cycle(rr)
    # sample k is the last real reading (the fault captures it), k+1, k+2, ... repeat it; the
    # (stale_periods + 1)-th repetition stops
    assert stop_cycle(rr) == k + k_stale + 1 and sup.events[-1].cause.startswith("stuck sensor")


class Silent:
    """A device wrapper whose samples stop arriving from device time ``after`` on (a dead link or device)."""

    def __init__(self, inner, after):
        self.inner, self.after = inner, after

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def read(self, timeout=None):
        s = self.inner.read(timeout)
        return None if s is not None and s.t >= self.after else s


def test_lost_samples_stop_after_stale_periods(run):
    rr, sup = lockstep(run, Silent(device_for_run(run), T_FAULT), stale_periods=4)
    k = int(np.flatnonzero(np.isnan(rr.log.column("t_dev")))[0])  # the first cycle without a sample
    assert stop_cycle(rr) == k + 4 and sup.events[-1].cause.startswith("stale input")
    assert np.all(rr.log.data[stop_cycle(rr):rr.log.n, -2:] == 0.0)


# ------------------------------------------------------------------ the device side, on a scripted clock
class ScriptedLink:
    """A DeviceLink stand-in: packets due at scripted times, samples collected."""

    def __init__(self, clock, script):
        self.clock, self.script, self.sent = clock, sorted(script, key=lambda p: p[0]), []

    def poll(self, timeout=0.0):
        now = self.clock.t
        due = [pk for t, pk in self.script if t <= now]
        self.script = [(t, pk) for t, pk in self.script if t > now]
        if not due:
            self.clock.t += max(timeout, 1e-5)
        return due

    def send_sample(self, s):
        self.sent.append((self.clock.t, s))

    def send_info(self, info):
        pass


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t

    def sleep(self, d):
        self.t += d


def _pk(kind, **kw):
    return {"reset": P.ResetPacket, "command": P.CommandPacket, "shutdown": P.ShutdownPacket}[kind](seq=0, stamp=0.0,
                                                                                                      **kw)


def test_device_watchdog_goes_safe_within_the_heartbeat_timeout(run):
    """Commands every period until t_last, then none: the device applies zero torque within X (+ one period)."""
    X, p, t_last = 0.02, 1e-3, 0.1
    dev = device_for_run(run, heartbeat_timeout=X)
    clock = Clock()
    script = [(0.0, _pk("reset", trial=0, x0=np.r_[np.asarray(run.q0, float), np.asarray(run.qd0, float)]))]
    # each command acknowledges the sample the device sent about a period earlier (seq = 1 + index)
    script += [(0.0005 + i * p, _pk("command", ack_seq=1 + i, u=np.array([5.0, -3.0]))) for i in range(int(t_last / p))]
    script += [(0.3, _pk("shutdown"))]
    link = ScriptedLink(clock, script)
    stats = serve(dev, link, mode="realtime", clock=clock)
    assert stats["watchdog_trips"] == 1
    safe = [(t, s) for t, s in link.sent if s.flags & FLAG_SAFE]
    t_safe = safe[0][0]
    last_cmd = script[-2][0]
    assert last_cmd + X < t_safe <= last_cmd + X + 2 * p
    assert dev.safe and np.all(dev.u_applied == 0.0)  # zero torque, not the last command (5, -3)


def test_device_ignores_commands_computed_from_stale_samples(run):
    """A delayed link: commands acknowledge samples older than X → they do not count as a heartbeat."""
    X, p = 0.02, 1e-3
    dev = device_for_run(run, heartbeat_timeout=X)
    clock = Clock()
    script = [(0.0, _pk("reset", trial=0, x0=np.r_[np.asarray(run.q0, float), np.asarray(run.qd0, float)]))]
    # commands arrive every period but acknowledge a sample 30 periods old (a 30 ms round trip)
    script += [(0.0305 + i * p, _pk("command", ack_seq=max(1, i + 1), u=np.array([5.0, -3.0]))) for i in range(100)]
    script += [(0.2, _pk("shutdown"))]
    link = ScriptedLink(clock, script)
    stats = serve(dev, link, mode="realtime", clock=clock)
    assert stats["stale_commands"] > 90 and stats["watchdog_trips"] == 1
    assert dev.safe_log[0][0] <= X + 2 * p


# ------------------------------------------------------------------ real time against a device process
#: a real-time run's staleness limit here: a Python loop on a shared, non-real-time machine can miss a few
#: samples in a row without any fault; the reaction times below are counted in these cycles
K_RT = 10


def _rt(faults, **kw):
    from aan.rt.demo import _duration_sets, realtime
    from aan.rt.setup import limits_for_run, scenario_run

    sets = _duration_sets("cao2021/3.1", 1.0, None)
    lim = limits_for_run(scenario_run("cao2021/3.1", sets), stale_periods=K_RT)
    return realtime("cao2021/3.1", sets, faults=faults, priority=None, limits=lim, **kw)["result"]


def _cycles_between(rr, t_fault):
    t = rr.log.column("t_host")
    k0 = int(np.flatnonzero(t >= t_fault)[0])
    return stop_cycle(rr) - k0


@pytest.mark.parametrize("spec", ["kill-device@0.4s", "loss:d2h=1@0.4s"])
def test_dead_device_or_link_stops_within_stale_periods(spec):
    rr = _rt([spec])
    assert rr.state == "PROTECTIVE_STOP" and rr.events[-1].cause.startswith("stale input"), rr.events
    # the (k+1)-th cycle without a new sample stops (+1: the fault lands somewhere inside a cycle)
    assert 0 <= _cycles_between(rr, 0.4) <= K_RT + 2


@pytest.mark.parametrize("spec", ["heartbeat-loss@0.4s", "stall-controller=60ms@0.4s", "delay:h2d=40ms@0.4s"])
def test_lost_heartbeat_makes_the_device_safe_and_the_supervisor_stop(spec):
    rr = _rt([spec])
    flags = rr.log.column("flags")
    safe = np.flatnonzero((flags > 0) & (flags.astype(int) & FLAG_SAFE > 0))
    assert safe.size, "the device never reported its safe reaction"
    assert rr.log.column("t_dev")[safe[0]] >= 0.4  # not before the fault (its timing: the scripted tests above)
    # the host stops on the device's FLAG_SAFE, after stale_periods + 1 cycles of it
    assert rr.state == "PROTECTIVE_STOP"
    assert rr.events[-1].cause == f"device safe reaction: FLAG_SAFE for {K_RT + 1} cycles (stale_periods = {K_RT})"


@pytest.mark.parametrize("spec", ["duplicate=0.5", "reorder=0.2"])
def test_duplicated_or_reordered_packets_are_tolerated(spec):
    rr = _rt([spec])
    assert rr.trials[0]["status"] == "ok" and rr.state == "RUNNING", rr.events
    assert rr.commands_over_limit((200.0, 200.0), 1e9, 1e-3) == 0
