"""The numbers both report pages quote: the Wilson score interval of a success rate, a median
that skips missing values, and a run's prediction error.

Example
-------
>>> tuple(round(x, 3) for x in wilson_interval(8, 10))
(0.49, 0.943)
>>> median([1.0, None, float("nan"), 3.0])
2.0
"""

from __future__ import annotations

import math

import numpy as np

from ebvs_hybrid.analysis.intervals import Z95, wilson_interval
from ebvs_hybrid.hybrid.strategies import predicting_modes

__all__ = ["Z95", "wilson_interval", "median", "prediction_error"]


def median(values) -> float | None:
    """The median of the finite values, None when there is none."""
    a = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    return float(np.median(a)) if a.size else None


def prediction_error(result) -> float | None:
    """Max over OFF_PREDICT / OFF_ODOMETRY samples of ``‖s_ctrl - s‖∞`` (px); None when the
    law never ran on predicted features."""
    diag = getattr(result, "diagnostics", None)
    if isinstance(diag, dict) and "prediction_error_px" in diag:
        return diag["prediction_error_px"]
    cf = getattr(result, "controller_features", None)
    if cf is None:
        return None
    pred = np.isin(result.mode, predicting_modes())
    diff = np.abs(cf[pred] - result.features[pred])
    return float(np.nanmax(diff)) if pred.any() and np.isfinite(diff).any() else None
