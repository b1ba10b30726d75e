"""The rule on a scenario's desired features ``s*``: N ≥ 4 image points (four in the seed),
written ``target.desired_features_px = [u1, v1, ..., uN, vN]`` (2N numbers), distinct, and with
four of them no three on a line, so that the pose of the target (VVS, the plane-to-image
homography) and a 2N × 6 interaction matrix of rank 6 exist.

Example
-------
>>> features_from_list([249, 156, 382, 156, 388, 305, 247, 304]).shape
(2, 4)
>>> features_from_list([1, 2, 3])
Traceback (most recent call last):
...
ebvs_hybrid.errors.ModelError: target.desired_features_px: got [1, 2, 3]; allowed: an even number 2N of pixel coordinates, N ≥ 4
"""

from __future__ import annotations

from itertools import combinations

import numpy as np

from ebvs_hybrid.errors import ModelError

__all__ = [
    "FEATURES_FIELD",
    "FEATURES_ALLOWED",
    "MIN_POINTS",
    "MIN_FEATURE_SEPARATION_PX",
    "features_from_list",
    "check_features",
]

FEATURES_FIELD = "target.desired_features_px"
MIN_POINTS = 4  # the fewest points of a defined pose and a rank-6 interaction matrix
FEATURES_ALLOWED = f"an even number 2N of pixel coordinates, N ≥ {MIN_POINTS}"
MIN_FEATURE_SEPARATION_PX = 1.0
_PIXEL_RANGE = 1e5  # |u|, |v| at most this (a file's typo, not an image point)


def features_from_list(value) -> np.ndarray:
    """``s*`` ``(2, N)`` from the file's flat list ``[u1, v1, ..., uN, vN]``, or the one-line
    error naming :data:`FEATURES_FIELD` (an odd count, fewer than 4 points, a non-number)."""
    if (
        not isinstance(value, list)
        or len(value) % 2
        or len(value) < 2 * MIN_POINTS
        or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value)
    ):
        raise ModelError(FEATURES_FIELD, value, FEATURES_ALLOWED)
    try:
        flat = np.array(value, dtype=float)
    except OverflowError:  # an integer beyond the float range
        raise ModelError(FEATURES_FIELD, value, FEATURES_ALLOWED + " (finite)") from None
    if not np.all(np.isfinite(flat)) or np.any(np.abs(flat) > _PIXEL_RANGE):
        raise ModelError(FEATURES_FIELD, value, f"numbers in {-_PIXEL_RANGE:g}..{_PIXEL_RANGE:g}")
    return flat.reshape(-1, 2).T


def check_features(s: np.ndarray) -> np.ndarray:
    """``s`` if it is ``(2, N)``, N ≥ 4, finite, its points distinct (at least
    :data:`MIN_FEATURE_SEPARATION_PX` apart) and four of them with no three on a line (each at
    least that far from the line through two others; with N = 4, the four themselves);
    otherwise the target is degenerate and neither the pose nor the law is defined."""
    if s.ndim != 2 or s.shape[0] != 2 or s.shape[1] < MIN_POINTS or not np.all(np.isfinite(s)):
        raise ModelError(FEATURES_FIELD, s.T.reshape(-1).tolist() if s.ndim == 2 else s.tolist(), FEATURES_ALLOWED)
    N = s.shape[1]
    if N == MIN_POINTS:
        bad = _collinear(s, (0, 1, 2, 3))
        if bad is not None:
            raise ModelError(FEATURES_FIELD, _flat(s), f"four distinct points, no three on a line ({_named(bad)} are)")
        return s
    for a, b in combinations(range(N), 2):
        if np.hypot(*(s[:, a] - s[:, b])) < MIN_FEATURE_SEPARATION_PX:
            raise ModelError(FEATURES_FIELD, _flat(s), f"distinct points ({_named((a, b))} coincide)")
    if not any(_collinear(s, quad) is None for quad in combinations(range(N), 4)):
        raise ModelError(FEATURES_FIELD, _flat(s), "points of which four have no three on a line")
    return s


def _collinear(s: np.ndarray, quad) -> tuple | None:
    """The first three of the points ``quad`` on a line (or too close), None if there are none."""
    for tri in combinations(quad, 3):
        P = s[:, tri]
        sides = [np.hypot(*(P[:, a] - P[:, b])) for a, b in ((0, 1), (1, 2), (0, 2))]
        area2 = abs((P[0, 1] - P[0, 0]) * (P[1, 2] - P[1, 0]) - (P[0, 2] - P[0, 0]) * (P[1, 1] - P[1, 0]))
        if min(sides) < MIN_FEATURE_SEPARATION_PX or area2 / max(sides) < MIN_FEATURE_SEPARATION_PX:
            return tri
    return None


def _flat(s: np.ndarray) -> list:
    return s.T.reshape(-1).tolist()


def _named(idx) -> str:
    return "features " + ", ".join(str(i + 1) for i in idx)
