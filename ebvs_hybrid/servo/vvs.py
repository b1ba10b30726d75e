"""Pose estimation by virtual visual servoing (seed §4.1, eq. 2–5; Marchand & Chaumette 2002).

A virtual camera at ``cMo`` projects the model points ``oP`` (eq. 2,
``p = pr_ξ(cMo, oP)``); its twist ``v = -λ₁ L_p⁺ (p - p_d)`` (eq. 5, ``L_p`` the interaction
matrix of the projected points, eq. 4) is applied through the exponential map,
``cMo ← exp(v)⁻¹ cMo`` (as ViSP's ``vpPose::poseVirtualVS``), until the update vanishes.

Example
-------
>>> import numpy as np
>>> from ebvs_hybrid.model.camera import PinholeCamera
>>> from ebvs_hybrid.model.geometry import transl, transform_points
>>> cam = PinholeCamera(550, 550, 320, 240, 640, 480)
>>> P_o = np.array([[-0.05, 0.05, 0.05, -0.05], [-0.05, -0.05, 0.05, 0.05], [0, 0, 0, 0.0]])
>>> cMo = transl(0.01, -0.02, 0.6)
>>> est = estimate_pose(cam, P_o, cam.project(transform_points(cMo, P_o)))
>>> bool(np.allclose(est.cMo, cMo, atol=1e-8))
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from ebvs_hybrid.errors import VVSError
from ebvs_hybrid.model import camera as camera_model
from ebvs_hybrid.model import geometry as sm
from ebvs_hybrid.model.camera import PinholeCamera

__all__ = ["PoseEstimate", "estimate_pose", "estimate_poses", "planar_initial_pose"]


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

    Each iteration is one call of a compiled step (:class:`VVSStep`: the Gauss-Newton step
    ``L⁺e`` by a Cholesky solve of ``LᵀL``, the exponential map), the exact ``np.linalg.pinv``
    step for an ill-conditioned ``LᵀL``; without CasADi, the numpy loop with ``pinv``
    throughout. Both give the same pose to rounding (the same fixed point).
    """
    P_o = np.asarray(P_o, dtype=float)
    p_d = np.asarray(uv, dtype=float)
    if not np.isfinite(p_d).all():
        raise VVSError("vvs.features: got non-finite pixels; allowed: finite image points")
    if p_d.ndim == 2 and p_d.shape[1] > 1 and float(np.ptp(p_d, axis=1).max()) < 1e-6:
        # Coincident image points: a target infinitely far away fits them (residual → 0); no pose.
        raise VVSError("vvs.features: got coincident image points; allowed: a non-degenerate view of the target")
    try:
        if cMo0 is None:
            with np.errstate(divide="ignore", invalid="ignore"):
                cMo = planar_initial_pose(camera, P_o, p_d)
        else:
            cMo = np.array(cMo0, dtype=float)
        if not np.isfinite(cMo).all():
            raise VVSError("vvs: no initial pose (degenerate features); allowed: a non-degenerate view of the target")
        step = VVSStep.get(P_o.shape[1]) if P_o.ndim == 2 and p_d.shape == (2, P_o.shape[1]) else None
        if step is None:
            return _vvs(camera, P_o, p_d, cMo, gain, max_iter, step_tol, max_residual)
        T, it, err, residual = step.solve_one(camera, P_o, p_d, cMo, gain, max_iter, step_tol)
        if err is not None:
            raise VVSError(err)
        if residual > max_residual:
            raise VVSError(f"vvs.residual: got {residual:.3g} px RMS; allowed: at most {max_residual:g} px")
        return PoseEstimate(cMo=T, residual=residual, iterations=it)
    except (np.linalg.LinAlgError, FloatingPointError, OverflowError) as exc:
        # A degenerate image (features on a line, coincident) has no pose: fail as VVS does.
        raise VVSError(
            f"vvs: {type(exc).__name__} ({exc}); allowed: features of a non-degenerate view of the target"
        ) from None


def _residual(camera, P_o, p_d, cMo) -> float:
    P_c = sm.transform_points(cMo, P_o)
    return float(np.sqrt(np.mean((camera.project(P_c) - p_d) ** 2)))


def _pinv_step(camera, P_o, p_d, cMo, gain):
    """One VVS iteration of the reference loop: ``(cMo', |v|)`` with ``v = -gain L⁺ e``
    (``np.linalg.pinv``); None when a point is behind the virtual camera."""
    P_c = sm.transform_points(cMo, P_o)
    if np.any(P_c[2] <= 1e-6):
        return None, None
    p = camera.project(P_c)
    e = p.T.reshape(-1) - p_d.T.reshape(-1)
    v = -gain * (np.linalg.pinv(camera.interaction_matrix(p, P_c[2])) @ e)
    return sm.inv(sm.exp_twist(v)) @ cMo, float(np.linalg.norm(v))


def _vvs(camera, P_o, p_d, cMo, gain, max_iter, step_tol, max_residual) -> PoseEstimate:
    """The numpy loop (``np.linalg.pinv`` every iteration)."""
    vn = float("nan")
    for it in range(1, max_iter + 1):
        cMo, vn = _pinv_step(camera, P_o, p_d, cMo, gain)
        if cMo is None:
            raise VVSError(
                f"vvs: a model point went behind the virtual camera at iteration {it}; allowed: a pose in front"
            )
        if not np.all(np.isfinite(cMo)):
            raise VVSError(f"vvs: non-finite pose at iteration {it}; allowed: a convergent estimate")
        if vn < step_tol:
            break
    else:
        raise VVSError(f"vvs: no convergence in {max_iter} iterations (|v| = {vn:.3g}); allowed: a convergent estimate")
    residual = _residual(camera, P_o, p_d, cMo)
    if residual > max_residual:
        raise VVSError(f"vvs.residual: got {residual:.3g} px RMS; allowed: at most {max_residual:g} px")
    return PoseEstimate(cMo=cMo, residual=residual, iterations=it)


# ------------------------------------------------------------------ the compiled step
class StepFlag(IntEnum):
    """The rows of the compiled VVS step's ``flags`` output (:func:`step_math`)."""

    BEHIND = 0  # a model point at depth <= 1e-6
    CERT = 1  # the Cholesky certificate held (else the pinv step)
    VNORM = 2  # |v| of the step
    SSE = 3  # sum of squared pixel errors at T
    FINITE = 4  # T' finite


STEP_FLAGS = tuple(f.name.lower() for f in StepFlag)
_CERT = 1e-8  # a Cholesky pivot of LᵀL below this fraction of its diagonal entry: the pinv step


def _T_to_vec(T):
    return np.concatenate([np.asarray(T, dtype=float)[:3, :3].ravel(), np.asarray(T, dtype=float)[:3, 3]])


def _vec_to_T(x):
    T = np.eye(4)
    T[:3, :3] = np.reshape(x[:9], (3, 3))
    T[:3, 3] = x[9:12]
    return T


def step_math(ops, n, T, pd, Po, cam, gain):
    """One VVS iteration on scalars (CasADi SX): the pose ``T`` (R row-major, t), the target
    image ``pd`` (``u1..uN, v1..vN``), the model points ``Po`` (``X1..XN, Y.., Z..``), the
    intrinsics ``(fx, fy, cx, cy)``. Returns ``(T', flags)`` (:data:`STEP_FLAGS`): a point
    at depth ≤ 1e-6, the Cholesky certificate, ``|v|``, ``Σ e²`` at ``T``, ``T'`` finite."""
    from ebvs_hybrid.jit.ops import add, all_of, any_of, chol_solve, dot, gram

    R = [T[0:3], T[3:6], T[6:9]]
    t = T[9:12]
    cols = [[Po[j], Po[n + j], Po[2 * n + j]] for j in range(n)]
    X, Y, Z = ([add(dot(R[r], P), t[r]) for P in cols] for r in range(3))
    behind = any_of(ops, [z <= 1e-6 for z in Z])
    rows, e = [], []
    for j in range(n):  # the pieces: the projection (eq. 2) and the interaction matrix (eq. 4)
        u, v = camera_model.project(cam, X[j], Y[j], Z[j])
        e += [u - pd[j], v - pd[n + j]]
        rows.extend(camera_model.interaction_rows(cam, u, v, Z[j]))
    A = gram(rows, rows)
    b = [sum((rows[r][a] * e[r] for r in range(1, 2 * n)), rows[0][a] * e[0]) for a in range(6)]
    xs, piv = chol_solve(ops, A, b)
    cert = all_of(ops, [piv[a] > _CERT * A[a][a] for a in range(6)])
    vel = [-gain * xa for xa in xs]
    vnorm = ops.sqrt(sum((vv * vv for vv in vel[1:]), vel[0] * vel[0]))
    sse = sum((ee * ee for ee in e[1:]), e[0] * e[0])
    # exp(v) as geometry.exp_twist (the rotation from the unit quaternion, as scipy's
    # from_rotvec), then T' = exp(v)⁻¹ T
    w = vel[3:]
    th = ops.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    small = th <= 1e-3  # scipy's from_rotvec: the Taylor series up to 1e-3
    th2 = th * th
    scale = ops.where(small, 0.5 - th2 / 48.0 + th2 * th2 / 3840.0, ops.sin(0.5 * th) / th)
    qx, qy, qz, qw = scale * w[0], scale * w[1], scale * w[2], ops.cos(0.5 * th)
    x2, y2, z2, w2 = qx * qx, qy * qy, qz * qz, qw * qw
    xy, zw, xz, yw, yz, xw = qx * qy, qz * qw, qx * qz, qy * qw, qy * qz, qx * qw
    Re = [
        [x2 - y2 - z2 + w2, 2 * (xy - zw), 2 * (xz + yw)],
        [2 * (xy + zw), -x2 + y2 - z2 + w2, 2 * (yz - xw)],
        [2 * (xz - yw), 2 * (yz + xw), -x2 - y2 + z2 + w2],
    ]
    Wm = [[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]]
    W2 = [[sum(Wm[r][k] * Wm[k][c] for k in range(3)) for c in range(3)] for r in range(3)]
    tiny = th < 1e-9
    hs = ops.sin(0.5 * th)
    cb = ops.where(tiny, 0.5, 2.0 * hs * hs / th2)
    cc = ops.where(tiny, 0.0, (th - ops.sin(th)) / (th2 * th))
    Vm = [[(1.0 if r == c else 0.0) + cb * Wm[r][c] + cc * W2[r][c] for c in range(3)] for r in range(3)]
    te = [Vm[r][0] * vel[0] + Vm[r][1] * vel[1] + Vm[r][2] * vel[2] for r in range(3)]
    Rn = [[Re[0][r] * R[0][c] + Re[1][r] * R[1][c] + Re[2][r] * R[2][c] for c in range(3)] for r in range(3)]
    d = [t[k] - te[k] for k in range(3)]
    tn = [Re[0][r] * d[0] + Re[1][r] * d[1] + Re[2][r] * d[2] for r in range(3)]
    Tn = [Rn[r][c] for r in range(3) for c in range(3)] + tn
    fin = all_of(ops, [ops.finite(x) for x in Tn])
    flags = [behind, cert, vnorm, sse, fin]  # in StepFlag order
    return Tn, flags


class VVSStep:
    """The compiled :func:`step_math` for N points (one per N, cached): ``ev()`` on its
    buffers for one pose, :meth:`columns` for many (the same machine code, so the same
    bits; CasADi's virtual machine and :class:`~ebvs_hybrid.jit.runtime.NumpyVM`
    without a compiler)."""

    _cache: dict = {}

    @classmethod
    def get(cls, n):
        from ebvs_hybrid.jit.runtime import jit_enabled

        key = (n, jit_enabled())  # a process that switches $EBVS_JIT gets the step it asks for
        if key not in cls._cache:
            try:
                import casadi  # noqa: F401
            except ImportError:
                cls._cache[key] = None
            else:
                cls._cache[key] = cls(n)
        return cls._cache[key]

    def __init__(self, n):
        import threading

        import casadi as ca

        from ebvs_hybrid.jit.ops import CasadiOps
        from ebvs_hybrid.jit.runtime import compile_function

        ops = CasadiOps()
        T, pd, Po = ca.SX.sym("T", 12), ca.SX.sym("pd", 2 * n), ca.SX.sym("Po", 3 * n)
        cam, g = ca.SX.sym("cam", 4), ca.SX.sym("gain")
        el = lambda x, m: [x[i] for i in range(m)]
        Tn, flags = step_math(ops, n, el(T, 12), el(pd, 2 * n), el(Po, 3 * n), el(cam, 4), g)
        self.function = ca.Function(
            f"ebvs_vvs_{n}",
            [T, pd, Po, cam, g],
            [ca.vertcat(*Tn), ca.vertcat(*flags)],
            ["T", "pd", "Po", "cam", "gain"],
            ["Tn", "flags"],
            {"cse": True},
        )
        self.n = n
        self.compiled, self.column_loop = compile_function(self.function)
        self.T, self.pd, self.Po, self.cam, self.gain = (
            np.zeros(12),
            np.zeros(2 * n),
            np.zeros(3 * n),
            np.zeros(4),
            np.zeros(1),
        )
        self.Tn, self.flags = np.zeros(12), np.zeros(len(STEP_FLAGS))
        self._buf, self.ev = (self.compiled or self.function).buffer()
        for i, a in enumerate((self.T, self.pd, self.Po, self.cam, self.gain)):
            self._buf.set_arg(i, memoryview(a))
        for i, a in enumerate((self.Tn, self.flags)):
            self._buf.set_res(i, memoryview(a))
        self._vm = None
        self.lock = threading.Lock()

    def columns(self, ins, cols):
        """``(Tn, flags)`` of the columns ``cols`` of the ``(nnz, m)`` inputs, as arrays
        ``(12, len(cols))`` and ``(5, len(cols))``."""
        if self.column_loop is not None:
            outs = [np.empty((12, ins[0].shape[1])), np.empty((len(STEP_FLAGS), ins[0].shape[1]))]
            self.column_loop(ins, outs, cols)
            return outs[0][:, cols], outs[1][:, cols]
        from ebvs_hybrid.jit.runtime import NumpyVM

        if self._vm is None:
            self._vm = NumpyVM(self.function)
        outs = self._vm([a[:, cols] for a in ins], len(cols))
        return outs[0].copy(), outs[1].copy()

    def solve_one(self, camera, P_o, p_d, cMo0, gain, max_iter, step_tol):
        """The VVS loop for one image: ``(cMo, iterations, error message or None, RMS
        residual)``."""
        with self.lock:
            self.T[:9] = cMo0[:3, :3].ravel()
            self.T[9:] = cMo0[:3, 3]
            self.pd[:] = p_d.ravel()
            self.Po[:] = P_o.ravel()
            self.cam[:] = (camera.fx, camera.fy, camera.cx, camera.cy)
            self.gain[0] = gain
            vn = np.nan
            for it in range(1, max_iter + 1):
                self.ev()
                behind, cert, vn, _, fin = self.flags.tolist()
                if behind:
                    return (
                        None,
                        it,
                        f"vvs: a model point went behind the virtual camera at iteration {it}; allowed: a pose in front",
                        None,
                    )
                if cert:
                    self.T[:] = self.Tn
                else:
                    Tn, vn = _pinv_step(camera, P_o, p_d, _vec_to_T(self.T), gain)
                    self.T[:] = _T_to_vec(Tn)
                    fin = bool(np.all(np.isfinite(Tn)))
                if not fin:
                    return None, it, f"vvs: non-finite pose at iteration {it}; allowed: a convergent estimate", None
                if vn < step_tol:
                    self.ev()  # Σ e² at the estimate
                    return _vec_to_T(self.T), it, None, _rms(self.flags[StepFlag.SSE], self.pd.size)
            return (
                None,
                max_iter,
                f"vvs: no convergence in {max_iter} iterations (|v| = {vn:.3g}); allowed: a convergent estimate",
                None,
            )


def estimate_poses(camera, P_o, uv_cols, cMo0, gain=1.0, max_iter=200, step_tol=1e-10, max_residual=5.0):
    """:func:`estimate_pose` for many images at once, from the same start ``cMo0``:
    ``uv_cols`` is ``(2N, m)`` (column i: ``u1..uN, v1..vN`` of image i). Returns
    ``(cMo, ok)``: ``(m, 4, 4)`` poses and whether each VVS succeeded (a failure is where
    :func:`estimate_pose` raises :class:`VVSError`). Each pose is, bit for bit, the one
    :func:`estimate_pose` gives for that image."""
    P_o = np.asarray(P_o, dtype=float)
    uv_cols = np.asarray(uv_cols, dtype=float)
    n = P_o.shape[1]
    m = uv_cols.shape[1]
    out = np.full((m, 4, 4), np.nan)
    ok = np.zeros(m, bool)
    step = VVSStep.get(n)
    fin = np.all(np.isfinite(uv_cols), axis=0)
    if step is None or cMo0 is None:
        for i in range(m):
            try:
                out[i] = estimate_pose(
                    camera, P_o, uv_cols[:, i].reshape(2, n), cMo0, gain, max_iter, step_tol, max_residual
                ).cMo
                ok[i] = True
            except VVSError:
                pass
        return out, ok
    cMo0 = np.asarray(cMo0, dtype=float)
    if not np.all(np.isfinite(cMo0)):
        return out, ok
    T = np.repeat(_T_to_vec(cMo0)[:, None], m, axis=1)
    ins = [
        T,
        np.ascontiguousarray(uv_cols),
        np.repeat(P_o.ravel()[:, None], m, axis=1),
        np.repeat(np.array([camera.fx, camera.fy, camera.cx, camera.cy], dtype=float)[:, None], m, axis=1),
        np.full((1, m), float(gain)),
    ]
    active = np.flatnonzero(fin)
    done = np.zeros(m, bool)
    with step.lock:
        for _ in range(max_iter):
            if not active.size:
                break
            Tn, fl = step.columns(ins, active)
            behind, cert, fin_t = fl[StepFlag.BEHIND] != 0, fl[StepFlag.CERT] != 0, fl[StepFlag.FINITE] != 0
            vn = fl[StepFlag.VNORM].copy()
            T[:, active[cert]] = Tn[:, cert]
            for c in np.flatnonzero(~cert & ~behind):
                i = active[c]
                try:
                    Ti, vn[c] = _pinv_step(camera, P_o, uv_cols[:, i].reshape(2, n), _vec_to_T(T[:, i]), gain)
                except (np.linalg.LinAlgError, FloatingPointError, OverflowError):
                    fin_t[c] = False  # estimate_pose raises VVSError
                    continue
                T[:, i] = _T_to_vec(Ti)
                fin_t[c] = bool(np.all(np.isfinite(Ti)))
            conv = ~behind & fin_t & (vn < step_tol)
            done[active[conv]] = True
            active = active[~behind & fin_t & ~conv]
        conv = np.flatnonzero(done)
        if conv.size:
            sse = step.columns(ins, conv)[1][3]  # Σ e² at the estimates
            res = np.array([_rms(x, 2 * n) for x in sse.tolist()])
            good = conv[~(res > max_residual)]
            out[good, :3, :3] = T[:9, good].T.reshape(-1, 3, 3)
            out[good, :3, 3] = T[9:, good].T
            out[good, 3] = (0.0, 0.0, 0.0, 1.0)
            ok[good] = True
    return out, ok


def _rms(sse, size) -> float:
    return math.sqrt(sse / size) if sse >= 0 else float("nan")
