"""Validation of a model against a measurement: fit, compare (where it fails), explain.

Only the comparison metrics are re-exported here; drawing lives in
:mod:`diagbench.reporting.validation_plots` (imported on demand, matplotlib Agg).
"""
from diagbench.validation.metrics import (
    DEFAULT_BANDS,
    OVERALL_SIGNALS,
    Z99,
    band_errors,
    binned_errors,
    compare_summary,
    default_operating_points,
    estimate_lag,
    failure_intervals,
    resid_correlation,
    signal_metrics,
    to_jsonable,
)

__all__ = [
    "DEFAULT_BANDS",
    "OVERALL_SIGNALS",
    "Z99",
    "band_errors",
    "binned_errors",
    "compare_summary",
    "default_operating_points",
    "estimate_lag",
    "failure_intervals",
    "resid_correlation",
    "signal_metrics",
    "to_jsonable",
]
