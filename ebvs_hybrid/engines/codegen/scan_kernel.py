"""The certified scan's tests on one step, written as scalar code for the compiled RK45 step.

:meth:`GuardScan._scan_step <ebvs_hybrid.engines.continuous.guard_scan.GuardScan._scan_step>` decides a
step in up to three stages; the first two look at the step's ends only and are computed
here, inside the step function (:func:`~ebvs_hybrid.engines.codegen.flow_kernel.step_math`),
with the same formulas (:mod:`ebvs_hybrid.engines.continuous.guard_scan` for their derivation):

1. the *cheap test* per watched margin ``m_k`` (``M_k`` from the rows' rate bounds)::

       m_k(b) ≥ 0  ∧  |m_k(a)| + |m_k(b)| + 2ε > M_k (b - a)

2. the *refined test* on the whole step: the signed range ``[d_lo, d_hi]`` of ``ṁ_k`` from
   the affine pieces of ``m_k`` that can be active on ``[a, b]`` (``derivative_range``; each
   region margin's pieces in both orientations, picked by the membership), then
   ``excluded(m_k(a), m_k(b), d_lo, d_hi, ε, b - a)``: with ``m_k(b) ≥ 0`` no visit, with
   ``m_k(b) < 0`` a bracket of the first crossing (no deeper visit before it).

The step is *settled* when every margin passes one of them with ``m_k(b) ≥ 0``; it is
*bracketed* when every margin is settled or has its bracket on the whole step, and some
margin has one (then the first crossing is a root of those margins on ``[a, b]``, as
``_scan_step`` would find it). Anything else (a step whose ``A`` changes by more than
``RHO_MAX``, a margin that needs bisection, a non-finite value) goes to ``_scan_step``.
"""

from __future__ import annotations

import math

from ebvs_hybrid.jit.ops import add, dot, fmax_all, fmin_all, mul

__all__ = ["step_tests"]


def _row_ranges(ops, spec, h, Q, A_a, A_b):
    """``(lo, hi, split)``: the signed rate bounds of each feature coordinate over the step
    (rows ``u1, v1, ...``; GuardScan.step_rates and _StepRates.range on the whole step) and
    whether ``A`` changes by more than ``RHO_MAX``."""
    from ebvs_hybrid.engines.continuous.guard_scan import RHO_MAX, SAFETY
    from ebvs_hybrid.engines.continuous.polynomials import bernstein_matrix

    n, R = spec.n, 2 * spec.npts
    D = len(Q[0])
    Dq = [[mul(mul(h, Q[i][j]), (j + 1) / h) for j in range(D)] for i in range(n)]
    B3, B4 = bernstein_matrix(D - 1).tolist(), bernstein_matrix(D).tolist()
    qb = [fmax_all(ops, [ops.fabs(dot(B3[r], Dq[i])) for r in range(D)]) for i in range(n)]
    Aa = [[A_a[r * n + i] for i in range(n)] for r in range(R)]
    dA = [[A_b[r * n + i] - A_a[r * n + i] for i in range(n)] for r in range(R)]
    nA = ops.sqrt(dot([x for row in dA for x in row], [x for row in dA for x in row]))
    nA0 = ops.sqrt(dot([x for row in Aa for x in row], [x for row in Aa for x in row]))
    pad = SAFETY * (0.5 * nA * ops.sqrt(dot(qb, qb)))
    lo, hi = [], []
    for r in range(R):
        a0 = [dot(Aa[r], [Dq[i][j] for i in range(n)]) for j in range(D)]
        a1 = [dot(dA[r], [Dq[i][j] for i in range(n)]) for j in range(D)]
        poly = [add(a0[j] if j < D else 0.0, a1[j - 1] if j > 0 else 0.0) for j in range(D + 1)]
        b = [dot(B4[c], poly) for c in range(D + 1)]
        l, u = fmin_all(ops, b), fmax_all(ops, b)
        widen = (SAFETY - 1) * ops.fmax(ops.fabs(l), ops.fabs(u)) + pad
        lo.append(l - widen)
        hi.append(u + widen)
    return lo, hi, nA > RHO_MAX * nA0


def _pieces(spec, i: int, k: int, inside: bool):
    """Margin ``(i, k)``'s affine pieces ``[(row, sign, const)]`` and ``is_min``
    (guard_scan.margin_pieces, without the hysteresis, added by the caller)."""
    W, H = spec.cam[4], spec.cam[5]
    su, sv, half = spec.s_star[0][i], spec.s_star[1][i], spec.half_square
    rows, sg = (2 * i, 2 * i, 2 * i + 1, 2 * i + 1), (-1.0, 1.0, -1.0, 1.0)
    if k == 0:
        c, is_min = (spec.band, spec.band - W, spec.band, spec.band - H), False
    else:
        c, is_min = (half + su, half - su, half + sv, half - sv), True
    if inside:
        return list(zip(rows, sg, c)), is_min, 1.0
    return list(zip(rows, (-s for s in sg), (-x for x in c))), not is_min, 1.0


def _derivative_range(ops, pieces, is_min, shift, xa, xb, lo, hi, h):
    """``[ṁ_lo, ṁ_hi]`` from the pieces that can be active (guard_scan.derivative_range)."""
    va = [add(add(c, shift), mul(s, xa[r])) for r, s, c in pieces]
    vb = [add(add(c, shift), mul(s, xb[r])) for r, s, c in pieces]
    Rr = [ops.fmax(ops.fabs(lo[r]), ops.fabs(hi[r])) * (0.5 * h) for r, _, _ in pieces]
    mid = [0.5 * (a + b) for a, b in zip(va, vb)]
    if is_min:
        bound = fmin_all(ops, [m + R for m, R in zip(mid, Rr)])
        active = [m - R <= bound for m, R in zip(mid, Rr)]
    else:
        bound = fmax_all(ops, [m - R for m, R in zip(mid, Rr)])
        active = [m + R >= bound for m, R in zip(mid, Rr)]
    d_lo = [ops.where(a, lo[r] if s > 0 else -hi[r], math.inf) for a, (r, s, _) in zip(active, pieces)]
    d_hi = [ops.where(a, hi[r] if s > 0 else -lo[r], -math.inf) for a, (r, s, _) in zip(active, pieces)]
    return fmin_all(ops, d_lo), fmax_all(ops, d_hi)


def _excluded(ops, fa, fb, lo, hi, eps, h):
    """guard_scan.excluded: no visit deeper than ε (``fb ≥ 0``), or a good bracket (``fb < 0``)."""
    down, up = ops.fmax(-lo, 0.0), ops.fmax(hi, 0.0)
    degenerate = ops.or_(down == 0.0, up == 0.0)
    same = (fa + eps) * up + (fb + eps) * down > h * down * up
    bracket = (fa + eps - fb) * up + eps * down > h * down * up
    return ops.or_(degenerate, ops.where(fb >= 0, same, bracket))


def step_tests(ops, spec, h, Q, A_a, A_b, ev_a, ex_a, ev_b, ex_b, uv_a, uv_b, direction, par):
    """``[settled, bracketed, cross_0, ..., cross_{2N+1}]`` of the step (module docstring).
    The watched margins at the ends: ``-dir · ev`` for the regions (the restart mask is in
    ``ev_a`` already), ``-extras[0]`` and ``extras[2]`` (masked at the restart by ``par[3]``);
    ``par = [rtol, atol, ε, first step, h/2 (hysteresis)]``."""
    N, R = spec.npts, 2 * spec.npts
    eps, first, half_h = par[2], par[3], par[4]
    lo, hi, split = _row_ranges(ops, spec, h, Q, A_a, A_b)
    xa = [c for j in range(N) for c in (uv_a[j], uv_a[N + j])]
    xb = [c for j in range(N) for c in (uv_b[j], uv_b[N + j])]
    rows = [ops.fmax(ops.fabs(a), ops.fabs(b)) for a, b in zip(lo, hi)]
    top = fmax_all(ops, rows)
    M = [ops.fmax(rows[2 * (k // 2)], rows[2 * (k // 2) + 1]) for k in range(R)] + [top, top]
    ma = [-(d * g) for d, g in zip(direction[:R], ev_a[:R])] + [
        ops.where(first, ops.fabs(x), x) for x in (-ex_a[0], ex_a[2])
    ]
    mb = [-(d * g) for d, g in zip(direction[:R], ev_b[:R])] + [-ex_b[0], ex_b[2]]
    ranges = []
    for m in range(R):
        i, k = divmod(m, 2)
        both = [
            _derivative_range(ops, *_pieces(spec, i, k, inside)[:2], half_h, xa, xb, lo, hi, h)
            for inside in (True, False)
        ]
        ins = direction[m] < 0
        ranges.append((ops.where(ins, both[0][0], both[1][0]), ops.where(ins, both[0][1], both[1][1])))
    conv = [(r, s, -s * spec.s_star[r % 2][r // 2] - spec.tolerance) for r in range(R) for s in (1.0, -1.0)]
    border = [
        (r, s, 0.0 if s > 0 else (spec.cam[4] if r % 2 == 0 else spec.cam[5])) for r in range(R) for s in (1.0, -1.0)
    ]
    ranges.append(_derivative_range(ops, conv, False, 0.0, xa, xb, lo, hi, h))
    ranges.append(_derivative_range(ops, border, True, 0.0, xa, xb, lo, hi, h))
    settled, ok, cross, anyc = 1.0, 1.0, [], 0.0
    fin = 1.0
    for a, b, Mk, (dl, dh) in zip(ma, mb, M, ranges):
        cheap = ops.and_(b >= 0, ops.fabs(a) + ops.fabs(b) + 2 * eps > Mk * h)
        refined = _excluded(ops, a, b, dl, dh, eps, h)
        s_k = ops.or_(cheap, ops.and_(b >= 0, refined))
        c_k = ops.and_(b < 0, refined)
        settled, ok = ops.and_(settled, s_k), ops.and_(ok, ops.or_(s_k, c_k))
        cross.append(c_k)
        anyc = ops.or_(anyc, c_k)
        for x in (a, b, Mk, dl, dh):
            fin = ops.and_(fin, ops.finite(x))
    good = ops.and_(fin, split == 0)
    return [ops.and_(good, settled), ops.and_(ops.and_(good, ok), anyc)] + cross
