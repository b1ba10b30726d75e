"""Serial-link robots from standard DH tables (the PA-10 is read from ``models/`` by
:func:`~ebvs_hybrid.model.model_files.pa10`).

The API follows the Robotics Toolbox for Python's ``DHRobot``: ``fkine``, ``jacob0``,
``jacobe``, ``dh``, ``qlim``. Standard (distal) DH: ``T_i = Rz(θ_i) Tz(d_i) Tx(a_i) Rx(α_i)``
with ``θ_i = q_i + offset_i`` (docs/design.md, *Conventions*).

Example
-------
>>> import numpy as np
>>> from ebvs_hybrid.model.model_files import pa10
>>> r = pa10()
>>> r.n, r.dh.shape, r.qlim.shape
(7, (7, 4), (2, 7))
>>> float(r.fkine(np.zeros(7))[2, 3])  # stretched upright: 0.317 + 0.45 + 0.48 + 0.07
1.317
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.jit.ops import NUMPY, add, mul, sub
from ebvs_hybrid.model import geometry as sm

__all__ = ["DHRobot", "dls_inverse", "link_table", "camera_chain", "rates", "FOLD"]

FOLD = 1e-15  # |cos α|, |sin α| below this (or this close to ±1) are exact in the link table


def link_table(dh) -> tuple:
    """Per link ``(a, d, cos α, sin α, offset)`` as Python floats, ``cos``/``sin`` within
    :data:`FOLD` of 0 or ±1 made exact (``cos(±π/2) = 6e-17`` is 0: the PA-10's ``α = ±90°``
    links then cost a permutation in a compiled kernel).

    >>> link_table([[0.0, 0.317, -math.pi / 2, 0.0]])
    ((0.0, 0.317, 0.0, -1.0, 0.0),)
    """

    def fold(x):
        return 0.0 if abs(x) < FOLD else (1.0 if abs(x - 1) < FOLD else (-1.0 if abs(x + 1) < FOLD else x))

    return tuple(
        (a, d, fold(math.cos(al)), fold(math.sin(al)), off) for a, d, al, off in np.asarray(dh, dtype=float).tolist()
    )


def camera_chain(ops, links, cMe, q):
    """The camera-frame kinematics in one backward pass (the one definition of every engine):
    ``cT_n = cMe = inv(eMc)``, ``cT_{i-1} = cT_i inv(A_i(q_i))`` with the standard DH link
    ``A_i = Rz(θ_i) Tz(d_i) Tx(a_i) Rx(α_i)``, ``θ_i = q_i + offset_i``, down to ``cT_0 = cMw``.

    ``links`` is :func:`link_table`, ``cMe`` ``(R rows, p)``, ``q`` the joints (scalars of
    ``ops``). Returns ``(R, p, cols)``: ``cMw = [R, p]`` (lists) and the camera Jacobian's
    columns ``[o_i × z_i; z_i]`` (joint ``i``'s axis ``z_i`` and origin ``o_i`` in the camera
    frame), so that ``v_c = cJ(q) q̇`` is the camera twist ``[v; ω]`` in the camera frame.

    >>> from ebvs_hybrid.model.model_files import pa10
    >>> r = pa10()
    >>> R, p, cols = camera_chain(NUMPY, link_table(r.dh), ([[1, 0, 0], [0, 1, 0], [0, 0, 1]], [0, 0, 0]), [0.0] * 7)
    >>> round(float(p[2]), 3)  # the base 1.317 m below the flange of the stretched arm
    -1.317
    """
    R = [list(r) for r in cMe[0]]
    p = list(cMe[1])
    cols = [None] * len(links)
    for i in reversed(range(len(links))):
        a, d, ca, sa, off = links[i]
        th = q[i] if off == 0.0 else q[i] + off
        c, s = ops.cos(th), ops.sin(th)
        c0, c1, c2 = ([R[r][k] for r in range(3)] for k in range(3))
        c1p = [sub(mul(ca, c1[r]), mul(sa, c2[r])) for r in range(3)]  # · Rx(-α)
        c2p = [add(mul(sa, c1[r]), mul(ca, c2[r])) for r in range(3)]
        p = [sub(sub(p[r], mul(a, c0[r])), mul(d, c2p[r])) for r in range(3)]  # · Tx(-a) Tz(-d)
        n0 = [sub(mul(c, c0[r]), mul(s, c1p[r])) for r in range(3)]  # · Rz(-θ)
        n1 = [add(mul(s, c0[r]), mul(c, c1p[r])) for r in range(3)]
        R = [[n0[r], n1[r], c2p[r]] for r in range(3)]
        z, o = c2p, p
        cols[i] = [o[1] * z[2] - o[2] * z[1], o[2] * z[0] - o[0] * z[2], o[0] * z[1] - o[1] * z[0], z[0], z[1], z[2]]
    return R, p, cols


def rates(ops, cols, v_c, refine: bool = True):
    """The robot's resolved-rate controller ``q̇ = cJ(q)⁺ v_c`` (the one definition):
    :func:`dls_inverse` on the Jacobian with columns ``cols`` (:func:`camera_chain`), no
    null-space motion. Returns ``(q̇, certified)`` (``ops.right_inverse``: a compiled kernel's
    undamped solve is certified where it is exactly this)."""
    return ops.right_inverse(cols, v_c, dls_inverse, refine)


def dls_inverse(J: np.ndarray, sigma_min: float = 0.02, damping_max: float = 0.05) -> np.ndarray:
    """Damped least-squares right inverse ``Jᵀ (J Jᵀ + μ² I)⁻¹`` with variable damping
    (Nakamura & Hanafusa 1986; Chiaverini 1997): ``μ = 0`` while the smallest singular value
    ``σ_min(J)`` is above ``sigma_min``, growing smoothly to ``damping_max`` at a singularity,
    ``μ² = μ_max² (1 - (σ/σ_min)²)``. Away from singularities this is the Moore-Penrose
    pseudo-inverse."""
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    smin = s[-1]
    mu2 = 0.0 if smin >= sigma_min else damping_max**2 * (1.0 - (smin / sigma_min) ** 2)
    return (Vt.T * (s / (s * s + mu2))) @ U.T


@dataclass(frozen=True)
class DHRobot:
    """A serial chain of revolute joints given by a standard DH table.

    ``dh`` is ``(n, 4)`` with columns ``a, d, alpha, offset`` (metres, radians); ``qlim`` is
    ``(2, n)`` radians (row 0 lower, row 1 upper limits); ``qd_max`` ``(n,)`` the joints'
    speed limits in rad/s and ``qdd_max`` ``(n,)`` their acceleration limits in rad/s² (None:
    not known; :mod:`ebvs_hybrid.model.actuator` saturates a command with them).
    """

    name: str
    dh: np.ndarray
    qlim: np.ndarray
    source: str = ""
    description: str = ""
    qd_max: np.ndarray | None = None
    qdd_max: np.ndarray | None = None
    _cache: dict = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self):
        # A cache of its own: dataclasses.replace passes the old robot's dict on, whose link
        # table and last camera chain are the old DH table's.
        object.__setattr__(self, "_cache", {})
        dh = np.asarray(self.dh, dtype=float)
        qlim = np.asarray(self.qlim, dtype=float)
        if dh.ndim != 2 or dh.shape[1] != 4 or dh.shape[0] < 1:
            raise ModelError("robot.dh", dh.shape, "an (n, 4) table with columns a, d, alpha, offset")
        if not np.all(np.isfinite(dh)):
            raise ModelError("robot.dh", "non-finite entry", "finite numbers")
        if qlim.shape != (2, dh.shape[0]) or not np.all(np.isfinite(qlim)):
            raise ModelError("robot.qlim", qlim.shape, f"a finite (2, {dh.shape[0]}) array")
        if np.any(qlim[0] >= qlim[1]):
            raise ModelError("robot.qlim", qlim.tolist(), "lower limits below upper limits")
        object.__setattr__(self, "dh", dh)
        object.__setattr__(self, "qlim", qlim)
        for name in ("qd_max", "qdd_max"):
            value = getattr(self, name)
            if value is None:
                continue
            x = np.asarray(value, dtype=float)
            if x.shape != (dh.shape[0],) or not np.all(np.isfinite(x)) or np.any(x <= 0):
                raise ModelError(f"robot.{name}", x.tolist(), f"{dh.shape[0]} finite positive numbers")
            object.__setattr__(self, name, x)
        # Precomputed per-link constants of Tx(a) Rx(alpha).
        ca, sa = np.cos(dh[:, 2]), np.sin(dh[:, 2])
        self._cache.update(ca=ca, sa=sa)

    @property
    def n(self) -> int:
        return self.dh.shape[0]

    def _check_q(self, q) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (self.n,):
            raise ModelError("q", q.shape, f"a joint vector of shape ({self.n},)")
        return q

    def link_transforms(self, Q) -> np.ndarray:
        """``(n, ..., 4, 4)``: each link's ``A_i = Rz(θ_i) Tz(d_i) Tx(a_i) Rx(α_i)``,
        ``θ_i = q_i + offset_i``, at the joints ``Q`` ``(n, ...)`` (one joint vector or columns
        of them), element by element (the same bits for one column and for many)."""
        Q = np.asarray(Q, dtype=float)
        col = (slice(None),) + (None,) * (Q.ndim - 1)  # a per-link constant against Q's columns
        a, d, off = self.dh[col + (0,)], self.dh[col + (1,)], self.dh[col + (3,)]
        ca, sa = self._cache["ca"][col], self._cache["sa"][col]
        th = Q + off
        ct, st = np.cos(th), np.sin(th)
        A = np.zeros(th.shape + (4, 4))
        A[..., 0, 0] = ct
        A[..., 0, 1] = -st * ca
        A[..., 0, 2] = st * sa
        A[..., 0, 3] = a * ct
        A[..., 1, 0] = st
        A[..., 1, 1] = ct * ca
        A[..., 1, 2] = -ct * sa
        A[..., 1, 3] = a * st
        A[..., 2, 1] = sa
        A[..., 2, 2] = ca
        A[..., 2, 3] = d
        A[..., 3, 3] = 1.0
        return A

    def link_poses(self, q) -> np.ndarray:
        """``(n+1, 4, 4)``: ``wT_0 = I`` and the pose of every link frame ``wT_i``."""
        A = self.link_transforms(self._check_q(q))
        T = np.empty((self.n + 1, 4, 4))
        T[0] = np.eye(4)
        for i in range(self.n):
            T[i + 1] = T[i] @ A[i]
        return T

    def flange_poses(self, Q) -> np.ndarray:
        """``(m, 4, 4)``: :meth:`fkine` at each column of the joints ``Q`` ``(n, m)``, the
        link transforms multiplied as stacks (equal to ``fkine`` to rounding, not bit for bit).

        >>> from ebvs_hybrid.model.model_files import pa10
        >>> r = pa10()
        >>> Q = np.array([np.zeros(7), np.full(7, 0.3)]).T
        >>> bool(np.allclose(r.flange_poses(Q), [r.fkine(q) for q in Q.T], rtol=0, atol=1e-14))
        True
        """
        A = self.link_transforms(Q)
        T = A[0]
        for i in range(1, self.n):
            T = T @ A[i]
        return T

    def rotations(self, Q) -> np.ndarray:
        """``(m, 3, 3)``: the flange rotation ``wRe`` at each column of the joints ``Q``
        ``(n, m)``, element by element (the same bits for one column and for many)."""
        Q = np.asarray(Q, dtype=float)
        ca, sa = self._cache["ca"][:, None], self._cache["sa"][:, None]
        th = Q + self.dh[:, 3:4]
        c, s = np.cos(th), np.sin(th)
        A = np.zeros(th.shape + (3, 3))  # the rotation of each link, (n, m, 3, 3)
        A[..., 0, 0], A[..., 0, 1], A[..., 0, 2] = c, -s * ca, s * sa
        A[..., 1, 0], A[..., 1, 1], A[..., 1, 2] = s, c * ca, -c * sa
        A[..., 2, 1], A[..., 2, 2] = sa, ca
        R = A[0]
        for i in range(1, self.n):
            R = sm.compose_rotations(R, A[i])
        return R

    def fkine(self, q) -> np.ndarray:
        """Forward kinematics: ``wMe``, the 4×4 pose of the flange in the base frame."""
        return self.link_poses(q)[-1]

    def jacob0(self, q) -> np.ndarray:
        """Geometric Jacobian ``(6, n)`` in the base frame, rows ``[v; ω]``: the twist of the
        flange origin ``[v; ω] = J0(q) q̇``, column i ``[z_{i-1} × (o_n - o_{i-1}); z_{i-1}]``."""
        T = self.link_poses(q)
        z = T[:-1, :3, 2]
        o = T[:-1, :3, 3]
        on = T[-1, :3, 3]
        J = np.empty((6, self.n))
        J[:3] = np.cross(z, on - o).T
        J[3:] = z.T
        return J

    def jacobe(self, q) -> np.ndarray:
        """Jacobian ``eJe`` in the flange frame: ``[[eRw, 0], [0, eRw]] J0``."""
        T = self.link_poses(q)
        R = T[-1, :3, :3]
        J0 = self.jacob0(q)
        return np.vstack([R.T @ J0[:3], R.T @ J0[3:]])

    @property
    def links(self) -> tuple:
        """:func:`link_table` of the DH table."""
        hit = self._cache.get("links")
        if hit is None:
            hit = self._cache["links"] = link_table(self.dh)
        return hit

    def camera_chain(self, q, eMc: np.ndarray):
        """:func:`camera_chain` for a camera at ``eMc``: ``(cMw, cJ)`` as arrays (new ones at
        each call). The last call's are kept: a flow evaluation asks for ``cMw`` (the image)
        and ``cJ`` (the rates) at the same joints, and over half the calls of a reference run
        repeat the one before (the same inputs, so the same bits).

        >>> from ebvs_hybrid.model.model_files import pa10
        >>> r, q = pa10(), np.full(7, 0.1)
        >>> a, b = r.camera_chain(q, np.eye(4)), r.camera_chain(q, np.eye(4))
        >>> all(np.array_equal(x, y) and x is not y for x, y in zip(a, b))
        True
        """
        q = self._check_q(q)
        eMc = np.asarray(eMc, dtype=float)
        key = (q.tobytes(), eMc.tobytes())
        hit = self._cache.get("chain")  # (key, cMw, cJ) of the last call: one tuple, so thread-safe
        if hit is not None and hit[0] == key:
            return hit[1].copy(), hit[2].copy()
        cMe = sm.inv(eMc)
        R, p, cols = camera_chain(NUMPY, self.links, (cMe[:3, :3].tolist(), cMe[:3, 3].tolist()), q.tolist())
        cMw = np.eye(4)
        cMw[:3, :3], cMw[:3, 3] = np.array(R, dtype=float), np.array(p, dtype=float)
        cJ = np.array(cols, dtype=float).T
        self._cache["chain"] = (key, cMw.copy(), cJ.copy())
        return cMw, cJ

    def jacobc(self, q, eMc: np.ndarray) -> np.ndarray:
        """Camera-frame Jacobian ``cJ = cVe · eJe`` for a camera mounted at ``eMc``: the
        camera twist in the camera frame is ``v_c = cJ(q) q̇`` (:func:`camera_chain`)."""
        return self.camera_chain(q, eMc)[1]

    def joint_rates(self, q, v_c, eMc: np.ndarray) -> np.ndarray:
        """The robot's own resolved-rate controller: ``q̇ = cJ(q)⁺ v_c`` by damped least
        squares (:func:`rates`); the redundant DOF is left to the minimum-norm
        solution (no null-space motion)."""
        J = self.jacobc(q, eMc)
        return rates(NUMPY, J.T, np.asarray(v_c, dtype=float))[0]

    def limit_margin(self, q) -> float:
        """Smallest distance (radians) of any joint to its limits; negative outside."""
        q = np.asarray(q, dtype=float)
        return float(np.min(np.minimum(q - self.qlim[0], self.qlim[1] - q)))

    def ikine(self, T_goal: np.ndarray, q0, eMc: np.ndarray | None = None, tol=1e-10, max_iter=500):
        """Numerical inverse kinematics by damped least squares from ``q0``: the joint vector
        whose flange (or camera, when ``eMc`` is given) pose is ``T_goal``. Raises
        :class:`ModelError` when it does not converge."""
        eMc = np.eye(4) if eMc is None else eMc
        q = self._check_q(q0).copy()
        for _ in range(max_iter):
            wMc = self.fkine(q) @ eMc
            if not np.all(np.isfinite(wMc)):
                break
            # Body-frame error twist that takes the current frame onto the goal.
            err = sm.log_pose(sm.inv(wMc) @ T_goal)
            if np.linalg.norm(err) < tol:
                return q
            J = self.jacobc(q, eMc)
            step = dls_inverse(J, sigma_min=0.05, damping_max=0.1) @ err
            nrm = np.linalg.norm(step)
            q = q + (step if nrm < 0.5 else step * (0.5 / nrm))
        raise ModelError("ikine", "goal pose", f"a pose reachable from q0 (no convergence in {max_iter} iterations)")
