"""The event generator's image regions (seed §3, Fig. 3; §5) and their guards.

Two ON regions per feature: the *band* of width ``band`` px along the whole image border,
and the feature's own *square* of side ``square`` px centred on its desired position
``s*_i``. The rest of the image is OFF for that feature. Guards are signed distances in
pixels, positive inside the region (docs/design.md, *The hybrid automaton*)::

    g_band_i   = band - min(u_i, W - u_i, v_i, H - v_i)
    g_square_i = square/2 - max(|u_i - u*_i|, |v_i - v*_i|)

A feature is *in* a region when its guard is > 0 (boundaries have measure zero; a point
exactly on a boundary is outside). Membership is an ``(N, 2)`` boolean array, columns
``[band, square]`` in the order of :data:`REGION_NAMES`.

Example
-------
>>> import numpy as np
>>> r = Regions(640, 480, 60.0, 60.0, np.array([[320.0], [240.0]]))
>>> r.membership(np.array([[10.0], [240.0]])).tolist()
[[True, False]]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.jit.ops import NUMPY

__all__ = ["Regions", "REGION_NAMES", "Crossing", "any_on", "detect_on", "guard_values"]

REGION_NAMES = ("band", "square")


def guard_values(ops, size, band, half_square, u, v, u_star, v_star):
    """The guards of one feature at pixel ``(u, v)``, the one definition of every engine:
    ``(g_band, g_square, d_border, |u - u*|, |v - v*|)`` with ``d_border = min(u, W - u, v,
    H - v)`` (the border margin), ``g_band = band - d_border``, ``g_square = square/2 -
    max(|u - u*|, |v - v*|)`` (``size = (W, H)``; scalars, arrays or CasADi expressions).

    >>> [float(x) for x in guard_values(NUMPY, (640, 480), 60.0, 30.0, 10.0, 240.0, 320.0, 240.0)]
    [50.0, -280.0, 10.0, 310.0, 0.0]
    """
    W, H = size
    d = ops.fmin(ops.fmin(u, W - u), ops.fmin(v, H - v))
    du, dv = ops.fabs(u - u_star), ops.fabs(v - v_star)
    return band - d, half_square - ops.fmax(du, dv), d, du, dv


@dataclass(frozen=True)
class Regions:
    """ON band and inner ON squares for an image of ``width × height`` px and desired
    features ``s_star`` ``(2, N)``."""

    width: int
    height: int
    band: float
    square: float
    s_star: np.ndarray

    def __post_init__(self):
        s = np.asarray(self.s_star, dtype=float)
        object.__setattr__(self, "s_star", s)
        if not (np.isfinite(self.band) and 0 < self.band < min(self.width, self.height) / 2):
            raise ModelError("regions.band_px", self.band, f"a width in (0, {min(self.width, self.height) / 2:g}) px")
        if not (np.isfinite(self.square) and self.square > 0):
            raise ModelError("regions.square_px", self.square, "a side > 0 px")
        half = self.square / 2
        inner = (
            (s[0] - half >= self.band)
            & (s[0] + half <= self.width - self.band)
            & (s[1] - half >= self.band)
            & (s[1] + half <= self.height - self.band)
        )
        if not np.all(inner):
            i = int(np.argmin(inner))
            raise ModelError(
                "regions.square_px",
                self.square,
                f"squares clear of the {self.band:g} px band (feature {i + 1} at {s[:, i].round(1).tolist()})",
            )

    @property
    def n(self) -> int:
        return self.s_star.shape[1]

    def _values(self, uv):
        uv = np.asarray(uv, dtype=float)
        size = (self.width, self.height)
        return guard_values(NUMPY, size, self.band, self.square / 2, uv[0], uv[1], self.s_star[0], self.s_star[1])

    def band_guard(self, uv: np.ndarray) -> np.ndarray:
        """``g_band`` (N,): positive in the band (and beyond the image border)."""
        return self._values(uv)[0]

    def square_guard(self, uv: np.ndarray) -> np.ndarray:
        """``g_square`` (N,): positive inside each feature's own square."""
        return self._values(uv)[1]

    def guards(self, uv: np.ndarray) -> np.ndarray:
        """All guards, ``(N, 2)``, columns ``[band, square]`` (for ``m`` images ``(2, m, N)``:
        ``(m, N, 2)``) (:func:`guard_values`)."""
        g = self._values(uv)
        return np.stack([g[0], g[1]], axis=-1)

    def membership(self, uv: np.ndarray) -> np.ndarray:
        """``(N, 2)`` booleans: feature i is in region k (``(m, N, 2)`` for ``m`` images)."""
        return self.guards(uv) > 0.0


@dataclass(frozen=True)
class Crossing:
    """One boundary crossing logged by the event generator, at hybrid time ``(t, j)``.

    ``feature`` is 1-based as in the seed's figures; ``region`` is ``band`` or ``square``;
    ``direction`` is ``in`` or ``out``. ``event`` says whether the crossing flipped the
    detector's condition "some feature is in ON" (an *event* as the seed counts them).
    """

    t: float
    j: int
    feature: int
    region: str
    direction: str
    event: bool = False

    def as_dict(self) -> dict:
        return {
            "t": self.t,
            "j": self.j,
            "feature": self.feature,
            "region": self.region,
            "direction": self.direction,
            "event": self.event,
        }


def any_on(member: np.ndarray) -> bool:
    """The detector's condition: some feature is in an ON region (band or its square)."""
    return bool(member.any()) if isinstance(member, np.ndarray) else bool(np.any(member))


def detect_on(member: np.ndarray, first_iteration: bool) -> bool:
    """The event detector (seed §3): ON while any feature is in ON, OFF when all are in OFF,
    and ON at the first iteration wherever the features are."""
    return first_iteration or any_on(member)
