"""Certified crossing detection between an integrator's step ends (the continuous engine).

``solve_ivp`` compares the signs of its event functions at step ends only: a feature that
enters a region and leaves it again within one step is not seen. This module scans every
accepted step of a segment's dense output ``q(t)`` and either *certifies* that no watched
margin crossed to the other side deeper than ``ε`` (``hybrid.guard_resolution_px``) within
the step, or finds the first point on the other side and locates the crossing with
:func:`scipy.optimize.brentq` on the dense output. The guarantee: every visit of a feature
into or out of a region deeper than ``ε``, however short, is reported (with respect to the
dense output, and under the rate bound's assumptions below).

Watched margins (positive on the side the discrete state says, a crossing when negative),
``N`` features, ``h`` the hysteresis::

    m_(i,k) = g_(i,k) + h/2   (feature i inside region k)     m_(i,k) = h/2 - g_(i,k)   (outside)
    m_conv  = ‖s - s*‖∞ - tolerance                           m_border = min_i border_margin(s_i)
    m_wake  = wake_px - ‖s - s_ego‖∞   (an event camera's armed OFF segment, :mod:`~ebvs_hybrid.hybrid.wake`)

**The exclusion test.** If ``ṁ ∈ [lo, hi]`` on ``[a, b]`` (``lo ≤ 0 ≤ hi``), a visit to the
other side deeper than ``ε`` and back takes at least ``(m(a) + ε)/(-lo)`` to go down and
``(ε + m(b))/hi`` to come back, so it is impossible when those exceed ``b - a``; with
``m(a) ≥ 0 > m(b)`` the same reasoning (``(m(a) + ε + |m(b)|)/(-lo) + ε/hi > b - a``) says no
visit deeper than ``ε`` precedes the last sign change: the bracket is good for a root
finder. For ``lo = -M``, ``hi = M`` both read ``|m(a)| + |m(b)| + 2ε > M (b - a)``: the cheap
test every step gets first, from values at its ends only. A margin that fails it is tested
again with the signed range of ``ṁ`` (a margin is a min/max of affine pieces of one
feature coordinate, :func:`margin_pieces`; only the pieces that can be active on
``[a, b]`` count), which settles a steady crossing at once; a piece that fails both is cut
in two at its midpoint (one evaluation of the dense output), left half first, until every
piece passes. This ends because ``M (b - a) < 2ε`` eventually.

**The rate bound.** Every margin is 1-Lipschitz in the features' coordinates (the guards of
:mod:`ebvs_hybrid.hybrid.regions` and the border margin are max/min of ``±u, ±v`` plus constants,
the error ``‖s - s*‖∞`` likewise), so what is needed is a bound on each coordinate's rate
over the step, with

    ṡ = A(q) q̇ + ∂s/∂t,     A(q) = L(s, Z) cJ(q)      (2N × n)

the interaction matrix of the true image times the true camera Jacobian (``cJ q̇`` is the
camera twist in the camera frame); ``∂s/∂t`` is nonzero only for a moving target. Along
one step, ``q̇(t)`` is the derivative of the dense-output polynomial itself (exact, no flow
evaluation; with the servo's rate state, ``y = [q; w]``, that of ``q``'s rows: the rate the
joints actually perform, the integral of ``w``, never the command, so the bound holds as it
did), and ``A`` is known at the step's ends (``A_a``, ``A_b``; the Jacobian comes
from the fault margins' evaluation there). With ``A_lin`` its linear interpolation, the
range of ``ṡ_r`` is that of the polynomial ``(A_lin q̇)_r`` (rigorously, by its Bernstein
coefficients ``[l, u]``), widened::

    [l - w, u + w],   w = (SAFETY - 1) max(|l|, |u|) + SAFETY (½ ‖A_b - A_a‖_F max_t ‖q̇‖₂ + |∂s/∂t|)

*What it assumes.* (1) The Jacobian ``A(q(t))`` deviates from ``A_lin`` by at most
``½ ‖A_b - A_a‖_F`` over the step. That holds when ``dA/dt`` stays within ``‖A_b - A_a‖``
of its mean over the step (``A`` changes at a roughly steady rate): the deviation is then
at most that times ``min(x, 1 - x) ≤ ½``. To keep this plausible a step over which ``A``
changes by more than ``RHO_MAX`` (10 %, Frobenius) is cut in two, with ``A`` evaluated at
the cut, up to ``MAX_SPLITS`` times; the joints move ~1e-2 rad in a step, so the actual
deviation is second order, ~1e-4 of ``‖A‖``. (2) ``SAFETY = 1.25`` absorbs rounding and
mild violations of (1). (3) For a moving target, the target's own image velocity
``∂s/∂t`` over a step is at most its one-sided values at the step's ends (the plate of
:mod:`ebvs_hybrid.model.moving_target` moves piecewise linearly and only slows down, except at
the push and at a wall contact, where the later end sees the larger speed).
``tests/test_guard_scan.py`` checks the ranges against the dense output's own velocity.

*The wake margin* (margin ``2N + 2``, :attr:`GuardScan.wake` set) is 1-Lipschitz in the gaps
``d = s - s_ego`` (the true features less those the controller expects from the arm's own
motion), so its rate is at most ``max_r |ḋ_r|`` with

    ḋ = (A - A_ego) q̇ + ∂s/∂t,      A_ego = L̂(s_ego, Z_ego) cĴ(q)

(``s_ego`` is a static world point seen through the controller's chain and intrinsics:
:meth:`~ebvs_hybrid.hybrid.wake.WakeWatch.jacobian`). ``ḋ`` is bounded as ``ṡ`` is, with
``A - A_ego`` for ``A`` (its Bernstein range, the same widening and ``½ ‖ΔD‖ max ‖q̇‖`` pad,
and ``|∂s/∂t|``) on the same parts of the step (the cuts of ``A``): assumption (1) for
``A - A_ego`` holds where it holds for ``A`` and ``A_ego`` (while the margin is positive the
believed points are within ``wake_px`` of the true ones, and ``A_ego`` changes as ``A`` does).
Its affine pieces (:func:`wake_piece`) read the gaps as coordinates ``2N + r``. A segment
with the wake armed is scanned step by step (``_scan_step``), as for a moving target.

Not scanned: the depth, joint-limit, singularity and camera-retreat faults (checked at
step ends by solve_ivp's events, as before). A step whose bisection needs more than
``BUDGET`` evaluations is accepted with a warning.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import brentq

from ebvs_hybrid.engines.continuous.brackets import excluded, first_bracket, restart_mask
from ebvs_hybrid.engines.continuous.polynomials import (
    bernstein_abs_bound,
    bernstein_matrix,
    dense_coefficients,
    derivative_coefficients,
    linear_times,
    reparametrize,
)

__all__ = [
    "GuardScan",
    "Hit",
    "first_bracket",
    "bernstein_abs_bound",
    "dense_coefficients",
    "reparametrize",
]

SAFETY = 1.25
RHO_MAX = 0.1  # largest relative change of A over a piece before the piece is cut
MAX_SPLITS = 6
BUDGET = 20_000  # margin evaluations per step before the scan gives up on it (with a warning)
_EPS = np.finfo(float).eps
_DT_TARGET = 1e-7  # s: one-sided difference step for a moving target's ∂s/∂t


# ----------------------------------------------------------------------- the margins
def margin_pieces(regions, member: np.ndarray, half_h: float, tolerance: float):
    """Each watched margin as an extremum of affine pieces of one feature coordinate,
    ``m_j = ext_p (c_p + σ_p x_{r_p})`` with ``x = (u1, v1, u2, v2, ...)``. Returns
    ``(rows, signs, consts, is_min)`` per margin (lists of arrays). From the definitions::

        half - max(|u - u*|, |v - v*|) = min(half + u* - u, half - u* + u, (same in v))
        band - min(u, W - u, v, H - v) = max(band - u, band - W + u, band - v, band - H + v)

    and ``m = g + h/2`` inside, ``h/2 - g`` outside (the extremum flips with the sign)."""
    W, H = float(regions.width), float(regions.height)
    s = regions.s_star
    half = regions.square / 2
    out = []
    for i in range(regions.n):
        ru, rv = 2 * i, 2 * i + 1
        rows = np.array([ru, ru, rv, rv])
        band = (
            np.array([regions.band, regions.band - W, regions.band, regions.band - H]),
            np.array([-1.0, 1.0, -1.0, 1.0]),
            False,
        )
        square = (
            np.array([half + s[0, i], half - s[0, i], half + s[1, i], half - s[1, i]]),
            np.array([-1.0, 1.0, -1.0, 1.0]),
            True,
        )
        for k, (c, sg, is_min) in enumerate((band, square)):
            if member[i, k]:
                out.append((rows, sg, c + half_h, is_min))
            else:
                out.append((rows, -sg, half_h - c, not is_min))
    rows = np.repeat(np.arange(2 * regions.n), 2)
    x_star = np.repeat(s.T.ravel(), 2)
    sg = np.tile([1.0, -1.0], 2 * regions.n)
    out.append((rows, sg, -sg * x_star - tolerance, False))  # max_r |x_r - x*_r| - tol
    lim = np.where(rows % 2 == 0, W, H)
    out.append((rows, sg, np.where(sg > 0, 0.0, lim), True))  # min(u, W - u, v, H - v)
    return out


def wake_piece(n: int, wake_px: float):
    """The wake margin as :func:`margin_pieces` gives the others: ``wake_px - max_r |d_r| =
    min_r min(wake_px - d_r, wake_px + d_r)``, the gaps ``d`` read at coordinates ``2N + r``."""
    rows = 2 * n + np.repeat(np.arange(2 * n), 2)
    return (rows, np.tile([-1.0, 1.0], 2 * n), np.full(4 * n, float(wake_px)), True)


def derivative_range(piece, xa: np.ndarray, xb: np.ndarray, lo: np.ndarray, hi: np.ndarray, h: float):
    """``[ṁ_lo, ṁ_hi]`` on a piece of length ``h`` for a margin given by ``piece`` (see
    :func:`margin_pieces`), the coordinates ``x`` at its ends and ``ẋ_r ∈ [lo_r, hi_r]``.

    An affine piece can be the active one somewhere in the piece only if its range there
    (``(v_a + v_b ± R h)/2``, ``R`` its rate bound) meets the margin's own: for a minimum,
    its lower end must not exceed the least upper end of all pieces (for a maximum, the
    mirror). ``ṁ`` lies in the hull of the active pieces' ``σ ẋ_r``."""
    rows, sg, c, is_min = piece
    va, vb = c + sg * xa[rows], c + sg * xb[rows]
    R = np.maximum(np.abs(lo[rows]), np.abs(hi[rows])) * (0.5 * h)
    mid = 0.5 * (va + vb)
    active = (mid - R <= np.min(mid + R)) if is_min else (mid + R >= np.max(mid - R))
    d_lo = np.where(sg > 0, lo[rows], -hi[rows])[active]
    d_hi = np.where(sg > 0, hi[rows], -lo[rows])[active]
    return float(d_lo.min()), float(d_hi.max())


# ----------------------------------------------------------------------- the rates
@dataclass
class ScanPoint:
    """A state on the dense output and what the scan needs of it (filled lazily)."""

    t: float
    y: np.ndarray
    obs: Any
    J: np.ndarray | None = None
    A: np.ndarray | None = None
    s_t: np.ndarray | None = None  # |∂s/∂t| (2N,), moving target only
    m: np.ndarray | None = None  # the watched margins (one segment, one membership)
    Aw: np.ndarray | None = None  # A - A_ego, the wake margin's Jacobian (an armed segment only)


class _StepRates:
    """Signed bounds ``[lo_r, hi_r]`` on ``ẋ_r`` (the features' image velocity, rows
    ``u1, v1, ...``) over a step or any part of it (module docstring)::

        P(u) = (A_a + u (A_b - A_a)) q̇(u)                      (Bernstein range [l, h])
        lo = l - (SAFETY-1) max(|l|, |h|) - SAFETY (δ + |∂s/∂t|),  hi likewise,
        δ = ½ ‖A_b - A_a‖_F max_t ‖q̇‖₂

    A step over which ``A`` changes by more than ``RHO_MAX`` is held as several parts."""

    def __init__(self, t_old: float, h: float):
        self.t_old, self.h = t_old, h
        self.parts: list[tuple] = []  # (x0, x1, P, pad)

    def add(self, x0: float, x1: float, P: np.ndarray, pad: np.ndarray):
        self.parts.append((x0, x1, P, pad))

    def range(self, ta: float | None = None, tb: float | None = None):
        """``(lo, hi)`` over ``[ta, tb]`` (default: the whole step)."""
        xa = 0.0 if ta is None else (ta - self.t_old) / self.h
        xb = 1.0 if tb is None else (tb - self.t_old) / self.h
        lo = hi = None
        for x0, x1, P, pad in self.parts:
            o0, o1 = max(xa, x0), min(xb, x1)
            if o1 < o0:
                continue
            w = x1 - x0
            Pp = P if (o0 == x0 and o1 == x1) else reparametrize(P, (o0 - x0) / w, (o1 - x0) / w)
            b = Pp @ bernstein_matrix(Pp.shape[1] - 1).T
            l, u = b.min(axis=1), b.max(axis=1)
            widen = (SAFETY - 1) * np.maximum(np.abs(l), np.abs(u)) + pad
            l, u = l - widen, u + widen
            lo = l if lo is None else np.minimum(lo, l)
            hi = u if hi is None else np.maximum(hi, u)
        return lo, hi


# ----------------------------------------------------------------------- the scan
@dataclass(frozen=True)
class Hit:
    """The first crossing found: time, state there (from the dense output), margin index
    (``2 i + k`` for feature ``i`` region ``k``; ``2N`` convergence; ``2N + 1`` border)."""

    t: float
    y: np.ndarray
    index: int


class GuardScan:
    """The certified scan for one automaton (regions, hysteresis, tolerance, plant)."""

    def __init__(self, aut, eps: float):
        sc = aut.scenario
        self.aut = aut
        self.plant = aut.plant
        self.eps = float(eps)
        self.half_h = 0.5 * sc.hysteresis_px
        self.n = sc.s_star.shape[1]
        self.eMc = sc.eMc
        self.robot = sc.robot
        self.nq = sc.q0.shape[0]  # the joints: the state's first rows (the servo's rates follow, when a state)
        self.camera = sc.camera
        self._pieces_key: bytes | None = None
        # The ideal event sensor of the segment (hybrid.wake.WakeWatch), armed by the model's
        # arm(): the wake margin is then watched too, as margin 2N + 2.
        self.wake: Any = None

    # indices
    @property
    def conv_index(self) -> int:
        return 2 * self.n

    @property
    def border_index(self) -> int:
        return 2 * self.n + 1

    @property
    def wake_index(self) -> int:
        return 2 * self.n + 2

    @staticmethod
    def region_of(index: int) -> tuple[int, int]:
        return divmod(index, 2)

    def pieces(self, member: np.ndarray):
        key = member.tobytes()
        if key != self._pieces_key:
            self._pieces = margin_pieces(self.aut.regions, member, self.half_h, self.aut.scenario.tolerance_px)
            self._pieces_key = key
        if self.wake is None:
            return self._pieces
        return [*self._pieces, wake_piece(self.n, self.wake.wake_px)]

    def point_margins(self, member: np.ndarray, p: ScanPoint) -> np.ndarray:
        """:meth:`margins` at the point ``p``, and the wake margin after them when armed."""
        m = self.margins(member, p.obs)
        if self.wake is None:
            return m
        pre = getattr(p.obs, "wake", None)  # the compiled model's points carry it
        return np.append(m, self.wake.margin(p.obs.uv, p.y) if pre is None else pre)

    def coordinates(self, p: ScanPoint) -> np.ndarray:
        """What the margins' pieces read (:func:`margin_pieces`): ``u1, v1, u2, ...``, and
        when armed the gaps ``d = s - s_ego`` in the same order after them."""
        x = np.ravel(np.asarray(p.obs.uv).T)
        if self.wake is None:
            return x
        pre = getattr(p.obs, "gap", None)  # the compiled model's points carry it
        return np.concatenate([x, self.wake.gap(p.obs.uv, p.y) if pre is None else pre])

    def wake_jacobian(self, p: ScanPoint) -> np.ndarray:
        """``A - A_ego`` (2N × n): ``ḋ = (A - A_ego) q̇ + ∂s/∂t`` (:class:`~ebvs_hybrid.hybrid.wake.WakeWatch`)."""
        if p.Aw is None:
            p.Aw = self.jacobian(p) - self.wake.jacobian(p.y)
        return p.Aw

    # margins and rates at one point
    def margins(self, member: np.ndarray, obs) -> np.ndarray:
        """The watched margins (2N + 2,), positive on the discrete state's side (from the
        guards ``(2N,)`` and extras ``[tol - ‖s - s*‖∞, ..., border, ...]`` the caller's
        ``obs`` carries, when it does: the compiled model's points)."""
        pre = getattr(obs, "guards", None)
        if pre is not None:
            ex = obs.extras
            with np.errstate(invalid="ignore"):
                side = np.where(member.ravel(), pre + self.half_h, self.half_h - pre)
            return np.concatenate([side, [-ex[0], ex[2]]])
        g = self.aut.regions.guards(obs.uv)
        side = np.where(member, g + self.half_h, self.half_h - g).ravel()
        with np.errstate(invalid="ignore"):
            conv = -self.aut.convergence_margin(obs)
            border = float(np.min(self.camera.border_margin(obs.uv)))
        return np.concatenate([side, [conv, border]])

    def jacobian(self, p: ScanPoint) -> np.ndarray:
        """``A = L(s, Z) cJ(q)`` (2N × n), rows ``u1, v1, u2, ...``: ``ṡ = A q̇`` (static target)."""
        if p.A is None:
            J = p.J if p.J is not None else self.robot.jacobc(p.y[: self.nq], self.eMc)
            p.A = self.camera.interaction_matrix(p.obs.uv, p.obs.Z) @ J
        return p.A

    def target_rate(self, p: ScanPoint) -> np.ndarray:
        """``|∂s/∂t|`` at fixed joints, the larger of the two one-sided differences (a moving
        target's image velocity; its trajectory is piecewise linear in t). All three pixels are
        the plant's own (not the point's, which may be a kernel's: a difference of two
        definitions over ``d`` would be their rounding gap amplified by ``1/d``)."""
        if p.s_t is None:
            d = _DT_TARGET * max(1.0, abs(p.t))
            q = p.y[: self.nq]
            uv = self.plant.observe(q, p.t).uv
            fwd = (self.plant.observe(q, p.t + d).uv - uv) / d
            bwd = (uv - self.plant.observe(q, p.t - d).uv) / d
            p.s_t = np.maximum(np.abs(fwd), np.abs(bwd)).T.ravel()
        return p.s_t

    def step_rates(
        self,
        interp,
        C: np.ndarray,
        pa: ScanPoint,
        pb: ScanPoint,
        point,
        rates: _StepRates | None = None,
        splits: int = 0,
        wrates: _StepRates | None = None,
    ) -> _StepRates:
        """The :class:`_StepRates` of ``[pa.t, pb.t]`` inside the step of ``interp``
        (dense-output coefficients ``C``); ``wrates``, when given, gets those of the wake
        gaps ``ḋ`` on the same parts (``A - A_ego`` in place of ``A``)."""
        h = float(interp.t) - float(interp.t_old)
        rates = _StepRates(float(interp.t_old), h) if rates is None else rates
        A0, A1 = self.jacobian(pa), self.jacobian(pb)
        dA = A1 - A0
        nA = float(np.linalg.norm(dA))
        if nA > RHO_MAX * np.linalg.norm(A0) and splits < MAX_SPLITS:
            # A changes fast over this piece: cut it, with A evaluated at the cut.
            tm = 0.5 * (pa.t + pb.t)
            pm = point(tm, interp(tm))
            self.step_rates(interp, C, pa, pm, point, rates, splits + 1, wrates)
            return self.step_rates(interp, C, pm, pb, point, rates, splits + 1, wrates)
        x0, x1 = (pa.t - interp.t_old) / h, (pb.t - interp.t_old) / h
        Dq = reparametrize(derivative_coefficients(C, h), x0, x1)
        qmax = float(np.linalg.norm(bernstein_abs_bound(Dq)))
        s_t = np.maximum(self.target_rate(pa), self.target_rate(pb)) if self.plant.time_varying else 0.0
        rates.add(x0, x1, linear_times(A0, dA, Dq), SAFETY * np.broadcast_to(0.5 * nA * qmax + s_t, (A0.shape[0],)))
        if wrates is not None:  # the wake gaps: A - A_ego on the same parts, the target's own motion is s's alone
            W0, W1 = self.wake_jacobian(pa), self.wake_jacobian(pb)
            pad_w = 0.5 * float(np.linalg.norm(W1 - W0)) * qmax + s_t
            wrates.add(x0, x1, linear_times(W0, W1 - W0, Dq), SAFETY * np.broadcast_to(pad_w, (W0.shape[0],)))
        return rates

    def margin_rates(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Per-margin bound on ``|ṁ|`` from the per-row ranges: feature i's ``‖ẋ_i‖∞`` for
        its two regions, the largest over all features for convergence and border, and
        (rows ``2N ..``, armed) the largest gap rate ``max_r |ḋ_r|`` for the wake margin."""
        rows = np.maximum(np.abs(lo), np.abs(hi))
        n2 = 2 * self.n
        img, gaps = rows[:n2], rows[n2:]
        feat = np.maximum(img[0::2], img[1::2])
        out = np.concatenate([np.repeat(feat, 2), [img.max(), img.max()]])
        return out if not gaps.size else np.append(out, gaps.max())

    # the scan of a segment
    def first_crossing(self, sol, member: np.ndarray, t0: float, point, light_point) -> Hit | None:
        """Scan every step of ``sol`` (a solve_ivp result with dense output; the last step
        up to the end of its interpolant, past a located event) for the first crossing of a
        watched margin. ``point(t, y)`` gives a :class:`ScanPoint` with its Jacobian (cached
        at step ends), ``light_point(t, y)`` one without (for the bisection)."""
        if sol.sol is None:
            return None
        ts, interps = sol.sol.ts, sol.sol.interpolants
        last = len(interps) - 1
        for k, interp in enumerate(interps):
            pa = point(float(ts[k]), sol.y[:, k])
            tb = float(interp.t_max) if k == last else float(ts[k + 1])
            # The last step goes on to its interpolant's end when an event cut it short.
            pb = point(tb, sol.y[:, k + 1] if tb == ts[k + 1] else interp(tb))
            if pb.t <= pa.t:
                continue
            hit = self._scan_step(interp, member, t0, pa, pb, point, light_point)
            if hit is not None:
                return hit
        return None

    def _scan_step(self, interp, member, t0, pa, pb, point, light_point, margins_at=None) -> Hit | None:
        """The scan of one step (module docstring); ``margins_at(t)``, when given, is
        ``(margins, (u1, v1, u2, ...))`` on the dense output at ``t`` in one call (the
        compiled model's), instead of ``light_point`` and :meth:`margins`."""
        for p in (pa, pb):  # a step's end is the next one's start: computed once
            if p.m is None:
                p.m = self.point_margins(member, p)
        ma, mb = restart_mask(pa.m, pa.t, t0), pb.m
        if not (np.all(np.isfinite(ma)) and np.all(np.isfinite(mb))):
            return None
        wrates = None if self.wake is None else _StepRates(float(interp.t_old), float(interp.t) - float(interp.t_old))
        rates = self.step_rates(interp, dense_coefficients(interp)[: self.nq], pa, pb, point, wrates=wrates)  # q's rows

        def ranges(a=None, b=None):  # the rows' rate bounds, the gaps' after them when armed
            lo, hi = rates.range(a, b)
            if wrates is None:
                return lo, hi
            wlo, whi = wrates.range(a, b)
            return np.concatenate([lo, wlo]), np.concatenate([hi, whi])

        lo, hi = ranges()
        M = self.margin_rates(lo, hi)
        if not np.all(np.isfinite(M)):
            return None
        # The cheap test, from the step ends only (the common case ends here).
        settled = (mb >= 0) & (np.abs(ma) + np.abs(mb) + 2 * self.eps > M * (pb.t - pa.t))
        if settled.all():
            return None
        pieces = self.pieces(member)
        memo: dict[float, tuple] = {pa.t: (ma, self.coordinates(pa)), pb.t: (mb, self.coordinates(pb))}

        def at(t: float):
            v = memo.get(t)
            if v is None and margins_at is not None:
                m, x = margins_at(t)
                v = memo[t] = (restart_mask(m, t, t0), x)
            elif v is None:
                p = light_point(t, interp(t))
                m = self.point_margins(member, p)
                v = memo[t] = (restart_mask(m, t, t0), self.coordinates(p))
            return v

        budget = [BUDGET]
        best = None
        for j in np.flatnonzero(~settled):
            piece = pieces[j]

            def settled_j(a, fa, b, fb, piece=piece):
                # The refined test: ṁ's range from the pieces active on [a, b].
                lo_ab, hi_ab = ranges(a, b)
                d_lo, d_hi = derivative_range(piece, at(a)[1], at(b)[1], lo_ab, hi_ab, b - a)
                return excluded(fa, fb, d_lo, d_hi, self.eps, b - a)

            m = lambda t, j=j: float(at(t)[0][j])
            br = first_bracket(m, pa.t, float(ma[j]), pb.t, float(mb[j]), settled_j, budget)
            if br is None:
                continue
            c, fc, d, _ = br
            if best is not None and c >= best[0]:
                continue  # an earlier crossing is already known
            # The same tolerances as solve_ivp's own event location.
            root = c if fc == 0 else brentq(m, c, d, xtol=4 * _EPS, rtol=4 * _EPS)
            if best is None or root < best[0]:
                best = (root, int(j))
        if best is None:
            return None
        t = float(best[0])
        return Hit(t, np.asarray(interp(t), dtype=float), best[1])
