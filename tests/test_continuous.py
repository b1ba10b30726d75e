"""The continuous engine: solve_ivp event location and each of its pitfalls."""

from types import SimpleNamespace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import ebvs_hybrid
from ebvs_hybrid.engines.continuous.ivp import segment_events
from ebvs_hybrid.hybrid.regions import Regions


def toy_values(g):
    """Adapter: one guard (feature 0, region 0) given as a function of (t, y)."""
    return lambda t, y: (np.array([[g(t, y)]]), np.array([]))


def test_restart_on_a_guard_does_not_refire():
    # y' = 1, guard g = y - 1: crossing located at t = 1; restart there and integrate on.
    g = lambda t, y: y[0] - 1.0
    ev = segment_events(toy_values(g), np.array([[False]]), 0.0)
    sol = solve_ivp(lambda t, y: [1.0], (0, 3), [0.0], events=ev, max_step=0.1)
    t1 = sol.t_events[0][0]
    assert t1 == pytest.approx(1.0, abs=1e-9)
    # Restart at the root with the flipped membership; the root may sit a hair short of the
    # boundary (make it so on purpose): the guard must not fire again.
    y1 = sol.y_events[0][0] - 1e-13
    ev = segment_events(toy_values(g), np.array([[True]]), t1)
    sol2 = solve_ivp(lambda t, y: [1.0], (t1, 3), y1, events=ev, max_step=0.1)
    assert sol2.status == 0 and len(sol2.t_events[0]) == 0


def test_restart_mask_does_not_hide_an_immediate_exit():
    # After entering at t = 1 the trajectory turns back at once (y' = -1): the exit must fire
    # even though the located root sat a hair on the outside.
    g = lambda t, y: y[0] - 1.0
    ev = segment_events(toy_values(g), np.array([[True]]), 1.0)
    sol = solve_ivp(lambda t, y: [-1.0], (1.0, 3), [1.0 - 1e-13], events=ev, max_step=0.1)
    assert sol.status == 1 and sol.t_events[0][0] == pytest.approx(1.0, abs=1e-9)


def test_max_step_bound_catches_two_crossings_within_one_free_step():
    # A guard that is positive only for 0.02 s: with a free step solve_ivp strides over it.
    g = lambda t, y: 0.01 - abs(y[0] - 1.0)
    free = solve_ivp(lambda t, y: [1.0], (0, 3), [0.0], events=segment_events(toy_values(g), np.array([[False]]), 0.0))
    assert len(free.t_events[0]) == 0  # the pitfall is real
    bounded = solve_ivp(
        lambda t, y: [1.0],
        (0, 3),
        [0.0],
        events=segment_events(toy_values(g), np.array([[False]]), 0.0),
        max_step=0.005,
    )
    assert bounded.t_events[0][0] == pytest.approx(0.99, abs=1e-9)


@pytest.mark.parametrize("c", [1e-4, -1e-4, 0.0])
def test_grazing_contact_gives_zero_or_two_crossings(c):
    # g(t) = c - (t - 1)^2: a touch at t = 1; membership must end consistent with the sign.
    g = lambda t, y: c - (y[0] - 1.0) ** 2
    member, t, y, n = False, 0.0, np.array([0.0]), 0
    while True:
        ev = segment_events(toy_values(g), np.array([[member]]), t)
        sol = solve_ivp(lambda tt, yy: [1.0], (t, 2.0), y, events=ev, max_step=0.01)
        t, y = sol.t[-1], sol.y[:, -1]
        if sol.status != 1:
            break
        member, n = not member, n + 1
    assert n in (0, 2) and member is False


def test_simultaneous_crossings_are_all_applied(paper51):
    # Two features cross at exactly the same time when the scene is symmetric; here force it:
    # membership from guards after a stop is g > 0 for every guard but the fired one.
    from ebvs_hybrid.engines.continuous.driver import _apply
    from ebvs_hybrid.hybrid.automaton import Automaton

    aut = Automaton(paper51, "hold")
    obs = aut.plant.observe(paper51.q0)
    d = aut.initial_state(obs).replace(locked_until=0.0)
    true_member = aut.regions.membership(obs.uv)
    stale = true_member.copy()
    stale[0, 1] = not stale[0, 1]
    stale[2, 1] = not stale[2, 1]  # two guards disagree at once; (0, 1) is the one that fired
    d = d.replace(member=stale)
    d2, logged = _apply(aut, d, 0.5, paper51.q0, obs, (0, 1))
    assert [(c.feature, c.region) for c in logged] == [(1, "square"), (3, "square")]
    assert np.array_equal(d2.member, true_member)


def guard_sign_changes_between_samples(r, regions: Regions):
    """Crossings implied by the recorded samples (same j, consecutive)."""
    g = np.array([regions.guards(uv) for uv in r.features]) > 0
    return g


@pytest.mark.parametrize("name", ["paper-5.1", "paper-5.2"])
@pytest.mark.parametrize("strategy", ["ibvs", "hold", "predict"])
def test_no_crossing_is_missed_or_invented(paper_runs, name, strategy):
    r = paper_runs[(name, strategy, "continuous")]
    sc = ebvs_hybrid.load_scenario(name)
    g = np.array([sc.regions.guards(uv) for uv in r.features])
    member = np.array(sc.regions.membership(r.features[0]))
    for k in range(1, len(r.t)):
        if r.j[k] == r.j[k - 1]:
            # Inside a flow: no guard changes sign (away from the boundary within tolerance).
            changed = (g[k] > 1e-6) & ~member | (g[k] < -1e-6) & member
            assert not changed.any(), f"missed crossing near t={r.t[k]}"
        else:
            for c in [c for c in r.crossings if r.j[k - 1] < c.j <= r.j[k]]:
                member[c.feature - 1, ("band", "square").index(c.region)] = c.direction == "in"
    assert len(r.crossings) == len({c.j for c in r.crossings})


def test_event_times_agree_with_a_tight_reference(paper52):
    from ebvs_hybrid.engines.continuous.driver import run_continuous

    loose = run_continuous(paper52, "predict")
    tight = run_continuous(paper52, "predict", rtol=1e-11, atol=1e-13, method="DOP853")
    assert [(c.feature, c.region, c.direction) for c in loose.crossings] == [
        (c.feature, c.region, c.direction) for c in tight.crossings
    ]
    np.testing.assert_allclose([c.t for c in loose.crossings], [c.t for c in tight.crossings], atol=1e-6)


# ------------------------------------------------------------------ the certified scan
from ebvs_hybrid.engines.continuous import guard_scan as gs  # noqa: E402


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


def test_the_visit_inside_one_step_is_seen_whatever_the_step_bound(paper51):
    # On paper-5.1's first start (camera-frame hold, default dwell) feature 2 dips 0.12 px
    # into its square for 1.4 ms at t = 0.405 s during OFF_HOLD: a step of T/2 used to stride
    # over it (4 events, 2 OFF intervals); T/8 did not.
    sc = paper51.replace(
        q0=np.radians([13.3791, 29.2001, -12.9575, 69.7261, -13.3051, 79.1201, 59.7273]),
        hold_frame="camera",
        min_dwell=None,
    )
    default = ebvs_hybrid.simulate(sc, strategy="hold")
    fine = ebvs_hybrid.simulate(sc.replace(max_step=0.005), strategy="hold")
    key = lambda r: [(c.feature, c.region, c.direction) for c in r.crossings]
    assert key(default) == key(fine)
    assert (default.metrics["n_events"], default.metrics["off_intervals"]) == (2, 1)
    np.testing.assert_allclose([c.t for c in default.crossings], [c.t for c in fine.crossings], atol=1e-6)


# ------------------------------------------------------------------ starts that are done
def test_a_start_within_tolerance_is_converged_at_t0(paper51):
    sc = paper51.replace(q0=paper51.q_star)
    for engine in ("continuous", "sampled"):
        r = ebvs_hybrid.simulate(sc, strategy="hold", engine=engine)
        assert (r.outcome, r.t_final) == ("converged", 0.0), engine


@pytest.mark.parametrize("joint, expected", [(6, "joint_limit"), (0, "feature_left_image")])
def test_a_start_past_a_fault_ends_at_t0_in_the_sampled_engines_order(paper51, joint, expected):
    # Joint 7 just past its upper limit: only the joint-limit margin is negative. Joint 1 past
    # its limit also throws the features out of the image: that fault comes first.
    q = paper51.q0.copy()
    q[joint] = paper51.robot.qlim[1][joint] + 1e-3
    for engine in ("continuous", "sampled"):
        r = ebvs_hybrid.simulate(paper51, strategy="hold", engine=engine, q0=q)
        assert (r.outcome, r.t_final) == (expected, 0.0), engine


# ------------------------------------------------------------------ the resolution field
@pytest.mark.parametrize("bad", [0.0, 1e-10, 2.0, float("nan"), float("inf"), True, "1e-6", None])
def test_guard_resolution_is_validated(paper51, bad):
    with pytest.raises(ebvs_hybrid.ModelError, match=r"^hybrid\.guard_resolution_px: ") as exc:
        paper51.replace(guard_resolution_px=bad)
    assert len(str(exc.value).splitlines()) == 1


def test_guard_resolution_reads_and_writes(paper51):
    from ebvs_hybrid.scenario.definition import Scenario

    assert paper51.guard_resolution_px == 1e-6
    d = paper51.to_dict()
    assert d["hybrid"]["guard_resolution_px"] == 1e-6
    d["hybrid"]["guard_resolution_px"] = 1e-3
    sc = Scenario.from_dict(d)
    assert sc.guard_resolution_px == 1e-3 and Scenario.from_dict(sc.to_dict()).guard_resolution_px == 1e-3


@pytest.mark.parametrize("name", ["paper-5.1", "paper-5.2"])
@pytest.mark.parametrize("engine", ["continuous", "sampled"])
def test_converged_means_strictly_inside_the_tolerance(paper_runs, name, engine):
    """``converged`` and ``final_error_px`` agree: converged iff the final error < tolerance."""
    for strategy in ("ibvs", "hold", "predict"):
        r = paper_runs[(name, strategy, engine)]
        m = r.metrics
        assert m["converged"] and m["final_error_px"] < r.tolerance_px
