"""The UDP link on loopback: HELLO/INFO, samples, commands, the reset handshake, stale/duplicate/late packets."""

from __future__ import annotations

import socket
import struct
import threading
import time
import zlib

import numpy as np
import pytest

from aan._validate import ConfigError, SetupError
from aan.rt import protocol as P
from aan.rt.types import FLAG_RESET, DeviceInfo, Sample
from aan.rt.udp import DeviceLink, LinkTimeout, UdpDevice, parse_address

INFO = DeviceInfo("Arm2", 2, 4, 0.001, 0.001, ("q1", "q2", "qd1", "qd2"), {"patient": "none"})


def sample(seq, trial=0, flags=0, x=None):
    x = np.full(4, float(seq)) if x is None else np.asarray(x, float)
    return Sample(seq=seq, t=seq * 1e-3, trial=trial, x=x, tau_meas=np.array([0.5, -0.5]), flags=flags)


class Responder:
    """A minimal device in a thread: answers HELLO (the link does), and RESET with a FLAG_RESET sample."""

    def __init__(self, link, ignore_resets=0):
        self.link, self.ignore = link, ignore_resets
        self.resets = []
        self.seq = 100
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self.run, daemon=True)

    def run(self):
        while not self._stop.is_set():
            for pk in self.link.poll(0.005):
                if pk.KIND == "reset":
                    self.resets.append(pk)
                    if self.ignore:
                        self.ignore -= 1
                        continue
                    self.seq += 1
                    self.link.send_sample(Sample(self.seq, 0.0, pk.trial, pk.x0.copy(), np.zeros(2), FLAG_RESET))

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self.thread.join(2.0)


@pytest.fixture
def pair():
    link = DeviceLink(("127.0.0.1", 0), info=INFO)
    dev = UdpDevice(f"udp://127.0.0.1:{link.port}", timeout=1.0)
    yield link, dev
    dev.close()
    link.close()


def connect(link, dev):
    """Make the link know the host without a thread: one command, polled."""
    dev.write(np.zeros(2))
    assert [p.KIND for p in link.poll(1.0)] == ["command"]


def settle():
    time.sleep(0.02)  # loopback delivery is immediate, but give the kernel a moment on a busy machine


# -- addresses -----------------------------------------------------------------------------------------
def test_parse_address():
    assert parse_address("udp://127.0.0.1:5555") == ("127.0.0.1", 5555)
    assert parse_address("localhost:1") == ("localhost", 1)
    assert parse_address("udp://[::1]:6000") == ("::1", 6000)
    assert parse_address(("10.0.0.2", "7")) == ("10.0.0.2", 7)
    for bad, match in [("tcp://1.2.3.4:5", "scheme must be udp"), ("udp://1.2.3.4", "expected udp://HOST:PORT"),
                       ("udp://:5555", "no host"), ("udp://h:0", "outside 1..65535"),
                       ("udp://h:99999", "outside"), ("udp://h:abc", "must be an integer"), (5555, "int"),
                       (("h",), "host, port")]:
        with pytest.raises(ConfigError, match=match):
            parse_address(bad)


# -- HELLO / INFO --------------------------------------------------------------------------------------
def test_hello_info(pair):
    link, dev = pair
    with Responder(link):
        assert dev.info() == INFO
    assert dev.info() is dev.info()  # cached: no second exchange
    assert link.counters.received >= 1 and link.host is not None


def test_info_timeout_names_the_address():
    silent = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    silent.bind(("127.0.0.1", 0))
    port = silent.getsockname()[1]
    dev = UdpDevice(("127.0.0.1", port), timeout=0.15)
    try:
        t0 = time.monotonic()
        with pytest.raises(LinkTimeout, match=f"no device answered at udp://127.0.0.1:{port} within 0.15 s"):
            dev.info()
        assert time.monotonic() - t0 >= 0.15
        assert isinstance(LinkTimeout("x"), SetupError) and isinstance(LinkTimeout("x"), TimeoutError)
        data, _ = silent.recvfrom(100)
        assert P.decode(data).KIND == "hello"
    finally:
        dev.close()
        silent.close()


def test_info_reports_a_version_mismatch():
    fake = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    fake.bind(("127.0.0.1", 0))
    dev = UdpDevice(("127.0.0.1", fake.getsockname()[1]), timeout=0.3)

    def answer():
        data, addr = fake.recvfrom(100)
        body = bytearray(P.encode_info(1, 0.0, INFO)[:-4])
        body[2] = 2
        fake.sendto(bytes(body) + struct.pack("<I", zlib.crc32(bytes(body))), addr)

    th = threading.Thread(target=answer)
    th.start()
    try:
        with pytest.raises(LinkTimeout, match="speaks protocol version 2, this host speaks version 1"):
            dev.info()
    finally:
        th.join()
        dev.close()
        fake.close()


# -- samples -------------------------------------------------------------------------------------------
def test_read_returns_the_newest_and_drops_old_and_duplicate(pair):
    link, dev = pair
    connect(link, dev)
    assert dev.read() is None
    for k in (1, 2, 3):
        link.send_sample(sample(k))
    settle()
    s = dev.read()
    assert s.seq == 3 and s.x.tolist() == [3.0] * 4 and s.t_host > 0
    assert dev.counters.skipped == 2 and dev.last_seq == 3
    assert dev.read() is None  # nothing new
    link.send_sample(sample(3))  # duplicate
    link.send_sample(sample(2))  # duplicate of an older one
    settle()
    assert dev.read() is None
    assert dev.counters.duplicates == 2
    link.send_sample(sample(6))  # 4 and 5 lost so far
    settle()
    assert dev.read().seq == 6
    assert dev.counters.lost == 2
    link.send_sample(sample(5))  # late: fills a gap, but older than the newest returned
    settle()
    assert dev.read() is None
    c = dev.counters
    assert (c.out_of_order, c.lost, c.received, c.returned) == (1, 1, 7, 2)


def test_reordered_before_read_returns_the_newest(pair):
    link, dev = pair
    connect(link, dev)
    for k in (10, 12, 11):
        link.send_sample(sample(k))
    settle()
    assert dev.read().seq == 12
    assert (dev.counters.out_of_order, dev.counters.lost) == (1, 0)


def test_bad_packets_are_dropped_and_counted(pair):
    link, dev = pair
    connect(link, dev)
    good = P.encode_sample(1, 0.0, sample(1))
    flipped = bytearray(good)
    flipped[30] ^= 0xFF
    v2 = bytearray(good[:-4])
    v2[2] = 2
    v2 = bytes(v2) + struct.pack("<I", zlib.crc32(bytes(v2)))
    for raw in (b"garbage", bytes(flipped), v2, P.encode_command(1, 0.0, [0.0], 0)):
        assert link.send_raw(raw)
    settle()
    assert dev.read() is None
    assert (dev.counters.bad, dev.counters.unexpected, dev.counters.received) == (3, 1, 0)
    link.send_raw(good)
    assert dev.read(1.0).seq == 1


def test_read_waits_up_to_timeout(pair):
    link, dev = pair
    connect(link, dev)
    t0 = time.monotonic()
    assert dev.read(None) is None and dev.read(0) is None
    assert dev.read(0.05) is None
    assert time.monotonic() - t0 >= 0.05
    timer = threading.Timer(0.05, lambda: link.send_sample(sample(1)))
    t0 = time.monotonic()
    timer.start()
    s = dev.read(2.0)
    timer.join()
    assert s is not None and s.seq == 1 and s.t_host - t0 >= 0.04


# -- commands ------------------------------------------------------------------------------------------
def test_write_acknowledges_the_last_sample(pair):
    link, dev = pair
    connect(link, dev)
    link.send_sample(sample(41))
    assert dev.read(1.0).seq == 41
    dev.write(np.array([1.5, -2.5]))
    dev.write(np.array([0.0, 0.0]), safe=True)
    got = []
    deadline = time.monotonic() + 1.0
    while len(got) < 2 and time.monotonic() < deadline:
        got += link.poll(0.1)
    a, b = got
    assert (a.KIND, a.ack_seq, a.safe, a.u.tolist()) == ("command", 41, False, [1.5, -2.5])
    assert (b.ack_seq, b.safe) == (41, True) and b.seq == a.seq + 1


def test_pause_resume_shutdown_and_close(pair):
    link, dev = pair
    dev.pause()
    dev.resume()
    dev.shutdown()
    got = []
    deadline = time.monotonic() + 1.0
    while len(got) < 3 and time.monotonic() < deadline:
        got += link.poll(0.1)
    assert [p.KIND for p in got] == ["pause", "resume", "shutdown"]
    dev.close()
    dev.close()
    with pytest.raises(RuntimeError, match="closed"):
        dev.write(np.zeros(2))
    assert link.poll(0.05) == []  # close sent nothing


# -- reset ---------------------------------------------------------------------------------------------
def test_reset_handshake(pair):
    link, dev = pair
    with Responder(link) as r:
        dev.info()
        dev.reset(3, [0.1, 0.2, 0.0, 0.0])
        assert len(r.resets) == 1 and r.resets[0].trial == 3
    s = dev.read()
    assert s.trial == 3 and s.flags & FLAG_RESET and s.x.tolist() == [0.1, 0.2, 0.0, 0.0]
    link.send_sample(sample(500, trial=2))  # a late sample of the previous trial: stale
    link.send_sample(sample(s.seq + 1, trial=3))
    settle()
    assert dev.read().seq == s.seq + 1
    assert dev.counters.stale == 1


def test_reset_retries_a_lost_reset(pair):
    link, dev = pair
    dev.retry = 0.02
    with Responder(link, ignore_resets=2) as r:
        dev.reset(1, np.zeros(4))
    assert len(r.resets) == 3
    assert len({p.seq for p in r.resets}) == 3  # each retry is a new packet
    assert dev.read().flags & FLAG_RESET


def test_reset_timeout_and_bad_x0(pair):
    link, dev = pair
    dev.timeout = 0.1
    with pytest.raises(LinkTimeout, match="did not acknowledge RESET of trial 4 within 0.1 s"):
        dev.reset(4, np.zeros(4))
    dev._info = INFO
    with pytest.raises(ConfigError, match="3 values"):
        dev.reset(0, np.zeros(3))


# -- the device's end ----------------------------------------------------------------------------------
def test_device_link_drops_bad_duplicate_and_late_packets(pair):
    link, dev = pair
    assert link.send_sample(sample(1)) is False and link.counters.unsent == 1  # no host yet
    host = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    host.bind(("127.0.0.1", 0))
    try:
        to = ("127.0.0.1", link.port)
        c5 = P.encode_command(5, 0.0, [1.0], 0)
        for raw in (c5, c5, P.encode_command(4, 0.0, [2.0], 0), b"\x00" * 30, P.encode_hello(3, 0.0),
                    P.encode_sample(9, 0.0, sample(9)), P.encode_command(6, 0.0, [3.0], 0)):
            host.sendto(raw, to)
        settle()
        got = link.poll()
        assert [(p.KIND, p.seq) for p in got] == [("command", 5), ("hello", 3), ("command", 6)]
        c = link.counters
        assert (c.duplicates, c.out_of_order, c.bad, c.unexpected, c.sessions) == (1, 1, 1, 1, 1)
        assert link.host == host.getsockname()
        info = P.decode(host.recv(2000))  # the automatic answer to the HELLO
        assert info.KIND == "info" and info.info == INFO
        # a new host address takes over and starts its own numbering
        connect(link, dev)
        assert link.counters.sessions == 2 and link.host != host.getsockname()
    finally:
        host.close()


def test_device_link_bind_errors():
    with DeviceLink() as a:
        with pytest.raises(SetupError, match="cannot bind"):
            DeviceLink(("127.0.0.1", a.port))
        assert a.url.startswith("udp://127.0.0.1:") and a.port > 0
