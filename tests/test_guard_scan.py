"""The certified scan between an integrator's step ends (:mod:`ebvs_hybrid.engines.continuous.guard_scan`).

Its contract: every visit of a watched margin to the other side deeper than ``ε`` inside a
step is reported (the first one, located to solve_ivp's tolerance), and a step whose end
values satisfy ``|m(a)| + |m(b)| + 2ε > M (b - a)`` (``M`` a bound on ``|ṁ|``) is settled
without evaluating anything inside it. The oracles are dense brute-force samplings of the
margin (random polynomials; the region guards of a real arm's dense output), which share
nothing with the scan but the function sampled.
"""

from __future__ import annotations

import warnings
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import ebvs_hybrid
from ebvs_hybrid.engines.continuous import guard_scan as gs
from ebvs_hybrid.hybrid.automaton import Automaton


def test_scan_finds_the_visit_a_free_step_strides_over():
    # The toy of test_max_step_bound_catches_two_crossings_within_one_free_step as one step
    # of [0, 3]: the guard 0.01 - |t - 1| is positive for 0.02 s only; with |ṁ| ≤ 1 the
    # bisection finds a point inside and the bracket holds the entry at 0.99.
    m = lambda t: -(0.01 - abs(t - 1.0))
    settled = lambda a, fa, b, fb: abs(fa) + abs(fb) + 2e-6 > 1.0 * (b - a)
    c, fc, d, fd = gs.first_bracket(m, 0.0, m(0.0), 3.0, m(3.0), settled, [1000])
    assert fc >= 0 > fd and c <= 0.99 <= d


def _bump(m0, slope, depth, centre, width):
    """m(t) = m0 + slope t - depth exp(-((t - c)/w)^2) on [0, 1], and a bound on |ṁ|."""
    m = lambda t: m0 + slope * t - depth * np.exp(-(((t - centre) / width) ** 2))
    return m, abs(slope) + depth * np.sqrt(2 / np.e) / width


@pytest.mark.parametrize("seed", range(40))
def test_every_visit_deeper_than_eps_is_bracketed(seed):
    rng = np.random.default_rng(seed)
    eps = 10 ** rng.uniform(-7, -3)
    m, M = _bump(
        rng.uniform(0, 0.5), rng.uniform(-0.3, 0.3), rng.uniform(0, 1), rng.uniform(0, 1), 10 ** rng.uniform(-4, -1)
    )
    if m(0.0) < 0:
        return
    grid = np.linspace(0, 1, 200_001)
    vals = m(grid)
    settled = lambda a, fa, b, fb: abs(fa) + abs(fb) + 2 * eps > M * (b - a)
    br = gs.first_bracket(m, 0.0, m(0.0), 1.0, m(1.0), settled, [100_000])
    deep = np.flatnonzero(vals < -eps)
    if br is None:
        assert not deep.size, "a visit deeper than eps was missed"
    else:
        c, fc, d, fd = br
        assert fc >= 0 > fd
        if deep.size:  # nothing deeper than eps before the bracket
            assert c <= grid[deep[0]]


@pytest.mark.parametrize("fa, fb", [(1.0, 1.0), (0.0, 0.5), (0.3, -0.2), (1e-3, 1e-3)])
def test_exclusion_test_with_a_symmetric_range_is_the_magnitude_test(fa, fb):
    eps, h = 1e-6, 0.02
    for M in (1.0, 10.0, 100.0, 1000.0):
        assert gs.excluded(fa, fb, -M, M, eps, h) == (abs(fa) + abs(fb) + 2 * eps > M * h)
    # A monotone margin has no visit and at most one root.
    assert gs.excluded(fa, fb, 5.0, 50.0, eps, h) and gs.excluded(fa, fb, -50.0, -5.0, eps, h)


@pytest.mark.parametrize("hysteresis", [0.0, 4.0])
def test_margin_pieces_are_the_margins(paper51, hysteresis):
    from ebvs_hybrid.hybrid.automaton import Automaton

    aut = Automaton(paper51.replace(hysteresis_px=hysteresis), "hold")
    scan = gs.GuardScan(aut, 1e-6)
    rng = np.random.default_rng(3)
    for _ in range(200):
        uv = np.vstack([rng.uniform(-20, 660, 4), rng.uniform(-20, 500, 4)])
        member = rng.random((4, 2)) < 0.5
        x = uv.T.ravel()
        ref = scan.margins(member, SimpleNamespace(uv=uv))  # the part of an observation the margins read
        for j, (rows, sg, c, is_min) in enumerate(
            gs.margin_pieces(aut.regions, member, scan.half_h, paper51.tolerance_px)
        ):
            vals = c + sg * x[rows]
            assert (vals.min() if is_min else vals.max()) == pytest.approx(ref[j], abs=1e-9)


@pytest.mark.parametrize("method", ["RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA"])
def test_dense_coefficients_reproduce_the_interpolant(method):
    sol = solve_ivp(
        lambda t, y: [y[1], -np.sin(y[0]) + 0.3 * np.cos(2 * t)],
        (0, 2),
        [0.4, 0.0],
        method=method,
        dense_output=True,
        rtol=1e-6,
    )
    for interp in sol.sol.interpolants[:: max(1, len(sol.sol.interpolants) // 5)]:
        C = gs.dense_coefficients(interp)
        h = interp.t - interp.t_old
        for x in (0.0, 0.3, 0.77, 1.0):
            poly = C @ x ** np.arange(C.shape[1])
            np.testing.assert_allclose(poly, interp(interp.t_old + x * h), rtol=1e-9, atol=1e-12)


def test_bernstein_bound_and_reparametrization():
    rng = np.random.default_rng(0)
    P = rng.normal(size=(5, 6))
    u = np.linspace(0, 1, 1001)
    vals = P @ u[None, :] ** np.arange(6)[:, None]
    assert np.all(np.abs(vals).max(axis=1) <= gs.bernstein_abs_bound(P) + 1e-12)
    Q = gs.reparametrize(P, 0.25, 0.6)
    np.testing.assert_allclose(
        Q @ u[None, :] ** np.arange(6)[:, None], P @ (0.25 + 0.35 * u)[None, :] ** np.arange(6)[:, None], atol=1e-12
    )


@pytest.mark.parametrize("strategy", ["hold", "ibvs"])
def test_rate_bounds_hold_along_the_dense_output(paper51, strategy):
    # The signed bounds on every feature coordinate's velocity over each step contain the
    # velocity of the dense output itself (central differences at 21 points per step).
    from ebvs_hybrid.hybrid.automaton import Automaton

    aut = Automaton(paper51, strategy)
    plant, scan = aut.plant, gs.GuardScan(aut, 1e-6)
    d = aut.initial_state(plant.observe(paper51.q0)).replace(v_last=np.array([0.05, -0.02, 0.03, 0.1, -0.1, 0.2]))
    if strategy == "hold":
        d = d.replace(mode=ebvs_hybrid.Mode.OFF_HOLD)
    flow = lambda t, y: plant.joint_rates(y, aut.twist(d, t, plant.observe(y, t)))
    sol = solve_ivp(flow, (0, 0.4), paper51.q0, dense_output=True, max_step=paper51.step_bound, rtol=1e-8, atol=1e-10)
    point = lambda t, y: gs.ScanPoint(float(t), np.asarray(y, float), plant.observe(y, t))
    for k, interp in enumerate(sol.sol.interpolants):
        ta, tb = sol.t[k], sol.t[k + 1]
        lo, hi = scan.step_rates(
            interp, gs.dense_coefficients(interp), point(ta, sol.y[:, k]), point(tb, sol.y[:, k + 1]), point
        ).range()
        dt = (tb - ta) * 1e-5
        for t in np.linspace(ta + dt, tb - dt, 21):
            rate = (plant.observe(interp(t + dt), t + dt).uv - plant.observe(interp(t - dt), t - dt).uv).T.ravel() / (
                2 * dt
            )
            assert np.all(lo - 1e-6 <= rate) and np.all(rate <= hi + 1e-6)


@pytest.mark.parametrize("case", ["moving-target", "hand-eye"])
def test_wake_rate_bounds_hold_along_the_dense_output(case):
    # The wake gaps d = s - s_ego: their signed rate bounds over each step (A - A_ego, and the
    # target's own image velocity) contain the dense output's own (central differences), where
    # d moves: the plate pushed at 0.2 s, or a static one seen with a hand-eye 1 cm off.
    from ebvs_hybrid.hybrid.wake import WakeWatch, target_estimate
    from ebvs_hybrid.model.sensor import SensorModel
    from ebvs_hybrid.servo.uncertainty import Uncertainty

    sc = ebvs_hybrid.load_scenario("moving-target" if case == "moving-target" else "paper-5.2")
    sc = sc.replace(sensor=SensorModel(kind="event-camera"))
    if case == "hand-eye":
        sc = sc.replace(uncertainty=Uncertainty(emc_translation_error_m=(0.01, 0.0, 0.0)))
    aut = Automaton(sc, "hold")
    plant, scan = aut.plant, gs.GuardScan(aut, 1e-6)
    scan.wake = WakeWatch(aut, target_estimate(aut, plant.observe(sc.q0).uv, sc.q0))
    d = aut.initial_state(plant.observe(sc.q0)).replace(
        v_last=np.array([0.05, -0.02, 0.03, 0.1, -0.1, 0.2]), mode=ebvs_hybrid.Mode.OFF_HOLD
    )
    flow = lambda t, y: plant.joint_rates(y, aut.twist(d, t, plant.observe(y, t)))
    sol = solve_ivp(flow, (0, 0.4), sc.q0, dense_output=True, max_step=sc.step_bound, rtol=1e-8, atol=1e-10)
    point = lambda t, y: gs.ScanPoint(float(t), np.asarray(y, float), plant.observe(y, t))
    gap = lambda t: scan.wake.gap(plant.observe(sol.sol(t), t).uv, sol.sol(t))
    moved = 0.0
    for k, interp in enumerate(sol.sol.interpolants):
        ta, tb = sol.t[k], sol.t[k + 1]
        w = gs._StepRates(float(interp.t_old), float(interp.t) - float(interp.t_old))
        pa, pb = point(ta, sol.y[:, k]), point(tb, sol.y[:, k + 1])
        scan.step_rates(interp, gs.dense_coefficients(interp), pa, pb, point, wrates=w)
        lo, hi = w.range()
        dt = (tb - ta) * 1e-5
        for t in np.linspace(ta + dt, tb - dt, 21):
            if case == "moving-target" and abs(t - 0.2) < 2 * dt:
                continue  # the push: the plate's velocity jumps there (the one-sided bound's kink)
            rate = (gap(t + dt) - gap(t - dt)) / (2 * dt)
            # 1e-4 px/s: the differences' rounding where d ≈ 1e-13 px (a static target's gap)
            assert np.all(lo - 1e-4 <= rate) and np.all(rate <= hi + 1e-4), (t, lo, rate, hi)
        moved = max(moved, float(np.abs(gap(tb)).max()))
    assert moved > 0.5  # the gaps did move (px)


# ------------------------------------------------------------------ random polynomials
def _values(c, t):
    """``Σ_k c_k t^k`` at ``t``."""
    return np.polynomial.polynomial.polyval(t, c)


def _rate_bound(c) -> float:
    """A bound on ``|ṁ|`` over ``[0, 1]``: the Bernstein bound of the derivative."""
    d = np.polynomial.polynomial.polyder(c)
    return float(gs.bernstein_abs_bound(d[None, :])[0]) if d.size else 0.0


GRID = np.linspace(0.0, 1.0, 20_001)


@given(
    c=st.lists(st.floats(-3.0, 3.0), min_size=2, max_size=6),
    fa=st.floats(0.0, 0.5),
    eps=st.sampled_from([1e-2, 1e-3, 1e-4]),
)
def test_random_polynomials_against_a_dense_sampling(c, fa, eps):
    """``first_bracket`` with the cheap test on ``m(t) = fa + Σ c_k t^k`` (k ≥ 1) over
    ``[0, 1]``: wherever the dense sampling sees ``m < -ε`` a bracket is returned that
    starts no later; a bracket is a sign change ``m(c) ≥ 0 > m(d)``; no bracket means the
    sampling sees nothing below ``-ε``."""
    coef = np.array([fa] + c)
    M = _rate_bound(coef)
    m = lambda t: float(_values(coef, t))

    settled = lambda a, fa_, b, fb_: abs(fa_) + abs(fb_) + 2 * eps > M * (b - a)
    budget = [200_000]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        br = gs.first_bracket(m, 0.0, fa, 1.0, m(1.0), settled, budget)
    assume(budget[0] > 0)  # the scan gave up (with a warning): no claim
    vals = _values(coef, GRID)
    deep = np.flatnonzero(vals < -eps)
    if br is None:
        assert not deep.size, "a visit deeper than eps was missed"
        return
    cc, fc, d, fd = br
    assert fc >= 0 > fd and 0.0 <= cc < d <= 1.0
    assert fc == m(cc) and fd == m(d)
    if deep.size:
        assert cc <= GRID[deep[0]]


@given(fa=st.floats(0.0, 2.0), fb=st.floats(0.0, 2.0), M=st.floats(0.0, 50.0), h=st.floats(1e-6, 1.0))
def test_the_bound_settles_a_step_from_its_ends(fa, fb, M, h):
    """``|m(a)| + |m(b)| + 2ε > M (b - a)``: no evaluation inside the step, no bracket; and it
    is sound: an M-Lipschitz margin with those end values cannot dip below ``-ε`` (the
    deepest such margin, the V of slopes ±M, stays above)."""
    eps = 1e-3
    settled = lambda a, fa_, b, fb_: abs(fa_) + abs(fb_) + 2 * eps > M * (b - a)
    assume(settled(0.0, fa, h, fb))
    calls = []
    br = gs.first_bracket(lambda t: calls.append(t) or 0.0, 0.0, fa, h, fb, settled, [10])
    assert br is None and not calls
    # the deepest M-Lipschitz path from (0, fa) to (h, fb), down at -M then up at +M
    # (there is one when M h ≥ |fa - fb|), bottoms out at (fa + fb - M h) / 2
    if M * h >= abs(fa - fb):
        assert (fa + fb - M * h) / 2 > -eps


# ------------------------------------------------------------------ a real arm, one step
def _margins(aut, member, uv) -> np.ndarray:
    """The watched region margins ``(N, 2)`` from the guards: ``g + h/2`` inside, ``h/2 - g`` outside."""
    g, hh = aut.regions.guards(uv), 0.5 * aut.scenario.hysteresis_px
    return np.where(member, g + hh, hh - g)


def _excursion(sc, depth: float):
    """An arc of one RK45 step on ``[0, 1]``, ``q(t) = q0 + a s(t) dq`` with ``s = 16 t² (1-t)²``
    (``q̇`` a cubic: RK45 integrates it exactly, the error estimate is 0 and one step of 1 s
    is accepted), along which the region margin closest to its boundary at ``q0`` reaches
    ``-depth`` at ``t = 1/2`` (negative ``depth``: stops that far short of the boundary).
    Returns the automaton, the membership, the solution and the margin's index."""
    aut = Automaton(sc, "hold")
    plant, q0 = aut.plant, sc.q0
    uv0 = plant.observe(q0).uv
    member = aut.regions.membership(uv0)
    m0 = _margins(aut, member, uv0)
    i, k = np.unravel_index(np.argmin(m0), m0.shape)
    # the pixel Jacobian by central differences, rows u1, v1, u2, ...
    A = np.empty((uv0.size, q0.size))
    for c in range(q0.size):
        e = np.zeros(q0.size)
        e[c] = 1e-6
        A[:, c] = (plant.observe(q0 + e).uv - plant.observe(q0 - e).uv).T.ravel() / 2e-6
    # the least joint motion that moves feature i's coordinate on which the margin depends
    # by one pixel a unit of a, towards the boundary
    grad = [(_margins(aut, member, uv0 + 1e-3 * dx)[i, k] - m0[i, k]) / 1e-3 for dx in np.eye(2)[:, :, None]]
    r = int(np.argmax(np.abs(grad)))
    row = -np.sign(grad[r]) * A[2 * i + r]
    dq = row / (row @ row)
    peak = lambda a: _margins(aut, member, plant.observe(q0 + a * dq).uv)[i, k] + depth
    a_hi = m0[i, k]
    while peak(a_hi) > 0:
        a_hi *= 1.02
    a = brentq(peak, 0.0, a_hi, xtol=1e-13)
    sd = lambda t: 32 * t * (1 - t) * (1 - 2 * t)
    sol = solve_ivp(lambda t, y: a * sd(t) * dq, (0.0, 1.0), q0, first_step=1.0, max_step=1.0, dense_output=True)
    return aut, member, sol, 2 * i + k


def _oracle_first_crossing(aut, member, sol):
    """The first sign change of any watched region margin on the dense output, sampled at
    4001 points (a visit of the tests' lasts 1.3 ms or more: five samples) and refined by
    brentq: ``(t, index, the margin's least sample)`` or None."""
    grid = np.linspace(0.0, 1.0, 4001)
    uv = np.array([aut.plant.observe(sol.sol(t)).uv for t in grid])
    m = np.array([_margins(aut, member, x).ravel() for x in uv])
    neg = np.flatnonzero((m < 0).any(axis=1))
    if not neg.size:
        return None
    n = neg[0]
    j = int(np.argmax(m[n] < 0))
    f = lambda t: _margins(aut, member, aut.plant.observe(sol.sol(t)).uv).ravel()[j]
    return brentq(f, grid[n - 1], grid[n], xtol=1e-14), j, float(m[:, j].min())


@pytest.mark.parametrize("depth", [0.05, 1e-4, -0.05])
def test_a_short_visit_inside_one_step_is_found(paper51, depth):
    """A dip of ``depth`` px past a region boundary lasting a few ms inside a step of 1 s
    (ε = 1e-6 px): the scan reports it at the first root of that margin, as the sampling
    finds it; a dip that stops short of the boundary is no crossing."""
    aut, member, sol, index = _excursion(paper51, depth)
    assert len(sol.t) == 2  # one step
    scan = gs.GuardScan(aut, 1e-6)
    point = lambda t, y: gs.ScanPoint(float(t), np.asarray(y, dtype=float), aut.plant.observe(y, t))
    hit = scan.first_crossing(sol, member, 0.0, point, point)
    oracle = _oracle_first_crossing(aut, member, sol)
    if depth < 0:
        assert oracle is None and hit is None
        return
    t_root, j, deepest = oracle
    assert j == index and deepest == pytest.approx(-depth, rel=1e-3, abs=1e-9)
    assert hit is not None and hit.index == index
    assert hit.t == pytest.approx(t_root, abs=1e-9) and 0.4 < hit.t < 0.5
    np.testing.assert_allclose(hit.y, sol.sol(hit.t), rtol=0, atol=1e-12)
