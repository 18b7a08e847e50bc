"""The full (unbounded) codec used by the simulator and the message bus."""

from __future__ import annotations

import json
import struct
import zlib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from delphis.comms.frame import FULL_VERSION, CodecError, FullCodec
from delphis.comms.report import StatusReport
from delphis.plan.model import Target

VECTORS = Path(__file__).parent / "data" / "frame_vectors.json"
FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])

finite = st.floats(allow_nan=False, allow_infinity=False)
names = st.text(max_size=20)
targets = st.builds(Target, st.integers(0, 10**6), st.integers(0, 10**6), finite, finite, finite)
reports = st.builds(
    StatusReport, auv=st.integers(-10, 10**9), vehicle_type=names, t=finite, x=finite, y=finite, z=finite,
    speed_mps=finite, current_goal=st.none() | names, in_lock=st.booleans(),
    completed=st.lists(names, max_size=30).map(tuple), targets=st.lists(targets, max_size=8).map(tuple),
    battery_fraction=finite, payloads=st.lists(names, max_size=4).map(tuple),
    covers=st.none() | st.frozensets(names, max_size=10))


def _report_from_json(d: dict) -> StatusReport:
    return StatusReport(
        auv=d["auv"], vehicle_type=d["vehicle_type"], t=d["t"], x=d["x"], y=d["y"], z=d["z"],
        speed_mps=d["speed_mps"], current_goal=d["current_goal"], in_lock=d["in_lock"],
        completed=tuple(d["completed"]), targets=tuple(Target(*t) for t in d["targets"]),
        battery_fraction=d["battery_fraction"], payloads=tuple(d["payloads"]),
        covers=None if d["covers"] is None else frozenset(d["covers"]))


def _message(payload: bytes, *, version: int = FULL_VERSION, length: int | None = None,
             crc: int | None = None) -> bytes:
    return struct.pack(">BII", version, len(payload) if length is None else length,
                       zlib.crc32(payload) if crc is None else crc) + payload


def test_golden_vectors():
    vectors = json.loads(VECTORS.read_text())["full"]
    assert len(vectors) >= 2
    codec = FullCodec()
    for v in vectors:
        report = _report_from_json(v["report"])
        data = codec.encode(report)
        assert data.hex() == v["hex"], v["comment"]
        decoded = codec.decode(data)
        assert decoded == report and decoded.covers == report.covers


@FAST
@given(reports)
def test_every_report_round_trips_exactly_and_re_encodes_byte_identically(report):
    codec = FullCodec()
    data = codec.encode(report)
    assert data[0] == FULL_VERSION
    back = codec.decode(data)
    assert back == report
    assert back.covers == report.covers
    assert codec.encode(back) == data


def test_integer_coordinates_become_floats_so_re_encoding_is_stable():
    codec = FullCodec()
    data = codec.encode(StatusReport(1, "transit", 3, 5, -2, z=1))
    back = codec.decode(data)
    assert isinstance(back.x, float) and back.x == 5.0
    assert codec.encode(back) == data


@pytest.mark.parametrize("report, words", [
    (StatusReport(1, "transit", 0.0, float("nan"), 0.0), "finite"),
    (StatusReport(1, "transit", 0.0, 0.0, float("inf")), "finite"),
    (StatusReport(True, "transit", 0.0, 0.0, 0.0), "whole number"),
    (StatusReport(1, 7, 0.0, 0.0, 0.0), "text"),
    (StatusReport(1, "transit", 0.0, 0.0, 0.0, completed=(3,)), "text"),
    (StatusReport(1, "transit", 0.0, 0.0, 0.0, targets=("mine",)), "cannot be encoded"),
])
def test_unencodable_reports_raise_codec_error(report, words):
    with pytest.raises(CodecError, match=words):
        FullCodec().encode(report)


def test_header_checks():
    codec = FullCodec()
    good = codec.encode(StatusReport(1, "transit", 0.0, 0.0, 0.0))
    payload = good[9:]
    with pytest.raises(CodecError, match="unknown report version 2"):
        codec.decode(_message(payload, version=2))
    with pytest.raises(CodecError, match="payload bytes"):
        codec.decode(_message(payload, length=len(payload) + 1))
    with pytest.raises(CodecError, match="checksum"):
        codec.decode(_message(payload, crc=zlib.crc32(payload) ^ 1))
    with pytest.raises(CodecError, match="shorter than"):
        codec.decode(good[:5])
    with pytest.raises(CodecError, match="exceeds"):
        FullCodec(max_bytes=10).decode(good)
    with pytest.raises(CodecError, match="bytes"):
        codec.decode(None)


@pytest.mark.parametrize("payload", [
    b"\xff\xfe not utf-8",
    b"{not json",
    b"[1, 2, 3]",
    b'{"auv": 1}',
    b"[" * 100_000 + b"]" * 100_000,
    b'{"x": NaN}',
    b"1" * 5000,
])
def test_payloads_with_a_valid_checksum_but_bad_content_raise_codec_error(payload):
    with pytest.raises(CodecError):
        FullCodec().decode(_message(payload))


@pytest.mark.parametrize("field, value", [
    ("auv", "one"), ("auv", 1.5), ("auv", True), ("x", "east"), ("x", None), ("x", 1e400),
    ("in_lock", 1), ("completed", "Leg 0"), ("completed", [1]), ("targets", [[1, 2, 3]]),
    ("targets", [[1, 2, 3.0, 4.0, "deep"]]), ("covers", "all"), ("current_goal", 5), ("payloads", [None]),
])
def test_wrongly_typed_fields_raise_codec_error(field, value):
    codec = FullCodec()
    obj = json.loads(codec.encode(StatusReport(1, "transit", 0.0, 0.0, 0.0))[9:])
    obj[field] = value
    payload = json.dumps(obj).encode()
    if field == "x" and value == 1e400:
        payload = payload.replace(b"Infinity", b"1e400")
    with pytest.raises(CodecError):
        codec.decode(_message(payload))


@FAST
@given(st.binary(max_size=64))
def test_random_bytes_raise_only_codec_error(data):
    try:
        FullCodec().decode(data)
    except CodecError:
        pass


@FAST
@given(report=reports, flips=st.lists(st.integers(0, 10**6), min_size=1, max_size=3), cut=st.integers(0, 600))
def test_corrupted_messages_are_detected(report, flips, cut):
    """Up to three flipped bits (CRC-32 detects them all at these sizes) or a truncation."""
    data = bytearray(FullCodec().encode(report))
    for bit in {b % (len(data) * 8) for b in flips}:
        data[bit // 8] ^= 1 << (bit % 8)
    data = bytes(data[:cut])
    with pytest.raises(CodecError):
        FullCodec().decode(data)
