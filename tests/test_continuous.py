"""The continuous engine: solve_ivp event location and each of its pitfalls."""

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
