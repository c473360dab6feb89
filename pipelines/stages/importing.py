"""The import stage: real recordings (CSV, WAV, MATLAB .mat, ROS 2 MCAP) in, a gearcm dataset out.

An *index CSV* lists the recordings, one row each: the source file, its health label, the
shaft speed and the tooth counts, and any further label columns
(:mod:`gearcm.pipelines.formats.recordings.index`). :func:`import_dataset` reads every
source file into its named signal channels, an optional tacho pulse train, and their sample
rate (:func:`~gearcm.pipelines.formats.recordings.read_source`), converts the signals to SI
units and writes them as ``<recording_id>.mcap`` (via :mod:`gearcm.pipelines.formats.mcap`):
one chosen signal is the channel ``acceleration``, several one channel each (``sensor_1``,
``channel_2``...), the tacho the channel ``tacho``. It writes the ``manifest.json`` that
``gearcm simulate`` writes too, so that ``gearcm features`` and ``gearcm detect`` read an
imported dataset exactly as a simulated one.

Errors: a bad command line or index *structure* is a :class:`ConfigError` (exit 2); a bad
source file or index *row* a :class:`DataError` (exit 1), whose message names the file
and the index line. With ``keep_going`` the other rows are imported and
:class:`ImportFailures` lists the failed rows at the end.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

from gearcm import __version__
from gearcm.pipelines.common import atomic_write_json, section_hash, sha256_file
from gearcm.pipelines.errors import BatchFailures, DataError
from gearcm.pipelines.formats.manifest import LIBRARY, MANIFEST, check_dataset_dir
from gearcm.pipelines.formats.mcap import Recording, Signal, write_recording
from gearcm.pipelines.formats.recordings import (
    SIGNAL_NAME,
    TACHO_NAME,
    ImportOptions,
    IndexRow,
    SourceRecording,
    parse_index_row,
    read_index,
    read_source,
)

__all__ = ["IMPORT_FORMAT", "SIGNAL_NAME", "ImportFailures", "import_dataset", "recording_metadata"]

IMPORT_FORMAT = "gearcm-import/1"


class ImportFailures(BatchFailures):
    """Rows that failed under ``keep_going``: ``failures`` is a list of (index line,
    message); ``manifest`` is the manifest of the rows that were imported (None when none
    were, and no manifest was written)."""

    def __init__(self, index: Path, failures: list[tuple[int, str]], total: int, manifest: dict | None):
        self.manifest = manifest
        note = f"{total - len(failures)} imported, listed in the manifest" if manifest else "nothing imported"
        super().__init__(index, failures, total, note, action="failed to import")


def _import_hash(index_sha256: str, options: ImportOptions) -> str:
    """Identity of an import: the index CSV's bytes and the options (their record, which
    leaves out the options added later while at their defaults: an older command line
    keeps its hash)."""
    return section_hash({"format": IMPORT_FORMAT, "index_sha256": index_sha256, "options": options.record()})


def _pulses_per_revolution(row: IndexRow, options: ImportOptions) -> int:
    """Tacho pulses per shaft revolution of a row: its index cell, else the option."""
    return row.tacho_pulses_per_revolution or options.pulses_per_revolution


def recording_metadata(
    row: IndexRow, source: SourceRecording, options: ImportOptions, digest: str
) -> dict[str, dict[str, str]]:
    """The MCAP metadata records of one imported recording (the keys the features stage reads).

    Parameters
    ----------
    row : IndexRow
        The recording's row of the index CSV: labels, shaft speed, tooth counts.
    source : SourceRecording
        The channels read from the row's file; its facts go to ``gearcm.import``, with
        ``signal_channels`` (a JSON list of the signal channels' names) and, with a tacho,
        ``tacho_pulses_per_revolution``.
    options : ImportOptions
        The import options (units and scale are recorded).
    digest : str
        The import hash, recorded as the provenance's ``config_hash``.

    Returns
    -------
    dict of str to dict of str to str
        Metadata record name -> {key: value}: ``gearcm.labels``,
        ``gearcm.parameters.physical``, ``gearcm.parameters.derived``, ``gearcm.import``
        and ``gearcm.provenance``.
    """
    physical = {"teeth_driving": str(row.teeth_driving), "shaft_speed_rpm": json.dumps(row.shaft_speed_rpm)}
    if row.teeth_driven is not None:
        physical["teeth_driven"] = str(row.teeth_driven)
    return {
        "gearcm.labels": dict(row.labels),
        "gearcm.parameters.physical": physical,
        "gearcm.parameters.derived": {
            "shaft_frequency_hz": json.dumps(row.shaft_frequency),
            "mesh_frequency_hz": json.dumps(row.shaft_frequency * row.teeth_driving),
        },
        "gearcm.import": {
            **source.facts,
            "signal_channels": json.dumps(list(source.signals)),
            **(
                {"tacho_pulses_per_revolution": str(_pulses_per_revolution(row, options))}
                if source.tacho is not None
                else {}
            ),
            "source_file": row.source.name,
            "source_sha256": sha256_file(row.source),
            "units": options.units,
            "scale": repr(options.scale),
        },
        "gearcm.provenance": {
            "package": "gearcm",
            "version": __version__,
            "config_hash": digest,
            "numpy": np.__version__,
        },
    }


def _import_row(
    row: IndexRow, options: ImportOptions, out: Path, digest: str, index_attachment: tuple[str, bytes]
) -> dict:
    """Read, convert and write one recording; returns its manifest entry."""
    target = out / f"{row.recording_id}.mcap"
    if target.exists() and row.source.exists() and target.resolve() == row.source.resolve():
        raise DataError(f"{row.source}: would be overwritten by the imported recording; choose another --out")
    source = read_source(row.source, options, row.sample_rate if row.sample_rate is not None else options.sample_rate)
    rate = source.sample_rate
    signals = {name: Signal(name, x, rate, options.stored_unit) for name, x in source.signals.items()}
    if source.tacho is not None:
        signals[TACHO_NAME] = Signal(TACHO_NAME, source.tacho, rate, "1")
    recording = Recording(
        signals,
        recording_metadata(row, source, options, digest),
        {"index.csv": index_attachment},
    )
    sha = write_recording(target, recording, library=LIBRARY)
    notes = _notes(source)
    return {
        "file": target.name,
        "sha256": sha,
        "labels": dict(row.labels),
        "sample_rate": rate,
        "n_samples": int(next(iter(signals.values())).n_samples),
        "source_file": str(row.source),
        **({"channels": list(signals)} if len(signals) > 1 else {}),  # one: acceleration, as ever
        **({"notes": notes} if notes else {}),
    }


def _notes(source: SourceRecording) -> list[str]:
    """What the reader changed in the file's content, for the import summary."""
    dropped = int(source.facts.get("dropped_empty_rows", 0))
    return [f"dropped {dropped} trailing empty row{'s' if dropped > 1 else ''}"] if dropped else []


def import_dataset(
    index_csv: str | Path,
    out_dir: str | Path,
    options: ImportOptions = ImportOptions(),
    *,
    force: bool = False,
    keep_going: bool = False,
    progress: Callable[[int, int, str], None] | None = None,
) -> dict:
    """Import every recording the index CSV lists into a dataset directory.

    Writes ``<recording_id>.mcap`` per row and ``manifest.json`` (format
    ``gearcm-dataset/1``, ``dataset.source = "import"``, the index CSV's SHA-256, the
    import hash as ``config_hash``; an entry of a recording with several channels lists
    them as ``channels``). The old manifest is removed before any recording is written, and
    the new one written last, so no manifest disagrees with its files.

    Parameters
    ----------
    index_csv : str or Path
        The index CSV; relative source files are relative to its folder.
    out_dir : str or Path
        The dataset directory; created when missing.
    options : ImportOptions
        How to read the source files.
    force : bool
        Replace a dataset of another import hash in ``out_dir`` (refused otherwise).
    keep_going : bool
        Import the other rows when one fails, and raise :class:`ImportFailures` at the end.
    progress : callable, optional
        Called as ``progress(done, total, name)`` after each row.

    Returns
    -------
    dict
        The manifest written.

    Raises
    ------
    ConfigError
        For a bad index structure or an option a row's format needs; always at once
        (it concerns every row).
    DataError
        At the first failing row, its message naming the file and the index line.
    ImportFailures
        With ``keep_going``, after importing the other rows.
    """
    index_csv, out = Path(index_csv), Path(out_dir)
    rows, raw = read_index(index_csv)
    index_sha = hashlib.sha256(raw).hexdigest()
    digest = _import_hash(index_sha, options)
    check_dataset_dir(out, digest, force)
    out.mkdir(parents=True, exist_ok=True)
    (out / MANIFEST).unlink(missing_ok=True)
    entries, failures, seen = [], [], {}
    for done, (line, cells) in enumerate(rows, 1):
        try:
            row = parse_index_row(index_csv, line, cells)
            if row.recording_id in seen:
                raise DataError(
                    f"{index_csv}, line {line}: recording_id {row.recording_id!r} is already used on line "
                    f"{seen[row.recording_id]}; give a recording_id column with unique names"
                )
            seen[row.recording_id] = line
            entries.append(_import_row(row, options, out, digest, ("text/csv", raw)))
        except DataError as error:
            message = str(error) if str(error).startswith(str(index_csv)) else f"{error} ({index_csv}, line {line})"
            if not keep_going:
                raise DataError(message) from None
            failures.append((line, message))
        if progress:
            progress(done, len(rows), cells.get("recording_id") or cells["file"])
    manifest = None
    if entries:
        entries.sort(key=lambda e: e["file"])
        manifest = {
            "dataset": {
                "format": "gearcm-dataset/1",
                "source": "import",
                "package_version": __version__,
                "config_hash": digest,
                "index": str(index_csv),
                "index_sha256": index_sha,
                "options": options.record(),
                "run": index_csv.stem,
                "n_recordings": len(entries),
            },
            "recordings": entries,
        }
        atomic_write_json(out / MANIFEST, manifest)
    if failures:
        raise ImportFailures(index_csv, failures, len(rows), manifest)
    return manifest
