"""Features tables: one Parquet file of per-window features with its provenance.

One row per window: ids, labels ``label.*``, scenario parameters ``param.*`` and feature
columns ``<method>.<level>.<feature>`` (:func:`gearcm.detect.features.feature_columns`
says which). The provenance -- the dataset manifest's SHA-256, the features config and its
hash, the package version -- is stored as ``gearcm.*`` keys of the Parquet schema metadata.
"""

from __future__ import annotations

from pathlib import Path

from gearcm.pipelines.common import atomic_output
from gearcm.pipelines.errors import DataError

__all__ = ["COMPONENTS_DIR", "FEATURES_FILE", "read_features", "read_table", "write_features_table"]

FEATURES_FILE = "features.parquet"
COMPONENTS_DIR = "components"


def write_features_table(frame, provenance: dict[str, str], target: str | Path) -> Path:
    """Write ``frame`` (a pandas DataFrame) to ``target`` atomically, with the ``gearcm.*``
    ``provenance`` in the schema metadata; returns ``target``."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(frame, preserve_index=False)
    table = table.replace_schema_metadata({**(table.schema.metadata or {}), **provenance})
    target = Path(target)
    with atomic_output(target) as fh:
        pq.write_table(table, fh)
    return target


def read_features(path: str | Path):
    """A features table and its provenance: (pandas.DataFrame, dict of str)."""
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except FileNotFoundError:
        raise DataError(f"{path}: features table not found") from None
    except Exception as error:  # pyarrow raises several types for a corrupt file
        raise DataError(f"{path}: not a readable Parquet features table ({error})") from None
    metadata = {k.decode(): v.decode() for k, v in (table.schema.metadata or {}).items() if k.startswith(b"gearcm.")}
    return table.to_pandas(), metadata


def read_table(features_path):
    """A features table and its provenance; DataError when unreadable or empty."""
    frame, provenance = read_features(features_path)
    if len(frame) == 0:
        raise DataError(f"{features_path}: the features table has no rows")
    return frame, provenance
