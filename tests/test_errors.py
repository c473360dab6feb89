"""The one error hierarchy (pipelines/errors.py): kinds, exit codes, and errors that cross
process boundaries intact."""

from __future__ import annotations

import pickle

import pytest

from gearcm.pipelines.errors import (
    BatchFailures,
    ConfigError,
    DataError,
    DatasetFileError,
    GearcmError,
    RegressionError,
    TorqueFileError,
)
from gearcm.pipelines.executors import ExecutorSpec, TaskPool
from gearcm.pipelines.stages.importing import ImportFailures

ERRORS = [
    DatasetFileError("/data/r.mcap", "corrupt MCAP file"),
    TorqueFileError("wind.csv: no column 'torque'", path="wind.csv"),
    ConfigError("run.toml: detect.n_boot: Input should be >= 0", field="detect.n_boot"),
    DataError("a.mcap: channel 'acceleration' is constant", path="a.mcap"),
    BatchFailures("dataset", [(None, "a.mcap: corrupt")], 4, "the table of the other 3 was written"),
    ImportFailures("index.csv", [(3, "x.wav: not found")], 5, None),
    RegressionError("roc_auc fell by 0.2", []),
]


def test_every_error_is_a_gearcm_error_with_its_exit_code():
    codes = {type(e).__name__: e.exit_code for e in ERRORS}
    assert all(isinstance(e, GearcmError) for e in ERRORS)
    assert codes["ConfigError"] == 2 and codes["RegressionError"] == 3
    assert {codes[n] for n in ("DatasetFileError", "TorqueFileError", "DataError", "BatchFailures")} == {1}
    assert isinstance(ERRORS[0], DataError) and isinstance(ERRORS[1], DataError)
    assert not isinstance(ERRORS[0], ValueError)  # one root: not caught by a bare `except ValueError`


@pytest.mark.parametrize("error", ERRORS, ids=lambda e: type(e).__name__)
def test_errors_pickle_with_their_message_and_attributes(error):
    copy = pickle.loads(pickle.dumps(error))
    assert type(copy) is type(error) and str(copy) == str(error) and copy.__dict__ == error.__dict__


def _raise(error: GearcmError) -> None:
    raise error


def test_an_error_raised_in_a_worker_process_arrives_as_raised():
    pool = TaskPool(ExecutorSpec(workers=2))
    with pytest.raises(DatasetFileError) as caught:
        pool.run(_raise, [(ERRORS[0],), (ERRORS[0],)], names=["a", "b"])
    assert caught.value.path == "/data/r.mcap" and caught.value.reason == "corrupt MCAP file"
