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

from dataclasses import dataclass, field

import numpy as np

from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.model import geometry as sm

__all__ = ["DHRobot", "dls_inverse"]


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
    ``(2, n)`` radians (row 0 lower, row 1 upper limits).
    """

    name: str
    dh: np.ndarray
    qlim: np.ndarray
    source: str = ""
    description: str = ""
    _cache: dict = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self):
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

    def jacobc(self, q, eMc: np.ndarray) -> np.ndarray:
        """Camera-frame Jacobian ``cJ = cVe · eJe`` for a camera mounted at ``eMc``: the
        camera twist in the camera frame is ``v_c = cJ(q) q̇``."""
        return sm.twist_transform(sm.inv(eMc)) @ self.jacobe(q)

    def joint_rates(self, q, v_c, eMc: np.ndarray) -> np.ndarray:
        """The robot's own resolved-rate controller: ``q̇ = cJ(q)⁺ v_c`` by damped least
        squares (:func:`dls_inverse`); the redundant DOF is left to the minimum-norm
        solution (no null-space motion)."""
        return dls_inverse(self.jacobc(q, eMc)) @ np.asarray(v_c, dtype=float)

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
