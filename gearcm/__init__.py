"""gearcm: gearbox condition monitoring, from physics-based simulation to damage detection.

The stages are sub-packages: :mod:`gearcm.simulate`, :mod:`gearcm.features` and
:mod:`gearcm.detect` are pure libraries (arrays in, arrays and tables out);
:mod:`gearcm.pipelines` owns configs, files, runs, the history and the ``gearcm`` CLI.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("gearcm")
except PackageNotFoundError:  # a source tree that is not installed
    __version__ = "0+unknown"
