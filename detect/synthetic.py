"""Synthetic features tables with the layout and the twin structure of the paper's grid.

For tests and benchmarks of :mod:`detect`: a known truth to check detectors and
evaluation protocols against. One table row per window, columns as produced by the
features stage (ids, ``label.*`` strings, ``param.*`` floats, ``<method>.<level>.<feature>``).

Model of a feature value (all Gaussian, independent unless said otherwise)::

    x = offset[setting, wind] + inputs[setting, wind, realisation] + window noise
        + cracked * effect * severity / severity_reference      (informative features only)

- ``inputs`` (sd ``recording_sd``) is shared by the healthy and the cracked runs of one
  (setting, wind, realisation): they have the same inputs;
- the healthy runs of the severities of one (setting, wind, realisation) are one physical
  recording: the same window noise (sd ``window_sd``), i.e. identical rows, plus
  ``twin_noise_sd`` of independent noise per copy (sensor noise);
- cracked runs have their own window noise;
- ``offset`` (sd ``setting_sd``) is a nuisance shift per (setting, wind).

Informative features carry the shift; the others ("noise features") never depend on
health. ``nan_fraction`` of the feature values is set to NaN at random.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

__all__ = ["SyntheticParams", "synthetic_features"]

_PREFIX = {"mrdmd": "mrdmd", "wavelet": "wavelet", "fourier": "fourier", "tsa": "gcm", "emd": "emd"}
_FEATURES = (
    "energy",
    "energy_share",
    "rms",
    "kurtosis",
    "crest_factor",
    "sv1",
    "sv2",
    "sv3",
    "dominant_frequency",
    "mesh_amplitude",
    "sideband_amplitude",
    "damage_index",
)


@dataclass(frozen=True)
class SyntheticParams:
    """The grid (settings x severities x winds x realisations, healthy and cracked,
    ``windows`` windows per recording), ``noise_features`` per feature set (name, count),
    the ``informative`` columns (each must belong to a known method), and the model
    parameters of the module docstring. ``effect`` is in units of ``window_sd``."""

    settings: tuple[str, ...] = ("first", "second", "third")
    severities: tuple[float, ...] = (10.0, 13.0, 16.0)
    winds: tuple[str, ...] = ("steady", "turbulent")
    realisations: int = 1
    windows: int = 4
    noise_features: tuple[tuple[str, int], ...] = (("mrdmd", 6), ("wavelet", 6), ("fourier", 4), ("tsa", 4), ("emd", 4))
    informative: tuple[str, ...] = (
        "mrdmd.2.damage_index",
        "wavelet.3.kurtosis",
        "fourier.1.sideband_sum",
        "gcm.difference.fm4",
        "emd.1.kurtosis",
    )
    effect: float = 3.0
    severity_reference: float = 10.0
    window_sd: float = 1.0
    recording_sd: float = 0.5
    setting_sd: float = 0.0
    twin_noise_sd: float = 0.0
    nan_fraction: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        if self.realisations < 1 or self.windows < 1:
            raise ValueError("realisations and windows must be >= 1")
        for name, count in self.noise_features:
            if name not in _PREFIX or count < 0:
                raise ValueError(f"noise_features: unknown set {name!r} or negative count")
        for column in self.informative:
            if column.split(".", 1)[0] not in _PREFIX.values():
                raise ValueError(f"informative column {column!r} has no known method prefix")
        if not 0.0 <= self.nan_fraction < 1.0:
            raise ValueError("nan_fraction must be in [0, 1)")


def _noise_names(params: SyntheticParams) -> list[str]:
    names = []
    for name, count in params.noise_features:
        prefix = _PREFIX[name]
        for j in range(count):
            level = "tsa" if prefix == "gcm" else str(j // len(_FEATURES) + 1)
            names.append(f"{prefix}.{level}.noise_{_FEATURES[j % len(_FEATURES)]}_{j}")
    return names


def synthetic_features(params: SyntheticParams = SyntheticParams()) -> pd.DataFrame:
    """A synthetic features table (module docstring); rows ordered setting, severity,
    wind, realisation, health (healthy first), window."""
    rng = np.random.default_rng(params.seed)
    informative = list(params.informative)
    columns = informative + [c for c in _noise_names(params) if c not in informative]
    p = len(columns)
    is_informative = np.array([c in informative for c in columns])
    m = params.windows
    offset = {(s, w): rng.normal(0.0, params.setting_sd, p) for s in params.settings for w in params.winds}
    inputs = {
        (s, w, r): rng.normal(0.0, params.recording_sd, p)
        for s in params.settings
        for w in params.winds
        for r in range(params.realisations)
    }
    healthy_noise = {key: rng.normal(0.0, params.window_sd, (m, p)) for key in inputs}
    rows, blocks = [], []
    for s in params.settings:
        for sev in params.severities:
            for w in params.winds:
                for r in range(params.realisations):
                    scenario = f"{s}-sev{sev:g}-{w}"
                    for health in ("healthy", "cracked"):
                        if health == "healthy":
                            values = healthy_noise[(s, w, r)] + rng.normal(0.0, params.twin_noise_sd, (m, p))
                        else:
                            shift = params.effect * params.window_sd * sev / params.severity_reference
                            values = rng.normal(0.0, params.window_sd, (m, p)) + shift * is_informative
                        blocks.append(values + offset[(s, w)] + inputs[(s, w, r)])
                        recording = f"{scenario}-r{r}-{health}"
                        for k in range(m):
                            rows.append(
                                {
                                    "recording_id": recording,
                                    "window": k,
                                    "start_sample": 1000 * k,
                                    "start_time": 0.015 * k,
                                    "n_samples": 2000,
                                    "delay_samples": 500,
                                    "sample_rate": 66666.67,
                                    "shaft_frequency": 25.0,
                                    "label.recording_id": recording,
                                    "label.scenario": scenario,
                                    "label.health": health,
                                    "label.cracked": "true" if health == "cracked" else "false",
                                    "label.severity_percent": repr(float(sev)) if health == "cracked" else "0.0",
                                    "label.scenario_severity_percent": repr(float(sev)),
                                    "label.internal_setting": s,
                                    "label.wind": w,
                                    "label.realisation": str(r),
                                    "label.model": "gear_pair",
                                    "param.severity": float(sev) if health == "cracked" else 0.0,
                                }
                            )
    X = np.vstack(blocks)
    if params.nan_fraction > 0:
        X[rng.random(X.shape) < params.nan_fraction] = np.nan
    frame = pd.DataFrame(rows)
    return pd.concat([frame, pd.DataFrame(X, columns=columns)], axis=1)
