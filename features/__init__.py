"""gearcm.features: per-window features of gear vibration (pure library: arrays in, arrays
and tables out).

- :mod:`.windows`: Table 5 windows (seed 000) and their tiling;
- :mod:`.hankel`: the time-delay (Hankel) embedding and its matrix-free operator;
- :mod:`.mrdmd`: multi-resolution DMD (Kutz, Fu & Brunton), :mod:`.wavelet`: the embedded
  8-level wavelet MRA, :mod:`.levels`: the per-level features of both;
- :mod:`.spectral`: Fourier mesh and sideband amplitudes; :mod:`.tsa` and
  :mod:`.indicators`: time-synchronous averaging and gear condition indicators;
  :mod:`.order_tracking`: the shaft angle from a mesh harmonic, without a tachometer;
  :mod:`.emd`: empirical mode decomposition;
- :mod:`.dynamics`: Poincare sections, Lyapunov exponents, regimes (the impact model);
- :mod:`.methods`: every configured method on a window or a whole signal
  (:class:`WindowFeatures` with frozen :class:`FeatureParams`).
"""

from .methods import FEATURE_METHODS, FeatureParams, WindowFeatures, WindowSizeError
from .order_tracking import OrderTrackingParams, ShaftAngleEstimate, track_shaft_angle
from .windows import WindowSpec, tile_windows, window_size

__all__ = [
    "FEATURE_METHODS",
    "FeatureParams",
    "OrderTrackingParams",
    "ShaftAngleEstimate",
    "WindowFeatures",
    "WindowSizeError",
    "WindowSpec",
    "tile_windows",
    "track_shaft_angle",
    "window_size",
]
