"""The wire protocol: round trips (bit for bit, NaN payloads included), every rejection, a golden packet."""

from __future__ import annotations

import struct
import zlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aan.rt import protocol as P
from aan.rt.types import DeviceInfo, Sample

U32 = st.integers(0, 2**32 - 1)
U64 = st.integers(0, 2**64 - 1)
# any float64 bit pattern: every NaN payload, ±inf, subnormals, -0.0
BITS = st.integers(0, 2**64 - 1)
ANY_FLOAT = BITS.map(lambda b: struct.unpack("<d", struct.pack("<Q", b))[0])


def f64_bits(values: list[int]) -> np.ndarray:
    return np.array(values, dtype=np.uint64).view(np.float64)


def bits(a: np.ndarray) -> list[int]:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64).tolist()


def fbits(v: float) -> int:
    return struct.unpack("<Q", struct.pack("<d", v))[0]


def reseal(body: bytes) -> bytes:
    return body + struct.pack("<I", zlib.crc32(body))


# -- round trips ---------------------------------------------------------------------------------------
@settings(max_examples=150)
@given(seq=U64, stamp=ANY_FLOAT, trial=U32, flags=U32, t=ANY_FLOAT,
       x=st.lists(BITS, max_size=12), tau=st.lists(BITS, max_size=6))
def test_sample_round_trip_bit_for_bit(seq, stamp, trial, flags, t, x, tau):
    s = Sample(seq=seq, t=t, trial=trial, x=f64_bits(x), tau_meas=f64_bits(tau), flags=flags)
    data = P.encode_sample(seq, stamp, s)
    assert len(data) == 20 + 18 + 8 * (len(x) + len(tau)) + 4
    pk = P.decode(data)
    assert isinstance(pk, P.SamplePacket) and P.packet_kind(pk) == "sample"
    assert pk.seq == seq == pk.sample.seq
    assert fbits(pk.stamp) == fbits(stamp) and fbits(pk.sample.t) == fbits(t)
    assert (pk.sample.trial, pk.sample.flags) == (trial, flags)
    assert bits(pk.sample.x) == x and bits(pk.sample.tau_meas) == tau
    assert pk.sample.x.dtype == np.float64 and pk.sample.x.flags.writeable
    assert P.encode(pk) == data


def test_nan_payloads_survive_the_wire():
    x = f64_bits([0x7FF8000000000001, 0xFFF0000000000DEF, 0x7FF4000000000000, 0x7FF8000000000000])
    tau = np.array([np.nan, -np.nan])
    s = Sample(1, float("nan"), 0, x, tau)
    out = P.decode(P.encode_sample(1, 0.0, s)).sample
    assert np.array_equal(out.x, x, equal_nan=True)
    assert bits(out.x) == bits(x) and bits(out.tau_meas) == bits(tau)  # the payload bits, not just "a NaN"


@settings(max_examples=100)
@given(seq=U64, stamp=ANY_FLOAT, u=st.lists(BITS, max_size=8), ack=U64, safe=st.booleans())
def test_command_round_trip(seq, stamp, u, ack, safe):
    data = P.encode_command(seq, stamp, f64_bits(u), ack, safe=safe)
    pk = P.decode(data)
    assert isinstance(pk, P.CommandPacket) and pk.KIND == "command"
    assert (pk.seq, pk.ack_seq, pk.safe, pk.flags) == (seq, ack, safe, int(safe))
    assert fbits(pk.stamp) == fbits(stamp) and bits(pk.u) == u
    assert P.encode(pk) == data


@settings(max_examples=100)
@given(seq=U64, stamp=ANY_FLOAT, trial=U32, x0=st.lists(BITS, max_size=12))
def test_reset_round_trip(seq, stamp, trial, x0):
    data = P.encode_reset(seq, stamp, trial, f64_bits(x0))
    pk = P.decode(data)
    assert isinstance(pk, P.ResetPacket) and pk.KIND == "reset"
    assert (pk.seq, pk.trial, bits(pk.x0)) == (seq, trial, x0)
    assert P.encode(pk) == data


JSONABLE = st.recursive(st.none() | st.booleans() | st.integers(-2**53, 2**53) | st.text(max_size=10)
                        | st.floats(allow_nan=False), lambda c: st.lists(c, max_size=3)
                        | st.dictionaries(st.text(max_size=5), c, max_size=3), max_leaves=8)


@settings(max_examples=100)
@given(seq=U64, robot=st.text(max_size=20), n_dof=st.integers(0, 255), nxp=st.integers(0, 255),
       dt=st.floats(allow_nan=False), period=st.floats(allow_nan=False),
       names=st.lists(st.text(max_size=8), max_size=6), extra=st.dictionaries(st.text(max_size=6), JSONABLE,
                                                                              max_size=4))
def test_info_round_trip(seq, robot, n_dof, nxp, dt, period, names, extra):
    info = DeviceInfo(robot=robot, n_dof=n_dof, nxp=nxp, dt=dt, period=period, state_names=tuple(names),
                      extra=extra)
    data = P.encode_info(seq, 2.5, info)
    pk = P.decode(data)
    assert isinstance(pk, P.InfoPacket) and pk.KIND == "info"
    assert pk.seq == seq and pk.info == info
    assert P.encode(pk) == data


@pytest.mark.parametrize("name,cls,code", [("hello", P.HelloPacket, 0x01), ("pause", P.PausePacket, 0x04),
                                           ("resume", P.ResumePacket, 0x05),
                                           ("shutdown", P.ShutdownPacket, 0x06)])
def test_bare_packets_round_trip(name, cls, code):
    data = getattr(P, f"encode_{name}")(2**64 - 1, -3.25)
    assert len(data) == 24 and data[3] == code
    pk = P.decode(data)
    assert type(pk) is cls and P.packet_kind(pk) == name
    assert (pk.seq, pk.stamp) == (2**64 - 1, -3.25)
    assert P.encode(pk) == data


# -- golden bytes, written from the documented table ---------------------------------------------------
def test_golden_sample_packet():
    body = bytes.fromhex(
        "414e"                # magic "AN"
        "01"                  # version 1
        "82"                  # type SAMPLE
        "0500000000000000"    # seq 5 (u64)
        "000000000000f83f"    # stamp 1.5 s (f64)
        "03000000"            # trial 3 (u32)
        "04000000"            # flags FLAG_RESET (u32)
        "000000000000e03f"    # t 0.5 s (f64)
        "02"                  # nxp 2 (u8)
        "01"                  # n_dof 1 (u8)
        "000000000000f03f"    # x[0] 1.0
        "00000000000000c0"    # x[1] -2.0
        "0000000000001040"    # tau_meas[0] 4.0
    )
    golden = body + struct.pack("<I", zlib.crc32(body))
    assert golden[-4:] == bytes.fromhex("407e7de5")  # the CRC written out as well
    s = Sample(seq=5, t=0.5, trial=3, x=np.array([1.0, -2.0]), tau_meas=np.array([4.0]), flags=4)
    assert P.encode_sample(5, 1.5, s) == golden
    pk = P.decode(golden)
    assert pk.sample.x.tolist() == [1.0, -2.0] and pk.sample.tau_meas.tolist() == [4.0]


def test_golden_command_packet():
    body = bytes.fromhex("414e0103" "0700000000000000" "0000000000000000"  # seq 7, stamp 0.0
                         "0600000000000000" "01000000" "01" "000000000000f0bf")  # ack 6, SAFE, nu 1, u -1.0
    golden = reseal(body)
    assert P.encode_command(7, 0.0, [-1.0], 6, safe=True) == golden


# -- rejections ----------------------------------------------------------------------------------------
def sample_bytes() -> bytes:
    return P.encode_sample(9, 1.0, Sample(9, 0.1, 1, np.arange(4.0), np.ones(2), 0))


def reason(data) -> str:
    with pytest.raises(P.ProtocolError) as e:
        P.decode(data)
    return e.value.reason


@pytest.mark.parametrize("n", [0, 1, 2, 10, 23])
def test_short_packet(n):
    with pytest.raises(P.ProtocolError, match=f"too short: {n} bytes") as e:
        P.decode(sample_bytes()[:n])
    assert e.value.reason == "short"


def test_flipping_any_byte_is_detected():
    data = sample_bytes()
    for i in range(len(data)):
        bad = bytearray(data)
        bad[i] ^= 0x10
        expected = "magic" if i < 2 else "version" if i == 2 else "crc"
        assert reason(bytes(bad)) == expected, i


def test_version_2_names_the_version():
    body = bytearray(sample_bytes()[:-4])
    body[2] = 2
    with pytest.raises(P.ProtocolError, match="unsupported protocol version 2") as e:
        P.decode(reseal(bytes(body)))
    assert e.value.reason == "version" and e.value.version == 2
    assert issubclass(P.ProtocolError, ValueError)


def test_bad_magic_and_crc_messages():
    with pytest.raises(P.ProtocolError, match="bad magic"):
        P.decode(b"XY" + sample_bytes()[2:])
    data = bytearray(sample_bytes())
    data[-1] ^= 1
    with pytest.raises(P.ProtocolError, match="bad CRC"):
        P.decode(bytes(data))


def test_unknown_type():
    body = bytearray(P.encode_hello(1, 0.0)[:-4])
    body[3] = 0x7F
    with pytest.raises(P.ProtocolError, match="unknown packet type 0x7f") as e:
        P.decode(reseal(bytes(body)))
    assert e.value.reason == "type"


def test_length_mismatch():
    body = sample_bytes()[:-4]
    assert reason(reseal(body + b"\0")) == "length"
    assert reason(reseal(body[:-1])) == "length"
    assert reason(reseal(body[:25])) == "length"  # not even the fixed part of a SAMPLE
    with pytest.raises(P.ProtocolError, match="SAMPLE packet with nxp=4, n_dof=2 must be 90 bytes, got 91"):
        P.decode(reseal(body + b"\0"))
    assert reason(reseal(P.encode_hello(1, 0.0)[:-4] + b"\0")) == "length"
    assert reason(reseal(P.encode_command(1, 0.0, [1.0], 0)[:-4] + b"\0" * 8)) == "length"
    info = P.encode_info(1, 0.0, DeviceInfo("r", 1, 2, 0.001, 0.001))
    assert reason(reseal(info[:-5])) == "length"


def test_info_with_bad_json_is_rejected():
    blob = b"\xff{"
    body = P._header(P.PacketType.INFO, 1, 0.0) + struct.pack("<BBddI", 1, 2, 0.001, 0.001, len(blob)) + blob
    with pytest.raises(P.ProtocolError, match="invalid JSON"):
        P.decode(reseal(body))


def test_memoryview_and_bytearray_decode():
    data = sample_bytes()
    assert P.decode(memoryview(bytearray(data))).sample.x.tolist() == [0.0, 1.0, 2.0, 3.0]


@pytest.mark.parametrize("call,match", [
    (lambda: P.encode_command(1, 0.0, np.zeros(256), 0), "at most 255"),
    (lambda: P.encode_command(1, 0.0, np.zeros((2, 2)), 0), "1-D"),
    (lambda: P.encode_command(-1, 0.0, [0.0], 0), "seq"),
    (lambda: P.encode_command(1, 0.0, [0.0], 2**64), "ack_seq"),
    (lambda: P.encode_reset(1, 0.0, 2**32, [0.0]), "trial"),
    (lambda: P.encode_sample(1, 0.0, Sample(1, 0.0, -1, np.zeros(2), np.zeros(1))), "trial"),
    (lambda: P.encode_info(1, 0.0, DeviceInfo("r", 300, 2, 0.001, 0.001)), "n_dof"),
    (lambda: P.encode_info(1, 0.0, DeviceInfo("r", 1, 2, 0.001, 0.001, extra={"x": object()})), "JSON"),
    (lambda: P.encode_info(1, 0.0, DeviceInfo("r", 1, 2, 0.001, 0.001, extra={"x": "a" * 70000})), "UDP limit"),
])
def test_encode_errors(call, match):
    with pytest.raises(P.ProtocolError, match=match) as e:
        call()
    assert e.value.reason == "encode"
