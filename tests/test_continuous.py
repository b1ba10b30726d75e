"""The continuous engine: solve_ivp event location and each of its pitfalls."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import ebvs_hybrid
from ebvs_hybrid.engines.continuous import segment_events
from ebvs_hybrid.regions import Regions


def toy_values(g):
    """Adapter: one guard (feature 0, region 0) given as a function of (t, y)."""
    return lambda t, y: (np.array([[g(t, y)]]), np.array([]))


def test_restart_on_a_guard_does_not_refire():
    # y' = 1, guard g = y - 1: crossing located at t = 1; restart there and integrate on.
    g = lambda t, y: y[0] - 1.0  # noqa: E731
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
    g = lambda t, y: y[0] - 1.0  # noqa: E731
    ev = segment_events(toy_values(g), np.array([[True]]), 1.0)
    sol = solve_ivp(lambda t, y: [-1.0], (1.0, 3), [1.0 - 1e-13], events=ev, max_step=0.1)
    assert sol.status == 1 and sol.t_events[0][0] == pytest.approx(1.0, abs=1e-9)


def test_max_step_bound_catches_two_crossings_within_one_free_step():
    # A guard that is positive only for 0.02 s: with a free step solve_ivp strides over it.
    g = lambda t, y: 0.01 - abs(y[0] - 1.0)  # noqa: E731
    free = solve_ivp(lambda t, y: [1.0], (0, 3), [0.0], events=segment_events(toy_values(g), np.array([[False]]), 0.0))
    assert len(free.t_events[0]) == 0  # the pitfall is real
    bounded = solve_ivp(lambda t, y: [1.0], (0, 3), [0.0], events=segment_events(toy_values(g), np.array([[False]]), 0.0), max_step=0.005)
    assert bounded.t_events[0][0] == pytest.approx(0.99, abs=1e-9)


@pytest.mark.parametrize("c", [1e-4, -1e-4, 0.0])
def test_grazing_contact_gives_zero_or_two_crossings(c):
    # g(t) = c - (t - 1)^2: a touch at t = 1; membership must end consistent with the sign.
    g = lambda t, y: c - (y[0] - 1.0) ** 2  # noqa: E731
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
    from ebvs_hybrid.automaton import Automaton
    from ebvs_hybrid.engines.continuous import _apply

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
    from ebvs_hybrid.engines.continuous import run_continuous

    loose = run_continuous(paper52, "predict")
    tight = run_continuous(paper52, "predict", rtol=1e-11, atol=1e-13, method="DOP853")
    assert [(c.feature, c.region, c.direction) for c in loose.crossings] == [
        (c.feature, c.region, c.direction) for c in tight.crossings
    ]
    np.testing.assert_allclose([c.t for c in loose.crossings], [c.t for c in tight.crossings], atol=1e-6)
