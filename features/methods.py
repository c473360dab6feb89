"""Every configured feature method on analysis windows: mrDMD, wavelet, Fourier, TSA, EMD.

:class:`FeatureParams` holds the settings of all methods (the ``[features]`` table of a run
config, as a frozen dataclass); :class:`WindowFeatures` applies them to windows of one size.
It is built once per (sample rate, shaft frequency), so that per-size work such as the
embedded-wavelet plan is shared by every window of that size. The features stage of
:mod:`gearcm.pipelines` uses it on every recording; a notebook uses it on any signal.

Feature names are ``<method>.<level>.<feature>`` (``mrdmd``, ``wavelet``, ``fourier``,
``gcm`` for the TSA-based gear condition indicators, ``emd``); see docs/features.md.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np

from .windows import WindowSpec, tile_windows, window_size

if TYPE_CHECKING:
    from .levels import LevelFeatures
    from .spectral import ToneAmplitudes
    from .wavelet import EmbeddedWaveletPlan

__all__ = ["FEATURE_METHODS", "FeatureParams", "WindowFeatures", "WindowSizeError"]

FeatureMethod = Literal["mrdmd", "wavelet", "fourier", "tsa", "emd"]
#: The feature methods, in the order they are computed.
FEATURE_METHODS: tuple[FeatureMethod, ...] = ("mrdmd", "wavelet", "fourier", "tsa", "emd")


class WindowSizeError(ValueError):
    """A window spec that the sample rate and shaft speed cannot give; ``field`` names the
    :class:`WindowSpec` field at fault ("delay_revolutions", "levels")."""

    def __init__(self, field: str, message: str):
        super().__init__(message)
        self.field = field


@dataclass(frozen=True)
class FeatureParams:
    """Settings of every feature method.

    Parameters
    ----------
    methods : tuple of str
        Some of :data:`FEATURE_METHODS`.
    windows : WindowSpec
        Window length and delay (Table 5 of seed 000), levels and overlap.
    singular_values : int
        Leading singular values of each level's Hankel embedding kept as features.
    wavelet, wavelet_mode : str
        PyWavelets discrete wavelet and signal extension mode of the wavelet MRA.
    mrdmd_max_cycles, mrdmd_rank, mrdmd_nyquist_factor
        :class:`gearcm.features.mrdmd.MrDMDParams` (levels come from ``windows``).
    tsa_points_per_revolution, tsa_shaft_harmonics, tsa_sidebands
        :class:`gearcm.features.tsa.TSAParams` and the :class:`~gearcm.features.tsa.OrderFilter`
        of the gear condition indicators.
    emd_max_imfs : int
        :class:`gearcm.features.emd.EMDParams`.
    """

    methods: tuple[FeatureMethod, ...] = FEATURE_METHODS
    windows: WindowSpec = field(default_factory=WindowSpec)
    singular_values: int = 3
    wavelet: str = "db8"
    wavelet_mode: str = "symmetric"
    mrdmd_max_cycles: float = 1.0
    mrdmd_rank: int | None = None
    mrdmd_nyquist_factor: float | None = 4.0
    tsa_points_per_revolution: int | None = None
    tsa_shaft_harmonics: int = 2
    tsa_sidebands: int = 1
    emd_max_imfs: int = 8

    def __post_init__(self) -> None:
        unknown = [m for m in self.methods if m not in FEATURE_METHODS]
        if unknown or not self.methods:
            raise ValueError(f"methods: expected some of {FEATURE_METHODS}, got {tuple(self.methods)}")


class WindowFeatures:
    """Computes every configured method's features on windows of one size.

    Parameters
    ----------
    params : FeatureParams
        The methods and their settings.
    sample_rate : float
        Hz.
    shaft_frequency : float
        Speed of the monitored shaft, Hz; sets the window size (Table 5) and the orders.
    teeth : int
        Tooth count of the gear on the monitored shaft (mesh order).

    Attributes
    ----------
    delay, length : int
        Embedding delay d and window length, samples.

    Raises
    ------
    WindowSizeError
        When the window spec gives a delay below one sample, or more wavelet levels than
        the window holds; ``field`` names the :class:`WindowSpec` field at fault.

    Examples
    --------
    >>> import numpy as np
    >>> from gearcm.features import FeatureParams, WindowFeatures, WindowSpec
    >>> fs, shaft, teeth = 5000.0, 25.0, 16
    >>> t = np.arange(int(2 * fs)) / fs
    >>> signal = np.sin(2 * np.pi * teeth * shaft * t) * (1 + 0.1 * np.sin(2 * np.pi * shaft * t))
    >>> spec = WindowSpec(delay_revolutions=5, extra_samples=1000, levels=3)
    >>> calculator = WindowFeatures(FeatureParams(methods=("fourier",), windows=spec), fs, shaft, teeth)
    >>> calculator.delay, calculator.length
    (1000, 2000)
    >>> table = calculator.table(signal)
    >>> len(table), round(table["fourier.1.sideband_ratio"].iloc[0], 2)
    (9, 0.1)
    """

    def __init__(self, params: FeatureParams, sample_rate: float, shaft_frequency: float, teeth: int):
        self.params = params
        self.sample_rate = float(sample_rate)
        self.shaft_frequency = float(shaft_frequency)
        self.teeth = int(teeth)
        spec = params.windows
        self.delay, self.length = window_size(spec, sample_rate, shaft_frequency)
        if self.delay < 1:
            raise WindowSizeError(
                "delay_revolutions",
                f"{spec.delay_revolutions:g} revolutions give a delay of "
                f"{self.delay} samples at {sample_rate:g} Hz and {shaft_frequency:g} Hz shaft speed; expected >= 1",
            )
        # per-size work, built on first use and shared by every window: the wavelet plan
        # (about 1 s), the DFT bases of the tone amplitudes, the Hankel Lanczos set-up
        self._wavelet_plan: EmbeddedWaveletPlan | None = None
        self._level_calculators: dict[str, LevelFeatures] = {}
        self._fourier_tones: ToneAmplitudes | None = None
        if "wavelet" in params.methods:
            from .wavelet import max_levels

            limit = max_levels(self.length - self.delay + 1, self._wavelet_params())
            if spec.levels > limit:
                raise WindowSizeError(
                    "levels",
                    f"{spec.levels} levels are too deep for windows of {self.length} samples with "
                    f"delay {self.delay} (at most {limit} with {params.wavelet})",
                )

    def _wavelet_params(self):
        from .wavelet import WaveletParams

        return WaveletParams(self.params.wavelet, self.params.wavelet_mode, self.params.windows.levels)

    def compute(
        self, window: np.ndarray, shaft_angle: np.ndarray | None = None
    ) -> tuple[dict[str, float], dict[str, np.ndarray]]:
        """Features of one window and the components of each decomposition.

        Parameters
        ----------
        window : ndarray, shape (length,)
            The analysed signal, any unit (features scale with it).
        shaft_angle : ndarray, shape (length,), optional
            Unwrapped angle of the monitored shaft, rad; without it the TSA indicators
            (``gcm.*``) are left out.

        Returns
        -------
        values : dict of str to float
            ``<method>.<level>.<feature>`` -> value.
        components : dict of str to ndarray
            Per decomposition ("mrdmd", "wavelet"), its level components, shape (L, length).
        """
        window = np.asarray(window, dtype=np.float64)
        if window.shape != (self.length,):
            raise ValueError(f"window: expected shape ({self.length},), got {window.shape}")
        p = self.params
        values: dict[str, float] = {}
        components: dict[str, np.ndarray] = {}
        if "mrdmd" in p.methods:
            from .mrdmd import MrDMDParams, mrdmd

            params = MrDMDParams(
                levels=p.windows.levels,
                max_cycles=p.mrdmd_max_cycles,
                rank=p.mrdmd_rank,
                nyquist_factor=p.mrdmd_nyquist_factor,
            )
            result = mrdmd(window, self.delay, 1.0 / self.sample_rate, params)
            stack = np.vstack([lv.component for lv in result.levels] + [result.residual])
            components["mrdmd"] = stack
            values.update(self._level_features(stack, "mrdmd", "residual"))
            for lv in result.levels:
                values[f"mrdmd.{lv.level}.n_modes"] = float(lv.frequency.size)
        if "wavelet" in p.methods:
            from .wavelet import embedded_wavelet_components, plan_embedded_wavelet

            wavelet = self._wavelet_params()
            if self._wavelet_plan is None:
                self._wavelet_plan = plan_embedded_wavelet(self.length, self.delay, wavelet)
            stack = embedded_wavelet_components(window, self.delay, wavelet, plan=self._wavelet_plan)
            components["wavelet"] = stack
            values.update(self._level_features(stack, "wavelet", "approx"))
        if "fourier" in p.methods:
            from .spectral import ToneAmplitudes, fourier_features, fourier_frequencies

            if self._fourier_tones is None:
                frequencies = fourier_frequencies(self.shaft_frequency, self.teeth)
                self._fourier_tones = ToneAmplitudes(self.length, self.sample_rate, frequencies)
            values.update(
                fourier_features(window, self.sample_rate, self.shaft_frequency, self.teeth, tones=self._fourier_tones)
            )
        if "tsa" in p.methods and shaft_angle is not None:
            from .indicators import gear_condition_indicators
            from .tsa import OrderFilter, TSAParams, time_synchronous_average

            tsa = time_synchronous_average(
                window,
                self.sample_rate,
                shaft_angle=shaft_angle,
                params=TSAParams(points_per_revolution=p.tsa_points_per_revolution),
            )
            order_filter = OrderFilter(
                teeth=self.teeth, shaft_harmonics=p.tsa_shaft_harmonics, sidebands=p.tsa_sidebands
            )
            values.update(gear_condition_indicators(tsa.average, order_filter))
        if "emd" in p.methods:
            from .emd import EMDParams, emd_features

            values.update(emd_features(window, self.sample_rate, EMDParams(max_imfs=p.emd_max_imfs)))
        return values, components

    def _level_features(self, stack: np.ndarray, method: str, last_label: str) -> dict[str, float]:
        if method not in self._level_calculators:
            from .levels import LevelFeatures

            self._level_calculators[method] = LevelFeatures(
                self.length,
                self.sample_rate,
                self.shaft_frequency,
                self.teeth,
                method=method,
                singular_values=self.params.singular_values,
                delay=self.delay,
                last_label=last_label,
            )
        return self._level_calculators[method](stack)

    def windows(
        self, signal: np.ndarray, shaft_angle: np.ndarray | None = None
    ) -> Iterator[tuple[int, dict[str, float], dict[str, np.ndarray]]]:
        """:meth:`compute` on every window tiling ``signal`` (overlap of ``params.windows``).

        Parameters
        ----------
        signal : ndarray, shape (n,)
            A whole record.
        shaft_angle : ndarray, shape (n,), optional
            Unwrapped shaft angle, rad, sampled with ``signal``.

        Yields
        ------
        start : int
            First sample of the window.
        values, components
            As :meth:`compute`.
        """
        signal = np.asarray(signal, dtype=np.float64)
        if shaft_angle is not None and np.shape(shaft_angle) != signal.shape:
            raise ValueError(f"shaft_angle: shape {np.shape(shaft_angle)} differs from the signal's {signal.shape}")
        for start in self.starts(signal.size):
            stop = start + self.length
            angle = shaft_angle[start:stop] if shaft_angle is not None else None
            values, components = self.compute(signal[start:stop], angle)
            yield int(start), values, components

    def starts(self, n_samples: int) -> np.ndarray:
        """Start samples (int64) of the windows tiling a record of ``n_samples``."""
        return tile_windows(n_samples, self.length, self.params.windows.overlap)

    def table(self, signal: np.ndarray, shaft_angle: np.ndarray | None = None):
        """The features of every window of ``signal`` as a pandas DataFrame: one row per
        window, columns ``window``, ``start_sample``, then the features in sorted order."""
        import pandas as pd

        rows = [
            {"window": index, "start_sample": start, **values}
            for index, (start, values, _) in enumerate(self.windows(signal, shaft_angle))
        ]
        frame = pd.DataFrame(rows, columns=["window", "start_sample"] if not rows else None)
        features = sorted(c for c in frame.columns if c not in ("window", "start_sample"))
        return frame[["window", "start_sample", *features]]
