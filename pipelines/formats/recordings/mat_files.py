"""MATLAB .mat recordings, read with :func:`scipy.io.loadmat`.

MATLAB v4 to v7 files; v7.3 files are HDF5 and refused with a hint. The numeric
``variable`` (default: the only one); a matrix is one signal per row or column, time along
its longer axis, ``channel`` picks one, or several, and ``tacho_channel`` a tachometer pulse
train; the rate must be given (.mat files have no standard place for it).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gearcm.pipelines.errors import ConfigError, DataError
from gearcm.pipelines.formats.recordings.options import SourceSignal
from gearcm.pipelines.formats.recordings.sampling import pick_channels

__all__ = ["read_mat_signal"]


def _mat_variables(path: Path) -> list[tuple[str, tuple, str]]:
    """(name, shape, MATLAB class) of every variable; DataError for v7.3 or non-MAT files."""
    from scipy.io import whosmat

    try:
        return whosmat(path)
    except NotImplementedError:
        raise DataError(
            f"{path}: a MATLAB v7.3 (HDF5) file, which scipy cannot read; re-save it in MATLAB as v7 "
            "(save(file, 'x', '-v7')) or export the signal to CSV or WAV"
        ) from None
    except Exception as error:  # scipy raises ValueError, MatReadError, TypeError... for non-MAT files
        raise DataError(f"{path}: not a readable MATLAB .mat file ({type(error).__name__}: {error})") from None


def read_mat_signal(
    path: str | Path,
    *,
    variable: str | None = None,
    channel: int | Sequence[int] | None = None,
    sample_rate: float | None = None,
    tacho_channel: int | None = None,
) -> SourceSignal:
    """Read a numeric variable of a MATLAB .mat file (v4 to v7) as one signal, or several.

    Parameters
    ----------
    path : str or Path
        The .mat file.
    variable : str, optional
        The variable; default: the file's only numeric one.
    channel : int or sequence of int, optional
        The signal of a matrix (one per row or column, time along its longer axis), from 0,
        or a sequence of them.
    sample_rate : float, optional
        Hz; required in fact (.mat files have no standard place for it): without it,
        ConfigError once the file itself has been checked.
    tacho_channel : int, optional
        The matrix column of a tachometer pulse train.

    Returns
    -------
    SourceSignal
        Samples (n,), or (n, k) for a sequence of k channels; the tacho (n,) or None; the
        given rate; and the variable, channel(s) and type as facts.

    Raises
    ------
    ConfigError
        When ``sample_rate`` is not given.
    DataError
        When the file is missing, a v7.3 (HDF5) or not a MAT file, the variable is
        missing, ambiguous or not a real vector or matrix, or the channel is out of range.
    """
    from scipy.io import loadmat

    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: file not found")
    variables = _mat_variables(path)
    numeric = [v for v in variables if v[2] in ("double", "single") or v[2].startswith(("int", "uint"))]
    listing = ", ".join(f"{n} {'x'.join(map(str, s))} {c}" for n, s, c in variables) or "(none)"
    if variable is None:
        if len(numeric) != 1:
            raise DataError(f"{path}: {len(numeric)} numeric variables; choose one with --variable ({listing})")
        variable = numeric[0][0]
    elif variable not in [v[0] for v in variables]:
        raise DataError(f"{path}: no variable {variable!r}; variables: {listing}")
    data = np.asarray(loadmat(path, variable_names=[variable])[variable])
    if data.dtype.kind not in "iuf":
        raise DataError(f"{path}: variable {variable!r} is {data.dtype} data; expected a real numeric array")
    data = np.atleast_1d(np.squeeze(data))
    if data.ndim > 2:
        raise DataError(f"{path}: variable {variable!r} has shape {data.shape}; expected a vector or a matrix")
    if data.ndim == 2 and data.shape[0] < data.shape[1]:
        data = data.T  # time along the longer axis
    values, tacho, chosen = pick_channels(path, data, channel, tacho_channel, f"variable {variable!r}")
    if sample_rate is None:
        raise ConfigError(
            f"{path}: a .mat file needs its sample rate: give --sample-rate HZ or a sample_rate_hz column in the index"
        )
    facts = {"variable": variable, **chosen, "mat_dtype": str(data.dtype), "sample_rate_source": "given"}
    return SourceSignal(
        values.astype(np.float64), float(sample_rate), facts, None if tacho is None else tacho.astype(np.float64)
    )
