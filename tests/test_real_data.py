"""The real-data path on an excerpt of a real recording (tests/data/spectraquest/README.md).

A SpectraQuest file imported with its four accelerometers, as docs/real-data.md does, and
its features computed with ``configs/spectraquest.toml``: every sensor becomes a channel,
and without a tachometer the shaft angle is tracked from the mesh. The tracked speed is
checked against an estimate that shares no code with the tracker: the autocorrelation of
the signal peaks at five revolutions (the hunting period of the 32/80 pair), so the shaft
speed is 5 fs / lag.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from gearcm.pipelines.config import load_config
from gearcm.pipelines.formats.mcap import read_recording
from gearcm.pipelines.formats.recordings import ImportOptions
from gearcm.pipelines.formats.tables import read_features
from gearcm.pipelines.stages.features import extract_features
from gearcm.pipelines.stages.importing import import_dataset

HERE = Path(__file__).resolve().parent
EXCERPT = HERE / "data" / "spectraquest" / "h30hz40-excerpt.csv"
CONFIG = HERE.parent / "configs" / "spectraquest.toml"
SAMPLE_RATE = 12906.0  # docs/real-data.md: 430.2 samples per revolution at 30 Hz
COLUMNS = ("sensor 1", "sensor 2", "sensor 3", "sensor 4")


def hunting_period_speed(x: np.ndarray, sample_rate: float) -> float:
    """Shaft speed (Hz) from the autocorrelation peak near five revolutions at about 30 Hz."""
    x = x - x.mean()
    lags = np.fft.irfft(np.abs(np.fft.rfft(x, 2 * x.size)) ** 2)
    near = np.arange(int(4.5 * sample_rate / 30), int(5.5 * sample_rate / 30))
    lag = near[np.argmax(lags[near])]
    # parabolic interpolation of the peak: the integer lag alone resolves 1/2150
    a, b, c = lags[lag - 1], lags[lag], lags[lag + 1]
    fine = lag + 0.5 * (a - c) / (a - 2 * b + c)
    return 5 * sample_rate / fine


def test_excerpt_imports_four_sensors_and_tracks_the_shaft(tmp_path):
    index = tmp_path / "index.csv"
    index.write_text(
        f"file,health,shaft_speed_rpm,teeth_driving,teeth_driven,load_percent\n{EXCERPT},healthy,1800,32,80,40\n"
    )
    options = ImportOptions(column=COLUMNS, sample_rate=SAMPLE_RATE, units="1")
    import_dataset(index, tmp_path / "dataset", options)
    recording = read_recording(next((tmp_path / "dataset").glob("*.mcap")))
    assert sorted(recording.signals) == ["sensor_1", "sensor_2", "sensor_3", "sensor_4"]
    cells = pd.read_csv(EXCERPT).dropna(how="all").to_numpy()
    for k in range(4):
        np.testing.assert_array_equal(recording.signals[f"sensor_{k + 1}"].samples, cells[:, k])

    config, _ = load_config(CONFIG)
    table = extract_features(tmp_path / "dataset", config.features, tmp_path / "features", jobs=1)
    frame, _ = read_features(table)
    assert set(frame["angle_source"]) == {"tracked"}
    assert any(c.startswith("sensor_4.gcm.") for c in frame.columns)  # TSA indicators on every sensor
    assert any(c.startswith("sensor_1.mrdmd.") for c in frame.columns)
    tracked = float(frame["tracked_shaft_frequency"].iloc[0])
    expected = hunting_period_speed(cells[:, 0], SAMPLE_RATE)
    assert abs(tracked / expected - 1) < 5e-4, (tracked, expected)
    # the shaft runs below the nominal 30 Hz at 40 % load (slip), by more than the tolerance
    assert tracked < 30.0 * (1 - 1e-3)

    # the report's signal figures draw the first analysed channel, not a missing 'acceleration'
    from gearcm.pipelines.formats.tables import read_table
    from gearcm.pipelines.report.figures import fig_components, fig_revolution, fig_spectrum, report_channel

    _, provenance = read_table(table)
    assert report_channel(recording, provenance) == "sensor_1"
    for figure in (
        fig_revolution("h30hz40", recording, recording, "sensor_1"),
        fig_spectrum("h30hz40", recording, recording, "sensor_1"),
        fig_components("h30hz40", recording, recording, provenance),
    ):
        assert figure.axes and figure.axes[0].lines
