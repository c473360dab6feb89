"""ROS 2 bags (MCAP), decoded with ``mcap_ros2``.

A ``sensor_msgs/msg/Imu`` topic gives one sample per message, ``linear_acceleration.<axis>``;
its rate from the header stamps (checked uniform) unless given. A
``std_msgs/msg/Float64MultiArray`` topic gives either one sample per message,
``data[element]`` (rate from the log times unless given), or, without ``element``, the
whole ``data`` array of each message as consecutive samples (the rate must then be given:
the messages carry no per-sample times). ROS 1 style type names (``sensor_msgs/Imu``) are
accepted. A given rate replaces the stamps.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gearcm.pipelines.errors import ConfigError, DataError
from gearcm.pipelines.formats.mcap import _wrap_errors, open_mcap_reader
from gearcm.pipelines.formats.recordings.options import SourceSignal
from gearcm.pipelines.formats.recordings.sampling import rate_from_times

__all__ = ["ARRAY_SCHEMA", "IMU_SCHEMA", "read_mcap_signal"]

IMU_SCHEMA = "sensor_msgs/msg/Imu"
ARRAY_SCHEMA = "std_msgs/msg/Float64MultiArray"


def _canonical_type(name: str) -> str:
    """'sensor_msgs/Imu' -> 'sensor_msgs/msg/Imu' (ROS 1 style names in ROS 2 bags)."""
    parts = name.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else name


def _choose_topic(path: Path, topics: dict[str, str], topic: str | None) -> str:
    """The topic to import from ``topics`` (topic -> canonical message type)."""
    listing = ", ".join(f"{t} ({k})" for t, k in sorted(topics.items())) or "(none)"
    supported = (IMU_SCHEMA, ARRAY_SCHEMA)
    if topic is not None:
        if topic not in topics:
            raise DataError(f"{path}: no topic {topic!r}; topics: {listing}")
        if topics[topic] not in supported:
            raise DataError(f"{path}: topic {topic!r} is {topics[topic]}; expected {IMU_SCHEMA} or {ARRAY_SCHEMA}")
        return topic
    candidates = [t for t, k in sorted(topics.items()) if k in supported]
    if not candidates:
        raise DataError(f"{path}: foreign MCAP: no {IMU_SCHEMA} or {ARRAY_SCHEMA} topic; topics: {listing}")
    if len(candidates) > 1:
        raise DataError(f"{path}: several signal topics ({', '.join(candidates)}); choose one with --topic")
    return candidates[0]


def _ros2_decoders() -> list | None:
    """The mcap reader decoder factories of ROS 2 messages; None without mcap-ros2-support."""
    try:
        from mcap_ros2.decoder import DecoderFactory
    except ImportError:
        return None
    return [DecoderFactory()]


def _decoded_messages(path: Path, reader, topic: str):
    """(log_time ns, decoded ROS 2 message) of ``topic``, in log-time order."""
    with _wrap_errors(path, "decoding ROS 2 messages"):
        return [
            (message.log_time, decoded) for _s, _c, message, decoded in reader.iter_decoded_messages(topics=[topic])
        ]


def _topic_types(path: Path, reader) -> dict[str, str]:
    """topic -> canonical message type, from the MCAP summary."""
    with _wrap_errors(path, "reading the summary"):
        summary = reader.get_summary()
    if summary is None:
        raise DataError(f"{path}: MCAP file without a summary section (unfinished recording; try `mcap recover`)")
    return {
        ch.topic: _canonical_type(summary.schemas[ch.schema_id].name)
        if ch.schema_id in summary.schemas
        else "(no schema)"
        for ch in summary.channels.values()
    }


def _imu_signal(
    path: Path, topic: str, messages: list, axis: str | None, element: int | None, sample_rate: float | None
) -> SourceSignal:
    if axis is None:
        raise ConfigError(
            f"{path}: topic {topic!r} is {IMU_SCHEMA}; choose its linear_acceleration axis with --axis x, y or z"
        )
    values = np.array([getattr(m.linear_acceleration, axis) for _t, m in messages], dtype=np.float64)
    facts = {"topic": topic, "message_type": IMU_SCHEMA, "axis": axis}
    if sample_rate is not None:
        return SourceSignal(values, float(sample_rate), {**facts, "sample_rate_source": "given"})
    stamps = np.array(
        [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for _t, m in messages], dtype=np.int64
    )
    rate = rate_from_times(
        (stamps - stamps[0]) * 1e-9 if stamps.size else stamps, f"{path}: topic {topic!r} header stamps"
    )
    return SourceSignal(
        values, rate, {**facts, "sample_rate_source": "header stamps", "first_stamp_ns": str(int(stamps[0]))}
    )


def _array_signal(
    path: Path, topic: str, messages: list, axis: str | None, element: int | None, sample_rate: float | None
) -> SourceSignal:
    facts = {"topic": topic, "message_type": ARRAY_SCHEMA}
    if element is None:
        if sample_rate is None:
            raise ConfigError(
                f"{path}: topic {topic!r}: with the whole data array of each message as consecutive samples, "
                "the messages carry no per-sample times; give --sample-rate HZ (or a sample_rate_hz index "
                "column), or take one element per message with --index N"
            )
        parts = [np.asarray(m.data, dtype=np.float64) for _t, m in messages]
        values = np.concatenate(parts) if parts else np.empty(0)
        return SourceSignal(values, float(sample_rate), {**facts, "element": "all", "sample_rate_source": "given"})
    short = [i for i, (_t, m) in enumerate(messages) if len(m.data) <= element]
    if short:
        i = short[0]
        raise DataError(
            f"{path}: topic {topic!r}: message {i} has {len(messages[i][1].data)} data elements; --index {element} is out of range"
        )
    values = np.array([m.data[element] for _t, m in messages], dtype=np.float64)
    facts.update(element=str(element))
    if sample_rate is not None:
        return SourceSignal(values, float(sample_rate), {**facts, "sample_rate_source": "given"})
    log_times = np.array([t for t, _m in messages], dtype=np.int64)
    rate = rate_from_times(
        (log_times - log_times[0]) * 1e-9 if log_times.size else log_times, f"{path}: topic {topic!r} log times"
    )
    return SourceSignal(values, rate, {**facts, "sample_rate_source": "log times"})


def read_mcap_signal(
    path: str | Path,
    *,
    topic: str | None = None,
    axis: str | None = None,
    element: int | None = None,
    sample_rate: float | None = None,
) -> SourceSignal:
    """Read one signal from a ROS 2 MCAP bag (an Imu or Float64MultiArray topic).

    Parameters
    ----------
    path : str or Path
        The MCAP file.
    topic : str, optional
        The topic; default: the bag's only Imu / Float64MultiArray topic.
    axis : str, optional
        ``linear_acceleration`` axis ``x``, ``y`` or ``z`` of an Imu topic; required for one.
    element : int, optional
        ``data[element]`` of each Float64MultiArray message; None: the whole array of
        each message as consecutive samples.
    sample_rate : float, optional
        Hz; replaces the header stamps or log times; required for whole arrays.

    Returns
    -------
    SourceSignal
        Samples (n,), the rate, and the topic, message type and rate source as facts.

    Raises
    ------
    ConfigError
        When a choice the topic needs (``axis``, ``sample_rate``) is missing, or
        mcap-ros2-support is not installed.
    DataError
        When the file is not a readable MCAP bag, the topic is missing, ambiguous, of
        another type or empty, ``element`` is out of range, or the stamps are not uniform.
    """
    path = Path(path)
    decoders = _ros2_decoders()
    with open_mcap_reader(path, decoder_factories=decoders or []) as reader:
        types = _topic_types(path, reader)
        chosen = _choose_topic(path, types, topic)
        kind = types[chosen]
        if decoders is None:
            raise ConfigError(
                "reading ROS 2 MCAP files needs the mcap-ros2-support package (pip install mcap-ros2-support)"
            )
        messages = _decoded_messages(path, reader, chosen)
    if not messages:
        raise DataError(f"{path}: topic {chosen!r} has no messages")
    build = _imu_signal if kind == IMU_SCHEMA else _array_signal
    return build(path, chosen, messages, axis, element, sample_rate)
