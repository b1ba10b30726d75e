"""SE(3) helpers on top of :mod:`scipy.spatial.transform`.

Conventions (docs/design.md, *Conventions*): ``aMb`` is the 4×4 homogeneous pose of frame ``b`` expressed in
frame ``a``; twists are ``[vx, vy, vz, ωx, ωy, ωz]`` (linear first), expressed in the frame
their name says.

Example
-------
>>> import numpy as np
>>> T = transl(0.1, 0.0, 0.5) @ rpy2tr(0.0, 0.0, np.pi / 2)
>>> np.allclose(inv(T) @ T, np.eye(4))
True
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from ebvs_hybrid.jit.ops import add, dot, mul, sub

__all__ = [
    "held_twist",
    "se3",
    "transl",
    "rpy2tr",
    "tr2rpy",
    "inv",
    "skew",
    "exp_twist",
    "log_pose",
    "twist_transform",
    "flange_twist",
    "flange_twists",
    "compose_rotations",
    "chord_distance",
    "camera_twist",
    "interpolate",
    "transform_points",
]


def se3(R: np.ndarray, t) -> np.ndarray:
    """Build the 4×4 pose ``[[R, t], [0, 1]]``."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(t, dtype=float).reshape(3)
    return T


def transl(x: float, y: float, z: float) -> np.ndarray:
    """Pure translation."""
    return se3(np.eye(3), (x, y, z))


def rpy2tr(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rotation ``Rz(yaw) Ry(pitch) Rx(roll)`` (radians) as a 4×4 pose, the ZYX convention of
    the Robotics Toolbox's ``rpy2tr``."""
    return se3(Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix(), (0.0, 0.0, 0.0))


def tr2rpy(T: np.ndarray) -> np.ndarray:
    """Inverse of :func:`rpy2tr`: ``[roll, pitch, yaw]`` in radians."""
    yaw, pitch, roll = Rotation.from_matrix(T[:3, :3]).as_euler("ZYX")
    return np.array([roll, pitch, yaw])


def inv(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform, ``[[Rᵀ, -Rᵀt], [0, 1]]`` (no general matrix inverse)."""
    R = T[:3, :3]
    t = T[:3, 3]
    Ti = np.eye(4)
    Ti[:3, :3] = R.T
    Ti[:3, 3] = -R.T @ t
    return Ti


def skew(w) -> np.ndarray:
    """The cross-product matrix ``[w]×`` with ``[w]× x = w × x``."""
    wx, wy, wz = np.asarray(w, dtype=float).reshape(3)
    return np.array([[0.0, -wz, wy], [wz, 0.0, -wx], [-wy, wx, 0.0]])


def exp_twist(xi, dt: float = 1.0) -> np.ndarray:
    """Exponential map of the twist ``xi = [v; ω]`` applied for ``dt``: the displacement
    ``exp(dt·[ξ]^)`` of a frame moving with constant body twist ``xi`` (ViSP's
    ``vpExponentialMap::direct``).

    With ``θ = ‖ω‖dt``, ``R = exp([ω dt]×)`` and
    ``t = (I + (1-cos θ)/θ² [ωdt]× + (θ - sin θ)/θ³ [ωdt]×²) v dt``.

    >>> np.allclose(exp_twist([1, 0, 0, 0, 0, 0], 0.5)[:3, 3], [0.5, 0, 0])
    True
    """
    xi = np.asarray(xi, dtype=float).reshape(6)
    v = xi[:3] * dt
    w = xi[3:] * dt
    th = float(np.linalg.norm(w))
    W = skew(w)
    if th < 1e-9:
        V = np.eye(3) + 0.5 * W
    else:
        # 1 - cos θ = 2 sin²(θ/2), without the cancellation of 1 - cos θ at small θ
        V = np.eye(3) + 2.0 * np.sin(0.5 * th) ** 2 / th**2 * W + (th - np.sin(th)) / th**3 * (W @ W)
    return se3(Rotation.from_rotvec(w).as_matrix(), V @ v)


def log_pose(T: np.ndarray) -> np.ndarray:
    """Inverse of :func:`exp_twist` with ``dt = 1``: the twist ``[v; ω]`` with
    ``exp_twist(log_pose(T)) == T`` (rotation angle below π)."""
    w = Rotation.from_matrix(T[:3, :3]).as_rotvec()
    th = float(np.linalg.norm(w))
    W = skew(w)
    if th < 1e-5:  # series form: 1 - cos(θ) underflows relative to θ² below this
        Vinv = np.eye(3) - 0.5 * W + (W @ W) / 12.0
    else:
        Vinv = (
            np.eye(3)
            - 0.5 * W
            # θ sin θ / (2 (1 - cos θ)) = (θ/2) cot(θ/2), without the cancellation of 1 - cos θ
            + (1.0 / th**2) * (1.0 - 0.5 * th / np.tan(0.5 * th)) * (W @ W)
        )
    return np.concatenate([Vinv @ T[:3, 3], w])


def twist_transform(aMb: np.ndarray) -> np.ndarray:
    """The 6×6 matrix ``aVb`` that maps a twist expressed in frame ``b`` to the same rigid
    motion expressed in frame ``a``: ``aVb = [[R, [t]× R], [0, R]]`` (ViSP's
    ``vpVelocityTwistMatrix``), with ``aMb = [R, t]``."""
    R = aMb[:3, :3]
    V = np.zeros((6, 6))
    V[:3, :3] = R
    V[3:, 3:] = R
    V[:3, 3:] = skew(aMb[:3, 3]) @ R
    return V


def _flange_frame(wMc: np.ndarray, eMc: np.ndarray) -> np.ndarray:
    """The camera pose seen from a frame at the flange origin with the base's axes:
    ``[wRc, wRe ᵉt_c]`` (the twist transform of :func:`flange_twist` is built on it)."""
    R = wMc[:3, :3]
    return se3(R, -R @ inv(eMc)[:3, 3])


def flange_twist(wMc: np.ndarray, eMc: np.ndarray, v_c) -> np.ndarray:
    """The flange twist ``[v_e; ω]`` in the base frame (``v_e`` the velocity of the flange
    origin) of the rigid motion whose camera twist in the camera frame is ``v_c``:
    ``ω = wRc ω_c``, ``v_e = wRc v_c + (wRe ᵉt_c) × ω`` (the adjoint of ``[wRc, wRe ᵉt_c]``).

    >>> import numpy as np
    >>> eMc = transl(0, 0, 0.1)
    >>> v = flange_twist(np.eye(4), eMc, [0, 0, 0, 0, 1.0, 0])  # camera turning about its y axis
    >>> v.round(3).tolist()  # the flange, 0.1 m behind, moves along -x
    [-0.1, 0.0, 0.0, 0.0, 1.0, 0.0]
    """
    return twist_transform(_flange_frame(wMc, eMc)) @ np.asarray(v_c, dtype=float)


def compose_rotations(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A_i B_i`` for stacks of rotations ``(m, 3, 3)`` (or one ``(3, 3)`` for all), each
    entry the sum of three products in order (numpy's einsum loop: the same bits for one
    product and for many, unlike a BLAS product)."""
    return np.einsum("...ij,...jk->...ik", A, B)


def _rotate(R, x):
    """``R_i x_i`` for ``R`` ``(m, 3, 3)`` and ``x`` ``(3, m)``, element by element: ``(3, m)``."""
    return (R[:, :, 0] * x[0][:, None] + R[:, :, 1] * x[1][:, None] + R[:, :, 2] * x[2][:, None]).T


def flange_twists(wRc: np.ndarray, eMc: np.ndarray, V: np.ndarray) -> np.ndarray:
    """:func:`flange_twist` of ``m`` motions at once, element by element: ``wRc`` ``(m, 3,
    3)`` the camera rotations, ``V`` ``(6, m)`` the camera twists; ``(6, m)``:
    ``ω = wRc ω_c``, ``v_e = wRc v_c - (wRc ᶜp_e) × ω`` (``ᶜp_e`` the flange origin in the
    camera frame)."""
    V = np.asarray(V, dtype=float)
    p_e = -eMc[:3, :3].T @ eMc[:3, 3]  # inv(eMc)'s translation
    w = _rotate(wRc, V[3:])
    pe_w = (wRc[:, :, 0] * p_e[0] + wRc[:, :, 1] * p_e[1] + wRc[:, :, 2] * p_e[2]).T
    cross = np.stack(
        [pe_w[1] * w[2] - pe_w[2] * w[1], pe_w[2] * w[0] - pe_w[0] * w[2], pe_w[0] * w[1] - pe_w[1] * w[0]]
    )
    return np.vstack([_rotate(wRc, V[:3]) - cross, w])


def camera_twist(wMc: np.ndarray, eMc: np.ndarray, v_e) -> np.ndarray:
    """Inverse of :func:`flange_twist`: the camera twist (camera frame) of the motion whose
    flange twist in the base frame is ``v_e``, at the camera pose ``wMc`` (:func:`held_twist`)."""
    cRw = np.asarray(wMc, dtype=float)[:3, :3].T.tolist()
    c_pe = inv(np.asarray(eMc, dtype=float))[:3, 3].tolist()
    return np.array(held_twist(cRw, c_pe, np.asarray(v_e, dtype=float).tolist()), dtype=float)


def held_twist(cRw, c_pe, v_e):
    """The camera twist (camera frame) of a flange twist ``v_e = [v; ω]`` held in the base
    frame (OFF_HOLD with ``hold_frame = "base"``), the one definition of every engine:
    ``[cRw v + ᶜp_e × (cRw ω); cRw ω]``, ``ᶜp_e`` the flange origin in the camera frame
    (``cRw`` rows and ``ᶜp_e`` of scalars, arrays or CasADi expressions).

    >>> [x + 0.0 for x in held_twist([[1, 0, 0], [0, 1, 0], [0, 0, 1]], [0.0, 0.0, -0.1], [0, 0, 0, 0, 1.0, 0])]
    [0.1, 0.0, 0.0, 0.0, 1.0, 0.0]
    """
    w = [dot(cRw[r], v_e[3:6]) for r in range(3)]
    v = [dot(cRw[r], v_e[0:3]) for r in range(3)]
    cross = [
        sub(mul(c_pe[1], w[2]), mul(c_pe[2], w[1])),
        sub(mul(c_pe[2], w[0]), mul(c_pe[0], w[2])),
        sub(mul(c_pe[0], w[1]), mul(c_pe[1], w[0])),
    ]
    return [add(v[r], cross[r]) for r in range(3)] + w


def chord_distance(P: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """The largest distance of the points ``P`` (K, 3) from the segment ``a → b``.

    >>> chord_distance(np.array([[0.5, 0.2, 0.0]]), np.zeros(3), np.array([1.0, 0, 0]))
    0.2
    """
    ab = b - a
    L2 = float(ab @ ab)
    s = np.clip((P - a) @ ab / L2, 0.0, 1.0) if L2 > 0 else np.zeros(len(P))
    return float(np.max(np.linalg.norm(P - a - s[:, None] * ab, axis=1)))


def interpolate(T0: np.ndarray, T1: np.ndarray, alpha) -> np.ndarray:
    """Straight-line pose interpolation: translation lerp and rotation SLERP
    (seed eq. 7–8 with the start pose at ``alpha = 0``, see docs/design.md, *The hybrid automaton*).

    ``alpha`` may be a scalar (returns 4×4) or an array (returns (K, 4, 4)).

    >>> T = interpolate(np.eye(4), transl(1, 0, 0), 0.25)
    >>> float(T[0, 3])
    0.25
    """
    a = np.asarray(alpha, dtype=float)
    slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([T0[:3, :3], T1[:3, :3]])))
    flat = a.reshape(-1)
    R = slerp(np.clip(flat, 0.0, 1.0)).as_matrix()
    out = np.tile(np.eye(4), (flat.size, 1, 1))
    out[:, :3, :3] = R
    out[:, :3, 3] = T0[:3, 3] + flat[:, None] * (T1[:3, 3] - T0[:3, 3])
    return out[0] if a.ndim == 0 else out.reshape(a.shape + (4, 4))


def transform_points(aMb: np.ndarray, P_b: np.ndarray) -> np.ndarray:
    """Map (3, N) points from frame ``b`` to frame ``a``."""
    P_b = np.asarray(P_b, dtype=float)
    return aMb[:3, :3] @ P_b + aMb[:3, 3:4]
