"""The 19 parameters of a straight-line prediction path, as the compiled backend reads them.

``pp = [R_s (row-major), unit axis, angle, t_s, t_e - t_s]``: the start rotation, the
axis-angle of ``R_sᵀ R_e`` (the rotation scipy's Slerp interpolates), the start translation
and the translation to go. :func:`predictor_params` gives those of one
:class:`~ebvs_hybrid.servo.prediction.FeaturePredictor`; :func:`prediction_params` those of many
paths to the same end, with the same IEEE operations on arrays (column ``i`` is bit for bit
path ``i``'s). :func:`path_alpha` is the path parameter ``α = 1 - exp(-τ/β)`` on arrays.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["predictor_params", "prediction_params", "path_alpha", "path_alpha_one", "IDENTITY_PATH"]

IDENTITY_PATH = tuple([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0] + [1.0, 0.0, 0.0] + [0.0] * 7)  # no motion


def predictor_params(predictor) -> np.ndarray:
    """The 19 prediction parameters of a :class:`~ebvs_hybrid.servo.prediction.FeaturePredictor`:
    ``R_s`` (row-major), the unit axis and angle of ``R_sᵀ R_e`` (the rotation scipy's Slerp
    interpolates), ``t_s``, ``t_e - t_s`` (:func:`prediction_params` of one path)."""
    s, e = predictor.cMo_start, predictor.cMo_end
    return np.array(
        _pp_math(
            _SCALAR,
            [float(x) for x in s[:3, :3].ravel()],
            [float(x) for x in s[:3, 3]],
            [float(x) for x in e[:3, :3].ravel()],
            [float(x) for x in e[:3, 3]],
        )
    )


def prediction_params(cMo_start, cMo_end) -> np.ndarray:
    """``(19, m)``: :func:`predictor_params` of the paths from each ``cMo_start[i]`` (``(m,
    4, 4)``) to ``cMo_end`` (4×4), computed on arrays with the same IEEE operations as on
    one path's floats, so column i is bit for bit ``predictor_params`` of path i."""
    S = np.asarray(cMo_start, dtype=float)
    e = np.asarray(cMo_end, dtype=float)
    Rs = [np.ascontiguousarray(S[:, r, c]) for r in range(3) for c in range(3)]
    ts = [np.ascontiguousarray(S[:, r, 3]) for r in range(3)]
    out = _pp_math(_ARRAY, Rs, ts, [float(x) for x in e[:3, :3].ravel()], [float(x) for x in e[:3, 3]])
    return np.array([np.broadcast_to(x, (S.shape[0],)) for x in out], dtype=float)


class _ScalarOps:
    sqrt = staticmethod(math.sqrt)
    atan2 = staticmethod(math.atan2)

    @staticmethod
    def where(c, a, b):
        return a if c else b


class _ArrayOps:
    sqrt = staticmethod(np.sqrt)

    @staticmethod
    def atan2(y, x):  # the C library's atan2 (math.atan2), element by element
        return np.array([math.atan2(a, b) for a, b in zip(np.asarray(y).tolist(), np.asarray(x).tolist())], dtype=float)

    @staticmethod
    def where(c, a, b):
        return np.where(c, a, b)


_SCALAR, _ARRAY = _ScalarOps(), _ArrayOps()


def _pp_math(ops, Rs, ts, Re, te):
    """The prediction parameters from ``R_s`` (9, row-major), ``t_s``, ``R_e``, ``t_e``: only
    ``+ - * /``, ``sqrt``, comparisons and the C library's ``atan2``, the same on floats and on
    arrays. The axis-angle of ``R = R_sᵀ R_e`` from the quaternion of Shepperd's method (the
    largest of ``tr R, R_00, R_11, R_22`` picks the stable formula; any positive multiple of
    the quaternion gives the same axis and angle)."""
    S = [Rs[0:3], Rs[3:6], Rs[6:9]]
    E = [Re[0:3], Re[3:6], Re[6:9]]
    m = [[S[0][r] * E[0][c] + S[1][r] * E[1][c] + S[2][r] * E[2][c] for c in range(3)] for r in range(3)]
    tr = m[0][0] + m[1][1] + m[2][2]
    c0 = (
        (tr >= m[0][0]) & (tr >= m[1][1]) & (tr >= m[2][2])
        if ops is _ARRAY
        else (tr >= m[0][0] and tr >= m[1][1] and tr >= m[2][2])
    )
    c1 = (m[0][0] >= m[1][1]) & (m[0][0] >= m[2][2]) if ops is _ARRAY else (m[0][0] >= m[1][1] and m[0][0] >= m[2][2])
    c2 = m[1][1] >= m[2][2]
    w_ = ops.where
    # (x, y, z, w) for the four cases: trace, R_00, R_11, R_22 largest
    qx = w_(c0, m[2][1] - m[1][2], w_(c1, 1.0 - tr + 2.0 * m[0][0], w_(c2, m[1][0] + m[0][1], m[0][2] + m[2][0])))
    qy = w_(c0, m[0][2] - m[2][0], w_(c1, m[0][1] + m[1][0], w_(c2, 1.0 - tr + 2.0 * m[1][1], m[1][2] + m[2][1])))
    qz = w_(c0, m[1][0] - m[0][1], w_(c1, m[0][2] + m[2][0], w_(c2, m[1][2] + m[2][1], 1.0 - tr + 2.0 * m[2][2])))
    qw = w_(c0, 1.0 + tr, w_(c1, m[2][1] - m[1][2], w_(c2, m[0][2] - m[2][0], m[1][0] - m[0][1])))
    neg = qw < 0.0  # the shorter way round (angle ≤ π), as scipy's as_rotvec
    qx, qy, qz, qw = w_(neg, -qx, qx), w_(neg, -qy, qy), w_(neg, -qz, qz), w_(neg, -qw, qw)
    nv = ops.sqrt(qx * qx + qy * qy + qz * qz)
    zero = nv == 0.0
    safe = w_(zero, 1.0, nv)
    ang = w_(zero, 0.0, 2.0 * ops.atan2(nv, qw))
    axis = [w_(zero, 1.0, qx / safe), w_(zero, 0.0, qy / safe), w_(zero, 0.0, qz / safe)]
    return list(Rs) + axis + [ang] + list(ts) + [te[k] - ts[k] for k in range(3)]


def path_alpha(tau, beta):
    """``α = 1 - exp(-max(τ, 0)/β)`` on arrays (numpy's ``expm1``, as
    :meth:`FeaturePredictor.alpha <ebvs_hybrid.servo.prediction.FeaturePredictor.alpha>`)."""
    return -np.expm1(-np.maximum(tau, 0.0) / beta)


def path_alpha_one(tau: float, beta: float) -> float:
    """:func:`path_alpha` of one time (the same IEEE operations: the bits of the array form)."""
    return -float(np.expm1(-max(tau, 0.0) / beta))
