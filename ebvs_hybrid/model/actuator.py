"""The arm's actuators: joint-speed limits and how a command beyond them is saturated.

The PA-10's servo amplifiers cannot turn a joint faster than ``q̇_max`` (the robot file's
``qd_max_deg_s``). A resolved-rate command ``q̇_c = cJ⁺ v_c`` beyond it is saturated before it
reaches the joints, one of two ways (:class:`Saturation`):

- ``scale``: the whole vector scaled by ``1 / r``, ``r = max(1, maxᵢ |q̇_c,i| / q̇_max,i)``, so
  that the direction of motion (and so the camera's direction of motion) is kept: the usual
  practice in visual servoing;
- ``clip``: each joint clipped to ``[-q̇_max,i, q̇_max,i]`` on its own (the direction changes).

Both are written once against the operations interface (:mod:`ebvs_hybrid.jit.ops`), a list of
``n`` scalars in and out, so that the reference backends (floats or numpy arrays, one column a
run) and the compiled kernels (CasADi expressions) saturate alike (docs/design.md, *One model*).

>>> from ebvs_hybrid.jit.ops import NUMPY
>>> [float(x) for x in saturate(NUMPY, [2.0, -0.5], (1.0, 1.0), Saturation.SCALE)]
[1.0, -0.25]
>>> [float(x) for x in saturate(NUMPY, [2.0, -0.5], (1.0, 1.0), Saturation.CLIP)]
[1.0, -0.5]
>>> float(rate_ratio(NUMPY, [2.0, -0.5], (1.0, 4.0)))
2.0
"""

from __future__ import annotations

from enum import Enum

from ebvs_hybrid.jit.ops import fmax_all, mul

__all__ = ["Saturation", "saturate", "rate_ratio"]


class Saturation(str, Enum):
    """How a joint-rate command beyond the limits is brought within them."""

    SCALE = "scale"  # the vector scaled: direction kept
    CLIP = "clip"  # each joint clipped on its own


def rate_ratio(ops, qd, qd_max):
    """``r = maxᵢ |q̇ᵢ| / q̇_max,i``: how far the command ``qd`` is beyond the limits (> 1) or
    within them (≤ 1). NaN-propagating on numpy (a non-finite command stays visible)."""
    return fmax_all(ops, [mul(ops.fabs(x), 1.0 / m) for x, m in zip(qd, qd_max)])


def saturate(ops, qd, qd_max, mode: Saturation):
    """The joint rates the arm performs for the command ``qd`` under the limits ``qd_max``
    (rad/s, one a joint): ``qd / max(1, r)`` (:data:`Saturation.SCALE`, ``r`` the
    :func:`rate_ratio`) or ``clip(qd, -qd_max, qd_max)`` (:data:`Saturation.CLIP`)."""
    if Saturation(mode) is Saturation.CLIP:
        return [ops.fmin(ops.fmax(x, -m), m) for x, m in zip(qd, qd_max)]
    inv = 1.0 / ops.fmax(rate_ratio(ops, qd, qd_max), 1.0)
    return [mul(x, inv) for x in qd]
