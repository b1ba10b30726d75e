"""The certified scan of :mod:`ebvs_hybrid.engines.continuous.guard_scan` over all the steps of a
segment at once.

:meth:`GuardScan._scan_step <ebvs_hybrid.engines.continuous.guard_scan.GuardScan._scan_step>` first
tries the *cheap test* on each step ``[a, b]`` from its ends alone, and only a step that
fails it gets the bisection. This module computes the cheap test for every step of a
segment in a few array operations (the same formulas, arrays of steps instead of one
step), then hands the steps that fail it, in order, to ``_scan_step`` itself (which does
the test again, splits a step whose ``A`` changes too fast and bisects). For a step ``k``
with the dense output ``y(x) = y_a + h Σ_j Q_j x^j`` (RK45: ``Q = Kᵀ P``), ``x ∈ [0, 1]``::

    q̇(x) = Σ_j j Q_j x^(j-1)                              (coefficients Dq)
    P(x) = (A_a + x (A_b - A_a)) q̇(x)                     (2N × (D+1) coefficients)
    [l_r, u_r] = hull of the Bernstein coefficients of P_r
    pad = SAFETY · ½ ‖A_b - A_a‖_F ‖max_x |Dq(x)|‖₂   (Bernstein bound per joint)
    lo = l - (SAFETY - 1) max(|l|, |u|) - pad,  hi = u + (SAFETY - 1) max(|l|, |u|) + pad
    M_(i,k) = max(|lo|, |hi|) over feature i's rows,  M_conv = M_border = over all rows
    settled ⇔ m(b) ≥ 0  ∧  |m(a)| + |m(b)| + 2ε > M (b - a)       (every margin)

(The test reads ``m(a)`` only as ``|m(a)|``, so the restart mask changes nothing here.) A step is handed on
when it is not settled, when ``‖A_b - A_a‖_F > RHO_MAX ‖A_a‖_F`` (``_scan_step`` cuts it),
when anything is non-finite, or always for a moving target (its ``∂s/∂t`` term is
``_scan_step``'s).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq

from ebvs_hybrid.engines.continuous.brackets import restart_mask
from ebvs_hybrid.engines.continuous.guard_scan import RHO_MAX, SAFETY, Hit
from ebvs_hybrid.engines.continuous.polynomials import bernstein_matrix

__all__ = ["watched_margins", "cheap_settled", "first_crossing", "bracketed_crossing"]

_EPS = np.finfo(float).eps


def watched_margins(guards: np.ndarray, extras: np.ndarray, member: np.ndarray, half_h: float) -> np.ndarray:
    """``(K, 2N + 2)`` margins positive on the discrete state's side (GuardScan.margins):
    ``g + h/2`` inside, ``h/2 - g`` outside, ``‖s - s*‖∞ - tol`` and the border margin,
    from the guards ``(K, 2N)`` (feature-major) and extras ``(K, 6)`` at the step ends."""
    inside = member.ravel()[None, :]
    with np.errstate(invalid="ignore"):
        side = np.where(inside, guards + half_h, half_h - guards)
    return np.concatenate([side, -extras[:, :1], extras[:, 2:3]], axis=1)


def cheap_settled(ts: np.ndarray, Q: np.ndarray, A: np.ndarray, marg: np.ndarray, eps: float) -> np.ndarray:
    """``(K,)`` booleans: step ``k`` (``[ts[k], ts[k+1]]``, dense-output coefficients
    ``Q[k]`` ``(n, D)``, image Jacobians ``A[k]``, ``A[k+1]`` ``(2N, n)``, margins ``marg``
    at its ends) passes the cheap test and needs nothing else (module docstring)."""
    h = ts[1:] - ts[:-1]
    D = Q.shape[2]
    with np.errstate(all="ignore"):
        j = np.arange(1, D + 1, dtype=float)
        Dq = (h[:, None, None] * Q) * (j[None, None, :] / h[:, None, None])  # GuardScan: C[:, 1:] (j / h)
        A0, dA = A[:-1], A[1:] - A[:-1]
        nA = np.sqrt(np.einsum("krn,krn->k", dA, dA))
        split = nA > RHO_MAX * np.sqrt(np.einsum("krn,krn->k", A0, A0))
        qbound = np.max(np.abs(Dq @ bernstein_matrix(D - 1).T), axis=2)  # (K, n)
        pad = SAFETY * (0.5 * nA * np.sqrt(np.einsum("kn,kn->k", qbound, qbound)))
        P = np.zeros((len(h), A.shape[1], D + 1))
        P[:, :, :-1] = A0 @ Dq
        P[:, :, 1:] += dA @ Dq
        b = P @ bernstein_matrix(D).T
        lo, hi = b.min(axis=2), b.max(axis=2)
        widen = (SAFETY - 1) * np.maximum(np.abs(lo), np.abs(hi)) + pad[:, None]
        rows = np.maximum(np.abs(lo - widen), np.abs(hi + widen))
        feat = np.maximum(rows[:, 0::2], rows[:, 1::2])
        top = rows.max(axis=1, keepdims=True)
        M = np.concatenate([np.repeat(feat, 2, axis=1), top, top], axis=1)
        ma, mb = marg[:-1], marg[1:]  # (the restart mask would change no |m(a)| read here)
        ok = (mb >= 0) & (np.abs(ma) + np.abs(mb) + 2 * eps > M * h[:, None])
        finite = np.isfinite(ma).all(axis=1) & np.isfinite(mb).all(axis=1) & np.isfinite(M).all(axis=1)
    return ok.all(axis=1) & ~split & finite


def first_crossing(scan, member: np.ndarray, t0: float, settled: np.ndarray, step, point, light_point):
    """The first crossing (a :class:`~ebvs_hybrid.engines.continuous.guard_scan.Hit`) among the steps
    that are not ``settled``, each scanned by ``GuardScan._scan_step``; ``step(k)`` gives
    step ``k``'s ``(interp, pa, pb)`` or ``(interp, pa, pb, margins_at)``. None when there
    is none."""
    for k in np.flatnonzero(~settled):
        interp, pa, pb, *fast = step(int(k))
        if pb.t <= pa.t:
            continue
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            hit = scan._scan_step(interp, member, t0, pa, pb, point, light_point, *fast)
        if hit is not None:
            return hit
    return None


def bracketed_crossing(
    margin_at, ta: float, ma: np.ndarray, tb: float, mb: np.ndarray, cross: np.ndarray, t0: float, interp
) -> Hit:
    """The first crossing on a *bracketed* step (:mod:`~ebvs_hybrid.engines.codegen.scan_kernel`):
    each crossing margin's root on ``[ta, tb]`` by ``brentq`` (solve_ivp's tolerances), the
    earliest one (the first margin on a tie), as ``GuardScan._scan_step`` finds it; ``ma``
    with the restart mask, ``margin_at(t, j)`` margin j on the dense output."""
    best = None
    for j in np.flatnonzero(cross):

        def m(t, j=j):
            if t == ta:
                return float(ma[j])
            if t == tb:
                return float(mb[j])
            v = margin_at(t, j)
            return restart_mask(v, t, t0)

        root = ta if ma[j] == 0 else brentq(m, ta, tb, xtol=4 * _EPS, rtol=4 * _EPS)
        if best is None or root < best[0]:
            best = (root, int(j))
    assert best is not None  # the caller passes at least one bracketed margin
    return Hit(float(best[0]), np.asarray(interp(best[0]), dtype=float), best[1])
