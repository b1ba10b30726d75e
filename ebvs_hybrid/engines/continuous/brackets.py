"""The certified scan's bisection (:mod:`~ebvs_hybrid.engines.continuous.guard_scan`): the first
bracket of a margin's crossing on a step, the exclusion test that settles a piece, and the
restart mask every margin and event value takes at a segment's start (:func:`restart_mask`,
:func:`restart_event`: the scan's, the RK45 loop's and solve_ivp's events).

A margin ``m`` with ``ṁ ∈ [lo, hi]`` on a piece of length ``h`` cannot visit the other side
deeper than ``ε`` and come back when the way down and the way back take longer than ``h``
(:func:`excluded`); :func:`first_bracket` cuts a step, left half first, until every piece is
settled or the first one with a sign change is found.

>>> excluded(1.0, 1.0, -1.0, 1.0, 1e-6, 1.5)
True
>>> first_bracket(lambda t: 0.5 - t, 0.0, 0.5, 1.0, -0.5, lambda a, fa, b, fb: b - a < 0.3, [100])
(0.5, 0.0, 0.75, -0.25)
"""

from __future__ import annotations

import warnings

import numpy as np

__all__ = ["first_bracket", "excluded", "restart_mask", "restart_event"]

_EPS = np.finfo(float).eps


def first_bracket(m, ta: float, fa: float, tb: float, fb: float, settled, budget: list):
    """The first bracket ``(c, m(c), d, m(d))`` with ``m(c) ≥ 0 > m(d)`` such that no visit
    of ``m`` below ``-ε`` lies in ``[ta, c]``, or None when ``[ta, tb]`` holds no such visit;
    ``fa = m(ta) ≥ 0``, ``fb = m(tb)``.

    ``settled(a, fa, b, fb)`` is the exclusion test on a piece (True: no visit deeper than
    ``ε`` on ``[a, b]`` when ``fb ≥ 0``; none before the last sign change when ``fb < 0``).
    Depth first, left half first; a piece too short to cut counts as settled.
    ``budget[0]`` counts the evaluations left (shared by the caller's margins)."""
    stack = [(ta, fa, tb, fb)]
    while stack:
        a, fa_, b, fb_ = stack.pop()
        if b - a <= 16 * _EPS * max(1.0, abs(a), abs(b)) or settled(a, fa_, b, fb_):
            if fb_ < 0:
                return a, fa_, b, fb_
            continue
        if budget[0] <= 0:
            warnings.warn(
                f"guard scan: evaluation budget exhausted on [{ta:.9g}, {tb:.9g}] s; step accepted uncertified",
                RuntimeWarning,
                stacklevel=2,
            )
            return None
        budget[0] -= 1
        mid = 0.5 * (a + b)
        fm = m(mid)
        if not np.isfinite(fm):
            return None  # a non-finite state inside the step: the engine's own checks end the run
        stack.append((mid, fm, b, fb_))
        stack.append((a, fa_, mid, fm))
    return None


def excluded(fa: float, fb: float, lo: float, hi: float, eps: float, h: float) -> bool:
    """The exclusion test with ``ṁ ∈ [lo, hi]`` on a piece of length ``h``, ``fa ≥ 0``.

    Same side (``fb ≥ 0``): a visit below ``-ε`` needs ``(fa + ε)/(-lo)`` to get there and
    ``(fb + ε)/hi`` to come back; impossible when the two exceed ``h`` (or when ``m`` is
    monotone). A bracket (``fb < 0``): an earlier visit deeper than ``ε`` needs
    ``(fa + ε + |fb|)/(-lo) + ε/hi > h``. With ``lo = -M``, ``hi = M`` this is
    ``|fa| + |fb| + 2ε > M h``."""
    down, up = max(-lo, 0.0), max(hi, 0.0)
    if fb >= 0:
        if down == 0.0 or up == 0.0:
            return True
        return (fa + eps) * up + (fb + eps) * down > h * down * up
    if up == 0.0 or down == 0.0:
        return True
    return (fa + eps - fb) * up + eps * down > h * down * up


def restart_mask(m, t, t0: float):
    """The restart mask (solve_ivp's): at the segment's start ``t == t0`` a margin (positive on
    the discrete state's side) counts as ``|m|``, so the crossing the jump there just took is
    not found again.

    >>> float(restart_mask(-0.0, 1.0, 1.0)), float(restart_mask(-2.0, 1.5, 1.0))
    (0.0, -2.0)
    """
    return np.abs(m) if t == t0 else m


def restart_event(g, direction, t: float, t0: float):
    """:func:`restart_mask` on an event value watched in ``direction`` (solve_ivp's: -1 for
    ``+ → -``, whose margin is ``g``; +1 for ``- → +``, whose margin is ``-g``): at ``t0``
    ``-direction · |g|``.

    >>> float(restart_event(-3.0, -1.0, 0.0, 0.0)), float(restart_event(3.0, 1.0, 0.0, 0.0))
    (3.0, -3.0)
    """
    return -direction * np.abs(g) if t == t0 else g
