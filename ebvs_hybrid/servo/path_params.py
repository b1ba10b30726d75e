"""The 25 parameters of a straight-line prediction path, and the path itself (the one
definition of every engine).

``pp = [R_s (row-major), unit axis, angle, t_s, t_e - t_s, ᵒp_s, ᵒp_e - ᵒp_s]``: the start
rotation, the axis-angle of ``R_sᵀ R_e`` (the rotation SLERP interpolates), the start
translation and the translation to go, the camera centres in the target frame (``ᵒp = -Rᵀ
t``). :func:`path_pose` is the pose ``cMo(α)`` of seed eq. 7-8 from them, on every backend;
:func:`predictor_params` gives those of one
:class:`~ebvs_hybrid.servo.prediction.FeaturePredictor`; :func:`prediction_params` those of many
paths to the same end, with the same IEEE operations on arrays (column ``i`` is bit for bit
path ``i``'s). :func:`path_alpha` is the path parameter ``α = 1 - exp(-τ/β)`` on arrays.
"""

from __future__ import annotations

import math

import numpy as np

from ebvs_hybrid.jit.ops import add, dot, mul

__all__ = [
    "predictor_params",
    "prediction_params",
    "path_alpha",
    "path_alpha_one",
    "path_pose",
    "path_points",
    "IDENTITY_PATH",
    "N_PATH",
]

N_PATH = 25  # the length of pp
IDENTITY_PATH = tuple([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0] + [1.0, 0.0, 0.0] + [0.0] * 13)  # no motion


def path_pose(ops, pp, alpha, camera_line: bool):
    """``(R(α), t(α))`` of the straight blind path (seed eq. 7-8, the start pose at ``α = 0``):
    ``R(α) = R_s (I + sin θ K + 2 sin²(θ/2) K²)``, ``θ = α · angle`` (Rodrigues on the axis
    ``K`` of ``R_sᵀ R_e``: SLERP), ``t(α) = t_s + α (t_e - t_s)`` (``seed``) or
    ``-R(α) (ᵒp_s + α (ᵒp_e - ᵒp_s))`` (``camera-line``: the centre on the chord).

    >>> from ebvs_hybrid.jit.ops import NUMPY
    >>> R, t = path_pose(NUMPY, IDENTITY_PATH, 0.5, False)
    >>> [float(x) for x in t]
    [0.0, 0.0, 0.0]
    """
    Rs = [pp[0:3], pp[3:6], pp[6:9]]
    k0, k1, k2 = pp[9], pp[10], pp[11]
    th = alpha * pp[12]
    sn, hs = ops.sin(th), ops.sin(0.5 * th)
    vc = 2.0 * (hs * hs)  # 1 - cos θ without cancellation
    K = [[0.0, -k2, k1], [k2, 0.0, -k0], [-k1, k0, 0.0]]
    KK = [[dot(K[r], [K[0][c], K[1][c], K[2][c]]) for c in range(3)] for r in range(3)]
    Rr = [[add(add(1.0 if r == c else 0.0, mul(sn, K[r][c])), mul(vc, KK[r][c])) for c in range(3)] for r in range(3)]
    Rp = [[dot(Rs[r], [Rr[0][c], Rr[1][c], Rr[2][c]]) for c in range(3)] for r in range(3)]
    if camera_line:
        centre = [pp[19 + r] + alpha * pp[22 + r] for r in range(3)]
        return Rp, [-dot(Rp[r], centre) for r in range(3)]
    return Rp, [pp[13 + r] + alpha * pp[16 + r] for r in range(3)]


def path_points(ops, pp, alpha, P_o, camera_line: bool):
    """The camera-frame points ``cMo(α) oP`` of the path (:func:`path_pose`; ``P_o`` 3 rows of
    constants): lists ``X, Y, Z``."""
    R, t = path_pose(ops, pp, alpha, camera_line)
    cols = [[P_o[0][j], P_o[1][j], P_o[2][j]] for j in range(len(P_o[0]))]
    return tuple([add(dot(R[r], Pj), t[r]) for Pj in cols] for r in range(3))


def predictor_params(predictor) -> np.ndarray:
    """The 25 prediction parameters of a :class:`~ebvs_hybrid.servo.prediction.FeaturePredictor`:
    ``R_s`` (row-major), the unit axis and angle of ``R_sᵀ R_e`` (the rotation scipy's Slerp
    interpolates), ``t_s``, ``t_e - t_s``, ``ᵒp_s``, ``ᵒp_e - ᵒp_s`` (:func:`prediction_params`
    of one path)."""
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


def _centre(R, t):
    """``ᵒp = -Rᵀ t`` for ``R`` row-major (9 scalars or arrays) and ``t`` (3)."""
    return [-(R[r] * t[0] + R[3 + r] * t[1] + R[6 + r] * t[2]) for r in range(3)]


def prediction_params(cMo_start, cMo_end) -> np.ndarray:
    """``(25, m)``: :func:`predictor_params` of the paths from each ``cMo_start[i]`` (``(m,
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
    ps, pe = _centre(Rs, ts), _centre(Re, te)
    return (
        list(Rs) + axis + [ang] + list(ts) + [te[k] - ts[k] for k in range(3)] + ps + [pe[k] - ps[k] for k in range(3)]
    )


def path_alpha(tau, beta):
    """``α = 1 - exp(-max(τ, 0)/β)`` on arrays (numpy's ``expm1``, as
    :meth:`FeaturePredictor.alpha <ebvs_hybrid.servo.prediction.FeaturePredictor.alpha>`)."""
    return -np.expm1(-np.maximum(tau, 0.0) / beta)


def path_alpha_one(tau: float, beta: float) -> float:
    """:func:`path_alpha` of one time (the same IEEE operations: the bits of the array form)."""
    return -float(np.expm1(-max(tau, 0.0) / beta))
