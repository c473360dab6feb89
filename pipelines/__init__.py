"""gearcm.pipelines: configs, datasets, caching, executors and the ``gearcm`` CLI."""

from gearcm import __version__

__all__ = ["__version__"]
