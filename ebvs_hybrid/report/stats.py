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

from ebvs_hybrid.hybrid.strategies import predicting_modes

__all__ = ["Z95", "wilson_interval", "median", "prediction_error"]

Z95 = 1.959963984540054  # the 0.975 quantile of the standard normal


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion: ``k`` successes in ``n`` trials.

    ``centre = (p + z²/2n) / (1 + z²/n)``, ``half = z √(p(1−p)/n + z²/4n²) / (1 + z²/n)``
    with ``p = k/n``; the default ``z`` gives a 95 % interval. Unlike the normal (Wald)
    interval it stays inside [0, 1] and is sensible at k = 0 or k = n. ``n = 0`` gives
    ``(nan, nan)``.

    >>> tuple(round(x, 3) for x in wilson_interval(8, 10))
    (0.49, 0.943)
    """
    if n < 0 or k < 0 or k > n:
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    z2 = z * z
    denom = 1 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / denom
    lo = 0.0 if k == 0 else max(0.0, centre - half)  # exact at the ends (no rounding)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return (lo, hi)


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
