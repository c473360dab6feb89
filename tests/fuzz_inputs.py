"""Bad inputs built for real, shared by test_bad_input.py, test_fuzz.py and bench/fuzz.py.

Everything here writes real files: a tiny simulated dataset (through the simulate stage),
recordings re-written with gearcm.pipelines.formats.mcap with one thing wrong, MCAP files written with the plain
``mcap`` writer, CSV files, TOML configs. Nothing is monkeypatched.
"""

from __future__ import annotations

import json
import math
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
from typer.testing import CliRunner

from gearcm.pipelines.cli import app
from gearcm.pipelines.common import sha256_file
from gearcm.pipelines.formats.mcap import (
    MESSAGE_ENCODING,
    SCHEMA_ENCODING,
    SCHEMA_NAME,
    SIGNAL_BLOCK_DEFINITION,
    Recording,
    Signal,
    encode_signal_block,
    read_recording,
    write_recording,
)

# Two recordings (healthy, cracked) of 1,385 samples at 40 kHz; windows of 396 + 400 samples.
TINY_CONFIG = """\
[run]
name = "bad-input"
seed = 5

[simulate]
revolutions = 8
transient_revolutions = 1

[simulate.scenarios]
severities_percent = [16.0]
wind = ["steady"]

[simulate.scenarios.internal_settings]
first = [0.01, 0.004, 0.002]

[simulate.sensor]
sample_rate = 40000.0

[features]
methods = ["wavelet", "fourier", "tsa"]

[features.windows]
delay_revolutions = 2
extra_samples = 400
levels = 4
overlap = 0.5

[detect]
n_boot = 20
"""

HEALTHY = "first-sev16-steady-r0-healthy.mcap"
CRACKED = "first-sev16-steady-r0-cracked.mcap"
LIBRARY = "gearcm-tests"


# --------------------------------------------------------------------------- the CLI


def run_cli(*args) -> tuple[int, str, BaseException | None]:
    """Run ``gearcm ARGS`` in-process: (exit code, stdout + stderr, unexpected exception).

    The third item is an exception that escaped the command (a crash) or None; a clean exit,
    including a typer.Exit/SystemExit with an error code, gives None.
    """
    result = CliRunner().invoke(app, [str(a) for a in args])
    text = result.output
    try:
        if result.stderr and result.stderr not in text:
            text += result.stderr
    except ValueError:  # stderr not captured separately
        pass
    crash = result.exception if not isinstance(result.exception, SystemExit) else None
    return result.exit_code, text, crash


# --------------------------------------------------------------------------- datasets


def make_dataset(root: Path) -> tuple[Path, Path]:
    """Write TINY_CONFIG to root/run.toml and simulate it into root/dataset."""
    from gearcm.pipelines.config import load_config
    from gearcm.pipelines.stages.simulate import simulate_dataset

    root.mkdir(parents=True, exist_ok=True)
    config = root / "run.toml"
    config.write_text(TINY_CONFIG)
    cfg, raw = load_config(config)
    simulate_dataset(cfg, raw, root / "dataset", jobs=1)
    return config, root / "dataset"


def copy_dataset(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def refresh_manifest(dataset: Path) -> None:
    """Re-hash every recording into the manifest (so the file's own content is what is tested)."""
    path = dataset / "manifest.json"
    manifest = json.loads(path.read_text())
    for entry in manifest["recordings"]:
        entry["sha256"] = sha256_file(dataset / entry["file"])
    path.write_text(json.dumps(manifest, indent=2, sort_keys=True))


def rewrite_recording(
    path: Path,
    *,
    signals: Callable[[dict[str, Signal]], dict[str, Signal]] | None = None,
    metadata: Callable[[dict[str, dict[str, str]]], dict[str, dict[str, str]]] | None = None,
) -> None:
    """Re-write a recording in place with gearcm.pipelines.formats.mcap after changing its signals or metadata."""
    rec = read_recording(path)
    new_signals = signals(dict(rec.signals)) if signals else rec.signals
    new_metadata = metadata({k: dict(v) for k, v in rec.metadata.items()}) if metadata else rec.metadata
    write_recording(path, Recording(new_signals, new_metadata, rec.attachments), library=LIBRARY)


def with_samples(name: str, make: Callable[[np.ndarray], np.ndarray]):
    """A ``signals`` changer for rewrite_recording: replace the samples of one channel."""

    def change(sigs: dict[str, Signal]) -> dict[str, Signal]:
        old = sigs[name]
        sigs[name] = Signal(name, make(np.array(old.samples)), old.sample_rate, old.unit, old.start_time)
        return sigs

    return change


def cut_all(n: int):
    """A ``signals`` changer keeping the first n samples of every channel."""

    def change(sigs: dict[str, Signal]) -> dict[str, Signal]:
        return {k: Signal(k, s.samples[:n], s.sample_rate, s.unit, s.start_time) for k, s in sigs.items()}

    return change


def bad_dataset(src: Path, dst: Path, **changes) -> Path:
    """A copy of the dataset whose recordings are re-written with ``changes`` (rewrite_recording)."""
    copy_dataset(src, dst)
    for mcap in sorted(dst.glob("*.mcap")):
        rewrite_recording(mcap, **changes)
    refresh_manifest(dst)
    return dst


# --------------------------------------------------------------------------- MCAP files


def truncated(data: bytes, keep: int) -> bytes:
    return data[:keep]


def flipped(data: bytes, positions) -> bytes:
    blob = bytearray(data)
    for p in positions:
        blob[p % len(blob)] ^= 0xFF
    return bytes(blob)


def write_foreign_mcap(path: Path) -> Path:
    """An MCAP file of another program: JSON messages on /imu and /odom, no gearcm channel."""
    from mcap.writer import Writer

    with open(path, "wb") as fh:
        writer = Writer(fh)
        writer.start(profile="", library="someone-else")
        schema = writer.register_schema("sensor_msgs/Imu", "jsonschema", b'{"type": "object"}')
        for topic in ("/imu", "/odom"):
            channel = writer.register_channel(topic, "json", schema)
            for t in range(3):
                writer.add_message(channel, t * 1000, json.dumps({"x": t}).encode(), t * 1000)
        writer.finish()
    return path


def write_signal_mcap(
    path: Path,
    samples: np.ndarray,
    *,
    channel_metadata: dict[str, str],
    block_rate: float,
    name: str = "acceleration",
    unit: str = "m/s^2",
) -> Path:
    """A gearcm-schema MCAP with hand-written channel metadata (to leave fields out or lie)."""
    from mcap.writer import Writer

    with open(path, "wb") as fh:
        writer = Writer(fh)
        writer.start(profile="", library=LIBRARY)
        schema = writer.register_schema(SCHEMA_NAME, SCHEMA_ENCODING, SIGNAL_BLOCK_DEFINITION.encode())
        channel = writer.register_channel("/gearcm/" + name, MESSAGE_ENCODING, schema, metadata=channel_metadata)
        writer.add_message(channel, 0, encode_signal_block(0, block_rate, 0, unit, samples), 0, sequence=0)
        writer.finish()
    return path


# --------------------------------------------------------------------------- CSV and TOML text


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value if v is not None) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {_toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(f"no TOML for {type(value).__name__}")


def to_toml(mapping: dict) -> str:
    """A TOML document of a mapping: scalars and inline arrays, one [table] per nested dict.
    None (which TOML cannot hold) leaves the key out."""
    lines: list[str] = []

    def table(prefix: list[str], values: dict) -> None:
        values = {k: v for k, v in values.items() if v is not None}
        scalars = {k: v for k, v in values.items() if not isinstance(v, dict)}
        tables = {k: v for k, v in values.items() if isinstance(v, dict)}
        if prefix and (scalars or not tables):
            lines.append("[" + ".".join(json.dumps(p) for p in prefix) + "]")
        for k, v in scalars.items():
            lines.append(f"{json.dumps(str(k))} = {_toml_value(v)}")
        for k, v in tables.items():
            table([*prefix, str(k)], v)

    table([], mapping)
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- fuzz targets
#
# Each target is (strategy, check). ``check(example, workdir)`` returns "accepted" when the
# code under test succeeded (and its result meets the target's invariants), "refused" when
# it raised one of the project's errors naming the file; anything else raises Unexpected. tests/test_fuzz.py runs each
# target a little under pytest; bench/fuzz.py runs them long and counts.


class Unexpected(AssertionError):
    """The code under test raised something other than the project's errors, or returned junk."""


def _unexpected(what: str, error: BaseException | None = None) -> Unexpected:
    if error is None:
        return Unexpected(what)
    return Unexpected(f"{what}: {type(error).__name__}: {error}")


def _st():
    from hypothesis import strategies as st

    return st


def _field_kinds(annotation) -> list:
    """Model classes, Literal choices and plain types an annotation allows."""
    import types
    import typing

    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        return [k for arg in typing.get_args(annotation) for k in _field_kinds(arg)]
    if origin is typing.Literal:
        return [("literal", typing.get_args(annotation))]
    if origin in (list, dict):
        return [(origin, typing.get_args(annotation))]
    return [annotation]


def _scalar(kind):
    st = _st()
    if kind is float:
        return st.one_of(
            st.floats(allow_nan=True, allow_infinity=True),
            st.floats(min_value=-2.0, max_value=200.0),
            st.sampled_from([0.0, -0.0, 1e-300, 1e300, -1.0, 0.5, 1.0, 15.0, 99.9, 100.0]),
        )
    if kind is int:
        return st.one_of(st.integers(-3, 20), st.integers(-(2**63), 2**63 - 1))
    if kind is str:
        return st.one_of(st.text(max_size=12), st.sampled_from(["", "db8", "acceleration", "kaimal", "a+b", "all"]))
    if kind is bool:
        return st.booleans()
    return st.none()


def _mistyped():
    st = _st()
    return st.one_of(
        st.booleans(),
        st.integers(-5, 5),
        st.floats(allow_nan=True),
        st.text(max_size=6),
        st.lists(st.integers(-2, 2), max_size=3),
        st.dictionaries(st.text(max_size=4), st.integers(), max_size=2),
    )


def _value_for(annotation, depth: int):
    from pydantic import BaseModel

    st = _st()
    options = []
    for kind in _field_kinds(annotation):
        if isinstance(kind, type) and issubclass(kind, BaseModel):
            options.append(section_strategy(kind, depth + 1))
        elif isinstance(kind, tuple) and kind[0] == "literal":
            options.append(st.sampled_from(list(kind[1])))
        elif isinstance(kind, tuple) and kind[0] is list:
            item = kind[1][0] if kind[1] else float
            inner = _field_kinds(item)
            if inner and isinstance(inner[0], tuple) and inner[0][0] == "literal":
                options.append(st.lists(st.sampled_from(list(inner[0][1])), max_size=4))
            else:
                options.append(st.lists(_scalar(inner[0] if inner else float), max_size=4))
        elif isinstance(kind, tuple) and kind[0] is dict:
            options.append(st.dictionaries(st.text(max_size=6), st.lists(_scalar(float), max_size=4), max_size=3))
        else:
            options.append(_scalar(kind))
    return st.one_of(*options, _mistyped()) if options else _mistyped()


def section_strategy(model, depth: int = 0):
    """Mappings of some of ``model``'s real fields (recursively) with random, often wrong values,
    and now and then a misspelt field."""
    st = _st()
    fields = model.model_fields
    known = st.fixed_dictionaries({}, optional={name: _value_for(f.annotation, depth) for name, f in fields.items()})
    misspelt = st.dictionaries(st.sampled_from([n + "s" for n in fields] or ["x"]), _mistyped(), max_size=1)
    return st.builds(lambda a, b: {**a, **b}, known, st.one_of(st.just({}), misspelt))


def config_strategy():
    from gearcm.pipelines.config import Config

    return section_strategy(Config)


def _config_floats_finite(value) -> bool:
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, dict):
        return all(_config_floats_finite(v) for v in value.values())
    if isinstance(value, list):
        return all(_config_floats_finite(v) for v in value)
    return True


def check_config_mapping(data: dict, workdir: Path | None = None) -> str:
    """parse_config raises only ConfigError; a valid config round-trips through resolved()
    (same hash) and plans its recordings (what `config validate` does) without a crash."""
    from gearcm.pipelines.common import section_hash
    from gearcm.pipelines.config import config_hash, parse_config, resolved
    from gearcm.pipelines.errors import ConfigError
    from gearcm.pipelines.stages.simulate import plan_recordings

    try:
        config = parse_config(data, "fuzz.toml")
    except ConfigError as error:
        if not str(error).startswith("fuzz.toml: "):
            raise _unexpected(f"ConfigError not naming the file: {error}") from None
        return "refused"
    except Exception as error:
        raise _unexpected("parse_config", error) from error
    values = resolved(config)
    try:
        again = parse_config(values, "resolved")
    except Exception as error:
        raise _unexpected("the resolved config does not parse again", error) from error
    if config_hash(again) != config_hash(config) or section_hash(resolved(again)) != section_hash(values):
        raise _unexpected("resolved config does not round-trip to the same hash")
    sim = config.simulate
    n_planned = len(sim.scenarios.internal_settings) * len(sim.scenarios.severities_percent) * len(sim.scenarios.wind)
    if n_planned * sim.realisations > 10_000:
        return "accepted"  # a plan this large is not built here (test_fuzz: realisations bound)
    try:
        plan_recordings(config)
    except ConfigError:
        return "refused"
    except Exception as error:
        raise _unexpected("plan_recordings", error) from error
    return "accepted"


def toml_text_strategy():
    """TOML documents: the schema's fields written out, sometimes with a cut or a typo."""
    st = _st()

    def render(data, cut, junk):
        text = to_toml(data)
        if cut is not None:
            text = text[: int(len(text) * cut)]
        return text + junk

    return st.builds(
        render,
        config_strategy(),
        st.one_of(st.none(), st.floats(0, 1)),
        st.one_of(st.just(""), st.text(max_size=10), st.sampled_from(["[", "=", '"', "[[a]]\n", "x = 1\nx = 2\n"])),
    )


def check_config_text(text: str, workdir: Path) -> str:
    from gearcm.pipelines.config import load_config
    from gearcm.pipelines.errors import ConfigError

    path = workdir / "fuzz.toml"
    path.write_bytes(text.encode("utf-8", "surrogatepass"))  # lone surrogates: not UTF-8
    try:
        load_config(path)
    except ConfigError as error:
        if str(path) not in str(error):
            raise _unexpected(f"ConfigError not naming the file: {error}") from None
        return "refused"
    except Exception as error:
        raise _unexpected("load_config", error) from error
    return "accepted"


# ---- MCAP bytes


def small_recording_bytes(workdir: Path) -> bytes:
    """A real recording written by gearcm.pipelines.formats.mcap: three channels in several blocks, metadata, attachments."""
    rng = np.random.default_rng(0)
    signals = {
        "acceleration": Signal("acceleration", rng.normal(size=300), 40000.0, "m/s^2"),
        "shaft_angle": Signal("shaft_angle", np.linspace(0, 6, 300), 40000.0, "rad"),
        "torque": Signal("torque", np.full(120, 190.0), 16000.0, "N m", start_time=0.001),
    }
    metadata = {
        "gearcm.labels": {"recording_id": "fuzz", "health": "healthy"},
        "gearcm.parameters.derived": {"shaft_frequency_hz": "202.0"},
    }
    attachments = {"config.toml": ("application/toml", b"[run]\nname = 'fuzz'\n")}
    path = workdir / "base.mcap"
    write_recording(path, Recording(signals, metadata, attachments), library=LIBRARY, block_size=64)
    return path.read_bytes()


def mutation_strategy():
    """A list of 1-4 byte edits: (op, position fraction, argument)."""
    st = _st()
    op = st.tuples(
        st.sampled_from(["truncate", "flip", "overwrite", "insert", "delete", "zero"]),
        st.floats(0, 1, exclude_max=True),
        st.one_of(st.integers(1, 255), st.binary(min_size=1, max_size=16)),
    )
    return st.lists(op, min_size=1, max_size=4)


def mutate(data: bytes, edits) -> bytes:
    blob = bytearray(data)
    for op, where, arg in edits:
        if not blob:
            break
        i = int(where * len(blob))
        n = arg if isinstance(arg, int) else len(arg)
        raw = arg if isinstance(arg, bytes) else bytes([arg])
        if op == "truncate":
            del blob[i:]
        elif op == "flip":
            blob[i] ^= raw[0]
        elif op == "overwrite":
            blob[i : i + len(raw)] = raw
        elif op == "insert":
            blob[i:i] = raw
        elif op == "delete":
            del blob[i : i + n]
        else:
            blob[i : i + n] = bytes(len(blob[i : i + n]))
    return bytes(blob)


def check_mcap_bytes(data: bytes, workdir: Path) -> str:
    """read_recording and describe_recording return or raise DatasetFileError naming the file."""
    from gearcm.pipelines.errors import DatasetFileError
    from gearcm.pipelines.formats.mcap import describe_recording

    path = workdir / "fuzz.mcap"
    path.write_bytes(data)
    outcome = "refused"
    for reader in (read_recording, describe_recording):
        try:
            result = reader(path)
        except DatasetFileError as error:
            if not str(error).startswith(str(path)):
                raise _unexpected(f"{reader.__name__}: DatasetFileError not naming the file: {error}") from None
            continue
        except Exception as error:
            raise _unexpected(reader.__name__, error) from error
        outcome = "accepted"
        if reader is read_recording:
            for sig in result.signals.values():
                if sig.samples.ndim != 1 or not sig.sample_rate > 0:
                    raise _unexpected(f"read_recording returned a bad signal {sig.name!r}")
    return outcome


def signal_mcap_strategy():
    """Hand-written gearcm channels: random metadata strings, block rate and samples."""
    st = _st()
    number_text = st.one_of(
        st.sampled_from(["4", "0", "-1", "1e3", "nan", "inf", "-inf", "", "4.0", "x", "1" * 30]),
        st.floats(allow_nan=True).map(repr),
        st.integers(-10, 10).map(str),
    )
    metadata = st.fixed_dictionaries(
        {},
        optional={k: number_text for k in ("sample_rate", "n_samples", "start_time", "block_size")}
        | {"unit": st.sampled_from(["m/s^2", "", "N m"])},
    )
    return st.tuples(
        metadata,
        st.floats(allow_nan=True, allow_infinity=True),
        st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=8),
        st.sampled_from(["acceleration", "x", "a b"]),
    )


def check_signal_mcap(example, workdir: Path) -> str:
    metadata, rate, samples, name = example
    path = workdir / "fuzz.mcap"
    write_signal_mcap(path, np.asarray(samples, dtype=float), channel_metadata=metadata, block_rate=rate, name=name)
    return check_mcap_bytes(path.read_bytes(), workdir)


# ---- CSV text


def csv_text_strategy():
    """Random text close to a torque CSV: a header, delimiters, numbers and junk."""
    st = _st()
    cell = st.one_of(
        st.floats(allow_nan=True, allow_infinity=True).map(repr),
        st.integers(-5, 100).map(str),
        st.sampled_from(
            ["", " ", "time", "torque", "Torque", "#", '"', '"1,2"', "nan", "1e400", "-", "1,5", "\x00", "\ufeff"]
        ),
        st.text(max_size=4),
    )
    row = st.lists(cell, max_size=4)
    delimiter = st.sampled_from([",", ";", "\t", " "])
    header = st.one_of(st.just(["time", "torque"]), st.just(["Time", " torque ", "x"]), row)

    def render(head, rows, delim, ending):
        return ending.join(delim.join(r) for r in [head, *rows])

    def nearly_valid(steps, torques, delim, spoil):
        rows = [["time", "torque"]]
        t = 0.0
        for step, value in zip(steps, torques, strict=False):  # two independent lists: the shorter sets the rows
            t += step
            rows.append([repr(t), repr(value)])
        for where, junk in spoil:  # a few cells replaced by junk
            r = rows[1 + int(where * (len(rows) - 1))] if len(rows) > 1 else rows[0]
            r[int(where * 7) % 2] = junk
        return "\n".join(delim.join(r) for r in rows) + "\n"

    finite = st.floats(-1e6, 1e6)
    return st.one_of(
        st.builds(render, header, st.lists(row, max_size=8), delimiter, st.sampled_from(["\n", "\r\n", "\r"])),
        st.builds(
            nearly_valid,
            st.lists(st.floats(1e-3, 1.0), min_size=1, max_size=8),
            st.lists(finite, max_size=8),
            st.sampled_from([",", ";", "\t"]),
            st.lists(st.tuples(st.floats(0, 1, exclude_max=True), cell), max_size=2),
        ),
        st.text(max_size=80),
    )


def check_torque_text(text: str, workdir: Path) -> str:
    """read_torque_csv / read_openfast_out return a valid series or raise TorqueFileError."""
    from gearcm.pipelines.errors import TorqueFileError
    from gearcm.pipelines.formats.torque import read_openfast_out, read_torque_csv

    path = workdir / "torque.csv"
    path.write_bytes(text.encode("utf-8", "surrogatepass"))
    calls = (
        ("read_torque_csv", lambda: read_torque_csv(path, "torque")),
        ("read_openfast_out", lambda: read_openfast_out(path, "torque")),
    )
    outcome = "refused"
    for name, call in calls:
        try:
            time, torque = call()
        except TorqueFileError as error:
            if str(path) not in str(error):
                raise _unexpected(f"{name}: TorqueFileError not naming the file: {error}") from None
            continue
        except Exception as error:
            raise _unexpected(name, error) from error
        ok = (
            time.shape == torque.shape
            and time.ndim == 1
            and time.size >= 2
            and np.all(np.diff(time) > 0)
            and np.all(np.isfinite(time))
            and np.all(np.isfinite(torque))
        )
        if not ok:
            raise _unexpected(f"{name} returned an invalid series: {time!r} {torque!r}")
        outcome = "accepted"
    return outcome


def importer_readers():
    """(name, call(path)) of the text readers of gearcm.pipelines.formats.recordings, when that package exists."""
    try:
        from gearcm.pipelines.formats import recordings as importers
    except ImportError:
        return None, []
    calls = {
        "read_csv_signal(time_column)": lambda p: importers.read_csv_signal(p, "value", time_column="time"),
        "read_csv_signal(sample_rate)": lambda p: importers.read_csv_signal(p, "value", sample_rate=1000.0),
        "read_index": lambda p: importers.read_index(p),
    }
    return importers, [(n, c) for n, c in calls.items() if hasattr(importers, n.split("(")[0])]


def check_importers_text(text: str, workdir: Path) -> str:
    """Every importer text reader on random text returns or raises one of the project's errors."""
    from gearcm.pipelines.errors import GearcmError

    module, readers = importer_readers()
    path = workdir / "import.csv"
    path.write_bytes(text.encode("utf-8", "surrogatepass").replace(b"torque", b"value"))
    outcome = "refused"
    for name, call in readers:
        try:
            call(path)
            outcome = "accepted"
        except GearcmError as error:
            if str(path) not in str(error):
                raise _unexpected(
                    f"gearcm.pipelines.formats.recordings.{name}: error not naming the file: {error}"
                ) from None
        except Exception as error:
            raise _unexpected(f"gearcm.pipelines.formats.recordings.{name}", error) from error
    return outcome


TARGETS = {
    # name: (strategy factory, check, needs the base recording)
    "config-mapping": (config_strategy, check_config_mapping),
    "config-toml-text": (toml_text_strategy, check_config_text),
    "mcap-mutations": (None, check_mcap_bytes),  # strategy built from the base recording
    "mcap-channel-metadata": (signal_mcap_strategy, check_signal_mcap),
    "torque-csv-text": (csv_text_strategy, check_torque_text),
    "importers-text": (csv_text_strategy, check_importers_text),
}


def target_strategy(name: str, workdir: Path):
    """The strategy of one target; the MCAP mutations apply to a real recording."""
    factory, _ = TARGETS[name]
    if factory is not None:
        return factory()
    base = small_recording_bytes(workdir)
    return mutation_strategy().map(lambda edits: mutate(base, edits))
