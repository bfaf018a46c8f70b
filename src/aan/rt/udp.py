"""The two ends of the UDP link: :class:`UdpDevice` (the host's :class:`~aan.rt.types.Device`) and
:class:`DeviceLink` (the socket of a device process). The wire format is :mod:`aan.rt.protocol`.

Neither end ever raises on a bad datagram: it is counted and dropped. Both sockets are non-blocking; a call
drains what the kernel holds and returns, so the cost per 1 kHz period stays at a few microseconds.
"""

from __future__ import annotations

import math
import re
import select
import socket
import time
from collections import deque
from dataclasses import asdict, dataclass

import numpy as np

from .._validate import ConfigError, SetupError, cut
from . import protocol as P
from .types import FLAG_RESET, Device, DeviceInfo, Sample

_RECV = 65536
_RCVBUF = 1 << 20
_SEEN = 1024  #: how many recent sample seqs the host remembers to tell a duplicate from a late packet


class LinkTimeout(SetupError, TimeoutError):
    """No device answered (a HELLO or a RESET) within the timeout. A :class:`~aan._validate.SetupError`:
    the CLI reports it in one line."""


def parse_address(address) -> tuple[str, int]:
    """``"udp://HOST:PORT"`` (or ``"HOST:PORT"``, ``"udp://[::1]:PORT"``, a ``(host, port)`` tuple) → (host, port).

    Raises
    ------
    ConfigError
        Another scheme, a missing host or port, a port outside 1..65535.
    """
    if isinstance(address, (tuple, list)):
        if len(address) != 2:
            raise ConfigError(f"a device address is (host, port), got {cut(repr(address))}")
        host, port = address
        host = str(host)
    elif isinstance(address, str):
        text = address.strip()
        m = re.fullmatch(r"(?:(?P<scheme>[A-Za-z][A-Za-z0-9+.-]*)://)?(?:\[(?P<h6>[^\]]+)\]|(?P<h>[^:/\[\]]*))"
                         r":(?P<port>[^:/]*)/?", text)
        if m is None:
            raise ConfigError(f"bad device address {cut(repr(address))}: expected udp://HOST:PORT, e.g. "
                              f"udp://127.0.0.1:5555")
        if m["scheme"] is not None and m["scheme"].lower() != "udp":
            raise ConfigError(f"bad device address {cut(repr(address))}: the scheme must be udp://, "
                              f"not {m['scheme']}://")
        host = m["h6"] if m["h6"] is not None else m["h"]
        port = m["port"]
    else:
        raise ConfigError(f"a device address is 'udp://HOST:PORT' or (host, port), got {type(address).__name__}")
    if not host:
        raise ConfigError(f"bad device address {cut(repr(address))}: no host (e.g. udp://127.0.0.1:5555)")
    try:
        port = int(port)
    except (TypeError, ValueError):
        raise ConfigError(f"bad device address {cut(repr(address))}: the port must be an integer, "
                          f"got {cut(repr(port))}") from None
    if not 1 <= port <= 65535:
        raise ConfigError(f"bad device address {cut(repr(address))}: port {port} is outside 1..65535")
    return host, port


def format_address(addr) -> str:
    host, port = addr[0], addr[1]
    return f"udp://[{host}]:{port}" if ":" in host else f"udp://{host}:{port}"


def _resolve(host: str, port: int, what: str):
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
    except socket.gaierror as exc:
        raise ConfigError(f"cannot resolve {what} host {host!r}: {exc}") from None
    family, _, _, _, sockaddr = infos[0]
    return family, sockaddr


def _socket(family) -> socket.socket:
    sock = socket.socket(family, socket.SOCK_DGRAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, _RCVBUF)
    except OSError:  # pragma: no cover - a platform that refuses a larger buffer keeps its default
        pass
    sock.setblocking(False)
    return sock


@dataclass
class HostCounters:
    """What :class:`UdpDevice` saw (datagram counts)."""

    received: int = 0  #: valid SAMPLE packets (including the dropped duplicates and late ones)
    bad: int = 0  #: datagrams that failed to decode (short, magic, version, CRC, type, length)
    unexpected: int = 0  #: valid packets that are not samples (e.g. an INFO outside ``info()``)
    duplicates: int = 0  #: samples whose seq was already received
    out_of_order: int = 0  #: samples that arrived after a newer one
    lost: int = 0  #: sample seqs never received (gaps; a late packet fills its gap again)
    stale: int = 0  #: samples of another trial than the one the last reset started
    skipped: int = 0  #: valid new samples superseded by a newer one before ``read`` returned them
    returned: int = 0  #: samples ``read`` returned
    sent: int = 0  #: packets sent
    send_errors: int = 0  #: sends the OS refused (e.g. nothing listens at the device's port)

    def as_dict(self) -> dict:
        return asdict(self)


class _SocketEnd:
    """Closing, the context manager and the repr of one end of the link (``self._sock``, ``self.url``)."""

    def close(self) -> None:
        """Close the socket; sends nothing. Idempotent."""
        if not self._closed:
            self._closed = True
            self._sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.url!r})"


class UdpDevice(_SocketEnd, Device):
    """The host side of the link: a :class:`~aan.rt.types.Device` at ``udp://HOST:PORT``.

    Parameters
    ----------
    address : str or (host, port)
        ``"udp://127.0.0.1:5555"`` (see :func:`parse_address`).
    timeout : float
        How long ``info()`` and ``reset()`` wait for the device's answer [s].
    retry : float
        Interval between HELLO / RESET retries while waiting [s] (default ``min(0.05, timeout / 4)``).

    Notes
    -----
    ``read`` returns the newest valid sample not returned before and drops duplicates and samples older than
    the newest returned (a reordered packet). After ``reset(trial, x0)`` only samples of that trial are taken.
    ``write`` numbers every packet with one counter (retries of HELLO and RESET included) and acknowledges the
    seq of the last sample ``read`` returned (0 before the first).
    """

    def __init__(self, address, *, timeout: float = 1.0, retry: float | None = None):
        self.address = parse_address(address)
        self.url = format_address(self.address)
        if not (isinstance(timeout, (int, float)) and math.isfinite(timeout) and timeout > 0):
            raise ConfigError(f"timeout must be a finite number > 0 [s], got {timeout!r}")
        self.timeout = float(timeout)
        self.retry = float(retry) if retry is not None else min(0.05, self.timeout / 4)
        if not (math.isfinite(self.retry) and self.retry > 0):
            raise ConfigError(f"retry must be a finite number > 0 [s], got {retry!r}")
        family, sockaddr = _resolve(*self.address, "device")
        self._sock = _socket(family)
        self._sock.connect(sockaddr)
        self._fd = [self._sock]
        self.counters = HostCounters()
        self._seq = 0  # host → device packet counter
        self._closed = False
        self._info: DeviceInfo | None = None
        self._info_packet: P.InfoPacket | None = None
        self._awaiting: int | None = None  # the trial reset() waits for
        self._seen_version: int | None = None
        self._refused = False
        self._rebase(None)

    # -- sequence bookkeeping -------------------------------------------------------------------------
    def _rebase(self, trial: int | None) -> None:
        """Start a new sample stream (a new session or trial): forget the seqs seen."""
        self._trial = trial
        self._seen: set[int] = set()
        self._seen_order: deque[int] = deque()
        self._first_seq: int | None = None
        self._max_seq: int | None = None
        self._last_returned: int | None = None
        self._pending: Sample | None = None

    @property
    def last_seq(self) -> int:
        """The seq of the last sample ``read`` returned (0 before the first): the next command's ack_seq."""
        return 0 if self._last_returned is None else self._last_returned

    def _take(self, s: Sample) -> None:
        """Account for one valid sample; keep it as the pending one if it is the newest not yet returned."""
        c = self.counters
        c.received += 1
        seq = s.seq
        if self._awaiting is not None and s.trial == self._awaiting and (
                s.flags & FLAG_RESET or (self._trial is not None and self._trial != s.trial)):
            # the reset's acknowledgement (or, if that was lost, the first sample of the new trial)
            if self._pending is not None:
                c.skipped += 1
            self._rebase(s.trial)
            self._awaiting = None
        elif self._trial is not None and s.trial != self._trial:
            c.stale += 1
            return
        if seq in self._seen:
            c.duplicates += 1
            return
        self._seen.add(seq)
        self._seen_order.append(seq)
        if len(self._seen_order) > _SEEN:
            self._seen.discard(self._seen_order.popleft())
        if self._max_seq is None:
            self._first_seq = self._max_seq = seq
        elif seq > self._max_seq:
            c.lost += seq - self._max_seq - 1
            self._max_seq = seq
        else:
            c.out_of_order += 1
            if seq > self._first_seq and seq > self._max_seq - _SEEN and c.lost > 0:
                c.lost -= 1  # it filled a gap counted as a loss
            if seq < self._first_seq:
                self._first_seq = seq
        if self._last_returned is not None and seq <= self._last_returned:
            return
        if self._pending is None:
            self._pending = s
        elif seq > self._pending.seq:
            self._pending = s
            c.skipped += 1
        else:
            c.skipped += 1

    def _drain(self) -> None:
        """Receive everything the socket holds (non-blocking)."""
        recv = self._sock.recv
        c = self.counters
        while True:
            try:
                data = recv(_RECV)
            except BlockingIOError:
                return
            except ConnectionRefusedError:  # an ICMP port-unreachable for an earlier send
                self._refused = True
                continue
            except InterruptedError:  # pragma: no cover
                continue
            try:
                pk = P.decode(data)
            except P.ProtocolError as exc:
                c.bad += 1
                if exc.reason == "version":
                    self._seen_version = exc.version
                continue
            if pk.TYPE == P.PacketType.SAMPLE:
                s = pk.sample
                s.t_host = time.monotonic()
                self._take(s)
            elif pk.TYPE == P.PacketType.INFO:
                self._info_packet = pk
                c.unexpected += 1
            else:
                c.unexpected += 1

    def _wait(self, timeout: float) -> bool:
        if timeout <= 0:
            return False
        r, _, _ = select.select(self._fd, (), (), timeout)
        return bool(r)

    def _send(self, data: bytes) -> None:
        try:
            self._sock.send(data)
            self.counters.sent += 1
        except (ConnectionRefusedError, BlockingIOError, OSError):
            if self._closed:
                raise
            self.counters.send_errors += 1
            self._refused = True

    def _next_seq(self) -> int:
        self._seq += 1
        return self._seq

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError(f"the link to {self.url} is closed")

    def _why(self) -> str:
        if self._seen_version is not None:
            return (f"; a device there speaks protocol version {self._seen_version}, this host speaks "
                    f"version {P.VERSION}")
        if self._refused:
            return "; the port is closed (nothing listens there)"
        return ""

    # -- Device ---------------------------------------------------------------------------------------
    def info(self, *, refresh: bool = False) -> DeviceInfo:
        """HELLO → INFO (retried every ``retry`` s until ``timeout``); cached after the first answer.

        A new answer starts a new session: the sample sequence bookkeeping is reset.

        Raises
        ------
        LinkTimeout
            No INFO within ``timeout``; the message names the address (and a version mismatch if one was seen).
        """
        self._check_open()
        if self._info is not None and not refresh:
            return self._info
        self._info_packet = None
        deadline = time.monotonic() + self.timeout
        tries = 0
        while True:
            now = time.monotonic()
            if now >= deadline:
                break
            self._send(P.encode_hello(self._next_seq(), now))
            tries += 1
            until = min(deadline, now + self.retry)
            while self._info_packet is None:
                self._drain()
                if self._info_packet is not None or not self._wait(until - time.monotonic()):
                    break
            if self._info_packet is not None:
                self.counters.unexpected -= 1  # it was expected
                self._info = self._info_packet.info
                self._rebase(None)
                return self._info
        raise LinkTimeout(f"no device answered at {self.url} within {self.timeout:g} s ({tries} HELLO sent)"
                          f"{self._why()}; is the device running?")

    def read(self, timeout: float | None = None) -> Sample | None:
        """The newest valid sample not returned before (``t_host`` = arrival time, ``time.monotonic()``).

        Parameters
        ----------
        timeout : float or None
            None or 0: return at once (None when nothing new); otherwise wait up to ``timeout`` [s] for one.
        """
        self._check_open()
        self._drain()
        if self._pending is None and timeout:
            deadline = time.monotonic() + timeout
            while self._pending is None and self._wait(deadline - time.monotonic()):
                self._drain()
        s = self._pending
        if s is not None:
            self._pending = None
            self._last_returned = s.seq
            self.counters.returned += 1
        return s

    def write(self, u, *, safe: bool = False) -> None:
        """Send a COMMAND with u (nu,) [N m], acknowledging the last sample returned (``last_seq``)."""
        self._check_open()
        self._send(P.encode_command(self._next_seq(), time.monotonic(), u, self.last_seq, safe))

    def reset(self, trial: int, x0) -> None:
        """Send RESET(trial, x0) and wait for its acknowledgement: the trial's first sample (FLAG_RESET).

        The RESET is re-sent (with a new seq) every ``retry`` s until ``timeout``. The acknowledging sample
        stays pending: the next ``read`` returns it unless a newer one of the trial arrived. If the FLAG_RESET
        sample itself is lost, any later sample of the new trial acknowledges (when the device was in
        another trial before).

        Raises
        ------
        ConfigError
            ``x0`` does not have the device's nxp values (when ``info()`` was called).
        LinkTimeout
            No acknowledgement within ``timeout``.
        """
        self._check_open()
        x0 = np.asarray(x0, dtype=float).reshape(-1)
        if self._info is not None and x0.size not in (0, self._info.nxp, 2 * self._info.n_dof):
            raise ConfigError(f"reset x0 has {x0.size} values; {self._info.robot} at {self.url} has "
                              f"nxp={self._info.nxp}")
        trial = int(trial)
        if not 0 <= trial < 2 ** 32:
            raise ConfigError(f"trial must be in [0, 2**32), got {trial}")
        self._drain()
        self._awaiting = trial
        deadline = time.monotonic() + self.timeout
        tries = 0
        try:
            while self._awaiting is not None:
                now = time.monotonic()
                if now >= deadline:
                    raise LinkTimeout(f"the device at {self.url} did not acknowledge RESET of trial {trial} "
                                      f"within {self.timeout:g} s ({tries} sent){self._why()}")
                self._send(P.encode_reset(self._next_seq(), now, trial, x0))
                tries += 1
                until = min(deadline, now + self.retry)
                while self._awaiting is not None:
                    self._drain()
                    if self._awaiting is None or not self._wait(until - time.monotonic()):
                        break
        finally:
            self._awaiting = None

    def pause(self) -> None:
        """Send PAUSE (the device applies its safe reaction and stops its watchdog). Does not wait."""
        self._check_open()
        self._send(P.encode_pause(self._next_seq(), time.monotonic()))

    def resume(self) -> None:
        """Send RESUME. Does not wait."""
        self._check_open()
        self._send(P.encode_resume(self._next_seq(), time.monotonic()))

    def shutdown(self) -> None:
        """Send SHUTDOWN: the device process ends. Does not wait. Not part of ``close()``."""
        self._check_open()
        self._send(P.encode_shutdown(self._next_seq(), time.monotonic()))



@dataclass
class DeviceCounters:
    """What :class:`DeviceLink` saw and sent (datagram counts)."""

    received: int = 0  #: valid packets delivered by ``poll``
    bad: int = 0  #: datagrams that failed to decode
    unexpected: int = 0  #: valid device → host packets (SAMPLE, INFO) sent to the device
    duplicates: int = 0  #: host packets whose seq was already delivered
    out_of_order: int = 0  #: host packets older than the newest delivered (dropped: a newer one superseded it)
    sessions: int = 0  #: times a new host address took over the link
    sent: int = 0
    send_errors: int = 0
    unsent: int = 0  #: sends before any host was known (dropped)

    def as_dict(self) -> dict:
        return asdict(self)


class DeviceLink(_SocketEnd):
    """The device's end of the link: a bound, non-blocking UDP socket.

    Parameters
    ----------
    bind : (host, port) or str
        Where to listen; port 0 picks a free port (see :attr:`port`).
    info : DeviceInfo, optional
        If given, every HELLO is answered with it automatically (the HELLO is still returned by ``poll``).

    Notes
    -----
    ``poll`` delivers each host packet at most once and in order: a packet whose seq is not above the newest
    delivered one from the same host is dropped (duplicate or late), except a HELLO, which is always
    delivered. A valid packet from a new address makes that address the host (a new session).
    """

    def __init__(self, bind=("127.0.0.1", 0), *, info: DeviceInfo | None = None):
        if isinstance(bind, str):
            host, port = parse_address(bind) if ":" in bind else (bind, 0)
        else:
            host, port = bind[0], int(bind[1])
        family, sockaddr = _resolve(host, port, "bind")
        self._sock = _socket(family)
        try:
            self._sock.bind(sockaddr)
        except OSError as exc:
            self._sock.close()
            raise SetupError(f"cannot bind the device link to {format_address((host, port))}: {exc}") from None
        self._fd = [self._sock]
        self.host = None  #: the host's address (of the last valid packet), None before the first
        self.info = info
        self.counters = DeviceCounters()
        self._newest: int | None = None
        self._seq = 0  # INFO counter
        self._closed = False

    @property
    def port(self) -> int:
        """The bound port."""
        return self._sock.getsockname()[1]

    @property
    def address(self) -> tuple[str, int]:
        return self._sock.getsockname()[:2]

    @property
    def url(self) -> str:
        return format_address(self.address)

    def fileno(self) -> int:
        return self._sock.fileno()

    def poll(self, timeout: float = 0.0) -> list[P.Packet]:
        """The valid host packets received since the last call, oldest first (non-blocking by default).

        Parameters
        ----------
        timeout : float
            If nothing is waiting, wait up to this long [s] for a first datagram.
        """
        out: list[P.Packet] = []
        self._drain(out)
        if not out and timeout and timeout > 0:
            if select.select(self._fd, (), (), timeout)[0]:
                self._drain(out)
        return out

    def _drain(self, out: list) -> None:
        recvfrom = self._sock.recvfrom
        c = self.counters
        while True:
            try:
                data, addr = recvfrom(_RECV)
            except (BlockingIOError, InterruptedError):
                return
            except ConnectionResetError:  # pragma: no cover - Windows reports ICMP errors on recvfrom
                continue
            try:
                pk = P.decode(data)
            except P.ProtocolError:
                c.bad += 1
                continue
            if pk.TYPE & 0x80:
                c.unexpected += 1
                continue
            if addr != self.host:
                self.host = addr
                self._newest = None
                c.sessions += 1
            seq = pk.seq
            if self._newest is not None and seq <= self._newest:
                if pk.TYPE != P.PacketType.HELLO:
                    if seq == self._newest:
                        c.duplicates += 1
                    else:
                        c.out_of_order += 1
                    continue
            else:
                self._newest = seq
            c.received += 1
            out.append(pk)
            if pk.TYPE == P.PacketType.HELLO and self.info is not None:
                self.send_info(self.info)

    def send_raw(self, data: bytes, addr=None) -> bool:
        """Send a datagram as it is to ``addr`` (default: the host). False if there is no host or the OS refused."""
        addr = self.host if addr is None else addr
        if addr is None:
            self.counters.unsent += 1
            return False
        try:
            self._sock.sendto(data, addr)
        except OSError:
            if self._closed:
                raise
            self.counters.send_errors += 1
            return False
        self.counters.sent += 1
        return True

    def send_sample(self, sample: Sample, *, stamp: float | None = None) -> bool:
        """Send ``sample`` (its own ``seq``) to the host; ``stamp`` defaults to ``time.monotonic()`` [s].

        Returns False (and counts ``unsent``) when no host has spoken yet.
        """
        if self.host is None:
            self.counters.unsent += 1
            return False
        return self.send_raw(P.encode_sample(sample.seq, time.monotonic() if stamp is None else stamp, sample))

    def send_info(self, info: DeviceInfo, *, stamp: float | None = None) -> bool:
        """Send an INFO (numbered by the link) to the host."""
        if self.host is None:
            self.counters.unsent += 1
            return False
        self._seq += 1
        return self.send_raw(P.encode_info(self._seq, time.monotonic() if stamp is None else stamp, info))

