"""The arm's actuators: joint-speed limits and how a command beyond them is saturated.

The PA-10's servo amplifiers cannot turn a joint faster than ``q̇_max`` (the robot file's
``qd_max_deg_s``). A resolved-rate command ``q̇_c = cJ⁺ v_c`` beyond it is saturated before it
reaches the joints, one of two ways (:class:`Saturation`):

- ``scale``: the whole vector scaled by ``1 / r``, ``r = max(1, maxᵢ |q̇_c,i| / q̇_max,i)``, so
  that the direction of motion (and so the camera's direction of motion) is kept: the usual
  practice in visual servoing;
- ``clip``: each joint clipped to ``[-q̇_max,i, q̇_max,i]`` on its own (the direction changes).

**The servo (optional).** With a first-order joint-velocity servo lag ``τ`` (``lag_s``) or the
acceleration limit ``q̈_max`` (the robot file's ``qdd_max_deg_s2``) on, the joint rate ``w`` is
a state of the arm that follows the saturated command ``c = saturate(q̇_c)``, per joint::

    ẇ = sat_{q̈_max}((c - w) / τ),      sat_a(x) = clip(x, -a, a)                 (servo_rate)

(``τ → 0`` with the limit on: ``w`` ramps at ``q̈_max`` towards ``c``, then follows it; the limit
off: no clip.) With ``c`` held over ``[0, h]`` it has a closed form (:func:`servo_step`): ``w``
runs linearly at ``± q̈_max`` while ``|c - w| > q̈_max τ``, for ``t₁ = (|c - w₀| - q̈_max τ)/q̈_max``,
then decays as ``c - e₁ exp(-(t - t₁)/τ)``, ``|e₁| ≤ q̈_max τ`` (so ``|ẇ| ≤ q̈_max`` throughout);
the joints move by its integral.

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
>>> w, dq = servo_step(NUMPY, [0.0], [1.0], 0.1, 0.0, (5.0,))  # ramps at 5 rad/s²: 0.5 rad/s after 0.1 s
>>> [round(float(w[0]), 12), round(float(dq[0]), 12)]
[0.5, 0.025]
"""

from __future__ import annotations

from enum import Enum

from ebvs_hybrid.jit.ops import fmax_all, mul

__all__ = ["Saturation", "saturate", "rate_ratio", "servo_rate", "servo_step"]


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


def servo_rate(ops, w, c, lag_s: float, qdd_max):
    """``ẇ = sat_{q̈_max}((c - w)/τ)`` per joint (module docstring): the joint accelerations of
    the servo at the rates ``w`` for the command ``c`` (lists of ``n``); ``qdd_max`` None: no
    clip. Needs ``τ = lag_s > 0`` (the continuous engine's flow)."""
    acc = [mul(c_i - w_i, 1.0 / lag_s) for w_i, c_i in zip(w, c)]
    if qdd_max is None:
        return acc
    return [ops.fmin(ops.fmax(x, -a), a) for x, a in zip(acc, qdd_max)]


def servo_step(ops, w0, c, h: float, lag_s: float, qdd_max):
    """``(w(h), ∫₀ʰ w dt)`` per joint: the servo's rates after ``h`` s of the held command ``c``
    from the rates ``w0``, and the joints' motion over it (the exact solution of
    :func:`servo_rate`; module docstring). ``lag_s = 0`` with ``qdd_max``: the ramp at
    ``q̈_max`` to ``c``, then ``c``; ``lag_s = 0`` without: ``(c, h c)``."""
    w_out, dq = [], []
    for i, (w_i, c_i) in enumerate(zip(w0, c)):
        w1, t1, moved = w_i, 0.0, 0.0
        if qdd_max is not None:  # the linear phase: |ẇ| = q̈_max while |c - w| > q̈_max τ
            a = qdd_max[i]
            e0 = c_i - w_i
            E = ops.fabs(e0)
            t1 = ops.fmin(h, ops.fmax((E - a * lag_s) / a, 0.0))
            w1 = w_i + e0 * (a * t1 / ops.fmax(E, 1e-300))  # a t1 ≤ E: at most the whole gap
            moved = 0.5 * t1 * (w_i + w1)  # exact: w is linear here
        r = h - t1  # the exponential phase (|c - w| ≤ q̈_max τ)
        if lag_s > 0.0:
            e1 = c_i - w1
            decay = ops.exp(-r / lag_s)
            w_out.append(c_i - e1 * decay)
            dq.append(moved + c_i * r - e1 * lag_s * (1.0 - decay))  # exp, not expm1: the C kernels' op set
        else:  # τ = 0: the rate is the command once the ramp has reached it
            w_out.append(ops.where(r > 0.0, c_i, w1))
            dq.append(moved + c_i * r)
    return w_out, dq
