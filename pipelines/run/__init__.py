"""A run: the chain of stages, cached by content in a run directory (docs/pipelines.md)."""
