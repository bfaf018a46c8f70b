"""Fault injection, deterministic given a seed: on the link (:class:`FaultyProxy` with :class:`LinkFaults`),
on the sensors (:class:`SensorFault`, applied by a device to each sample) and the CLI's fault specs
(:func:`parse_fault`, :func:`split_faults`).

Fault spec syntax (times in s, ms or us, a bare number is seconds; angles in rad or deg)::

    KIND[:QUALIFIER][=VALUE[~JITTER]][@START[-END]]

=====================  ==========================  ===========================================================
kind                   value                       meaning
=====================  ==========================  ===========================================================
``nan-sensor``         —                           the sensed values become NaN (``:J``: joint J only)
``stuck-sensor``       —                           the sensed values freeze at their value at START
``spike-sensor``       angle (``0.5``, ``10deg``)  q jumps by the angle for one sample at START
``loss``               probability (``0.2``, 20%)  each packet is dropped with that probability
``delay``              time[~time]                 each packet is delayed by mean ± jitter (uniform)
``reorder``            probability                 a packet is held back and sent after the next one
``duplicate``          probability                 a packet is sent twice
``kill-device``        —                           the device process is killed at START
``stall-controller``   time                        the controller stops for that long at START
``heartbeat-loss``     —                           the host stops sending commands from START (to END)
=====================  ==========================  ===========================================================

A link fault applies to both directions unless qualified with ``:h2d`` (host → device, the commands) or
``:d2h`` (device → host, the samples). Examples: ``nan-sensor@2s``, ``stuck-sensor:1@1.5s``,
``spike-sensor=0.5@2s``, ``loss=0.2@1s-3s``, ``delay:d2h=5ms~2ms@1s``, ``reorder=0.1``, ``duplicate=0.1``,
``kill-device@3s``, ``stall-controller=50ms@2s``, ``heartbeat-loss@2s``.
"""

from __future__ import annotations

import dataclasses
import heapq
import math
import random
import re
import select
import socket
import threading
import time
from dataclasses import dataclass, field
from typing import NamedTuple, Sequence

import numpy as np

from .._validate import ConfigError, cut, nonnegative
from .types import Sample

INF = math.inf


def _prob(name: str, v) -> float:
    v = float(v)
    if not (0.0 <= v <= 1.0):
        raise ConfigError(f"{name} must be a probability in [0, 1], got {v!r}")
    return v


def _window(t_on, t_off) -> tuple[float, float]:
    t_on, t_off = float(t_on), float(t_off)
    if not (math.isfinite(t_on) and t_on >= 0.0):
        raise ConfigError(f"a fault's start must be a finite time >= 0 [s], got {t_on!r}")
    if not (t_off > t_on):
        raise ConfigError(f"a fault's end ({t_off!r} s) must come after its start ({t_on!r} s)")
    return t_on, t_off


# -- link faults --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LinkFaults:
    """What the link does to the packets of one direction while ``t_on <= t < t_off``.

    Parameters
    ----------
    loss : float
        Probability that a packet is dropped.
    delay : float
        Mean one-way extra delay [s].
    jitter : float
        Half-width of the uniform spread of the delay [s]: delay ± jitter, clipped at 0.
    reorder : float
        Probability that a packet is held back and released right after the next packet (a swap).
    duplicate : float
        Probability that a packet is sent twice (the copy right after the original).
    seed : int
        Seed of the proxy's random draws (with the other faults' seeds of the same direction).
    t_on, t_off : float
        The window [s] relative to :meth:`FaultyProxy.start` in which the faults act.
    """

    loss: float = 0.0
    delay: float = 0.0
    jitter: float = 0.0
    reorder: float = 0.0
    duplicate: float = 0.0
    seed: int = 0
    t_on: float = 0.0
    t_off: float = INF

    def __post_init__(self):
        for name in ("loss", "reorder", "duplicate"):
            object.__setattr__(self, name, _prob(name, getattr(self, name)))
        for name in ("delay", "jitter"):
            object.__setattr__(self, name, nonnegative(name, getattr(self, name)))
        t_on, t_off = _window(self.t_on, self.t_off)
        object.__setattr__(self, "t_on", t_on)
        object.__setattr__(self, "t_off", t_off)

    def active(self, t: float) -> bool:
        """True when t [s since the proxy started] is within [t_on, t_off)."""
        return self.t_on <= t < self.t_off


@dataclass
class DirectionStats:
    """Counts of one direction of a :class:`FaultyProxy`."""

    received: int = 0  #: datagrams that entered the proxy
    forwarded: int = 0  #: datagrams sent on (a duplicate counts twice)
    dropped: int = 0  #: lost on purpose
    duplicated: int = 0
    reordered: int = 0  #: held back behind the next packet
    delayed: int = 0  #: given a delay > 0
    send_errors: int = 0  #: the OS refused to send (e.g. nothing listens at the target)
    no_host: int = 0  #: device → host datagrams before the host spoke (dropped)

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


#: a held-back (reordered) packet is released after this long if no next packet comes [s]
HOLD_MAX = 0.05


class _Direction:
    def __init__(self, name: str, faults):
        if faults is None:
            faults = ()
        elif isinstance(faults, LinkFaults):
            faults = (faults,)
        faults = tuple(faults)
        for f in faults:
            if not isinstance(f, LinkFaults):
                raise ConfigError(f"{name} faults must be LinkFaults, got {type(f).__name__}")
        self.name = name
        self.faults = faults
        self.rng = random.Random(f"{name}:{','.join(str(f.seed) for f in faults)}")
        self.stats = DirectionStats()
        self.held: tuple[bytes, float] | None = None  # (datagram, when held)

    def combined(self, t: float):
        keep_l = keep_d = keep_r = 1.0
        delay = 0.0
        jitter = 0.0
        for f in self.faults:
            if f.t_on <= t < f.t_off:
                keep_l *= 1.0 - f.loss
                keep_d *= 1.0 - f.duplicate
                keep_r *= 1.0 - f.reorder
                delay += f.delay
                jitter += f.jitter
        loss, dup, reo = 1.0 - keep_l, 1.0 - keep_d, 1.0 - keep_r
        return loss, delay, jitter, reo, dup


class FaultyProxy:
    """A UDP proxy between a host and a device that loses, delays, reorders and duplicates packets.

    The host talks to ``proxy.port`` as if it were the device; the proxy forwards to ``target`` from its own
    socket and sends the device's answers back to the last host address it heard from.

    Parameters
    ----------
    listen : (host, port)
        Where the host's side listens (port 0: a free port, see :attr:`port`).
    target : (host, port)
        The device.
    host_to_device, device_to_host : LinkFaults or sequence of LinkFaults, optional
        The faults of each direction; several are combined while their windows overlap (losses,
        duplications and reorderings as independent events, delays and jitters added).

    Notes
    -----
    Every packet consumes exactly five draws of its direction's generator (loss, duplicate, reorder and two
    jitters) whatever is active, so a seed fixes the pattern as a function of the packet's index. Packets
    still queued when the proxy stops are discarded. Use it as a context manager or call
    :meth:`start` / :meth:`stop`.
    """

    def __init__(self, listen=("127.0.0.1", 0), target=("127.0.0.1", 0), host_to_device=None,
                 device_to_host=None):
        self.target = (str(target[0]), int(target[1]))
        if not 1 <= self.target[1] <= 65535:
            raise ConfigError(f"the proxy's target port must be in 1..65535, got {self.target[1]}")
        self._front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._front.bind((str(listen[0]), int(listen[1])))
        self._front.setblocking(False)
        self._back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._back.bind((str(listen[0]), 0))
        self._back.connect(self.target)
        self._back.setblocking(False)
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self.h2d = _Direction("host_to_device", host_to_device)
        self.d2h = _Direction("device_to_host", device_to_host)
        self.host = None  #: the host's address (the last one heard on the front socket)
        self._queue: list = []  # (due, n, datagram, direction)
        self._n = 0
        self._t0 = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._closed = False

    @property
    def port(self) -> int:
        """The port the host connects to."""
        return self._front.getsockname()[1]

    @property
    def address(self) -> tuple[str, int]:
        return self._front.getsockname()[:2]

    @property
    def stats(self) -> dict:
        """``{"host_to_device": {...}, "device_to_host": {...}}``, see :class:`DirectionStats`."""
        return {"host_to_device": self.h2d.stats.as_dict(), "device_to_host": self.d2h.stats.as_dict()}

    @property
    def t0(self) -> float | None:
        """``time.monotonic()`` at :meth:`start` (the origin of the fault windows) [s]."""
        return self._t0

    def start(self, t0: float | None = None) -> "FaultyProxy":
        """Start forwarding in a background thread; the windows count from ``t0`` (default: now)."""
        if self._closed:
            raise RuntimeError("the proxy was stopped; make a new one")
        if self._thread is None:
            self._t0 = time.monotonic() if t0 is None else float(t0)
            self._thread = threading.Thread(target=self._run, name="aan-faulty-proxy", daemon=True)
            self._thread.start()
        return self

    def rebase(self, t0: float) -> None:
        """Count the fault windows from ``t0`` (``time.monotonic()``) from now on, e.g. the start of a run."""
        self._t0 = float(t0)

    def stop(self) -> None:
        """Stop the thread and close the sockets (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        try:
            self._wake_w.send(b"x")
        except OSError:  # pragma: no cover
            pass
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        for s in (self._front, self._back, self._wake_r, self._wake_w):
            s.close()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    # -- the thread -----------------------------------------------------------------------------------
    def _emit(self, d: _Direction, data: bytes) -> None:
        try:
            if d is self.h2d:
                self._back.send(data)
            else:
                if self.host is None:
                    d.stats.no_host += 1
                    return
                self._front.sendto(data, self.host)
            d.stats.forwarded += 1
        except OSError:
            d.stats.send_errors += 1

    def _schedule(self, d: _Direction, data: bytes, due: float, now: float) -> None:
        if due <= now and not self._queue:
            self._emit(d, data)
        else:
            self._n += 1
            heapq.heappush(self._queue, (due, self._n, data, d))

    def _ingress(self, d: _Direction, data: bytes, now: float) -> None:
        st = d.stats
        st.received += 1
        rnd = d.rng.random
        u_loss, u_dup, u_reo, j1, _j2 = rnd(), rnd(), rnd(), rnd(), rnd()  # _j2: reserved (per-copy jitter)
        loss, delay, jitter, reo, dup = d.combined(now - self._t0)
        if u_loss < loss:
            st.dropped += 1
            return
        if u_reo < reo and d.held is None:
            d.held = (data, now)
            st.reordered += 1
            return
        lag = max(0.0, delay + jitter * (2.0 * j1 - 1.0)) if (delay or jitter) else 0.0
        if lag > 0:
            st.delayed += 1
        due = now + lag
        self._schedule(d, data, due, now)
        if u_dup < dup:
            st.duplicated += 1
            self._schedule(d, data, due, now)
        if d.held is not None:
            held, _ = d.held
            d.held = None
            self._schedule(d, held, due, now)

    def _release_held(self, now: float) -> None:
        for d in (self.h2d, self.d2h):
            if d.held is not None and now - d.held[1] >= HOLD_MAX:
                held, _ = d.held
                d.held = None
                self._schedule(d, held, now, now)

    def _next_timeout(self, now: float):
        t = None
        if self._queue:
            t = self._queue[0][0] - now
        for d in (self.h2d, self.d2h):
            if d.held is not None:
                th = d.held[1] + HOLD_MAX - now
                t = th if t is None else min(t, th)
        return None if t is None else max(0.0, t)

    def _run(self) -> None:
        front, back, wake = self._front, self._back, self._wake_r
        fds = [front, back, wake]
        while not self._stop.is_set():
            timeout = self._next_timeout(time.monotonic())
            try:
                ready, _, _ = select.select(fds, (), (), timeout)
            except (OSError, ValueError):  # pragma: no cover - a socket closed under us
                return
            now = time.monotonic()
            if wake in ready:
                return
            if front in ready:
                while True:
                    try:
                        data, addr = front.recvfrom(65536)
                    except (BlockingIOError, InterruptedError):
                        break
                    except OSError:
                        continue
                    self.host = addr
                    self._ingress(self.h2d, data, now)
            if back in ready:
                while True:
                    try:
                        data = back.recv(65536)
                    except (BlockingIOError, InterruptedError):
                        break
                    except OSError:  # ICMP port unreachable: the device is not (yet) there
                        continue
                    self._ingress(self.d2h, data, now)
            now = time.monotonic()
            self._release_held(now)
            q = self._queue
            while q and q[0][0] <= now:
                _, _, data, d = heapq.heappop(q)
                self._emit(d, data)


# -- sensor faults ------------------------------------------------------------------------------------
SENSOR_KINDS = ("nan", "stuck", "spike")


@dataclass
class SensorFault:
    """A sensor failure a device applies to each sample before sending it.

    Parameters
    ----------
    kind : {"nan", "stuck", "spike"}
        ``"nan"``: the joint's sensed values (every block of x: q, q̇ and, for an SEA, θ, θ̇; and tau_meas)
        read NaN while active. ``"stuck"``: they repeat the values of the first sample of the window while
        active (seq, t, trial and flags keep advancing). ``"spike"``: ``magnitude`` [rad] is added to q of the
        joint(s) for exactly one sample, the first with t ≥ start (``duration`` is not used).
    start : float
        When the fault begins [s], in the time passed to :meth:`apply`.
    duration : float
        How long it lasts [s] (inf: to the end).
    joint : int or None
        The faulty joint (None: all joints).
    magnitude : float
        The spike's size [rad] (``"spike"`` only).

    Notes
    -----
    Stateful: it remembers the previous call's t. When t goes backwards (the device passes its time within
    the trial and a new trial began) the fault re-arms: a spike fires again, a stuck sensor captures again.
    :meth:`rearm` does the same explicitly.
    """

    kind: str
    start: float
    duration: float = INF
    joint: int | None = None
    magnitude: float = 0.0
    _last_t: float | None = field(default=None, init=False, repr=False, compare=False)
    _held: tuple | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self):
        if self.kind not in SENSOR_KINDS:
            raise ConfigError(f"sensor fault kind must be one of {', '.join(SENSOR_KINDS)}, got {self.kind!r}")
        self.start = float(self.start)
        if not (math.isfinite(self.start) and self.start >= 0):
            raise ConfigError(f"sensor fault start must be a finite time >= 0 [s], got {self.start!r}")
        self.duration = float(self.duration)
        if not self.duration > 0:
            raise ConfigError(f"sensor fault duration must be > 0 [s], got {self.duration!r}")
        if self.joint is not None:
            if isinstance(self.joint, bool) or int(self.joint) != self.joint or self.joint < 0:
                raise ConfigError(f"sensor fault joint must be None or an index >= 0, got {self.joint!r}")
            self.joint = int(self.joint)
        self.magnitude = float(self.magnitude)
        if not math.isfinite(self.magnitude):
            raise ConfigError(f"sensor fault magnitude must be finite [rad], got {self.magnitude!r}")

    @property
    def end(self) -> float:
        return self.start + self.duration

    def active(self, t: float) -> bool:
        """True when start ≤ t < start + duration."""
        return self.start <= t < self.start + self.duration

    def rearm(self) -> None:
        """Forget the previous call (a spike fires again, a stuck sensor captures again)."""
        self._last_t = None
        self._held = None

    def _indices(self, s: Sample):
        n = s.n_dof
        if self.joint is None:
            return slice(None), slice(None)
        if self.joint >= n:
            raise ConfigError(f"sensor fault on joint {self.joint}, but the sample has {n} joints")
        blocks = s.x.shape[0] // n if n else 0
        return np.arange(blocks) * n + self.joint, self.joint

    def apply(self, sample: Sample, t: float) -> Sample:
        """The sample as the faulty sensor reports it at time t [s].

        Returns
        -------
        Sample
            A modified copy while the fault acts, else ``sample`` itself.
        """
        last = self._last_t
        restarted = last is not None and t < last
        if restarted:
            self._held = None
        self._last_t = t
        if self.kind == "spike":
            fires = t >= self.start and (last is None or restarted or last < self.start)
            if not fires:
                return sample
            n = sample.n_dof
            x = np.array(sample.x, dtype=float)
            if self.joint is None:
                x[:n] += self.magnitude
            else:
                self._indices(sample)
                x[self.joint] += self.magnitude
            return dataclasses.replace(sample, x=x)
        if not self.active(t):
            self._held = None
            return sample
        ix, it = self._indices(sample)
        x = np.array(sample.x, dtype=float)
        tau = np.array(sample.tau_meas, dtype=float)
        if self.kind == "nan":
            x[ix] = np.nan
            tau[it] = np.nan
        else:  # stuck
            if self._held is None:
                self._held = (x.copy(), tau.copy())
            x[ix] = self._held[0][ix]
            tau[it] = self._held[1][it]
        return dataclasses.replace(sample, x=x, tau_meas=tau)


def apply_sensor_faults(faults: Sequence[SensorFault], sample: Sample, t: float) -> Sample:
    """Apply several sensor faults in order."""
    for f in faults:
        sample = f.apply(sample, t)
    return sample


# -- fault specs --------------------------------------------------------------------------------------
class _Kind(NamedTuple):
    group: str  # "sensor" | "link" | "process"
    value: str | None  # None | "prob" | "time" | "angle" | "delay"
    point: bool  # takes a start time only (no END)
    help: str


FAULT_KINDS: dict[str, _Kind] = {
    "nan-sensor": _Kind("sensor", None, False, "nan-sensor[:J]@T"),
    "stuck-sensor": _Kind("sensor", None, False, "stuck-sensor[:J]@T"),
    "spike-sensor": _Kind("sensor", "angle", True, "spike-sensor[:J]=RAD@T"),
    "loss": _Kind("link", "prob", False, "loss[:h2d|:d2h]=P[@T0-T1]"),
    "delay": _Kind("link", "delay", False, "delay[:h2d|:d2h]=MEAN[~JITTER][@T0-T1]"),
    "reorder": _Kind("link", "prob", False, "reorder[:h2d|:d2h]=P[@T0-T1]"),
    "duplicate": _Kind("link", "prob", False, "duplicate[:h2d|:d2h]=P[@T0-T1]"),
    "kill-device": _Kind("process", None, True, "kill-device@T"),
    "stall-controller": _Kind("process", "time", True, "stall-controller=DURATION@T"),
    "heartbeat-loss": _Kind("process", None, False, "heartbeat-loss@T0[-T1]"),
}
DIRECTIONS = ("both", "h2d", "d2h")

_NUM = r"(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?"
_SPEC = re.compile(r"(?P<kind>[a-z][a-z-]*)(?::(?P<qual>[A-Za-z0-9_]+))?(?:=(?P<value>[^@]*))?"
                   r"(?:@(?P<window>.*))?")
_QTY = re.compile(rf"(?P<num>[+-]?{_NUM})\s*(?P<unit>[a-zA-Zµ%°]*)")
_TIME_UNITS = {"": 1.0, "s": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6}
_ANGLE_UNITS = {"": 1.0, "rad": 1.0, "deg": math.pi / 180, "°": math.pi / 180}


def _valid_kinds() -> str:
    return "; ".join(k.help for k in FAULT_KINDS.values())


@dataclass(frozen=True)
class FaultSpec:
    """One parsed ``--fault`` spec.

    Attributes
    ----------
    kind : str
        A key of :data:`FAULT_KINDS`.
    params : dict
        SI values: ``{"p": ...}`` (loss, reorder, duplicate), ``{"delay": s, "jitter": s}``,
        ``{"magnitude": rad}`` (spike-sensor), ``{"duration": s}`` (stall-controller), ``{}`` otherwise.
    start, end : float
        The window [s]; ``end`` is inf when open (stall-controller: start + duration; kill-device and
        spike-sensor: inf, they act once at start).
    joint : int or None
        Sensor faults: the joint (None: all).
    direction : str or None
        Link faults: ``"both"``, ``"h2d"`` (host → device) or ``"d2h"`` (device → host).
    text : str
        The spec as given.
    """

    kind: str
    params: dict = field(default_factory=dict)
    start: float = 0.0
    end: float = INF
    joint: int | None = None
    direction: str | None = None
    text: str = ""

    @property
    def group(self) -> str:
        """``"sensor" | "link" | "process"``."""
        return FAULT_KINDS[self.kind].group


def _bad(spec: str, why: str, usage: bool = False) -> ConfigError:
    tail = (f"usage: {_valid_kinds()}" if usage else f"valid kinds: {', '.join(FAULT_KINDS)}")
    return ConfigError(f"bad fault spec {cut(repr(spec))}: {why}. The form is KIND[:QUALIFIER][=VALUE][@START[-END]] "
                       f"(times in s, ms or us, e.g. loss=0.2@1s-3s); {tail}")


def _quantity(spec: str, text: str, units: dict, what: str) -> float:
    m = _QTY.fullmatch(text.strip())
    if m is None:
        raise _bad(spec, f"{text!r} is not a {what}")
    unit = m["unit"]
    if unit not in units:
        raise _bad(spec, f"unknown unit {unit!r} in {text!r} (a {what} takes "
                         f"{', '.join(u for u in units if u) or 'no unit'})")
    return float(m["num"]) * units[unit]


def _time(spec: str, text: str) -> float:
    v = _quantity(spec, text, _TIME_UNITS, "time")
    if not (math.isfinite(v) and v >= 0):
        raise _bad(spec, f"time {text!r} must be finite and >= 0")
    return v


def _probability(spec: str, text: str) -> float:
    text = text.strip()
    pct = text.endswith("%")
    v = _quantity(spec, text[:-1] if pct else text, {"": 1.0}, "probability")
    if pct:
        v /= 100.0
    if not 0.0 <= v <= 1.0:
        raise _bad(spec, f"probability {text!r} is outside [0, 1]")
    return v


def parse_fault(spec: str) -> FaultSpec:
    """Parse ``KIND[:QUALIFIER][=VALUE[~JITTER]][@START[-END]]`` (see the module docs).

    Raises
    ------
    ConfigError
        An unknown kind, a missing or superfluous value, a bad unit, qualifier or window; the message lists
        the valid kinds.
    """
    if not isinstance(spec, str):
        raise ConfigError(f"a fault spec is a string, got {type(spec).__name__}")
    text = spec.strip()
    m = _SPEC.fullmatch(text.lower())
    if m is None:
        raise _bad(spec, "it does not parse", usage=True)
    kind = m["kind"]
    if kind not in FAULT_KINDS:
        raise _bad(spec, f"unknown kind {kind!r}", usage=True)
    k = FAULT_KINDS[kind]
    value, qual, window = m["value"], m["qual"], m["window"]
    # value
    params: dict = {}
    if k.value is None:
        if value is not None:
            raise _bad(spec, f"{kind} takes no value (usage: {k.help})")
    else:
        if value is None or not value.strip():
            raise _bad(spec, f"{kind} needs a value (usage: {k.help})")
        if "~" in value and k.value != "delay":
            raise _bad(spec, "only delay takes a jitter (MEAN~JITTER)")
        if k.value == "prob":
            params["p"] = _probability(spec, value)
        elif k.value == "time":
            params["duration"] = _time(spec, value)
            if params["duration"] <= 0:
                raise _bad(spec, f"{kind} needs a duration > 0")
        elif k.value == "angle":
            v = _quantity(spec, value, _ANGLE_UNITS, "angle")
            if not math.isfinite(v):
                raise _bad(spec, "the angle must be finite")
            params["magnitude"] = v
        else:  # delay
            mean, _, jit = value.partition("~")
            params["delay"] = _time(spec, mean)
            params["jitter"] = _time(spec, jit) if jit else 0.0
    # qualifier
    joint = direction = None
    if k.group == "sensor":
        if qual is not None:
            if not qual.isdigit():
                raise _bad(spec, f"a sensor fault's qualifier is a joint index (e.g. {kind}:0), got {qual!r}")
            joint = int(qual)
    elif k.group == "link":
        direction = "both" if qual is None else qual.lower()
        if direction not in DIRECTIONS:
            raise _bad(spec, f"a link fault's qualifier is h2d or d2h, got {qual!r}")
    elif qual is not None:
        raise _bad(spec, f"{kind} takes no qualifier")
    # window
    start, end = 0.0, INF
    if window is not None:
        m = re.fullmatch(rf"\s*({_NUM}\s*[a-zµ]*)\s*(?:(-)\s*({_NUM}\s*[a-zµ]*))?\s*", window)
        if m is None:
            raise _bad(spec, f"bad window {window!r} (expected @START or @START-END, e.g. @1s-3s)")
        a, sep, b = m[1], m[2], m[3]
        start = _time(spec, a)
        if sep:
            if k.point:
                raise _bad(spec, f"{kind} happens at one time (usage: {k.help}), not in a window")
            end = _time(spec, b)
            if not end > start:
                raise _bad(spec, f"the window's end ({b}) must come after its start ({a})")
    if kind == "stall-controller":
        end = start + params["duration"]
    return FaultSpec(kind=kind, params=params, start=start, end=end, joint=joint, direction=direction,
                     text=text)


class FaultPlan(NamedTuple):
    """Faults grouped by who applies them (see :func:`split_faults`)."""

    host_to_device: tuple[LinkFaults, ...]  #: for ``FaultyProxy(host_to_device=...)``
    device_to_host: tuple[LinkFaults, ...]  #: for ``FaultyProxy(device_to_host=...)``
    sensor: tuple[SensorFault, ...]  #: for the device (``SimulatedDevice(sensor_faults=...)``)
    process: tuple[FaultSpec, ...]  #: kill-device, stall-controller, heartbeat-loss: for the runner

    @property
    def needs_proxy(self) -> bool:
        return bool(self.host_to_device or self.device_to_host)


def split_faults(specs: Sequence, *, seed: int = 0) -> FaultPlan:
    """Group faults (:class:`FaultSpec` or spec strings) by who applies them.

    Each link spec becomes one :class:`LinkFaults` with its window, in one direction or both; each carries
    ``seed`` (the proxy derives a different generator per direction). Sensor specs become
    :class:`SensorFault` (``start``/``duration`` from the window).
    """
    h2d: list[LinkFaults] = []
    d2h: list[LinkFaults] = []
    sensor: list[SensorFault] = []
    process: list[FaultSpec] = []
    for s in specs:
        if isinstance(s, str):
            s = parse_fault(s)
        if not isinstance(s, FaultSpec):
            raise ConfigError(f"a fault is a FaultSpec or a spec string, got {type(s).__name__}")
        g = s.group
        if g == "link":
            p = s.params
            kw = ({"loss": p["p"]} if s.kind == "loss" else {"reorder": p["p"]} if s.kind == "reorder"
                  else {"duplicate": p["p"]} if s.kind == "duplicate"
                  else {"delay": p["delay"], "jitter": p["jitter"]})
            lf = LinkFaults(**kw, seed=seed, t_on=s.start, t_off=s.end)
            if s.direction in ("both", "h2d"):
                h2d.append(lf)
            if s.direction in ("both", "d2h"):
                d2h.append(lf)
        elif g == "sensor":
            kind = s.kind.split("-")[0]
            sensor.append(SensorFault(kind, s.start, duration=s.end - s.start, joint=s.joint,
                                      magnitude=s.params.get("magnitude", 0.0)))
        else:
            process.append(s)
    return FaultPlan(tuple(h2d), tuple(d2h), tuple(sensor), tuple(process))
