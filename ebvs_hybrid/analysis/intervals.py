"""Confidence intervals of the success rates the analyses and reports quote.

>>> tuple(round(x, 3) for x in wilson_interval(8, 10))
(0.49, 0.943)
"""

from __future__ import annotations

import math

__all__ = ["Z95", "wilson_interval"]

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
