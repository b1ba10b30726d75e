"""Pose estimation by virtual visual servoing (seed §4.1, eq. 2–5; Marchand & Chaumette 2002).

A virtual camera at ``cMo`` projects the model points ``oP`` (eq. 2,
``p = pr_ξ(cMo, oP)``); its twist ``v = -λ₁ L_p⁺ (p - p_d)`` (eq. 5, ``L_p`` the interaction
matrix of the projected points, eq. 4) is applied through the exponential map,
``cMo ← exp(v)⁻¹ cMo`` (as ViSP's ``vpPose::poseVirtualVS``), until the update vanishes.

Example
-------
>>> import numpy as np
>>> from ebvs_hybrid.camera import PinholeCamera
>>> from ebvs_hybrid.geometry import transl, transform_points
>>> cam = PinholeCamera(550, 550, 320, 240, 640, 480)
>>> P_o = np.array([[-0.05, 0.05, 0.05, -0.05], [-0.05, -0.05, 0.05, 0.05], [0, 0, 0, 0.0]])
>>> cMo = transl(0.01, -0.02, 0.6)
>>> est = estimate_pose(cam, P_o, cam.project(transform_points(cMo, P_o)))
>>> bool(np.allclose(est.cMo, cMo, atol=1e-8))
True
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import geometry as sm
from .camera import PinholeCamera
from .errors import VVSError

__all__ = ["PoseEstimate", "estimate_pose", "planar_initial_pose"]


@dataclass(frozen=True)
class PoseEstimate:
    """Result of :func:`estimate_pose`: the pose ``cMo``, the RMS reprojection residual in
    pixels and the number of VVS iterations."""

    cMo: np.ndarray
    residual: float
    iterations: int


def planar_initial_pose(camera: PinholeCamera, P_o: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """A closed-form first guess of ``cMo`` for coplanar points, from the plane-to-image
    homography (Zhang 1999, §3.1): ``H ∝ K [r1 r2 t]``."""
    c = P_o.mean(axis=1, keepdims=True)
    _, _, Vt = np.linalg.svd((P_o - c).T)
    oRp = Vt.T.copy()  # plane frame: x, y in the plane, z its normal
    if np.linalg.det(oRp) < 0:
        oRp[:, 2] *= -1
    P_p = oRp.T @ (P_o - c)
    xy = camera.normalized(uv)
    A = []
    for (X, Y), (x, y) in zip(P_p[:2].T, xy.T):
        A.append([X, Y, 1, 0, 0, 0, -x * X, -x * Y, -x])
        A.append([0, 0, 0, X, Y, 1, -y * X, -y * Y, -y])
    H = np.linalg.svd(np.asarray(A))[2][-1].reshape(3, 3)
    H /= np.linalg.norm(H[:, 0])
    if H[2, 2] < 0:  # the plane origin must be in front of the camera
        H = -H
    r1, r2, t = H[:, 0], H[:, 1], H[:, 2]
    U, _, Wt = np.linalg.svd(np.column_stack([r1, r2, np.cross(r1, r2)]))
    R = U @ Wt
    if np.linalg.det(R) < 0:
        R = U @ np.diag([1, 1, -1]) @ Wt
    cMp = sm.se3(R, t)
    oMp = sm.se3(oRp, c.ravel())
    return cMp @ sm.inv(oMp)


def estimate_pose(
    camera: PinholeCamera,
    P_o: np.ndarray,
    uv: np.ndarray,
    cMo0: np.ndarray | None = None,
    gain: float = 1.0,
    max_iter: int = 200,
    step_tol: float = 1e-10,
    max_residual: float = 5.0,
) -> PoseEstimate:
    """Estimate ``cMo`` from the image ``uv`` (2, N) of the model points ``P_o`` (3, N).

    Starts from ``cMo0``, or from :func:`planar_initial_pose` when it is ``None``. Stops when
    the twist norm falls below ``step_tol``; raises :class:`~ebvs_hybrid.errors.VVSError`
    when that does not happen within ``max_iter`` iterations, when a point falls behind the
    virtual camera, or when the residual is above ``max_residual`` px RMS.
    """
    P_o = np.asarray(P_o, dtype=float)
    p_d = np.asarray(uv, dtype=float)
    if not np.all(np.isfinite(p_d)):
        raise VVSError("vvs.features: got non-finite pixels; allowed: finite image points")
    try:
        return _vvs(camera, P_o, p_d, cMo0, gain, max_iter, step_tol, max_residual)
    except (np.linalg.LinAlgError, FloatingPointError, OverflowError) as exc:
        # A degenerate image (features on a line, coincident) has no pose: fail as VVS does.
        raise VVSError(f"vvs: {type(exc).__name__} ({exc}); allowed: features of a non-degenerate view of the target") from None


def _vvs(camera, P_o, p_d, cMo0, gain, max_iter, step_tol, max_residual) -> PoseEstimate:
    with np.errstate(divide="ignore", invalid="ignore"):
        cMo = planar_initial_pose(camera, P_o, p_d) if cMo0 is None else np.array(cMo0, dtype=float)
    if not np.all(np.isfinite(cMo)):
        raise VVSError("vvs: no initial pose (degenerate features); allowed: a non-degenerate view of the target")
    e_ref = p_d.T.reshape(-1)
    for it in range(1, max_iter + 1):
        P_c = sm.transform_points(cMo, P_o)
        if np.any(P_c[2] <= 1e-6):
            raise VVSError(f"vvs: a model point went behind the virtual camera at iteration {it}; allowed: a pose in front")
        p = camera.project(P_c)
        e = p.T.reshape(-1) - e_ref
        v = -gain * (np.linalg.pinv(camera.interaction_matrix(p, P_c[2])) @ e)
        cMo = sm.inv(sm.exp_twist(v)) @ cMo
        if not np.all(np.isfinite(cMo)):
            raise VVSError(f"vvs: non-finite pose at iteration {it}; allowed: a convergent estimate")
        if np.linalg.norm(v) < step_tol:
            break
    else:
        raise VVSError(f"vvs: no convergence in {max_iter} iterations (|v| = {np.linalg.norm(v):.3g}); allowed: a convergent estimate")
    P_c = sm.transform_points(cMo, P_o)
    residual = float(np.sqrt(np.mean((camera.project(P_c) - p_d) ** 2)))
    if residual > max_residual:
        raise VVSError(f"vvs.residual: got {residual:.3g} px RMS; allowed: at most {max_residual:g} px")
    return PoseEstimate(cMo=cMo, residual=residual, iterations=it)
