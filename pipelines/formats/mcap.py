"""Store one recording of uniformly sampled signals per MCAP file.

Each signal becomes one MCAP channel, topic ``/gearcm/<name>``, whose messages
are blocks of up to ``block_size`` samples encoded as CDR with the ROS 2 message
definition :data:`SIGNAL_BLOCK_DEFINITION` (schema ``gearcm/msg/SignalBlock``,
schema encoding ``ros2msg``), so that ROS 2-aware MCAP viewers (Foxglove,
Lichtblick, PlotJuggler, ``mcap cat --json``) can decode and plot the data.
CDR is serialized and parsed here with numpy/struct for speed.

Channel metadata (all strings; floats as ``repr`` so they round-trip exactly):
``unit``, ``sample_rate`` (Hz), ``n_samples``, ``start_time`` (s) and
``block_size``.  Message ``log_time`` = ``publish_time`` = ``stamp_ns`` of the
block, ``sequence`` = block index within the channel.

Files are written atomically and deterministically: the same recording and
``library`` string give a byte-identical file.  Everything that is wrong with a
file on reading is reported as :class:`DatasetFileError` naming the file.

This module is generic: it knows nothing of the simulation, features or
detectors.
"""

from __future__ import annotations

import hashlib
import io
import math
import os
import struct
import zlib
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import IO, Any

import numpy as np
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from gearcm.pipelines.common import atomic_output
from gearcm.pipelines.errors import DatasetFileError

__all__ = [
    "ATTACHMENT_TIME_NS",
    "CHUNK_SIZE",
    "DEFAULT_BLOCK_SIZE",
    "MESSAGE_ENCODING",
    "SCHEMA_ENCODING",
    "SCHEMA_NAME",
    "SIGNAL_BLOCK_DEFINITION",
    "TOPIC_PREFIX",
    "ChannelSummary",
    "Recording",
    "RecordingSummary",
    "Signal",
    "decode_signal_block",
    "describe_recording",
    "encode_signal_block",
    "open_mcap_reader",
    "read_recording",
    "write_recording",
]

PathLike = str | os.PathLike

SCHEMA_NAME = "gearcm/msg/SignalBlock"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
TOPIC_PREFIX = "/gearcm/"
SIGNAL_BLOCK_DEFINITION = (
    "# A block of uniformly sampled values of one signal.\n"
    "uint64 stamp_ns        # time of the first sample in the block, ns\n"
    "float64 sample_rate    # Hz\n"
    "uint64 first_sample    # index of the first sample in the recording\n"
    "string unit            # SI unit of the values\n"
    "float64[] samples      # the values\n"
)
DEFAULT_BLOCK_SIZE = 8192
CHUNK_SIZE = 1024 * 1024
ATTACHMENT_TIME_NS = 0  # log_time and create_time of attachments: deterministic

_MCAP_MAGIC = b"\x89MCAP0\r\n"
_CDR_LE_HEADER = b"\x00\x01\x00\x00"
_BLOCK_HEAD = struct.Struct("<QdQI")  # stamp_ns, sample_rate, first_sample, len(unit)+1
_U32 = struct.Struct("<I")
_MAX_U64 = 2**64 - 1
_MAX_U32 = 2**32 - 1
_CHANNEL_KEYS = ("unit", "sample_rate", "n_samples", "start_time", "block_size")


# --------------------------------------------------------------------------- data


def _check_name(name: object) -> str:
    if not isinstance(name, str) or not name:
        raise ValueError(f"signal name must be a non-empty string, got {name!r}")
    if name != name.strip() or any(c in name for c in "/\\\x00") or not name.isprintable():
        raise ValueError(
            f"signal name {name!r} must be printable, without slashes, NUL or "
            "surrounding whitespace (it becomes the topic /gearcm/<name>)"
        )
    return name


@dataclass(frozen=True, eq=False)
class Signal:
    """One uniformly sampled signal.

    ``samples`` is stored as a read-only 1-D float64 copy.  Equality compares
    name, unit, rate, start time and the sample bits exactly (NaN == NaN).
    """

    name: str  # e.g. "acceleration"; topic becomes f"/gearcm/{name}"
    samples: np.ndarray  # 1-D float64
    sample_rate: float  # Hz
    unit: str  # e.g. "m/s^2", "N m", "N/m", "rad", "1"
    start_time: float = 0.0  # s, of the first sample

    def __post_init__(self) -> None:
        _check_name(self.name)
        raw = np.asarray(self.samples)
        if raw.dtype.kind not in "iuf":
            raise TypeError(f"signal {self.name!r}: samples must be real numbers, got dtype {raw.dtype}")
        if raw.ndim != 1:
            raise ValueError(f"signal {self.name!r}: samples must be 1-D, got shape {raw.shape}")
        samples = np.array(raw, dtype=np.float64, copy=True)
        samples.setflags(write=False)
        object.__setattr__(self, "samples", samples)

        if isinstance(self.sample_rate, bool):
            raise TypeError(f"signal {self.name!r}: sample_rate must be a number")
        rate = float(self.sample_rate)
        if not (math.isfinite(rate) and rate > 0.0):
            raise ValueError(f"signal {self.name!r}: sample_rate must be finite and > 0 Hz, got {rate!r}")
        object.__setattr__(self, "sample_rate", rate)

        if isinstance(self.start_time, bool):
            raise TypeError(f"signal {self.name!r}: start_time must be a number")
        start = float(self.start_time)
        if not (math.isfinite(start) and start >= 0.0):
            raise ValueError(
                f"signal {self.name!r}: start_time must be finite and >= 0 s "
                f"(MCAP log times are unsigned), got {start!r}"
            )
        end_ns = (start + len(samples) / rate) * 1e9
        if end_ns >= _MAX_U64:
            raise ValueError(f"signal {self.name!r}: time span exceeds uint64 nanoseconds")
        object.__setattr__(self, "start_time", start)

        if not isinstance(self.unit, str) or "\x00" in self.unit:
            raise ValueError(f"signal {self.name!r}: unit must be a string without NUL")

    @property
    def topic(self) -> str:
        return TOPIC_PREFIX + self.name

    @property
    def n_samples(self) -> int:
        return int(self.samples.shape[0])

    @property
    def duration(self) -> float:
        """``n_samples / sample_rate`` in seconds."""
        return self.n_samples / self.sample_rate

    def times(self) -> np.ndarray:
        """Time of each sample, s."""
        return self.start_time + np.arange(self.n_samples) / self.sample_rate

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Signal):
            return NotImplemented
        return (
            self.name == other.name
            and self.unit == other.unit
            and self.sample_rate == other.sample_rate
            and self.start_time == other.start_time
            and self.samples.shape == other.samples.shape
            and self.samples.tobytes() == other.samples.tobytes()
        )

    __hash__ = None  # type: ignore[assignment]


@dataclass(frozen=True)
class Recording:
    """One recording: signals by name, MCAP metadata records, attachments."""

    signals: dict[str, Signal]
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: dict[str, tuple[str, bytes]] = field(default_factory=dict)  # name -> (media_type, data)

    def __post_init__(self) -> None:
        for key, sig in self.signals.items():
            if not isinstance(sig, Signal):
                raise TypeError(f"signals[{key!r}] is not a Signal")
            if key != sig.name:
                raise ValueError(f"signals key {key!r} differs from Signal.name {sig.name!r}")
        for name, mapping in self.metadata.items():
            if not isinstance(name, str) or not isinstance(mapping, Mapping):
                raise TypeError(f"metadata[{name!r}] must map a str name to a dict[str, str]")
            for k, v in mapping.items():
                if not isinstance(k, str) or not isinstance(v, str):
                    raise TypeError(
                        f"metadata[{name!r}][{k!r}]: keys and values must be str, "
                        f"got {type(k).__name__} -> {type(v).__name__}"
                    )
        for name, item in self.attachments.items():
            if (
                not isinstance(name, str)
                or not isinstance(item, tuple)
                or len(item) != 2
                or not isinstance(item[0], str)
                or not isinstance(item[1], (bytes, bytearray, memoryview))
            ):
                raise TypeError(f"attachments[{name!r}] must be a (media_type: str, data: bytes) tuple")


@dataclass(frozen=True)
class ChannelSummary:
    name: str
    topic: str
    unit: str
    sample_rate: float  # Hz
    n_samples: int
    duration: float  # s, n_samples / sample_rate
    n_blocks: int
    start_time: float = 0.0  # s
    block_size: int | None = None


@dataclass(frozen=True)
class RecordingSummary:
    path: str
    library: str
    profile: str
    channels: dict[str, ChannelSummary]
    metadata: dict[str, dict[str, str]]
    attachments: tuple[str, ...]  # names, in file order
    other_topics: tuple[str, ...] = ()  # non-gearcm topics in the file

    def to_dict(self) -> dict[str, Any]:
        return {
            "path": self.path,
            "library": self.library,
            "profile": self.profile,
            "channels": {n: vars(c).copy() for n, c in self.channels.items()},
            "metadata": {n: dict(m) for n, m in self.metadata.items()},
            "attachments": list(self.attachments),
            "other_topics": list(self.other_topics),
        }


# --------------------------------------------------------------------------- CDR


def _align(offset: int, n: int) -> int:
    return (offset + n - 1) & ~(n - 1)


def _stamp_ns(start_time: float, first_sample: int, sample_rate: float) -> int:
    return int(round((start_time + first_sample / sample_rate) * 1e9))


def encode_signal_block(stamp_ns: int, sample_rate: float, first_sample: int, unit: str, samples: np.ndarray) -> bytes:
    """Serialize one ``gearcm/msg/SignalBlock`` as little-endian CDR (with header)."""
    unit_b = unit.encode("utf-8") + b"\x00"
    values = np.ascontiguousarray(samples, dtype="<f8")
    if values.ndim != 1:
        raise ValueError(f"block samples must be 1-D, got shape {values.shape}")
    if len(values) > _MAX_U32:
        raise ValueError("block too long for a CDR sequence")
    # Offsets below are relative to the start of the payload (after the 4-byte header).
    pos = _BLOCK_HEAD.size + len(unit_b)
    pad4 = _align(pos, 4) - pos
    pos += pad4 + 4
    pad8 = (_align(pos, 8) - pos) if len(values) else 0
    return b"".join(
        (
            _CDR_LE_HEADER,
            _BLOCK_HEAD.pack(stamp_ns, sample_rate, first_sample, len(unit_b)),
            unit_b,
            b"\x00" * pad4,
            _U32.pack(len(values)),
            b"\x00" * pad8,
            values.tobytes(),
        )
    )


def decode_signal_block(data: bytes) -> tuple[int, float, int, str, np.ndarray]:
    """Parse one CDR ``gearcm/msg/SignalBlock``.

    Returns ``(stamp_ns, sample_rate, first_sample, unit, samples)``; ``samples``
    is a read-only float64 view into ``data``.  Raises ``ValueError`` on
    malformed input.
    """
    view = memoryview(data)
    n = len(view)
    if n < 4 + _BLOCK_HEAD.size:
        raise ValueError(f"block of {n} bytes is too short for a SignalBlock")
    if bytes(view[:2]) != _CDR_LE_HEADER[:2]:
        raise ValueError(
            f"unsupported CDR encapsulation {bytes(view[:4]).hex(' ')} (expected little-endian CDR 00 01 00 00)"
        )
    stamp_ns, sample_rate, first_sample, unit_len = _BLOCK_HEAD.unpack_from(view, 4)
    pos = _BLOCK_HEAD.size  # relative to the payload
    if pos + unit_len > n - 4:
        raise ValueError(f"unit string length {unit_len} runs past the end of the block")
    if unit_len == 0:
        unit = ""
    else:
        raw = view[4 + pos : 4 + pos + unit_len]
        if raw[-1] != 0:
            raise ValueError("unit string is not NUL-terminated")
        try:
            unit = bytes(raw[:-1]).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise ValueError(f"unit string is not UTF-8: {exc}") from None
    pos = _align(pos + unit_len, 4)
    if pos + 4 > n - 4:
        raise ValueError("block ends before the samples sequence length")
    (count,) = _U32.unpack_from(view, 4 + pos)
    pos += 4
    if count:
        pos = _align(pos, 8)
    end = pos + 8 * count
    if end > n - 4:
        raise ValueError(f"samples sequence of {count} values needs {end + 4} bytes, block has {n}")
    if n - 4 - end > 7:
        raise ValueError(f"{n - 4 - end} unexpected trailing bytes after the samples")
    samples = np.frombuffer(view, dtype="<f8", count=count, offset=4 + pos)
    return stamp_ns, sample_rate, first_sample, unit, samples


class _HashingStream:
    """Write-only stream wrapper that hashes what passes through (Writer needs write/tell)."""

    def __init__(self, fh: IO[bytes]):
        self._fh = fh
        self._hash = hashlib.sha256()

    def write(self, data: bytes) -> int:
        self._hash.update(data)
        return self._fh.write(data)

    def tell(self) -> int:
        return self._fh.tell()

    def flush(self) -> None:
        self._fh.flush()

    def hexdigest(self) -> str:
        return self._hash.hexdigest()


# --------------------------------------------------------------------------- writing


def write_recording(
    path: PathLike,
    recording: Recording,
    *,
    library: str,
    block_size: int = DEFAULT_BLOCK_SIZE,
) -> str:
    """Write ``recording`` to the MCAP file ``path`` atomically.

    ``library`` goes into the MCAP header verbatim (pin it, e.g.
    ``"gearcm/0.1.0"``, so rebuilds are byte-identical).  Signals are written
    sorted by name as channels, their blocks interleaved in time order;
    metadata records sorted by name (keys sorted), attachments sorted by name
    with ``log_time = create_time = 0``.  Returns the SHA-256 hex digest of
    the file written.
    """
    if not isinstance(recording, Recording):
        raise TypeError("recording must be a Recording")
    if not isinstance(library, str):
        raise TypeError("library must be a str")
    if isinstance(block_size, bool) or not isinstance(block_size, int) or block_size < 1:
        raise ValueError(f"block_size must be a positive int, got {block_size!r}")
    if block_size > _MAX_U32:
        raise ValueError("block_size too large for a CDR sequence")

    signals = [recording.signals[k] for k in sorted(recording.signals)]
    # Block plan: (stamp_ns, channel order, block index, first_sample) -> time order.
    plan: list[tuple[int, int, int, int]] = []
    for order, sig in enumerate(signals):
        for block, first in enumerate(range(0, sig.n_samples, block_size)):
            plan.append((_stamp_ns(sig.start_time, first, sig.sample_rate), order, block, first))
    plan.sort()

    with atomic_output(path) as fh:
        stream = _HashingStream(fh)
        writer = Writer(stream, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
        writer.start(profile="", library=library)
        schema_id = writer.register_schema(
            name=SCHEMA_NAME,
            encoding=SCHEMA_ENCODING,
            data=SIGNAL_BLOCK_DEFINITION.encode("utf-8"),
        )
        channel_ids = []
        for sig in signals:
            channel_ids.append(
                writer.register_channel(
                    topic=sig.topic,
                    message_encoding=MESSAGE_ENCODING,
                    schema_id=schema_id,
                    metadata={
                        "block_size": str(block_size),
                        "n_samples": str(sig.n_samples),
                        "sample_rate": repr(sig.sample_rate),
                        "start_time": repr(sig.start_time),
                        "unit": sig.unit,
                    },
                )
            )
        for stamp, order, block, first in plan:
            sig = signals[order]
            data = encode_signal_block(stamp, sig.sample_rate, first, sig.unit, sig.samples[first : first + block_size])
            writer.add_message(
                channel_id=channel_ids[order],
                log_time=stamp,
                data=data,
                publish_time=stamp,
                sequence=block,
            )
        for name in sorted(recording.metadata):
            mapping = recording.metadata[name]
            writer.add_metadata(name, {k: mapping[k] for k in sorted(mapping)})
        for name in sorted(recording.attachments):
            media_type, blob = recording.attachments[name]
            writer.add_attachment(
                create_time=ATTACHMENT_TIME_NS,
                log_time=ATTACHMENT_TIME_NS,
                name=name,
                media_type=media_type,
                data=bytes(blob),
            )
        writer.finish()
        digest = stream.hexdigest()
    return digest


# --------------------------------------------------------------------------- reading


def _open_checked(path: PathLike) -> IO[bytes]:
    """Open ``path`` for reading and check both MCAP magics; raise DatasetFileError."""
    p = os.fspath(path)
    try:
        fh = open(p, "rb")
    except FileNotFoundError:
        raise DatasetFileError(p, "file not found") from None
    except IsADirectoryError:
        raise DatasetFileError(p, "is a directory, not an MCAP file") from None
    except OSError as exc:
        raise DatasetFileError(p, f"cannot open file: {exc.strerror or exc}") from None
    try:
        try:
            size = os.fstat(fh.fileno()).st_size
            head = fh.read(len(_MCAP_MAGIC))
            if head != _MCAP_MAGIC:
                if size == 0:
                    raise DatasetFileError(p, "not an MCAP file: the file is empty")
                raise DatasetFileError(p, f"not an MCAP file: bad magic bytes {head[:8]!r} (expected {_MCAP_MAGIC!r})")
            tail = b""
            if size >= 2 * len(_MCAP_MAGIC):
                fh.seek(-len(_MCAP_MAGIC), io.SEEK_END)
                tail = fh.read(len(_MCAP_MAGIC))
            if tail != _MCAP_MAGIC:
                raise DatasetFileError(
                    p,
                    f"truncated or incomplete MCAP file ({size} bytes): no closing magic, "
                    "so the writer did not finish (interrupted write or cut file)",
                )
            fh.seek(0)
        except OSError as exc:
            raise DatasetFileError(p, f"cannot read file: {exc.strerror or exc}") from None
    except BaseException:
        fh.close()
        raise
    return fh


class _BoundedReader:
    """A read-only view of an open file whose reads never ask for more than the file holds.

    A corrupt record length (e.g. a chunk claiming 2**60 bytes) then gives a short read,
    which the mcap reader reports as a truncated record, instead of an attempt to allocate
    that much memory.
    """

    def __init__(self, fh: IO[bytes]):
        self._fh = fh
        self._size = os.fstat(fh.fileno()).st_size

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def seek(self, offset: int, whence: int = io.SEEK_SET) -> int:
        return self._fh.seek(offset, whence)

    def tell(self) -> int:
        return self._fh.tell()

    def read(self, size: int | None = -1) -> bytes:
        left = max(0, self._size - self._fh.tell())
        if size is None or size < 0 or size > left:
            size = left
        return self._fh.read(size)

    def readinto(self, buffer) -> int:
        data = self.read(len(buffer))
        buffer[: len(data)] = data
        return len(data)

    def __getattr__(self, name: str):  # anything else (fileno, closed, ...) is the file's
        return getattr(self._fh, name)


@contextmanager
def open_mcap_reader(path: PathLike, **options: Any) -> Iterator[Any]:
    """An mcap reader (``make_reader(..., **options)``) of the MCAP file ``path``, for a ``with``.

    The file's magics are checked first, and the reader's reads are bounded by the file
    size (a corrupt record length gives a truncated-record error, not a huge allocation).
    The reader's own errors are not translated: wrap its use in ``_wrap_errors``. Raises
    DatasetFileError when the file cannot be opened or is not a finished MCAP file.
    """
    with _open_checked(path) as fh:
        yield make_reader(_BoundedReader(fh), **options)


@contextmanager
def _wrap_errors(path: PathLike, what: str) -> Iterator[None]:
    try:
        yield
    except DatasetFileError:
        raise
    except MemoryError:
        raise DatasetFileError(
            path,
            f"not enough memory while {what}: a corrupt length field, or a recording too large for this machine",
        ) from None
    except Exception as exc:  # mcap, struct, zstandard, zlib, unicode, ... errors
        raise DatasetFileError(path, f"corrupt MCAP file while {what}: {type(exc).__name__}: {exc}") from exc


@dataclass(frozen=True)
class _ChannelInfo:
    id: int
    name: str
    topic: str
    unit: str
    sample_rate: float
    n_samples: int
    start_time: float
    block_size: int | None


def _gearcm_channels(path: str, summary: Any) -> tuple[dict[str, _ChannelInfo], tuple[str, ...]]:
    """Validate the summary's channels; return gearcm channels by name and other topics."""
    if summary is None:
        raise DatasetFileError(path, "MCAP file has no summary section (writer did not finish)")
    channels: dict[str, _ChannelInfo] = {}
    others: list[str] = []
    for cid in sorted(summary.channels):
        ch = summary.channels[cid]
        schema = summary.schemas.get(ch.schema_id) if ch.schema_id else None
        if schema is None or schema.name != SCHEMA_NAME:
            others.append(ch.topic)
            continue
        where = f"channel {ch.topic!r}"
        if schema.encoding != SCHEMA_ENCODING or ch.message_encoding != MESSAGE_ENCODING:
            raise DatasetFileError(
                path,
                f"{where}: schema {SCHEMA_NAME} must use schema encoding "
                f"{SCHEMA_ENCODING!r} and message encoding {MESSAGE_ENCODING!r}, got "
                f"{schema.encoding!r} / {ch.message_encoding!r}",
            )
        if not ch.topic.startswith(TOPIC_PREFIX) or len(ch.topic) == len(TOPIC_PREFIX):
            raise DatasetFileError(path, f"{where}: topic must be {TOPIC_PREFIX}<name>")
        name = ch.topic[len(TOPIC_PREFIX) :]
        if name in channels:
            raise DatasetFileError(path, f"{where}: topic appears on more than one channel")
        md = ch.metadata
        missing = [k for k in ("unit", "sample_rate", "n_samples") if k not in md]
        if missing:
            raise DatasetFileError(path, f"{where}: channel metadata lacks {', '.join(missing)}")
        try:
            rate = float(md["sample_rate"])
            n = int(md["n_samples"])
            start = float(md.get("start_time", "0.0"))
            bsize = int(md["block_size"]) if "block_size" in md else None
        except ValueError as exc:
            raise DatasetFileError(path, f"{where}: bad channel metadata: {exc}") from None
        if not (math.isfinite(rate) and rate > 0) or n < 0 or not (math.isfinite(start) and start >= 0):
            raise DatasetFileError(
                path,
                f"{where}: bad channel metadata sample_rate={md['sample_rate']!r} "
                f"n_samples={md['n_samples']!r} start_time={md.get('start_time')!r}",
            )
        if bsize is not None and bsize < 1:
            raise DatasetFileError(path, f"{where}: bad channel metadata block_size={bsize}")
        channels[name] = _ChannelInfo(cid, name, ch.topic, md["unit"], rate, n, start, bsize)
    if not channels:
        found = ", ".join(sorted(others)) if others else "(none)"
        raise DatasetFileError(path, f"foreign MCAP: no gearcm channels (schema {SCHEMA_NAME}); found topics: {found}")
    return channels, tuple(sorted(others))


def _read_attachments(path: str, fh: IO[bytes], reader: Any, summary: Any) -> dict[str, tuple[str, bytes]]:
    out: dict[str, tuple[str, bytes]] = {}
    for att in reader.iter_attachments():
        if att.name in out:
            raise DatasetFileError(path, f"duplicate attachment name {att.name!r}")
        out[att.name] = (att.media_type, bytes(att.data))
    # The mcap reader does not check attachment CRCs; do it from the raw records.
    for idx in summary.attachment_indexes:
        fh.seek(idx.offset)
        raw = fh.read(idx.length)
        if len(raw) != idx.length or len(raw) < 13:
            raise DatasetFileError(path, f"attachment {idx.name!r} runs past the end of the file")
        (stored,) = _U32.unpack_from(raw, len(raw) - 4)
        if stored != 0 and stored != zlib.crc32(raw[9:-4]):
            raise DatasetFileError(path, f"attachment {idx.name!r} fails its CRC check (corrupt)")
    return out


def _read_metadata(path: str, reader: Any) -> dict[str, dict[str, str]]:
    out: dict[str, dict[str, str]] = {}
    for md in reader.iter_metadata():
        if md.name in out:
            raise DatasetFileError(path, f"duplicate metadata record name {md.name!r}")
        out[md.name] = dict(md.metadata)
    return out


def read_recording(path: PathLike, signals: list[str] | None = None) -> Recording:
    """Read a recording written by :func:`write_recording`.

    ``signals`` restricts which signals are decoded (others are not
    decompressed where they live in separate chunks).  Metadata and
    attachments are always read.  Every problem with the file raises
    :class:`DatasetFileError`.
    """
    p = os.fspath(path)
    if isinstance(signals, str):
        raise TypeError("signals must be a list of names, not a str")
    with _open_checked(p) as fh:
        with _wrap_errors(p, "reading the summary"):
            reader = make_reader(_BoundedReader(fh), validate_crcs=True)
            summary = reader.get_summary()
        channels, _ = _gearcm_channels(p, summary)

        if signals is None:
            wanted = list(channels)
        else:
            wanted = list(dict.fromkeys(signals))
            absent = [s for s in wanted if s not in channels]
            if absent:
                raise DatasetFileError(
                    p,
                    f"signal(s) {', '.join(map(repr, absent))} not in the recording; "
                    f"available: {', '.join(sorted(channels))}",
                )
        by_id = {channels[n].id: channels[n] for n in wanted}
        blocks: dict[int, list[np.ndarray]] = {cid: [] for cid in by_id}
        next_first: dict[int, int] = {cid: 0 for cid in by_id}

        with _wrap_errors(p, "reading messages"):
            messages = reader.iter_messages(topics=[channels[n].topic for n in wanted], log_time_order=False)
            for _schema, channel, message in messages:
                info = by_id.get(channel.id)
                if info is None:
                    continue
                index = len(blocks[channel.id])
                where = f"signal {info.name!r} block {index} (sequence {message.sequence})"
                try:
                    stamp, rate, first, unit, values = decode_signal_block(message.data)
                except ValueError as exc:
                    raise DatasetFileError(p, f"{where}: malformed SignalBlock: {exc}") from None
                expected = next_first[channel.id]
                if first != expected:
                    kind = "gap" if first > expected else "overlap or out-of-order block"
                    raise DatasetFileError(
                        p,
                        f"{where}: first_sample={first}, expected {expected} ({kind}); "
                        "blocks must be contiguous and in order",
                    )
                if rate != info.sample_rate:
                    raise DatasetFileError(
                        p, f"{where}: sample_rate {rate!r} differs from the channel's {info.sample_rate!r}"
                    )
                if unit != info.unit:
                    raise DatasetFileError(p, f"{where}: unit {unit!r} differs from the channel's {info.unit!r}")
                want_ns = _stamp_ns(info.start_time, first, rate)
                if abs(stamp - want_ns) > max(1.0, 0.5e9 / rate):
                    raise DatasetFileError(
                        p, f"{where}: stamp_ns {stamp} inconsistent with start_time and rate (expected {want_ns})"
                    )
                blocks[channel.id].append(values)
                next_first[channel.id] = first + len(values)

        out: dict[str, Signal] = {}
        for name in wanted:
            info = channels[name]
            got = next_first[info.id]
            if got != info.n_samples:
                raise DatasetFileError(
                    p,
                    f"signal {name!r}: {got} samples in blocks, channel metadata says "
                    f"{info.n_samples} (missing or extra blocks)",
                )
            parts = blocks[info.id]
            samples = np.concatenate(parts) if parts else np.empty(0, dtype=np.float64)
            out[name] = Signal(
                name=name,
                samples=samples,
                sample_rate=info.sample_rate,
                unit=info.unit,
                start_time=info.start_time,
            )

        with _wrap_errors(p, "reading metadata and attachments"):
            metadata = _read_metadata(p, reader)
            attachments = _read_attachments(p, fh, reader, summary)
    return Recording(signals=out, metadata=metadata, attachments=attachments)


def describe_recording(path: PathLike) -> RecordingSummary:
    """Summarize a recording from its MCAP summary section, without decoding samples.

    Block counts come from the summary statistics; sample counts from the
    channel metadata.  Only if either is missing are the messages read.
    """
    p = os.fspath(path)
    with _open_checked(p) as fh:
        with _wrap_errors(p, "reading the summary"):
            reader = make_reader(_BoundedReader(fh), validate_crcs=True)
            header = reader.get_header()
            summary = reader.get_summary()
        channels, others = _gearcm_channels(p, summary)
        stats = summary.statistics
        counts: dict[int, int] | None = dict(stats.channel_message_counts) if stats is not None else None
        if counts is None:
            counts = {info.id: 0 for info in channels.values()}
            with _wrap_errors(p, "counting messages"):
                for _s, channel, _m in reader.iter_messages(
                    topics=[c.topic for c in channels.values()], log_time_order=False
                ):
                    counts[channel.id] = counts.get(channel.id, 0) + 1
        out = {}
        for name, info in channels.items():
            out[name] = ChannelSummary(
                name=name,
                topic=info.topic,
                unit=info.unit,
                sample_rate=info.sample_rate,
                n_samples=info.n_samples,
                duration=info.n_samples / info.sample_rate,
                n_blocks=int(counts.get(info.id, 0)),
                start_time=info.start_time,
                block_size=info.block_size,
            )
        with _wrap_errors(p, "reading metadata"):
            metadata = _read_metadata(p, reader)
        names = tuple(idx.name for idx in summary.attachment_indexes)
    return RecordingSummary(
        path=p,
        library=header.library,
        profile=header.profile,
        channels=out,
        metadata=metadata,
        attachments=names,
        other_topics=others,
    )
