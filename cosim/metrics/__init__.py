"""Metrics kernels (MODEL.md section 8): pure numpy/pandas, no SUMO.

time headway and TTC, streaming per-class histograms, the streaming warning log with near-crash
classification, collision attribution, and the study-shaped summary tables.
"""

from cosim.metrics.collisions import CAUSES, AttributionParams, attribute_collisions
from cosim.metrics.histogram import CLASSES, ClassHistogram, HeadwayHistogram, TtcHistogram
from cosim.metrics.kinematics import headway_and_ttc, time_headway, ttc
from cosim.metrics.tables import (
    ecdf,
    render_table,
    summary_tables,
    table_records,
    warning_stats,
)
from cosim.metrics.warning_log import OUTCOMES, WarningLog

__all__ = [
    "CAUSES",
    "CLASSES",
    "OUTCOMES",
    "AttributionParams",
    "ClassHistogram",
    "HeadwayHistogram",
    "TtcHistogram",
    "WarningLog",
    "attribute_collisions",
    "ecdf",
    "headway_and_ttc",
    "render_table",
    "summary_tables",
    "table_records",
    "time_headway",
    "ttc",
    "warning_stats",
]
