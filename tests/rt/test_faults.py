"""Fault injection: the lossy proxy (counts and lower bounds only, no upper timing bounds), sensor faults
(exact values) and the fault spec parser."""

from __future__ import annotations

import math
import random
import socket
import time

import numpy as np
import pytest

from aan._validate import ConfigError
from aan.rt import protocol as P
from aan.rt.faults import (HOLD_MAX, FaultSpec, FaultyProxy, LinkFaults, SensorFault, apply_sensor_faults,
                           parse_fault, split_faults)
from aan.rt.types import Sample
from aan.rt.udp import DeviceLink, UdpDevice


def sample(seq, x=None, tau=(0.5, -0.5), n_dof=2, trial=0):
    x = np.arange(2 * n_dof, dtype=float) + seq if x is None else np.asarray(x, float)
    return Sample(seq=seq, t=seq * 1e-3, trial=trial, x=x, tau_meas=np.asarray(tau, float), flags=0)


class Rig:
    """device link ← proxy ← raw host socket (to count every datagram the host side gets)."""

    def __init__(self, **kw):
        self.link = DeviceLink()
        self.proxy = FaultyProxy(target=("127.0.0.1", self.link.port), **kw).start()
        self.host = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.host.bind(("127.0.0.1", 0))
        self.host.settimeout(0.3)
        self.to = ("127.0.0.1", self.proxy.port)

    def register(self):
        """The host speaks first so that the proxy and the link know where to send."""
        self.host.sendto(P.encode_hello(0, 0.0), self.to)  # seq 0: a UdpDevice behind the same proxy starts at 1
        got = self.link.poll(1.0)
        time.sleep(0.02)
        got += self.link.poll()  # a duplicated HELLO is delivered twice (HELLO is never dropped)
        assert {p.KIND for p in got} == {"hello"}

    def received(self, idle=0.3):
        out = []
        while True:
            try:
                out.append(P.decode(self.host.recv(2000)))
            except socket.timeout:
                return out
            self.host.settimeout(idle)

    def close(self):
        self.proxy.stop()
        self.host.close()
        self.link.close()


@pytest.fixture
def rig_factory():
    rigs = []

    def make(**kw):
        rigs.append(Rig(**kw))
        return rigs[-1]

    yield make
    for r in rigs:
        r.close()


# -- the proxy -----------------------------------------------------------------------------------------
def test_clean_proxy_forwards_both_ways(rig_factory):
    r = rig_factory()
    r.register()
    for k in range(1, 11):
        r.link.send_sample(sample(k))
    assert [p.seq for p in r.received()] == list(range(1, 11))
    st = r.proxy.stats
    assert st["host_to_device"]["forwarded"] == 1 and st["device_to_host"]["forwarded"] == 10


def test_loss_1_nothing_arrives(rig_factory):
    r = rig_factory(host_to_device=LinkFaults(loss=1.0), device_to_host=LinkFaults(loss=1.0))
    for k in range(1, 21):
        r.host.sendto(P.encode_command(k, 0.0, [0.0], 0), r.to)
    time.sleep(0.1)
    assert r.link.poll(0.1) == []
    st = r.proxy.stats["host_to_device"]
    assert (st["received"], st["dropped"], st["forwarded"]) == (20, 20, 0)
    # the other direction: the link learns the host from a packet sent directly, the proxy forwards nothing
    r.link.host = r.proxy._back.getsockname()
    for k in range(1, 21):
        r.link.send_sample(sample(k))
    assert r.received() == []
    assert r.proxy.stats["device_to_host"]["dropped"] == 20


def test_duplicate_1_every_packet_twice_and_udp_device_dedups(rig_factory):
    r = rig_factory(device_to_host=LinkFaults(duplicate=1.0), host_to_device=LinkFaults(duplicate=1.0))
    r.register()
    for k in range(1, 9):
        r.link.send_sample(sample(k))
    seqs = [p.seq for p in r.received()]
    assert sorted(seqs) == sorted(list(range(1, 9)) * 2)
    dev = UdpDevice(("127.0.0.1", r.proxy.port), timeout=1.0)
    try:
        dev.write(np.zeros(2))
        dev.write(np.ones(2))
        got = []
        deadline = time.monotonic() + 1.0
        while len(got) < 2 and time.monotonic() < deadline:
            got += r.link.poll(0.1)
        time.sleep(0.05)
        got += r.link.poll()
        assert [p.u.tolist() for p in got] == [[0.0, 0.0], [1.0, 1.0]]  # the link dropped the copies
        assert r.link.counters.duplicates == 2
        returned = []
        for k in range(20, 26):
            r.link.send_sample(sample(k))
            s = dev.read(1.0)
            returned.append(s.seq)
        time.sleep(0.05)
        assert dev.read() is None
        assert returned == list(range(20, 26)) and dev.counters.duplicates == 6
    finally:
        dev.close()


def test_delay_shifts_arrival(rig_factory):
    d = 0.03
    r = rig_factory(device_to_host=LinkFaults(delay=d))
    dev = UdpDevice(("127.0.0.1", r.proxy.port), timeout=1.0)
    try:
        dev.write(np.zeros(2))  # the proxy now answers to dev
        assert r.link.poll(1.0)
        for k in range(1, 6):
            sent = time.monotonic()
            r.link.send_sample(sample(k), stamp=sent)
            s = dev.read(2.0)
            assert s is not None and s.seq == k
            assert s.t_host - sent >= d
        assert r.proxy.stats["device_to_host"]["delayed"] == 5
    finally:
        dev.close()


def _drop_pattern(seed, n=40):
    rig = Rig(device_to_host=LinkFaults(loss=0.5, seed=seed))
    try:
        rig.register()
        for k in range(1, n + 1):
            rig.link.send_sample(sample(k))
        return [p.seq for p in rig.received()]
    finally:
        rig.close()


def test_seeded_loss_is_deterministic():
    a, b, c = _drop_pattern(7), _drop_pattern(7), _drop_pattern(8)
    assert a == b != c
    # the documented draw order: five draws per packet, the first decides the loss
    rng = random.Random("device_to_host:7")
    expected = []
    for k in range(1, 41):
        u = [rng.random() for _ in range(5)]
        if u[0] >= 0.5:
            expected.append(k)
    assert a == expected


def test_reorder_1_swaps_neighbours(rig_factory):
    r = rig_factory(device_to_host=LinkFaults(reorder=1.0))
    r.register()
    for k in range(1, 7):
        r.link.send_sample(sample(k))
    assert [p.seq for p in r.received()] == [2, 1, 4, 3, 6, 5]
    r.link.send_sample(sample(7))  # held, no next one: released after HOLD_MAX
    t0 = time.monotonic()
    assert [p.seq for p in r.received(idle=0.3)] == [7]
    assert time.monotonic() - t0 >= HOLD_MAX * 0.9
    assert r.proxy.stats["device_to_host"]["reordered"] == 4


def test_fault_window(rig_factory):
    r = rig_factory(device_to_host=LinkFaults(loss=1.0, t_on=0.0, t_off=0.4))
    r.register()
    for k in range(1, 6):
        r.link.send_sample(sample(k))
    assert r.received(idle=0.1) == []
    time.sleep(max(0.0, r.proxy.t0 + 0.45 - time.monotonic()))
    for k in range(6, 9):
        r.link.send_sample(sample(k))
    assert [p.seq for p in r.received()] == [6, 7, 8]


def test_link_faults_validation():
    assert LinkFaults(loss=0.2, t_on=1.0, t_off=3.0).active(2.0)
    assert not LinkFaults(t_on=1.0, t_off=3.0).active(3.0)
    for kw, match in [({"loss": 1.5}, "loss"), ({"delay": -1.0}, "delay"), ({"jitter": math.inf}, "jitter"),
                      ({"t_on": 2.0, "t_off": 1.0}, "end"), ({"duplicate": float("nan")}, "duplicate")]:
        with pytest.raises(ConfigError, match=match):
            LinkFaults(**kw)


# -- sensor faults -------------------------------------------------------------------------------------
def test_nan_sensor_all_and_one_joint():
    f = SensorFault("nan", start=1.0, duration=0.5)
    s = sample(1)
    assert f.apply(s, 0.99) is s and f.apply(s, 1.5) is s
    out = f.apply(s, 1.0)
    assert out is not s and np.isnan(out.x).all() and np.isnan(out.tau_meas).all()
    assert s.x.tolist() == [1.0, 2.0, 3.0, 4.0]  # the input is untouched
    # an SEA-like sample: x = [q, q̇, θ, θ̇] (nxp = 8, n_dof = 2); joint 1 only
    g = SensorFault("nan", start=0.0, joint=1)
    sea = Sample(3, 0.1, 2, np.arange(8.0), np.array([5.0, 6.0]), flags=1)
    out = g.apply(sea, 0.1)
    nan = float("nan")
    np.testing.assert_array_equal(out.x, [0.0, nan, 2.0, nan, 4.0, nan, 6.0, nan])
    np.testing.assert_array_equal(out.tau_meas, [5.0, nan])
    assert (out.seq, out.t, out.trial, out.flags) == (3, 0.1, 2, 1)
    with pytest.raises(ConfigError, match="joint 1, but the sample has 1 joints"):
        g.apply(Sample(1, 0.0, 0, np.zeros(2), np.zeros(1)), 0.0)


def test_stuck_sensor_repeats_the_values_at_its_start():
    f = SensorFault("stuck", start=0.010, duration=0.010)
    outs = [f.apply(sample(k, tau=(k, -k)), k * 1e-3) for k in range(5, 25)]
    by_t = {k: o for k, o in zip(range(5, 25), outs)}
    assert by_t[9].x.tolist() == [9.0, 10.0, 11.0, 12.0]  # before: live
    for k in range(10, 20):
        assert by_t[k].x.tolist() == [10.0, 11.0, 12.0, 13.0] and by_t[k].tau_meas.tolist() == [10.0, -10.0]
        assert by_t[k].seq == k and by_t[k].t == k * 1e-3  # seq and time keep advancing
    assert by_t[20].x.tolist() == [20.0, 21.0, 22.0, 23.0]  # after: live again
    # one joint: the other stays live
    g = SensorFault("stuck", start=0.0, joint=0)
    g.apply(sample(1), 0.0)
    out = g.apply(sample(5, tau=(7.0, 8.0)), 0.004)
    assert out.x.tolist() == [1.0, 6.0, 3.0, 8.0] and out.tau_meas.tolist() == [0.5, 8.0]


def test_spike_is_one_sample_and_rearms_on_a_new_trial():
    f = SensorFault("spike", start=0.002, magnitude=0.5)
    xs = [f.apply(sample(k, x=[0.0, 1.0, 2.0, 3.0]), k * 1e-3).x.tolist() for k in range(5)]
    assert xs == [[0.0, 1.0, 2.0, 3.0], [0.0, 1.0, 2.0, 3.0], [0.5, 1.5, 2.0, 3.0], [0.0, 1.0, 2.0, 3.0],
                  [0.0, 1.0, 2.0, 3.0]]
    assert f.apply(sample(1, x=np.zeros(4)), 0.0).x.tolist() == [0.0] * 4  # time went back: re-armed
    assert f.apply(sample(2, x=np.zeros(4)), 0.0025).x.tolist() == [0.5, 0.5, 0.0, 0.0]
    g = SensorFault("spike", start=0.0, joint=1, magnitude=-0.25)
    assert g.apply(sample(1, x=np.zeros(4)), 0.0).x.tolist() == [0.0, -0.25, 0.0, 0.0]
    both = apply_sensor_faults([SensorFault("spike", 0.0, magnitude=1.0), SensorFault("nan", 0.0, joint=0)],
                               sample(1, x=np.zeros(4)), 0.0)
    np.testing.assert_array_equal(both.x, [np.nan, 1.0, np.nan, 0.0])


def test_sensor_fault_validation():
    for kw, match in [({"kind": "drift", "start": 0.0}, "nan, stuck, spike"), ({"kind": "nan", "start": -1.0},
                      "start"), ({"kind": "nan", "start": 0.0, "duration": 0.0}, "duration"),
                      ({"kind": "nan", "start": 0.0, "joint": -1}, "joint"),
                      ({"kind": "spike", "start": 0.0, "magnitude": math.nan}, "magnitude")]:
        with pytest.raises(ConfigError, match=match):
            SensorFault(**kw)


# -- fault specs ---------------------------------------------------------------------------------------
INF = math.inf


@pytest.mark.parametrize("text,kind,params,start,end,joint,direction", [
    ("nan-sensor@2s", "nan-sensor", {}, 2.0, INF, None, None),
    ("stuck-sensor@1.5s", "stuck-sensor", {}, 1.5, INF, None, None),
    ("stuck-sensor:1@1.5s-2s", "stuck-sensor", {}, 1.5, 2.0, 1, None),
    ("spike-sensor=0.5@2s", "spike-sensor", {"magnitude": 0.5}, 2.0, INF, None, None),
    ("spike-sensor:0=-90deg@2", "spike-sensor", {"magnitude": -math.pi / 2}, 2.0, INF, 0, None),
    ("loss=0.2@1s-3s", "loss", {"p": 0.2}, 1.0, 3.0, None, "both"),
    ("loss:h2d=20%@500ms-3s", "loss", {"p": 0.2}, 0.5, 3.0, None, "h2d"),
    ("delay=5ms~2ms@1s", "delay", {"delay": 0.005, "jitter": 0.002}, 1.0, INF, None, "both"),
    ("delay:d2h=250us", "delay", {"delay": 250e-6, "jitter": 0.0}, 0.0, INF, None, "d2h"),
    ("reorder=0.1", "reorder", {"p": 0.1}, 0.0, INF, None, "both"),
    ("duplicate=0.1", "duplicate", {"p": 0.1}, 0.0, INF, None, "both"),
    ("kill-device@3s", "kill-device", {}, 3.0, INF, None, None),
    ("stall-controller=50ms@2s", "stall-controller", {"duration": 0.05}, 2.0, 2.05, None, None),
    ("heartbeat-loss@2s", "heartbeat-loss", {}, 2.0, INF, None, None),
    ("heartbeat-loss@2s-2.5s", "heartbeat-loss", {}, 2.0, 2.5, None, None),
    (" Loss=1e-1@1e-3s-2 ", "loss", {"p": 0.1}, 1e-3, 2.0, None, "both"),
])
def test_parse_fault_examples(text, kind, params, start, end, joint, direction):
    f = parse_fault(text)
    assert isinstance(f, FaultSpec)
    assert (f.kind, f.joint, f.direction) == (kind, joint, direction)
    assert f.params.keys() == params.keys()
    for k, v in params.items():
        assert f.params[k] == pytest.approx(v, rel=1e-12)
    assert f.start == pytest.approx(start, rel=1e-12) and f.end == pytest.approx(end, rel=1e-12)


@pytest.mark.parametrize("text,match", [
    ("", "does not parse"), ("explode@2s", "unknown kind 'explode'"), ("loss", "loss needs a value"),
    ("loss=1.2", "outside"), ("loss=abc", "not a probability"), ("nan-sensor=1@2s", "takes no value"),
    ("kill-device@1s-2s", "one time"), ("stall-controller@2s", "needs a value"),
    ("stall-controller=0ms@2s", "duration > 0"), ("delay=5parsecs", "unknown unit"),
    ("loss=0.1~0.2", "only delay takes a jitter"), ("loss:up=0.1", "h2d or d2h"),
    ("nan-sensor:x@1", "joint index"), ("kill-device:1@1", "no qualifier"), ("loss=0.1@3s-1s", "after its start"),
    ("delay=5ms@soon", "bad window"), ("spike-sensor=1km@1", "unknown unit"),
])
def test_parse_fault_rejects(text, match):
    with pytest.raises(ConfigError, match=match) as e:
        parse_fault(text)
    msg = str(e.value)
    assert "kill-device" in msg and "heartbeat-loss" in msg  # the valid kinds are listed


def test_split_faults():
    plan = split_faults(["loss=0.2@1s-3s", "delay:d2h=5ms~1ms", parse_fault("duplicate:h2d=0.5"),
                         "stuck-sensor:1@1.5s-2s", "spike-sensor=0.1@2s", "kill-device@3s",
                         "heartbeat-loss@2s"], seed=4)
    assert plan.host_to_device == (LinkFaults(loss=0.2, seed=4, t_on=1.0, t_off=3.0),
                                   LinkFaults(duplicate=0.5, seed=4))
    assert plan.device_to_host == (LinkFaults(loss=0.2, seed=4, t_on=1.0, t_off=3.0),
                                   LinkFaults(delay=0.005, jitter=0.001, seed=4))
    assert plan.sensor == (SensorFault("stuck", 1.5, duration=0.5, joint=1),
                           SensorFault("spike", 2.0, magnitude=0.1))
    assert [p.kind for p in plan.process] == ["kill-device", "heartbeat-loss"]
    assert plan.needs_proxy and not split_faults(["nan-sensor@1"]).needs_proxy
    with pytest.raises(ConfigError, match="FaultSpec or a spec string"):
        split_faults([3])
