"""Run configs: the pydantic models of every section (:mod:`.schema`) and reading,
overriding and hashing a config file (:mod:`.loader`)."""

from gearcm.pipelines.config.loader import (
    apply_overrides,
    config_hash,
    load_config,
    merge_tables,
    parse_config,
    parse_override,
    resolved,
)
from gearcm.pipelines.config.schema import (
    Config,
    DetectSection,
    DynamicsSection,
    FeaturesSection,
    RecordingsSection,
    RunSection,
    SimulateSection,
    WindowsSection,
)

__all__ = [
    "Config",
    "DetectSection",
    "DynamicsSection",
    "FeaturesSection",
    "RecordingsSection",
    "RunSection",
    "SimulateSection",
    "WindowsSection",
    "apply_overrides",
    "config_hash",
    "load_config",
    "merge_tables",
    "parse_config",
    "parse_override",
    "resolved",
]
