"""The metrics of a batch as a table: one array of length N per name of :data:`METRIC_NAMES`
(a single run's ``result.metrics``, ``time_in_mode`` split per mode), and its empty form (an
``invalid_start`` row: counts -1, floats NaN).

>>> empty_metrics(2)["outcome"].tolist(), empty_metrics(2)["frames"].tolist()
(['invalid_start', 'invalid_start'], [-1, -1])
"""

from __future__ import annotations

import numpy as np

INVALID_START = "invalid_start"
METRIC_NAMES = (
    "converged",
    "outcome",
    "final_error_px",
    "t_final",
    "n_events",
    "n_crossings",
    "mode_switches",
    "off_intervals",
    "time_in_mode_ON",
    "time_in_mode_OFF_HOLD",
    "time_in_mode_OFF_PREDICT",
    "frames",
    "images_processed",
    "min_border_margin_px",
    "min_inter_event_time",
)


INT_METRICS = ("n_events", "n_crossings", "mode_switches", "off_intervals", "frames", "images_processed")


def empty_metrics(N):
    m = {}
    for k in METRIC_NAMES:
        if k == "converged":
            m[k] = np.zeros(N, bool)
        elif k == "outcome":
            m[k] = np.full(N, INVALID_START, dtype=object)
        elif k in INT_METRICS:
            m[k] = np.full(N, -1, dtype=np.int64)
        else:
            m[k] = np.full(N, np.nan)
    return m
