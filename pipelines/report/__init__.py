"""The evaluation report: report.json (the machine-readable document), report.md and a
self-contained report.html with its figures."""

from gearcm.pipelines.report.document import build_report, write_report
from gearcm.pipelines.report.summary import METRIC_KEYS, REPORT_KEYS, SCHEMA, summarise, verdict_paragraph

__all__ = ["METRIC_KEYS", "REPORT_KEYS", "SCHEMA", "build_report", "summarise", "verdict_paragraph", "write_report"]
