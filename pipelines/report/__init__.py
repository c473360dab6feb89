"""The evaluation report: report.json (the machine-readable document), report.md and a
self-contained report.html with its figures."""

from gearcm.pipelines.report.document import (
    METRIC_KEYS,
    REPORT_KEYS,
    SCHEMA,
    build_report,
    summarise,
    verdict_paragraph,
    write_report,
)

__all__ = ["METRIC_KEYS", "REPORT_KEYS", "SCHEMA", "build_report", "summarise", "verdict_paragraph", "write_report"]
