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
from ebvs_hybrid.jit.ops import mul

__all__ = ["PinholeCamera", "project", "interaction_rows"]


def project(xi, X, Y, Z):
    """The perspective projection ``pr_ξ`` (seed eq. 2), the one definition of every engine:
    ``u = fx X/Z + cx``, ``v = fy Y/Z + cy`` for ``ξ = (fx, fy, cx, cy)`` and camera-frame
    coordinates (scalars, arrays or CasADi expressions, element by element).

    >>> project((550.0, 550.0, 320.0, 240.0), 0.1, 0.0, 1.0)
    (375.0, 240.0)
    """
    fx, fy, cx, cy = xi[:4]
    return fx * X / Z + cx, fy * Y / Z + cy


def interaction_rows(xi, u, v, Z):
    """The two rows ``(L_u, L_v)`` (6 entries each) of the pixel interaction matrix of a point
    at pixel ``(u, v)`` and depth ``Z`` (seed §2, ``L_s``; Chaumette & Hutchinson 2006 eq. 11),
    the one definition of every engine; ``(x, y)`` the normalized coordinates::

        L_u = fx [-1/Z, 0, x/Z, xy, -(1+x²), y]
        L_v = fy [0, -1/Z, y/Z, 1+y², -xy, -x]

    >>> [round(float(a), 3) for a in interaction_rows((550.0, 550.0, 320.0, 240.0), 320.0, 240.0, 0.5)[0]]
    [-1100.0, 0.0, 0.0, 0.0, -550.0, 0.0]
    """
    fx, fy, cx, cy = xi[:4]
    x, y = (u - cx) / fx, (v - cy) / fy
    iz = 1.0 / Z
    Lu = [mul(fx, -iz), 0.0, mul(fx, x * iz), mul(fx, x * y), mul(fx, -(1.0 + x * x)), mul(fx, y)]
    Lv = [0.0, mul(fy, -iz), mul(fy, y * iz), mul(fy, 1.0 + y * y), mul(fy, -(x * y)), mul(fy, -x)]
    return Lu, Lv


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
    def xi(self) -> tuple:
        """The intrinsics ``ξ = (fx, fy, cx, cy)`` as Python floats."""
        return (float(self.fx), float(self.fy), float(self.cx), float(self.cy))

    @property
    def K(self) -> np.ndarray:
        """The 3×3 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def project(self, P_c: np.ndarray) -> np.ndarray:
        """Perspective projection ``pr_ξ`` (seed eq. 2): ``u = fx X/Z + cx``, ``v = fy Y/Z + cy``.

        ``P_c`` is ``(3, N)`` in the camera frame; returns ``(2, N)`` pixels.
        """
        P_c = np.asarray(P_c, dtype=float)
        return np.vstack(project(self.xi, P_c[0], P_c[1], P_c[2]))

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
        uv = np.asarray(uv, dtype=float)
        Z = np.broadcast_to(np.asarray(Z, dtype=float), uv.shape[1:])
        n = uv.shape[1]
        Lu, Lv = interaction_rows(self.xi, uv[0], uv[1], Z)
        L = np.empty((n, 2, 6))
        for c in range(6):
            L[:, 0, c], L[:, 1, c] = Lu[c], Lv[c]
        return L.reshape(2 * n, 6)

    def border_margin(self, uv: np.ndarray) -> np.ndarray:
        """Signed distance of each point to the image border in pixels: positive inside the
        image, negative outside."""
        uv = np.asarray(uv, dtype=float)
        return np.minimum.reduce([uv[0], self.width - uv[0], uv[1], self.height - uv[1]])
