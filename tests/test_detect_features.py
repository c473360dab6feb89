"""detect.features and detect.groups: feature sets, design matrix, physical groups, twins."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from gearcm.detect.features import feature_columns, feature_sets, resolve_feature_set, select
from gearcm.detect.groups import (
    check_no_leakage,
    cracked_labels,
    deduplicate_twins,
    physical_groups,
    twin_groups,
)
from gearcm.detect.synthetic import SyntheticParams, synthetic_features


def _table() -> pd.DataFrame:
    return pd.DataFrame(
        {
            "recording_id": ["a", "a", "b"],
            "window": [0, 1, 0],
            "label.scenario": ["s", "s", "s"],
            "param.alpha": [0.1, 0.1, 0.2],
            "wavelet.1.energy": [1.0, np.inf, 3.0],
            "gcm.tsa.fm0": [0.5, 0.6, np.nan],
            "mrdmd.residual.rms": [1.0, 2.0, 3.0],
            "fourier.1.mesh": [1.0, 1.0, 1.0],
            "emd.1.kurtosis": [3.0, 3.1, 2.9],
            "wavelet.approx.sv1": [0.1, 0.2, 0.3],
        }
    )


def test_feature_sets_are_the_columns_of_each_method_in_table_order():
    sets = feature_sets(_table())
    assert list(sets) == ["mrdmd", "wavelet", "fourier", "tsa", "emd"]
    assert sets["wavelet"] == ["wavelet.1.energy", "wavelet.approx.sv1"]
    assert sets["tsa"] == ["gcm.tsa.fm0"]  # the gcm.* indicators
    assert sets["mrdmd"] == ["mrdmd.residual.rms"]
    # ids, labels and scenario parameters are never features
    assert not any(
        c.startswith(("label.", "param.")) or c in ("recording_id", "window") for c in feature_columns(_table())
    )
    assert feature_sets(_table().drop(columns=["emd.1.kurtosis"]))["emd"] == []


def test_resolve_feature_set_names_unions_and_lists():
    t = _table()
    assert resolve_feature_set(t, "all") == feature_columns(t)
    assert resolve_feature_set(t, "wavelet+tsa") == ["wavelet.1.energy", "wavelet.approx.sv1", "gcm.tsa.fm0"]
    assert resolve_feature_set(t, ["gcm.tsa.fm0"]) == ["gcm.tsa.fm0"]
    with pytest.raises(ValueError, match="unknown feature set"):
        resolve_feature_set(t, "spectrogram")
    with pytest.raises(KeyError):
        resolve_feature_set(t, ["nope"])


def test_select_keeps_nan_and_turns_inf_into_nan():
    t = _table()
    X = select(t, ["wavelet.1.energy", "gcm.tsa.fm0"])
    assert X.shape == (3, 2) and X.dtype == np.float64
    assert np.isnan(X[1, 0]) and np.isnan(X[2, 1])  # inf -> NaN, NaN kept (imputed inside detectors)
    assert X[0, 0] == 1.0 and X[2, 0] == 3.0
    assert np.isinf(t["wavelet.1.energy"]).sum() == 1  # the caller's table is untouched
    with pytest.raises(KeyError):
        select(t, ["missing"])
    with pytest.raises(ValueError, match="numeric"):
        select(t, ["label.scenario"])


# ------------------------------------------------------------------------- groups


def test_healthy_twins_of_the_three_severities_are_one_physical_recording():
    f = synthetic_features(SyntheticParams())
    g = physical_groups(f)
    healthy = f["label.health"] == "healthy"
    # healthy: one group per (setting, wind, realisation) = 3 x 2 x 1 = 6, each holding the
    # three severities' healthy recordings (3 x 4 windows)
    hg = pd.Series(g[healthy]).value_counts()
    assert len(hg) == 6 and (hg == 12).all()
    per_group_scenarios = f[healthy].groupby(g[healthy])["label.scenario"].nunique()
    assert (per_group_scenarios == 3).all()
    # cracked: one group per recording (3 settings x 3 severities x 2 winds)
    cg = pd.Series(g[~healthy]).value_counts()
    assert len(cg) == 18 and (cg == 4).all()
    assert set(g[healthy]).isdisjoint(g[~healthy])
    # a recording never spans two groups; a cracked group is exactly one recording
    assert f.assign(g=g).groupby("recording_id")["g"].nunique().max() == 1
    assert f[~healthy].groupby(g[~healthy])["recording_id"].nunique().eq(1).all()


def test_groups_use_numeric_severities_and_fall_back_to_recording_id():
    f = synthetic_features(SyntheticParams(severities=(13.0,), settings=("first",), winds=("steady",)))
    g1 = physical_groups(f)
    f2 = f.copy()
    f2["label.severity_percent"] = f2["label.severity_percent"].replace({"13.0": "13"})
    assert np.array_equal(physical_groups(f2), g1)
    # a real recording without scenario labels: its own group
    real = f.copy()
    real.loc[real.index[:4], ["label.internal_setting", "label.wind"]] = None
    g3 = physical_groups(real)
    assert set(g3[:4]) == {f"recording:{real['recording_id'].iloc[0]}"}
    assert np.array_equal(g3[4:], g1[4:])
    # stricter level: a cracked recording and its healthy twin share the inputs group
    gi = physical_groups(f, level="inputs")
    assert np.unique(gi).size == 1
    assert twin_groups(f)[-1] == g1[0]  # the cracked row's healthy twin is the healthy group
    with pytest.raises(ValueError):
        physical_groups(f, level="window")


def test_cracked_labels_from_either_label_column():
    f = synthetic_features(SyntheticParams(settings=("first",), severities=(10.0,)))
    y = cracked_labels(f)
    assert np.array_equal(y, (f["label.health"] == "cracked").to_numpy().astype(int))
    assert np.array_equal(cracked_labels(f.drop(columns=["label.cracked"])), y)
    assert np.array_equal(cracked_labels(f.drop(columns=["label.health"])), y)
    with pytest.raises(ValueError, match="pass y explicitly"):
        cracked_labels(f.drop(columns=["label.health", "label.cracked"]))


def test_deduplicate_twins_drops_only_identical_healthy_copies():
    f = synthetic_features(SyntheticParams())
    d = deduplicate_twins(f)
    # 72 cracked windows + 6 physical healthy recordings x 4 windows
    assert len(d) == 72 + 24
    assert (d["label.health"] == "cracked").sum() == 72
    assert d.index.isin(f.index).all()
    # with independent sensor noise on each copy nothing is identical: all rows kept
    noisy = synthetic_features(SyntheticParams(twin_noise_sd=0.1))
    assert len(deduplicate_twins(noisy)) == len(noisy)


def test_check_no_leakage():
    check_no_leakage(np.array(["a", "b"]), np.array(["c"]))
    with pytest.raises(ValueError, match="both sides"):
        check_no_leakage(np.array(["a", "b", "b"]), np.array(["b", "c"]))


def test_a_set_narrowed_to_level_features_keeps_only_those_columns():
    import pandas as pd

    from gearcm.detect.features import resolve_feature_set

    frame = pd.DataFrame(
        columns=[
            "recording_id",
            "mrdmd.1.energy",
            "mrdmd.1.sideband_amplitude",
            "mrdmd.residual.sideband_amplitude",
            "mrdmd.2.damage_index",
            "wavelet.1.sideband_amplitude",
        ]
    )
    assert resolve_feature_set(frame, "mrdmd:sideband_amplitude,damage_index") == [
        "mrdmd.1.sideband_amplitude",
        "mrdmd.residual.sideband_amplitude",
        "mrdmd.2.damage_index",
    ]
    assert resolve_feature_set(frame, "mrdmd:energy+wavelet:sideband_amplitude") == [
        "mrdmd.1.energy",
        "wavelet.1.sideband_amplitude",
    ]


def test_a_set_can_leave_out_level_features():
    import pandas as pd

    from gearcm.detect.features import resolve_feature_set
    from gearcm.pipelines.config import DetectSection

    frame = pd.DataFrame(
        columns=[
            "recording_id",
            "wavelet.1.energy",
            "wavelet.1.dominant_order",
            "wavelet.2.dominant_frequency",
            "wavelet.approx.kurtosis",
            "mrdmd.1.dominant_order",
        ]
    )
    assert resolve_feature_set(frame, "wavelet:-dominant_frequency,-dominant_order") == [
        "wavelet.1.energy",
        "wavelet.approx.kurtosis",
    ]
    # the exclusion is per part: the mrdmd part keeps its argmax column
    assert resolve_feature_set(frame, "wavelet:-dominant_order+mrdmd") == [
        "wavelet.1.energy",
        "wavelet.2.dominant_frequency",
        "wavelet.approx.kurtosis",
        "mrdmd.1.dominant_order",
    ]
    for bad in ("wavelet:energy,-dominant_order", "wavelet:-", "wavelet:"):
        with pytest.raises(ValueError, match="wavelet"):
            resolve_feature_set(frame, bad)
    assert DetectSection(feature_sets=["sensor_1.wavelet:-dominant_order"]).feature_sets == [
        "sensor_1.wavelet:-dominant_order"
    ]
