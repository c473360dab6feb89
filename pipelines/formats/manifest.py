"""The dataset manifest: ``manifest.json`` beside the recordings of a dataset.

It lists every recording (file name, SHA-256, labels, sample rate, length) and the
dataset's provenance (format ``gearcm-dataset/1``, package version, config hash). The
simulate and import stages write it; every later stage reads it through
:func:`read_manifest`, which validates it, and :func:`dataset_inputs`, which checks each
recording against its hash.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from gearcm import __version__
from gearcm.pipelines.common import sha256_file
from gearcm.pipelines.errors import DataError

__all__ = ["LIBRARY", "MANIFEST", "RecordingInput", "check_dataset_dir", "dataset_inputs", "read_manifest"]

MANIFEST = "manifest.json"
#: The ``library`` string of every MCAP file gearcm writes.
LIBRARY = f"gearcm {__version__}"


@dataclass(frozen=True)
class RecordingInput:
    """What the features stage needs of one recording."""

    recording_id: str
    path: str
    labels: dict[str, str]


def read_manifest(dataset: Path) -> tuple[dict, str]:
    """The dataset manifest and its SHA-256."""
    manifest_path = dataset / MANIFEST
    if not manifest_path.is_file():
        raise DataError(f"{dataset}: not a gearcm dataset (no {MANIFEST})")
    try:
        manifest = json.loads(manifest_path.read_text())
        manifest["recordings"]
    except (ValueError, KeyError, TypeError):
        raise DataError(f"{manifest_path}: not a valid gearcm manifest") from None
    except OSError as error:
        raise DataError(f"{manifest_path}: cannot read the manifest ({error.strerror})") from None
    _check_entries(manifest_path, manifest)
    return manifest, sha256_file(manifest_path)


def _check_entries(manifest_path: Path, manifest: dict) -> None:
    """Each recording entry has a file name, a SHA-256 and labels with a recording_id."""
    entries = manifest["recordings"] if isinstance(manifest, dict) else None
    if not isinstance(entries, list):
        raise DataError(f"{manifest_path}: not a valid gearcm manifest (recordings must be a list)")
    for i, entry in enumerate(entries):
        problem = None
        if not isinstance(entry, dict):
            problem = "is not a table"
        elif not isinstance(entry.get("file"), str) or not entry["file"] or Path(entry["file"]).name != entry["file"]:
            problem = "lacks a plain 'file' name"
        elif not isinstance(entry.get("sha256"), str):
            problem = "lacks 'sha256'"
        elif not isinstance(entry.get("labels"), dict) or not isinstance(entry["labels"].get("recording_id"), str):
            problem = "lacks 'labels.recording_id'"
        if problem:
            raise DataError(f"{manifest_path}: not a valid gearcm manifest (recordings[{i}] {problem})")


def dataset_inputs(
    dataset: Path, manifest: dict, *, verify: bool = True, failures: list[str] | None = None
) -> list[RecordingInput]:
    """The recordings a manifest lists, each checked against its SHA-256. A recording that
    fails the check raises DataError, or, given a ``failures`` list, is left out and its
    message appended there."""
    inputs = []
    for entry in manifest["recordings"]:
        path = dataset / entry["file"]
        problem = None
        if not path.is_file():
            problem = f"{path}: listed in the manifest but missing"
        elif verify and sha256_file(path) != entry["sha256"]:
            problem = f"{path}: SHA-256 differs from the manifest (modified or corrupt)"
        if problem is None:
            inputs.append(RecordingInput(entry["labels"]["recording_id"], str(path), dict(entry["labels"])))
        elif failures is None:
            raise DataError(problem)
        else:
            failures.append(problem)
    return inputs


def check_dataset_dir(out: Path, digest: str, force: bool) -> None:
    """DataError unless ``out`` is free for a dataset of config hash ``digest``: empty, or
    holding a dataset of the same hash, or ``force`` (the run replaces it)."""
    manifest = out / MANIFEST
    if not manifest.exists() or force:
        return
    try:
        previous = json.loads(manifest.read_text())["dataset"]["config_hash"]
    except (OSError, ValueError, KeyError, TypeError):
        raise DataError(f"{manifest}: exists but is not a gearcm manifest; choose another --out") from None
    if previous != digest:
        raise DataError(
            f"{out}: holds a dataset of another config (hash {previous[:12]}); "
            "choose another --out, or pass --force to replace it"
        )
