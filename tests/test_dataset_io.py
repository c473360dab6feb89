"""Tests of pipelines.mcap_io: MCAP storage of sampled signals."""

from __future__ import annotations

import ast
import hashlib
import json
import os
from pathlib import Path

import numpy as np
import pytest
from fuzz_inputs import write_foreign_mcap
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.records import Schema
from mcap.writer import CompressionType, Writer
from mcap_ros2.decoder import DecoderFactory

from gearcm.pipelines.common import atomic_write_bytes, atomic_write_json, atomic_write_text, sha256_file
from gearcm.pipelines.errors import DataError, DatasetFileError
from gearcm.pipelines.formats import mcap as mcap_io
from gearcm.pipelines.formats.mcap import (
    SCHEMA_NAME,
    SIGNAL_BLOCK_DEFINITION,
    Recording,
    Signal,
    decode_signal_block,
    describe_recording,
    encode_signal_block,
    read_recording,
    write_recording,
)

LIB = "gearcm-test/0"
FS = 200e6 / 3000  # 66 666.67 Hz, not an integer: exercises repr round trip


def make_recording(seed: int = 0) -> Recording:
    rng = np.random.default_rng(seed)
    accel = rng.standard_normal(20_001) * 3.0
    accel[:5] = [np.nan, np.inf, -np.inf, -0.0, 5e-324]  # bit-exact storage of odd values
    signals = [
        Signal("acceleration", accel, FS, "m/s^2"),
        Signal("torque", 100.0 + rng.standard_normal(1_000), 1_000.0, "N m", start_time=0.25),
        Signal("mesh_stiffness", rng.uniform(1e8, 2e8, 4_096), 4_096.0, "N/m"),  # exactly 1 block
        Signal("angle", np.cumsum(rng.random(37)), 0.1, "rad", start_time=12.5),
        Signal("empty", np.empty(0), 10.0, "1"),
    ]
    return Recording(
        signals={s.name: s for s in signals},
        metadata={
            "run": {"seed": str(seed), "fault": "pitting", "severity": "0.3"},
            "gearbox": {"z1": "23", "z2": "61", "note": "ünïcode ok"},
        },
        attachments={
            "config.json": ("application/json", b'{"a": 1}\n'),
            "blob.bin": ("application/octet-stream", bytes(range(256)) * 3),
        },
    )


def bits(a: np.ndarray) -> bytes:
    return np.asarray(a, dtype="<f8").tobytes()


@pytest.fixture()
def rec() -> Recording:
    return make_recording()


@pytest.fixture()
def written(tmp_path: Path, rec: Recording) -> Path:
    path = tmp_path / "rec.mcap"
    write_recording(path, rec, library=LIB, block_size=4096)
    return path


def dir_listing(d: Path) -> list[str]:
    return sorted(p.name for p in d.iterdir())


# ------------------------------------------------------------------ round trip


def test_round_trip_signals_exact(written: Path, rec: Recording) -> None:
    back = read_recording(written)
    assert sorted(back.signals) == sorted(rec.signals)
    for name, sig in rec.signals.items():
        got = back.signals[name]
        assert got.name == name
        assert got.unit == sig.unit
        assert got.sample_rate == sig.sample_rate  # exact float
        assert got.start_time == sig.start_time
        assert got.samples.dtype == np.float64 and got.samples.ndim == 1
        assert got.samples.shape == sig.samples.shape
        assert bits(got.samples) == bits(sig.samples)  # exact, incl. NaN, inf, -0.0, subnormal
        assert got == sig
    assert back == rec


def test_round_trip_metadata_and_attachments(written: Path, rec: Recording) -> None:
    back = read_recording(written)
    assert back.metadata == rec.metadata
    assert back.attachments == rec.attachments
    assert all(isinstance(d, bytes) for _, d in back.attachments.values())


def test_read_subset_of_signals(written: Path, rec: Recording) -> None:
    back = read_recording(written, signals=["torque", "angle"])
    assert set(back.signals) == {"torque", "angle"}
    assert back.signals["torque"] == rec.signals["torque"]
    assert back.metadata == rec.metadata


@pytest.mark.parametrize("block_size", [1, 7, 4096, 100_000])
def test_round_trip_any_block_size(tmp_path: Path, rec: Recording, block_size: int) -> None:
    path = tmp_path / "b.mcap"
    write_recording(path, rec, library=LIB, block_size=block_size)
    assert read_recording(path) == rec
    summ = describe_recording(path)
    for name, sig in rec.signals.items():
        assert summ.channels[name].n_blocks == -(-sig.n_samples // block_size)


def test_samples_are_blocks_not_single_messages(written: Path, rec: Recording) -> None:
    with open(written, "rb") as fh:
        stats = make_reader(fh).get_summary().statistics
    total_samples = sum(s.n_samples for s in rec.signals.values())
    # 20001 -> 5 blocks, 1000 -> 1, 4096 -> 1, 37 -> 1, 0 -> 0
    assert stats.message_count == 8
    assert stats.message_count < total_samples / 100


# ------------------------------------------------------------------ determinism, hashing


def test_rewrite_is_byte_identical(tmp_path: Path) -> None:
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    ha = write_recording(a, make_recording(), library=LIB)
    # Same content built again, with dicts in a different insertion order.
    r = make_recording()
    shuffled = Recording(
        signals=dict(reversed(list(r.signals.items()))),
        metadata={k: dict(reversed(list(v.items()))) for k, v in reversed(list(r.metadata.items()))},
        attachments=dict(reversed(list(r.attachments.items()))),
    )
    hb = write_recording(b, shuffled, library=LIB)
    assert a.read_bytes() == b.read_bytes()
    assert ha == hb


def test_library_string_is_written_verbatim(tmp_path: Path, rec: Recording) -> None:
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    write_recording(a, rec, library="gearcm/1.2.3")
    write_recording(b, rec, library="gearcm/1.2.4")
    assert a.read_bytes() != b.read_bytes()
    with open(a, "rb") as fh:
        header = make_reader(fh).get_header()
    assert header.library == "gearcm/1.2.3"
    assert header.profile == ""
    assert describe_recording(a).library == "gearcm/1.2.3"


def test_sha256_matches_hashlib(tmp_path: Path, rec: Recording) -> None:
    path = tmp_path / "h.mcap"
    digest = write_recording(path, rec, library=LIB)
    expected = hashlib.sha256(path.read_bytes()).hexdigest()
    assert digest == expected
    assert sha256_file(path) == expected
    assert len(digest) == 64


def test_different_data_different_hash(tmp_path: Path) -> None:
    h0 = write_recording(tmp_path / "0.mcap", make_recording(0), library=LIB)
    h1 = write_recording(tmp_path / "1.mcap", make_recording(1), library=LIB)
    assert h0 != h1


# ------------------------------------------------------------------ encoding, checked by mcap_ros2


def test_mcap_ros2_decoder_reads_every_block(written: Path, rec: Recording) -> None:
    seen: dict[str, list[int]] = {}
    with open(written, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert {s.name for s in summary.schemas.values()} == {SCHEMA_NAME}
        for schema in summary.schemas.values():
            assert schema.encoding == "ros2msg"
            assert schema.data.decode() == SIGNAL_BLOCK_DEFINITION
        for _schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            assert channel.message_encoding == "cdr"
            assert channel.topic.startswith("/gearcm/")
            sig = rec.signals[channel.topic[len("/gearcm/") :]]
            first = decoded.first_sample
            values = np.array(decoded.samples, dtype=np.float64)
            assert bits(values) == bits(sig.samples[first : first + len(values)])
            assert decoded.unit == sig.unit
            assert decoded.sample_rate == sig.sample_rate
            stamp = round((sig.start_time + first / sig.sample_rate) * 1e9)
            assert decoded.stamp_ns == stamp
            assert message.log_time == message.publish_time == stamp
            assert message.sequence == first // 4096
            seen.setdefault(sig.name, []).append(first)
    for name, sig in rec.signals.items():
        if sig.n_samples:
            assert seen[name] == list(range(0, sig.n_samples, 4096))
        else:
            assert name not in seen


def test_channel_metadata_strings(written: Path, rec: Recording) -> None:
    with open(written, "rb") as fh:
        channels = make_reader(fh).get_summary().channels.values()
    by_topic = {c.topic: c for c in channels}
    assert set(by_topic) == {f"/gearcm/{n}" for n in rec.signals}
    md = by_topic["/gearcm/acceleration"].metadata
    assert md["unit"] == "m/s^2"
    assert md["sample_rate"] == repr(FS) and float(md["sample_rate"]) == FS
    assert md["n_samples"] == "20001"


def test_messages_are_in_log_time_order(written: Path) -> None:
    with open(written, "rb") as fh:
        times = [m.log_time for _, _, m in make_reader(fh).iter_messages(log_time_order=False)]
    assert times == sorted(times)


def _ros2_decoder():
    schema = Schema(id=1, name=SCHEMA_NAME, encoding="ros2msg", data=SIGNAL_BLOCK_DEFINITION.encode())
    return DecoderFactory().decoder_for("cdr", schema)


@pytest.mark.parametrize("unit", ["", "1", "Pa", "rad", "N m", "m/s^2", "N/m^2", "m/s^2xy", "µm"])
@pytest.mark.parametrize("n", [0, 1, 3])
def test_cdr_alignment_against_mcap_ros2(unit: str, n: int) -> None:
    # Unit lengths 0..8 bytes move the sequence across every 4/8-byte alignment case.
    values = np.arange(n, dtype=np.float64) * 0.5 - 1.25
    data = encode_signal_block(123_456_789_012, 51_200.0, 2**40 + 3, unit, values)
    assert data[:4] == b"\x00\x01\x00\x00"
    ref = _ros2_decoder()(data)
    assert ref.stamp_ns == 123_456_789_012
    assert ref.sample_rate == 51_200.0
    assert ref.first_sample == 2**40 + 3
    assert ref.unit == unit
    assert list(ref.samples) == list(values)
    mine = decode_signal_block(data)
    assert mine[:4] == (123_456_789_012, 51_200.0, 2**40 + 3, unit)
    assert bits(mine[4]) == bits(values)


@settings(max_examples=60, deadline=None)
@given(
    stamp=st.integers(0, 2**64 - 1),
    rate=st.floats(1e-6, 1e9),
    first=st.integers(0, 2**64 - 1),
    unit=st.text(alphabet=st.characters(blacklist_characters="\x00", blacklist_categories=["Cs"]), max_size=12),
    values=st.lists(st.floats(allow_nan=False), max_size=20),
)
def test_cdr_property_matches_mcap_ros2(stamp, rate, first, unit, values) -> None:
    arr = np.array(values, dtype=np.float64)
    data = encode_signal_block(stamp, rate, first, unit, arr)
    ref = _ros2_decoder()(data)
    assert (ref.stamp_ns, ref.sample_rate, ref.first_sample, ref.unit) == (stamp, rate, first, unit)
    assert list(ref.samples) == values
    mine = decode_signal_block(data)
    assert mine[:4] == (stamp, rate, first, unit)
    assert bits(mine[4]) == bits(arr)


@pytest.mark.parametrize(
    "data",
    [b"", b"\x00\x01\x00\x00", b"\x00\x00\x00\x00" + bytes(40), b"\x00\x01\x00\x00" + bytes(27)],
)
def test_decode_rejects_malformed_blocks(data: bytes) -> None:
    with pytest.raises(ValueError):
        decode_signal_block(data)


def test_decode_rejects_sequence_past_end() -> None:
    data = bytearray(encode_signal_block(0, 1.0, 0, "1", np.ones(4)))
    with pytest.raises(ValueError, match="samples sequence"):
        decode_signal_block(bytes(data[:-8]))


# ------------------------------------------------------------------ describe


def test_describe_recording_figures(written: Path, rec: Recording) -> None:
    summ = describe_recording(written)
    assert summ.path == str(written)
    assert set(summ.channels) == set(rec.signals)
    for name, sig in rec.signals.items():
        ch = summ.channels[name]
        assert ch.topic == f"/gearcm/{name}"
        assert ch.unit == sig.unit
        assert ch.sample_rate == sig.sample_rate
        assert ch.n_samples == sig.n_samples
        assert ch.duration == sig.n_samples / sig.sample_rate
        assert ch.start_time == sig.start_time
        assert ch.block_size == 4096
    assert summ.channels["acceleration"].n_blocks == 5
    assert summ.channels["acceleration"].duration == pytest.approx(20_001 / FS)
    assert summ.channels["torque"].duration == 1.0
    assert summ.channels["angle"].duration == pytest.approx(370.0)
    assert summ.channels["empty"].n_blocks == 0
    assert summ.metadata == rec.metadata
    assert sorted(summ.attachments) == sorted(rec.attachments)
    assert summ.other_topics == ()
    json.dumps(summ.to_dict())  # serializable for a CLI --json


def test_describe_does_not_decode_samples(written: Path, monkeypatch) -> None:
    def boom(*a, **k):
        raise AssertionError("describe_recording decoded a block")

    monkeypatch.setattr(mcap_io, "decode_signal_block", boom)
    assert describe_recording(written).channels["torque"].n_samples == 1000


# ------------------------------------------------------------------ error cases


def assert_file_error(excinfo, path: Path, *phrases: str) -> None:
    msg = str(excinfo.value)
    assert isinstance(excinfo.value, DatasetFileError)
    assert isinstance(excinfo.value, DataError)  # one hierarchy: a DataError, exit code 1
    assert str(path) in msg, msg
    for phrase in phrases:
        assert phrase in msg, msg


@pytest.mark.parametrize("fn", [read_recording, describe_recording])
def test_missing_file(tmp_path: Path, fn) -> None:
    path = tmp_path / "nope.mcap"
    with pytest.raises(DatasetFileError) as ei:
        fn(path)
    assert_file_error(ei, path, "not found")


@pytest.mark.parametrize("fn", [read_recording, describe_recording])
def test_text_file_renamed_mcap(tmp_path: Path, fn) -> None:
    path = tmp_path / "notes.mcap"
    path.write_text("time,accel\n0,1.0\n0.1,2.0\n")
    with pytest.raises(DatasetFileError) as ei:
        fn(path)
    assert_file_error(ei, path, "not an MCAP file", "magic")


def test_empty_file(tmp_path: Path) -> None:
    path = tmp_path / "empty.mcap"
    path.write_bytes(b"")
    with pytest.raises(DatasetFileError) as ei:
        read_recording(path)
    assert_file_error(ei, path, "not an MCAP file", "empty")


def test_directory(tmp_path: Path) -> None:
    path = tmp_path / "dir.mcap"
    path.mkdir()
    with pytest.raises(DatasetFileError) as ei:
        read_recording(path)
    assert_file_error(ei, path, "directory")


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="needs a non-root POSIX user")
def test_unreadable_file(written: Path) -> None:
    written.chmod(0)
    try:
        with pytest.raises(DatasetFileError) as ei:
            read_recording(written)
        assert_file_error(ei, written, "cannot open")
    finally:
        written.chmod(0o644)


@pytest.mark.parametrize("keep", [0.5, 0.9, -1, -8, -40, 9])
@pytest.mark.parametrize("fn", [read_recording, describe_recording])
def test_truncated_file(tmp_path: Path, written: Path, keep, fn) -> None:
    data = written.read_bytes()
    n = int(len(data) * keep) if isinstance(keep, float) else (keep if keep > 0 else len(data) + keep)
    path = tmp_path / "cut.mcap"
    path.write_bytes(data[:n])
    with pytest.raises(DatasetFileError) as ei:
        fn(path)
    assert_file_error(ei, path, "truncated")


@pytest.mark.parametrize("where", [0.2, 0.5])
def test_corrupt_chunk_is_wrapped(tmp_path: Path, written: Path, where: float) -> None:
    data = bytearray(written.read_bytes())
    i = int(len(data) * where)
    data[i : i + 16] = bytes(b ^ 0xA5 for b in data[i : i + 16])
    path = tmp_path / "corrupt.mcap"
    path.write_bytes(bytes(data))
    with pytest.raises(DatasetFileError) as ei:
        read_recording(path)
    assert_file_error(ei, path)


def test_corrupt_attachment_detected(tmp_path: Path, written: Path) -> None:
    data = bytearray(written.read_bytes())
    i = data.find(bytes(range(256)))
    assert i > 0
    data[i + 10] ^= 0xFF
    path = tmp_path / "att.mcap"
    path.write_bytes(bytes(data))
    with pytest.raises(DatasetFileError) as ei:
        read_recording(path)
    assert_file_error(ei, path, "blob.bin", "CRC")


def write_foreign(path: Path) -> None:
    with open(path, "wb") as fh:
        w = Writer(fh, compression=CompressionType.ZSTD)
        w.start(profile="", library="someone-else")
        sid = w.register_schema("Imu", "jsonschema", b'{"type": "object"}')
        for topic in ("/imu", "/odom"):
            cid = w.register_channel(topic, "json", sid)
            for t in range(3):
                w.add_message(cid, t * 1000, json.dumps({"x": t}).encode(), t * 1000)
        w.finish()


@pytest.mark.parametrize("fn", [read_recording, describe_recording])
def test_foreign_mcap(tmp_path: Path, fn) -> None:
    path = tmp_path / "foreign.mcap"
    write_foreign_mcap(path)
    with pytest.raises(DatasetFileError) as ei:
        fn(path)
    assert_file_error(ei, path, "foreign MCAP", "no gearcm channels", "found topics", "/imu", "/odom")


def test_requested_signal_missing_lists_available(written: Path) -> None:
    with pytest.raises(DatasetFileError) as ei:
        read_recording(written, signals=["acceleration", "temperature"])
    assert_file_error(ei, written, "'temperature'", "not in the recording", "available", "acceleration", "torque")
    assert "'acceleration' not" not in str(ei.value)


def write_raw_blocks(path: Path, firsts: list[int], n_samples: int, block: int = 10) -> None:
    """A gearcm-looking file with blocks at the given first_sample indices, in that order."""
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start(profile="", library=LIB)
        sid = w.register_schema(SCHEMA_NAME, "ros2msg", SIGNAL_BLOCK_DEFINITION.encode())
        cid = w.register_channel(
            "/gearcm/x", "cdr", sid, {"unit": "1", "sample_rate": "100.0", "n_samples": str(n_samples)}
        )
        for seq, first in enumerate(firsts):
            stamp = round(first / 100.0 * 1e9)
            data = encode_signal_block(stamp, 100.0, first, "1", np.arange(first, first + block, dtype=float))
            w.add_message(cid, stamp, data, stamp, seq)
        w.finish()


def test_raw_block_helper_reads_when_contiguous(tmp_path: Path) -> None:
    path = tmp_path / "ok.mcap"
    write_raw_blocks(path, [0, 10, 20], 30)
    sig = read_recording(path).signals["x"]
    assert bits(sig.samples) == bits(np.arange(30.0))
    assert sig.start_time == 0.0


def test_gap_in_blocks(tmp_path: Path) -> None:
    path = tmp_path / "gap.mcap"
    write_raw_blocks(path, [0, 10, 30], 30)
    with pytest.raises(DatasetFileError) as ei:
        read_recording(path)
    assert_file_error(ei, path, "'x'", "first_sample=30", "expected 20", "gap")


def test_out_of_order_blocks(tmp_path: Path) -> None:
    path = tmp_path / "ooo.mcap"
    write_raw_blocks(path, [0, 20, 10], 30)
    with pytest.raises(DatasetFileError) as ei:
        read_recording(path)
    assert_file_error(ei, path, "'x'", "first_sample=20", "expected 10")


def test_duplicate_block(tmp_path: Path) -> None:
    path = tmp_path / "dup.mcap"
    write_raw_blocks(path, [0, 10, 10], 30)
    with pytest.raises(DatasetFileError) as ei:
        read_recording(path)
    assert_file_error(ei, path, "out-of-order")


def test_missing_final_block(tmp_path: Path) -> None:
    path = tmp_path / "short.mcap"
    write_raw_blocks(path, [0, 10], 30)
    with pytest.raises(DatasetFileError) as ei:
        read_recording(path)
    assert_file_error(ei, path, "'x'", "20 samples", "30")


def test_malformed_block_payload(tmp_path: Path) -> None:
    path = tmp_path / "bad.mcap"
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start(profile="", library=LIB)
        sid = w.register_schema(SCHEMA_NAME, "ros2msg", SIGNAL_BLOCK_DEFINITION.encode())
        cid = w.register_channel("/gearcm/x", "cdr", sid, {"unit": "1", "sample_rate": "1.0", "n_samples": "3"})
        w.add_message(cid, 0, b"\x00\x01\x00\x00garbage", 0, 0)
        w.finish()
    with pytest.raises(DatasetFileError) as ei:
        read_recording(path)
    assert_file_error(ei, path, "malformed SignalBlock")


# ------------------------------------------------------------------ atomic writes


def test_failed_rename_leaves_nothing(tmp_path: Path, rec: Recording, monkeypatch) -> None:
    def fail(src, dst):
        raise OSError("disk on fire")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OSError, match="disk on fire"):
        write_recording(tmp_path / "r.mcap", rec, library=LIB)
    assert dir_listing(tmp_path) == []


def test_failure_mid_encoding_leaves_nothing(tmp_path: Path, rec: Recording) -> None:
    bad = Signal("zzz_bad", np.zeros(10), 1.0, "1")
    object.__setattr__(bad, "samples", np.zeros((10, 2)))  # invalid data slipped past validation
    broken = Recording(signals={**rec.signals, "zzz_bad": bad})
    with pytest.raises(ValueError, match="1-D"):
        write_recording(tmp_path / "r.mcap", broken, library=LIB, block_size=1000)
    assert dir_listing(tmp_path) == []


def test_failure_after_some_blocks_keeps_old_file(tmp_path: Path, rec: Recording, monkeypatch) -> None:
    path = tmp_path / "r.mcap"
    path.write_bytes(b"old contents")
    real = mcap_io.encode_signal_block
    calls = []

    def flaky(*args):
        calls.append(1)
        if len(calls) == 3:
            raise RuntimeError("encoder crashed")
        return real(*args)

    monkeypatch.setattr(mcap_io, "encode_signal_block", flaky)
    with pytest.raises(RuntimeError, match="encoder crashed"):
        write_recording(path, rec, library=LIB, block_size=100)
    assert len(calls) == 3
    assert path.read_bytes() == b"old contents"
    assert dir_listing(tmp_path) == ["r.mcap"]


def test_overwrite_replaces_existing(tmp_path: Path, rec: Recording) -> None:
    path = tmp_path / "r.mcap"
    path.write_bytes(b"old")
    write_recording(path, rec, library=LIB)
    assert read_recording(path) == rec
    assert dir_listing(tmp_path) == ["r.mcap"]


def test_atomic_write_helpers(tmp_path: Path, monkeypatch) -> None:
    atomic_write_bytes(tmp_path / "b.bin", b"\x00\x01")
    assert (tmp_path / "b.bin").read_bytes() == b"\x00\x01"
    atomic_write_text(tmp_path / "t.txt", "héllo\n")
    assert (tmp_path / "t.txt").read_bytes() == "héllo\n".encode()
    atomic_write_json(tmp_path / "j.json", {"b": [1, 2], "a": {"z": 1, "y": None}})
    text = (tmp_path / "j.json").read_text()
    assert text == '{\n  "a": {\n    "y": null,\n    "z": 1\n  },\n  "b": [\n    1,\n    2\n  ]\n}\n'
    assert dir_listing(tmp_path) == ["b.bin", "j.json", "t.txt"]
    # Rejected JSON leaves nothing; a failed replace leaves the old file and no temp file.
    with pytest.raises(ValueError):
        atomic_write_json(tmp_path / "nan.json", {"x": float("nan")})
    monkeypatch.setattr(os, "replace", lambda s, d: (_ for _ in ()).throw(OSError("no")))
    with pytest.raises(OSError):
        atomic_write_bytes(tmp_path / "b.bin", b"new")
    assert (tmp_path / "b.bin").read_bytes() == b"\x00\x01"
    assert dir_listing(tmp_path) == ["b.bin", "j.json", "t.txt"]


def test_file_permissions_follow_umask(tmp_path: Path, rec: Recording) -> None:
    old = os.umask(0o022)
    try:
        write_recording(tmp_path / "r.mcap", rec, library=LIB)
    finally:
        os.umask(old)
    assert (tmp_path / "r.mcap").stat().st_mode & 0o777 == 0o644


# ------------------------------------------------------------------ Signal validation


def test_signal_validation_and_immutability() -> None:
    src = np.arange(5, dtype=np.int32)
    s = Signal("a", src, 10, "1")
    assert s.samples.dtype == np.float64 and s.sample_rate == 10.0
    assert not s.samples.flags.writeable
    src[0] = 99
    assert s.samples[0] == 0.0  # a copy, not a view of the caller's array
    assert s.duration == 0.5 and s.topic == "/gearcm/a"
    with pytest.raises(ValueError):
        Signal("a", np.zeros((2, 2)), 1.0, "1")
    with pytest.raises(TypeError):
        Signal("a", np.zeros(2, dtype=complex), 1.0, "1")
    for rate in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError):
            Signal("a", np.zeros(2), rate, "1")
    with pytest.raises(ValueError):
        Signal("a", np.zeros(2), 1.0, "1", start_time=-1.0)
    for name in ("", "a/b", " a"):
        with pytest.raises(ValueError):
            Signal(name, np.zeros(2), 1.0, "1")
    with pytest.raises(ValueError):
        Recording(signals={"b": Signal("a", np.zeros(2), 1.0, "1")})
    with pytest.raises(TypeError):
        Recording(signals={}, metadata={"m": {"k": 1}})


# ------------------------------------------------------------------ independence


def test_module_is_generic() -> None:
    tree = ast.parse(Path(mcap_io.__file__).read_text())
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            imported.add((node.module or "").split(".")[0] if node.level == 0 else "<relative>")
    assert not imported & {"simulate", "features", "detect", "<relative>"}, imported
