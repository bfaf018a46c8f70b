"""The wire protocol between a host (the controller) and a device: versioned, little-endian, CRC-checked.

Every packet is one UDP datagram::

    header (20 bytes) | payload (by type) | CRC32 (4 bytes)

+--------+------+--------+----------+------------------------------------------------------------+
| offset | size | type   | field    | meaning                                                    |
+========+======+========+==========+============================================================+
| 0      | 2    | bytes  | magic    | ``b"AN"``                                                  |
| 2      | 1    | u8     | version  | :data:`VERSION` (= 1)                                      |
| 3      | 1    | u8     | type     | :class:`PacketType`                                        |
| 4      | 8    | u64    | seq      | the sender's sequence number                               |
| 12     | 8    | f64    | stamp    | the sender's clock when it sent the packet [s]             |
| 20     | ...  |        | payload  | by type (see the ``encode_*`` functions and ``docs/rt.md``) |
| n - 4  | 4    | u32    | crc      | ``zlib.crc32`` of bytes ``[0, n - 4)``                      |
+--------+------+--------+----------+------------------------------------------------------------+

A receiver checks, in this order: the length (at least 24 bytes), the magic, the version, the CRC, the type
and the payload length, and rejects a packet at the first failure with a :class:`ProtocolError` whose
``reason`` is ``"short" | "magic" | "version" | "crc" | "type" | "length"``. The magic and the version are at
the same offsets in every version, so a packet of another version is reported as such, not as a bad CRC.

Sequence numbers: the host numbers every packet it sends with one counter (+1 per packet, retries included),
so a device can drop duplicates and packets older than the newest it has taken. A device's SAMPLE carries the
sample's own number (``Sample.seq``: +1 per sample, a gap is a loss); its INFO packets are numbered by the link.
"""

from __future__ import annotations

import enum
import json
import struct
import zlib
from dataclasses import dataclass, field

import numpy as np

from .types import DeviceInfo, Sample

MAGIC = b"AN"
VERSION = 1
#: the largest UDP payload over IPv4 [bytes]; an encoder refuses a larger packet
MAX_PACKET = 65507

#: COMMAND flag bits (the other bits are reserved: sent as 0, ignored by a receiver)
CMD_SAFE = 1


class PacketType(enum.IntEnum):
    """The packet types (byte 3). Host → device types are < 0x80, device → host ones have the top bit set."""

    HELLO = 0x01
    RESET = 0x02
    COMMAND = 0x03
    PAUSE = 0x04
    RESUME = 0x05
    SHUTDOWN = 0x06
    INFO = 0x81
    SAMPLE = 0x82


class ProtocolError(ValueError):
    """A datagram is not a valid packet of this protocol (``reason`` says why) or a value cannot be encoded.

    ``reason`` is one of ``"short"``, ``"magic"``, ``"version"``, ``"crc"``, ``"type"``, ``"length"`` (decoding)
    or ``"encode"``; ``version`` is the received version byte when ``reason == "version"``.
    """

    def __init__(self, message: str, reason: str, version: int | None = None):
        super().__init__(message)
        self.reason = reason
        self.version = version


_HDR = struct.Struct("<2sBBQd")  # magic, version, type, seq, stamp
_CRC = struct.Struct("<I")
_SAMPLE = struct.Struct("<IIdBB")  # trial, flags, t, nxp, n_dof
_COMMAND = struct.Struct("<QIB")  # ack_seq, flags, nu
_RESET = struct.Struct("<IB")  # trial, nxp
_INFO = struct.Struct("<BBddI")  # n_dof, nxp, dt, period, json length
HEADER_SIZE = _HDR.size  # 20
CRC_SIZE = _CRC.size  # 4
MIN_PACKET = HEADER_SIZE + CRC_SIZE  # 24
_F8 = np.dtype("<f8")


# -- packets ------------------------------------------------------------------------------------------
@dataclass(slots=True)
class Packet:
    """Fields every packet has: the sender's sequence number and its send time ``stamp`` [s]."""

    seq: int
    stamp: float
    TYPE = None  # type: ignore[assignment]
    KIND = ""


@dataclass(slots=True)
class HelloPacket(Packet):
    """HELLO (host → device): asks for an INFO. No payload."""

    TYPE = PacketType.HELLO
    KIND = "hello"


@dataclass(slots=True)
class PausePacket(Packet):
    """PAUSE (host → device): apply the safe reaction and stop the heartbeat watchdog. No payload."""

    TYPE = PacketType.PAUSE
    KIND = "pause"


@dataclass(slots=True)
class ResumePacket(Packet):
    """RESUME (host → device): leave a pause (the next trial still starts with a RESET). No payload."""

    TYPE = PacketType.RESUME
    KIND = "resume"


@dataclass(slots=True)
class ShutdownPacket(Packet):
    """SHUTDOWN (host → device): the device process ends. No payload."""

    TYPE = PacketType.SHUTDOWN
    KIND = "shutdown"


@dataclass(slots=True)
class CommandPacket(Packet):
    """COMMAND (host → device): joint torques ``u`` (nu,) [N m] computed from sample ``ack_seq``."""

    ack_seq: int = 0
    flags: int = 0
    u: np.ndarray = field(default_factory=lambda: np.zeros(0))
    TYPE = PacketType.COMMAND
    KIND = "command"

    @property
    def safe(self) -> bool:
        """The command is the supervisor's stop reaction (flag bit 0)."""
        return bool(self.flags & CMD_SAFE)


@dataclass(slots=True)
class ResetPacket(Packet):
    """RESET (host → device): start trial ``trial`` from the plant state ``x0`` (nxp,)."""

    trial: int = 0
    x0: np.ndarray = field(default_factory=lambda: np.zeros(0))
    TYPE = PacketType.RESET
    KIND = "reset"


@dataclass(slots=True)
class SamplePacket(Packet):
    """SAMPLE (device → host): one sensor reading; ``sample.seq`` is the header's seq."""

    sample: Sample | None = None
    TYPE = PacketType.SAMPLE
    KIND = "sample"


@dataclass(slots=True)
class InfoPacket(Packet):
    """INFO (device → host): the device's description, the answer to a HELLO."""

    info: DeviceInfo | None = None
    TYPE = PacketType.INFO
    KIND = "info"


def packet_kind(packet: Packet) -> str:
    """``"hello" | "reset" | "command" | "pause" | "resume" | "shutdown" | "info" | "sample"``."""
    return packet.KIND


# -- encoding -----------------------------------------------------------------------------------------
def _seal(body: bytes) -> bytes:
    if len(body) + CRC_SIZE > MAX_PACKET:
        raise ProtocolError(f"packet of {len(body) + CRC_SIZE} bytes exceeds the UDP limit of {MAX_PACKET}",
                            "encode")
    return body + _CRC.pack(zlib.crc32(body))


def _header(ptype: int, seq: int, stamp: float) -> bytes:
    try:
        return _HDR.pack(MAGIC, VERSION, ptype, seq, stamp)
    except struct.error as exc:
        raise ProtocolError(f"cannot encode header (seq={seq!r}, stamp={stamp!r}): seq must be an integer in "
                            f"[0, 2**64), stamp a float: {exc}", "encode") from None


def _f8(name: str, a) -> np.ndarray:
    a = np.asarray(a, dtype=_F8)
    if a.ndim != 1:
        raise ProtocolError(f"{name} must be 1-D, got shape {a.shape}", "encode")
    if a.shape[0] > 255:
        raise ProtocolError(f"{name} has {a.shape[0]} values; the protocol carries at most 255", "encode")
    return a


def _bare(ptype: PacketType):
    def encode(seq: int, stamp: float) -> bytes:
        return _seal(_header(ptype, seq, stamp))

    encode.__name__ = f"encode_{ptype.name.lower()}"
    encode.__doc__ = (f"A {ptype.name} packet (no payload) with sequence number ``seq`` and send time "
                      f"``stamp`` [s].")
    return encode


encode_hello = _bare(PacketType.HELLO)
encode_pause = _bare(PacketType.PAUSE)
encode_resume = _bare(PacketType.RESUME)
encode_shutdown = _bare(PacketType.SHUTDOWN)


def encode_sample(seq: int, stamp: float, sample: Sample) -> bytes:
    """A SAMPLE packet.

    Parameters
    ----------
    seq : int
        Header sequence number (normally ``sample.seq``; the decoded sample carries this one).
    stamp : float
        Sender's clock at sending [s].
    sample : Sample
        trial (u32), flags (u32), t [s] (f64), x (nxp ≤ 255,) and tau_meas (n_dof ≤ 255,) (f64 each).
        ``t_host`` is not sent.
    """
    x = _f8("x", sample.x)
    tau = _f8("tau_meas", sample.tau_meas)
    try:
        fixed = _SAMPLE.pack(sample.trial, sample.flags, sample.t, x.shape[0], tau.shape[0])
    except struct.error as exc:
        raise ProtocolError(f"cannot encode sample (trial={sample.trial!r}, flags={sample.flags!r}, "
                            f"t={sample.t!r}): trial and flags must be integers in [0, 2**32): {exc}",
                            "encode") from None
    return _seal(_header(PacketType.SAMPLE, seq, stamp) + fixed + x.tobytes() + tau.tobytes())


def encode_command(seq: int, stamp: float, u, ack_seq: int, safe: bool = False) -> bytes:
    """A COMMAND packet: ack_seq (u64, the sample u was computed from), flags (u32, bit 0 SAFE), u (nu,) [N m]."""
    u = _f8("u", u)
    try:
        fixed = _COMMAND.pack(ack_seq, CMD_SAFE if safe else 0, u.shape[0])
    except struct.error as exc:
        raise ProtocolError(f"cannot encode command: ack_seq={ack_seq!r} must be an integer in [0, 2**64): {exc}",
                            "encode") from None
    return _seal(_header(PacketType.COMMAND, seq, stamp) + fixed + u.tobytes())


def encode_reset(seq: int, stamp: float, trial: int, x0) -> bytes:
    """A RESET packet: trial (u32) and the initial plant state x0 (nxp ≤ 255,) [rad, rad/s]."""
    x0 = _f8("x0", x0)
    try:
        fixed = _RESET.pack(trial, x0.shape[0])
    except struct.error as exc:
        raise ProtocolError(f"cannot encode reset: trial={trial!r} must be an integer in [0, 2**32): {exc}",
                            "encode") from None
    return _seal(_header(PacketType.RESET, seq, stamp) + fixed + x0.tobytes())


def encode_info(seq: int, stamp: float, info: DeviceInfo) -> bytes:
    """An INFO packet: n_dof (u8), nxp (u8), dt [s] (f64), period [s] (f64), then a length-prefixed (u32)
    UTF-8 JSON object ``{"robot": str, "state_names": [str, ...], "extra": {...}}``."""
    try:
        blob = json.dumps({"robot": info.robot, "state_names": list(info.state_names), "extra": info.extra},
                          separators=(",", ":")).encode("utf-8")
    except (TypeError, ValueError) as exc:
        raise ProtocolError(f"cannot encode the device info as JSON: {exc}", "encode") from None
    try:
        fixed = _INFO.pack(info.n_dof, info.nxp, info.dt, info.period, len(blob))
    except struct.error as exc:
        raise ProtocolError(f"cannot encode info (n_dof={info.n_dof!r}, nxp={info.nxp!r}): sizes must be "
                            f"integers in [0, 255], dt and period floats: {exc}", "encode") from None
    return _seal(_header(PacketType.INFO, seq, stamp) + fixed + blob)


def encode(packet: Packet) -> bytes:
    """Encode any decoded packet again (``decode(encode(p)) == p`` up to array identity)."""
    t = packet.TYPE
    if t == PacketType.SAMPLE:
        return encode_sample(packet.seq, packet.stamp, packet.sample)
    if t == PacketType.COMMAND:
        return encode_command(packet.seq, packet.stamp, packet.u, packet.ack_seq, packet.safe)
    if t == PacketType.RESET:
        return encode_reset(packet.seq, packet.stamp, packet.trial, packet.x0)
    if t == PacketType.INFO:
        return encode_info(packet.seq, packet.stamp, packet.info)
    if t is None:
        raise ProtocolError(f"{type(packet).__name__} is not a concrete packet type", "encode")
    return _seal(_header(t, packet.seq, packet.stamp))


# -- decoding -----------------------------------------------------------------------------------------
def _length(name: str, n: int, expected: int, detail: str = "") -> None:
    if n != expected:
        raise ProtocolError(f"{name} packet{detail} must be {expected} bytes, got {n}", "length")


def _at_least(name: str, n: int, minimum: int) -> None:
    if n < minimum:
        raise ProtocolError(f"{name} packet must be at least {minimum} bytes, got {n}", "length")


def _floats(data, offset: int, count: int) -> np.ndarray:
    return np.frombuffer(data, dtype=_F8, count=count, offset=offset).astype(np.float64)


def _d_sample(data, n, seq, stamp):
    _at_least("SAMPLE", n, MIN_PACKET + _SAMPLE.size)
    trial, flags, t, nxp, n_dof = _SAMPLE.unpack_from(data, HEADER_SIZE)
    _length("SAMPLE", n, MIN_PACKET + _SAMPLE.size + 8 * (nxp + n_dof), f" with nxp={nxp}, n_dof={n_dof}")
    arr = _floats(data, HEADER_SIZE + _SAMPLE.size, nxp + n_dof)
    return SamplePacket(seq, stamp, Sample(seq, t, trial, arr[:nxp], arr[nxp:], flags))


def _d_command(data, n, seq, stamp):
    _at_least("COMMAND", n, MIN_PACKET + _COMMAND.size)
    ack_seq, flags, nu = _COMMAND.unpack_from(data, HEADER_SIZE)
    _length("COMMAND", n, MIN_PACKET + _COMMAND.size + 8 * nu, f" with nu={nu}")
    return CommandPacket(seq, stamp, ack_seq, flags, _floats(data, HEADER_SIZE + _COMMAND.size, nu))


def _d_reset(data, n, seq, stamp):
    _at_least("RESET", n, MIN_PACKET + _RESET.size)
    trial, nxp = _RESET.unpack_from(data, HEADER_SIZE)
    _length("RESET", n, MIN_PACKET + _RESET.size + 8 * nxp, f" with nxp={nxp}")
    return ResetPacket(seq, stamp, trial, _floats(data, HEADER_SIZE + _RESET.size, nxp))


def _d_info(data, n, seq, stamp):
    _at_least("INFO", n, MIN_PACKET + _INFO.size)
    n_dof, nxp, dt, period, size = _INFO.unpack_from(data, HEADER_SIZE)
    _length("INFO", n, MIN_PACKET + _INFO.size + size, f" with a {size}-byte JSON blob")
    start = HEADER_SIZE + _INFO.size
    try:
        meta = json.loads(bytes(data[start:start + size]).decode("utf-8"))
        if not isinstance(meta, dict):
            raise ValueError("not a JSON object")
        info = DeviceInfo(robot=str(meta.get("robot", "")), n_dof=n_dof, nxp=nxp, dt=dt, period=period,
                          state_names=tuple(str(s) for s in meta.get("state_names", ())),
                          extra=dict(meta.get("extra") or {}))
    except (ValueError, TypeError, AttributeError) as exc:  # UnicodeDecodeError and JSONDecodeError are ValueErrors
        raise ProtocolError(f"INFO packet carries an invalid JSON blob: {exc}", "length") from None
    return InfoPacket(seq, stamp, info)


def _bare_decoder(cls):
    def d(data, n, seq, stamp):
        _length(cls.TYPE.name, n, MIN_PACKET)
        return cls(seq, stamp)

    return d


_DECODERS = {
    PacketType.SAMPLE: _d_sample,
    PacketType.COMMAND: _d_command,
    PacketType.RESET: _d_reset,
    PacketType.INFO: _d_info,
    PacketType.HELLO: _bare_decoder(HelloPacket),
    PacketType.PAUSE: _bare_decoder(PausePacket),
    PacketType.RESUME: _bare_decoder(ResumePacket),
    PacketType.SHUTDOWN: _bare_decoder(ShutdownPacket),
}
_DECODERS_BY_INT = {int(k): v for k, v in _DECODERS.items()}


def decode(data: bytes) -> Packet:
    """Decode one datagram (bytes, bytearray or memoryview).

    Returns
    -------
    Packet
        A :class:`SamplePacket`, :class:`CommandPacket`, :class:`ResetPacket`, :class:`InfoPacket`,
        :class:`HelloPacket`, :class:`PausePacket`, :class:`ResumePacket` or :class:`ShutdownPacket`
        (its arrays are fresh, writable float64 copies).

    Raises
    ------
    ProtocolError
        Short packet, bad magic, unsupported version, bad CRC, unknown type or payload length mismatch
        (checked in that order; ``.reason`` names the failure).
    """
    n = len(data)
    if n < MIN_PACKET:
        raise ProtocolError(f"packet too short: {n} bytes, a packet has at least {MIN_PACKET} "
                            f"({HEADER_SIZE}-byte header + {CRC_SIZE}-byte CRC)", "short")
    magic, version, ptype, seq, stamp = _HDR.unpack_from(data)
    if magic != MAGIC:
        raise ProtocolError(f"bad magic {bytes(magic)!r} (expected {MAGIC!r}): not a packet of this protocol",
                            "magic")
    if version != VERSION:
        raise ProtocolError(f"unsupported protocol version {version} (this side speaks version {VERSION})",
                            "version", version)
    crc = _CRC.unpack_from(data, n - CRC_SIZE)[0]
    if crc != zlib.crc32(data[: n - CRC_SIZE]):
        raise ProtocolError(f"bad CRC: packet says {crc:#010x}, its bytes give "
                            f"{zlib.crc32(data[: n - CRC_SIZE]):#010x} (corrupted in transit)", "crc")
    decoder = _DECODERS_BY_INT.get(ptype)
    if decoder is None:
        raise ProtocolError(f"unknown packet type {ptype:#04x} (known: "
                            f"{', '.join(f'{t.name}={int(t):#04x}' for t in PacketType)})", "type")
    return decoder(data, n, seq, stamp)

