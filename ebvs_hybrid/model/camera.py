"""Ideal pinhole camera: projection, interaction matrix, image-border margins.

Pixels have their origin at the top-left corner, ``u`` to the right, ``v`` down
(docs/design.md, *Conventions*). Camera-frame points are ``(3, N)`` arrays with ``z`` along the optical axis.

Example
-------
>>> import numpy as np
>>> cam = PinholeCamera(fx=550.0, fy=550.0, cx=320.0, cy=240.0, width=640, height=480)
>>> cam.project(np.array([[0.0], [0.0], [1.0]])).ravel().tolist()
[320.0, 240.0]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ebvs_hybrid.errors import ModelError

__all__ = ["PinholeCamera"]


@dataclass(frozen=True)
class PinholeCamera:
    """Ideal pinhole camera with intrinsics ``ξ = (fx, fy, cx, cy)`` in pixels and an image
    of ``width × height`` pixels; no distortion."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    name: str = "camera"

    def __post_init__(self):
        for field in ("fx", "fy"):
            val = getattr(self, field)
            if not (np.isfinite(val) and val > 0):
                raise ModelError(f"camera.{field}", val, "a finite focal length > 0 px")
        for field in ("width", "height"):
            val = getattr(self, field)
            if not (isinstance(val, (int, np.integer)) and 0 < val <= 100_000):
                raise ModelError(f"camera.{field}", val, "an integer number of pixels in 1..100000")
        for field, size in (("cx", self.width), ("cy", self.height)):
            val = getattr(self, field)
            if not (np.isfinite(val) and 0 <= val <= size):
                raise ModelError(f"camera.{field}", val, f"a principal point inside 0..{size} px")

    @property
    def K(self) -> np.ndarray:
        """The 3×3 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def project(self, P_c: np.ndarray) -> np.ndarray:
        """Perspective projection ``pr_ξ`` (seed eq. 2): ``u = fx X/Z + cx``, ``v = fy Y/Z + cy``.

        ``P_c`` is ``(3, N)`` in the camera frame; returns ``(2, N)`` pixels.
        """
        P_c = np.asarray(P_c, dtype=float)
        Z = P_c[2]
        return np.vstack([self.fx * P_c[0] / Z + self.cx, self.fy * P_c[1] / Z + self.cy])

    def normalized(self, uv: np.ndarray) -> np.ndarray:
        """Pixels to normalized image coordinates ``x = (u - cx)/fx``, ``y = (v - cy)/fy``."""
        uv = np.asarray(uv, dtype=float)
        return np.vstack([(uv[0] - self.cx) / self.fx, (uv[1] - self.cy) / self.fy])

    def backproject(self, uv: np.ndarray, Z) -> np.ndarray:
        """Camera-frame points ``(3, N)`` at depths ``Z`` whose images are ``uv``."""
        xy = self.normalized(uv)
        Z = np.broadcast_to(np.asarray(Z, dtype=float), xy.shape[1:])
        return np.vstack([xy[0] * Z, xy[1] * Z, Z])

    def interaction_matrix(self, uv: np.ndarray, Z) -> np.ndarray:
        """Interaction matrix of N image points in pixel units, ``(2N, 6)``, rows
        ``u1, v1, u2, v2, …``, so that ``ṡ = L v_c`` with ``v_c = [v; ω]`` the camera twist
        in the camera frame (seed §2, ``L_s``; Chaumette & Hutchinson 2006 eq. 11)::

            L_x = [[-1/Z, 0, x/Z, xy, -(1+x²), y],
                   [0, -1/Z, y/Z, 1+y², -xy, -x]]
            L_uv = diag(fx, fy) · L_x

        with ``(x, y)`` the normalized coordinates of the point.
        """
        x, y = self.normalized(uv)
        Z = np.broadcast_to(np.asarray(Z, dtype=float), x.shape)
        n = x.size
        L = np.empty((n, 2, 6))
        iz = 1.0 / Z
        L[:, 0, 0] = -iz
        L[:, 0, 1] = 0.0
        L[:, 0, 2] = x * iz
        L[:, 0, 3] = x * y
        L[:, 0, 4] = -(1.0 + x * x)
        L[:, 0, 5] = y
        L[:, 1, 0] = 0.0
        L[:, 1, 1] = -iz
        L[:, 1, 2] = y * iz
        L[:, 1, 3] = 1.0 + y * y
        L[:, 1, 4] = -x * y
        L[:, 1, 5] = -x
        L[:, 0, :] *= self.fx
        L[:, 1, :] *= self.fy
        return L.reshape(2 * n, 6)

    def border_margin(self, uv: np.ndarray) -> np.ndarray:
        """Signed distance of each point to the image border in pixels: positive inside the
        image, negative outside."""
        uv = np.asarray(uv, dtype=float)
        return np.minimum.reduce([uv[0], self.width - uv[0], uv[1], self.height - uv[1]])
