"""The planned blind-zone path of ``predict-fov`` (the one definition of every engine and of
the planner, :mod:`~ebvs_hybrid.servo.fov_prediction`).

The straight path of :func:`~ebvs_hybrid.servo.path_params.path_pose` bent by a camera
displacement ``δ(α) ∈ R⁶`` (a twist in the camera frame) that is piecewise linear over the
``K + 1`` waypoints ``α_k = k/K``:

    cMo(α) = exp(δ(α)^) · cMo_line(α),   δ(α) = Σ_k max(0, 1 - |αK - k|) δ_k

(:func:`planned_path_pose`); ``exp`` is Rodrigues' formula (:func:`twist_exp`). The planner
chooses the ``δ_k``; the predictor, the compiled kernels and the planner's constraints all
evaluate this one function (numpy floats, CasADi expressions).

>>> from ebvs_hybrid.jit.ops import NUMPY
>>> from ebvs_hybrid.servo.path_params import IDENTITY_PATH
>>> R, t = planned_path_pose(NUMPY, IDENTITY_PATH, 0.5, [[0.0] * 6, [0.2, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0] * 6])
>>> [round(float(x), 12) for x in t]  # δ(0.5) = δ_1: a 0.2 m shift along x
[0.2, 0.0, 0.0]
"""

from __future__ import annotations

from ebvs_hybrid.jit.ops import add, dot, mul
from ebvs_hybrid.servo import path_params

__all__ = ["WAYPOINTS", "twist_exp", "waypoint_twist", "planned_path_pose", "planned_path_points"]

WAYPOINTS = 16  # K: the planner's segments (K + 1 waypoints, δ_0 = δ_K = 0)
_SERIES = 1e-12  # θ² below which exp uses its series (the closed form's 0/0 is avoided)


def twist_exp(ops, xi):
    """``(R rows, t)`` of ``exp([v; ω]^)``: ``R = I + A [ω]× + B [ω]×²``, ``t = (I + B [ω]× +
    C [ω]×²) v`` with ``A = sin θ/θ``, ``B = (1 - cos θ)/θ² = 2 sin²(θ/2)/θ²``, ``C = (θ - sin
    θ)/θ³``, ``θ = ‖ω‖`` (their series below ``θ² = 1e-12``; every branch finite, so a
    derivative through it is too)."""
    v, w = list(xi[:3]), list(xi[3:6])
    th2 = dot(w, w)
    big = th2 > _SERIES
    s2 = ops.where(big, th2, 1.0)
    th = ops.sqrt(s2)
    sn, hs = ops.sin(th), ops.sin(0.5 * th)
    A = ops.where(big, sn / th, 1.0 - th2 / 6.0)
    B = ops.where(big, 2.0 * (hs * hs) / s2, 0.5 - th2 / 24.0)
    C = ops.where(big, (th - sn) / (s2 * th), 1.0 / 6.0 - th2 / 120.0)
    W = [[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]]
    WW = [[dot(W[r], [W[0][c], W[1][c], W[2][c]]) for c in range(3)] for r in range(3)]
    eye = [[1.0 if r == c else 0.0 for c in range(3)] for r in range(3)]
    R = [[add(add(eye[r][c], mul(A, W[r][c])), mul(B, WW[r][c])) for c in range(3)] for r in range(3)]
    V = [[add(add(eye[r][c], mul(B, W[r][c])), mul(C, WW[r][c])) for c in range(3)] for r in range(3)]
    return R, [dot(V[r], v) for r in range(3)]


def _hat(ops, x):
    """``max(0, 1 - |x|)``: the weight of a waypoint at distance ``x`` (in segments)."""
    if type(x) is float:
        return max(0.0, 1.0 - abs(x))
    return ops.fmax(0.0, 1.0 - ops.fabs(x))


def waypoint_twist(ops, delta, alpha):
    """``δ(α)``, linear between the waypoints ``delta`` (``K + 1`` rows of 6, at ``α_k = k/K``)."""
    K = len(delta) - 1
    x = alpha * float(K)
    out: list = [0.0] * 6
    for k in range(K + 1):
        h = _hat(ops, x - float(k))
        out = [add(out[c], mul(h, delta[k][c])) for c in range(6)]
    return out


def planned_path_pose(ops, pp, alpha, delta, camera_line: bool = False):
    """``(R(α), t(α))`` of ``exp(δ(α)^) · cMo_line(α)``, the line of the path parameters ``pp``
    (:func:`~ebvs_hybrid.servo.path_params.path_pose`) and the waypoints ``delta``."""
    Rl, tl = path_params.path_pose(ops, pp, alpha, camera_line)
    Rb, tb = twist_exp(ops, waypoint_twist(ops, delta, alpha))
    R = [[dot(Rb[r], [Rl[0][c], Rl[1][c], Rl[2][c]]) for c in range(3)] for r in range(3)]
    return R, [add(dot(Rb[r], tl), tb[r]) for r in range(3)]


def planned_path_points(ops, pp, alpha, delta, P_o, camera_line: bool = False):
    """The camera-frame points ``cMo(α) oP`` of the planned path (``P_o`` 3 rows of
    constants): lists ``X, Y, Z``."""
    R, t = planned_path_pose(ops, pp, alpha, delta, camera_line)
    cols = [[P_o[0][j], P_o[1][j], P_o[2][j]] for j in range(len(P_o[0]))]
    return tuple([add(dot(R[r], Pj), t[r]) for Pj in cols] for r in range(3))
