"""The stages: objects in, files out. Each reads what the stage before it wrote
(simulate or import -> dataset, features -> Parquet table, detect -> evaluation and models)."""
