"""gearcm.pipelines: everything that touches the outside world.

Sub-packages, lowest layer first (docs/architecture.md; a module imports only its own
layer and those below):

- :mod:`.errors`, :mod:`.common`: the one error hierarchy; atomic writes, hashes, JSON, clock;
- :mod:`.formats`: MCAP recordings, the dataset manifest, features tables, torque series,
  real recordings by format, channel export; :mod:`.executors`: local processes or Dask;
- :mod:`.config`: the run config's schema and its loading (TOML, ``extends``, ``--set``);
- :mod:`.history`: the history database of evaluations, trends and regressions;
- :mod:`.stages`: simulate, import, features, detect, dynamics (objects in, files out);
- :mod:`.report`: report.json, report.md, report.html and figures;
- :mod:`.run`: the cached chain of stages in a run directory, and its lock;
- :mod:`.cli`: the ``gearcm`` commands, thin over the above.
"""

from gearcm import __version__

__all__ = ["__version__"]
