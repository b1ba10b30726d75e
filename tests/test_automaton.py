"""The automaton's guards, detector, resets and flows (unit and property tests)."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from ebvs_hybrid.hybrid import jumps
from ebvs_hybrid.hybrid.automaton import Automaton, Mode, Strategy, is_zeno
from ebvs_hybrid.hybrid.metrics import off_spans


@pytest.fixture(scope="module")
def aut_predict(paper52):
    return Automaton(paper52, Strategy.PREDICT)


members = arrays(bool, (4, 2))


def test_off_mode_per_strategy(paper51):
    assert Automaton(paper51, "ibvs").off_mode is None
    assert Automaton(paper51, "hold").off_mode is Mode.OFF_HOLD
    assert Automaton(paper51, "predict").off_mode is Mode.OFF_PREDICT


@given(member=members, first=st.booleans())
def test_detector_on_iff_some_feature_in_on_or_first(paper51, member, first):
    for strategy in ("hold", "predict"):
        mode = Automaton(paper51, strategy).target_mode(member, first)
        assert (mode is Mode.ON) == (first or bool(member.any()))
    assert Automaton(paper51, "ibvs").target_mode(member, first) is Mode.ON


@given(before=members, after=members)
def test_jump_logs_each_changed_membership_once_and_flags_events(paper51, before, after):
    aut = Automaton(paper51, "hold")
    d = aut.initial_state(aut.plant.observe(paper51.q0)).replace(
        member=before, locked_until=0.0, v_last=np.ones(6), last_q=paper51.q0
    )
    d = d.replace(mode=aut.target_mode(before))
    d2, logged = aut.jump(d, 1.0, after)
    assert len(logged) == int(np.sum(before != after))
    assert [c.j for c in logged] == list(range(d.j + 1, d.j + 1 + len(logged)))
    # An event is a crossing that flips "some feature in ON"; there is at most one net flip,
    # and it happened iff the condition differs before and after.
    flips = sum(c.event for c in logged)
    assert flips % 2 == int(before.any() != after.any())
    assert d2.mode is aut.target_mode(after, False)
    for c in logged:
        k = ("band", "square").index(c.region)
        assert after[c.feature - 1, k] == (c.direction == "in")


def test_hold_reset_keeps_last_command_bit_for_bit(paper51):
    aut = Automaton(paper51.replace(hold_frame="camera"), "hold")
    obs = aut.plant.observe(paper51.q0)
    d = aut.initial_state(obs).replace(locked_until=0.0)
    v = aut.twist(d, 0.0, obs)
    d = aut.record_image(d, obs, v)
    off = np.zeros((4, 2), bool)
    d2, _ = aut.jump(d, 0.5, off)
    assert d2.mode is Mode.OFF_HOLD
    other = aut.plant.observe(paper51.q_star)
    assert aut.twist(d2, 3.0, other).tobytes() == v.tobytes()


def test_base_hold_keeps_the_flange_twist_of_the_last_command(paper51):
    """hold_frame "base": at the switch the held twist is the camera twist of the last ON
    command; elsewhere it is the camera twist of the same base-frame flange twist."""
    sc = paper51.replace(hold_frame="base")
    aut = Automaton(sc, "hold")
    obs = aut.plant.observe(sc.q0)
    d = aut.initial_state(obs).replace(locked_until=0.0)
    v = aut.twist(d, 0.0, obs)
    d = aut.record_image(d, obs, v)
    d2, _ = aut.jump(d, 0.5, np.zeros((4, 2), bool))
    assert d2.mode is Mode.OFF_HOLD
    np.testing.assert_allclose(aut.twist(d2, 0.5, obs), v, atol=1e-15)
    q = sc.q_star
    qd = aut.plant.joint_rates(q, aut.twist(d2, 3.0, aut.plant.observe(q)))
    qd0 = aut.plant.joint_rates(sc.q0, v)
    np.testing.assert_allclose(sc.robot.jacob0(q) @ qd, sc.robot.jacob0(sc.q0) @ qd0, atol=1e-12)


@pytest.mark.parametrize("engine", ["continuous", "sampled"])
@pytest.mark.parametrize("frame", ["base", "camera"])
def test_held_velocity_frame_on_both_engines(paper51, engine, frame):
    """Oracle: finite differences of the flange positions along the arc. With "base" the
    flange moves on a straight line at constant velocity in every OFF_HOLD span (the ideal
    arm); under the speed limits the scaled joint rates keep the direction, so the line stays
    straight and only the speed along it changes. With "camera" it does not (the camera
    screws about its own axes)."""
    from helpers import FIRST_51_Q0_DEG

    import ebvs_hybrid
    from ebvs_hybrid.model import geometry as sm

    def worst(sc):
        r = ebvs_hybrid.simulate(sc, strategy="hold", engine=engine)
        p = np.array([sc.robot.fkine(q)[:3, 3] for q in r.q])
        spans = [(t0, t1) for t0, t1, m in off_spans(r.t, r.mode) if t1 - t0 > 0.1]
        assert spans
        worst_speed, worst_line = 0.0, 0.0
        for t0, t1 in spans:
            k = np.flatnonzero((r.t >= t0) & (r.t <= t1) & (r.mode == "OFF_HOLD"))
            k = k[np.diff(r.t[k], append=np.inf) > 1e-9][:-1]  # one sample per instant, all inside the span
            vel = np.diff(p[k], axis=0) / np.diff(r.t[k])[:, None]
            worst_speed = max(worst_speed, float(np.max(np.abs(vel - vel[0]))) / float(np.linalg.norm(vel[0])))
            worst_line = max(worst_line, sm.chord_distance(p[k], p[k[0]], p[k[-1]]))
        return worst_speed, worst_line

    sc = paper51.replace(hold_frame=frame, q0=np.radians(FIRST_51_Q0_DEG), min_dwell=None, limits=False)
    worst_speed, worst_line = worst(sc)
    if frame == "base":
        # the frame loop holds q̇ for a frame: straight to first order in T
        assert worst_speed < (1e-6 if engine == "continuous" else 0.05) and worst_line < (
            1e-6 if engine == "continuous" else 1e-3
        )
        if engine == "continuous":  # (the frame loop's limited run from this start drives the
            # wrist into the damped zone of a singularity, where J J⁺ ≠ I bends any line)
            _, limited_line = worst(sc.replace(limits=True))
            assert limited_line < 1e-6
    else:
        assert worst_speed > 0.1 and worst_line > 1e-3


def test_predict_reset_is_continuous_at_entry(aut_predict, paper52):
    aut = aut_predict
    obs = aut.plant.observe(paper52.q0, 0.7)  # the last image, taken at the switch
    d = aut.initial_state(obs).replace(locked_until=0.0)
    v_on = aut.twist(d, 0.0, obs)
    d = aut.record_image(d, obs, v_on)
    d2, _ = aut.jump(d, 0.7, np.zeros((4, 2), bool))
    assert d2.mode is Mode.OFF_PREDICT
    # At entry the predicted features are the last real ones and the command is unchanged.
    np.testing.assert_allclose(d2.predictor.features(0.0), obs.uv, atol=1e-6)
    np.testing.assert_allclose(aut.twist(d2, 0.7, obs), v_on, atol=1e-7)
    # Far along the path the prediction reaches s* and the command vanishes.
    np.testing.assert_allclose(d2.predictor.features(60 * paper52.beta_s), paper52.s_star, atol=1e-6)
    assert np.linalg.norm(aut.twist(d2, 0.7 + 60 * paper52.beta_s, obs)) < 1e-8


def test_first_iteration_is_on_and_its_end_switch_is_a_jump_without_crossing(paper51):
    aut = Automaton(paper51, "hold")
    obs = aut.plant.observe(paper51.q0)
    d = aut.initial_state(obs).replace(member=np.zeros((4, 2), bool))
    assert d.mode is Mode.ON and aut.locked(d, 0.5 * paper51.frame_period)
    d = aut.record_image(d, obs, aut.twist(d, 0.0, obs))
    d_early, _ = aut.jump(d, 0.5 * paper51.frame_period, d.member)
    assert d_early.mode is Mode.ON  # still the first iteration
    d2, logged = aut.jump(d, paper51.frame_period, d.member)
    assert logged == [] and d2.mode is Mode.OFF_HOLD and d2.j == d.j + 1


@given(dwell_ms=st.integers(0, 1000), dt_ms=st.integers(0, 2000))
def test_min_dwell_locks_the_detector_after_a_switch(paper51, dwell_ms, dt_ms):
    dwell, dt = dwell_ms / 1000, dt_ms / 1000  # whole milliseconds: no rounding at the edge
    sc = paper51.replace(min_dwell=dwell)
    aut = Automaton(sc, "hold")
    obs = aut.plant.observe(sc.q0)
    on = np.zeros((4, 2), bool)
    on[0, 0] = True
    d = aut.initial_state(obs).replace(member=on, locked_until=0.0)
    d = aut.record_image(d, obs, aut.twist(d, 0.0, obs))
    d1, _ = aut.jump(d, 1.0, np.zeros((4, 2), bool))  # E: the last feature leaves ON
    assert d1.mode is Mode.OFF_HOLD and d1.locked_until == 1.0 + dwell
    d2, logged = aut.jump(d1, 1.0 + dt, on)  # a feature re-enters the band
    assert len(logged) == 1 and logged[0].event  # always logged as a crossing and an event
    assert d2.mode is (Mode.ON if dt_ms >= dwell_ms else Mode.OFF_HOLD)


@given(h=st.floats(0.0, 20.0), g=st.floats(-30, 30), inside=st.booleans())
def test_hysteresis_is_a_schmitt_trigger(paper51, h, g, inside):
    """In above ``+h/2``, out below ``-h/2``; on the sampled engine's frames the thresholds
    are ``±max(h/2, 1e-9)`` (a dead zone, so float noise on a boundary decides nothing)."""
    aut = Automaton(paper51.replace(hysteresis_px=h), "hold")
    member = np.full((4, 2), inside)
    new = aut.update_membership(member, np.full((4, 2), g))
    expected = g > -h / 2 if inside else g > h / 2
    assert np.all(new == expected)
    eps = max(h / 2, 1e-9)
    framed = aut.update_membership(member, np.full((4, 2), g), jumps.DEAD_ZONE_PX)
    assert np.all(framed == (g >= -eps if inside else g > eps))


def test_fault_margins_positive_at_paper_starts(paper51, paper52):
    for sc in (paper51, paper52):
        aut = Automaton(sc, "ibvs")
        assert np.all(aut.fault_margins(sc.q0, aut.plant.observe(sc.q0)) > 0)


@given(times=st.lists(st.floats(0, 100), min_size=0, max_size=30), k=st.integers(2, 10), w=st.floats(1e-3, 5))
def test_is_zeno_matches_definition(times, k, w):
    times = sorted(times)
    expected = any(times[i + k - 1] - times[i] <= w for i in range(len(times) - k + 1)) if len(times) >= k else False
    # is_zeno looks at the most recent window only; checking it after each jump finds any window.
    found = any(is_zeno(times[: n + 1], k, w) for n in range(len(times)))
    assert found == expected


@pytest.mark.parametrize("engine", ["continuous", "sampled"])
def test_odometry_predicts_exactly_with_a_perfect_model(engine):
    import ebvs_hybrid

    r = ebvs_hybrid.simulate("paper-5.2", strategy="odometry", engine=engine)
    assert r.outcome == "converged" and "OFF_ODOMETRY" in set(r.mode)
    assert r.diagnostics["prediction_error_px"] < 1e-6  # closed loop on exact kinematics


def test_odometry_reset_estimates_the_target_in_the_world(paper52):
    aut = Automaton(paper52, "odometry")
    obs = aut.plant.observe(paper52.q0, 0.2)
    d = aut.initial_state(obs).replace(locked_until=0.0)
    d = aut.record_image(d, obs, aut.twist(d, 0.2, obs))
    d2, _ = aut.jump(d, 0.2, np.zeros((4, 2), bool))
    assert d2.mode is Mode.OFF_ODOMETRY
    np.testing.assert_allclose(d2.wMo_est, paper52.wMo, atol=1e-8)


def test_smoothing_removes_the_velocity_jump_at_off_to_on(paper51):
    base = paper51.replace(smooth_mu=20.0)
    aut = Automaton(base, "hold")
    obs = aut.plant.observe(base.q0, 0.0)
    d = aut.initial_state(obs).replace(locked_until=0.0, mode=Mode.OFF_HOLD, v_last=np.array([0.1, 0, 0, 0, 0, 0.2]))
    on = np.zeros((4, 2), bool)
    on[0, 0] = True
    d2, _ = aut.jump(d, 1.0, on, obs)
    assert d2.mode is Mode.ON
    np.testing.assert_allclose(aut.twist(d2, 1.0, obs), d.v_last, atol=1e-12)  # continuous at t_s
    later = aut.twist(d2, 1.5, obs)
    np.testing.assert_allclose(later, aut.on_twist(obs) + np.exp(-20 * 0.5) * (d.v_last - aut.on_twist(obs)))


def test_adaptive_gain_law(paper51):
    from ebvs_hybrid.servo.control import AdaptiveGain

    g = AdaptiveGain(4.0, 1.0, 0.5)
    assert g(0.0) == pytest.approx(4.0) and g(1e4) == pytest.approx(1.0)
    h = 1e-6
    assert (g(h) - g(0.0)) / h == pytest.approx(-0.5, rel=1e-4)  # slope at zero
    sc = paper51.replace(adaptive_gain=(0.3, 0.05, 0.01))
    r = __import__("ebvs_hybrid").simulate(sc, "ibvs", "sampled")
    assert r.outcome == "converged"


def test_the_hybrid_systems_data_are_the_automatons_own_rules(paper51):
    """HyEQ's names (f, C, D, g, the terminal set) over the rules: the flow map is the joint
    rates of the mode's twist, D the membership update and the detector, g the jump, C
    neither D nor terminal."""
    from ebvs_hybrid import Outcome

    aut = Automaton(paper51, "hold")
    q = paper51.q0
    obs = aut.plant.observe(q)
    d = aut.record_image(aut.initial_state(obs), obs, aut.twist(aut.initial_state(obs), 0.0, obs))
    assert np.array_equal(aut.flow_map(d, 0.0, q), aut.plant.joint_rates(q, aut.twist(d, 0.0, obs)))
    guards = aut.regions.guards(obs.uv)
    member, due = aut.jump_set(d, 0.0, guards)
    assert np.array_equal(member, aut.update_membership(d.member, guards)) and not due
    assert aut.in_flow_set(d, 0.0, q)
    out = ~d.member  # every membership disagrees with its guard: in D, not in C
    assert aut.in_jump_set(d, 0.0, out)
    d_far = d.replace(member=out)
    assert aut.jump_set(d_far, 0.0, guards)[1] and not aut.in_flow_set(d_far, 0.0, q)
    assert aut.jump_map(d, 1.0, np.zeros_like(d.member))[0].mode is Mode.OFF_HOLD
    q_star = paper51.q_star  # converged: terminal, so not in C
    assert aut.terminal(q_star, aut.plant.observe(q_star)) is Outcome.CONVERGED
    assert not aut.in_flow_set(aut.initial_state(aut.plant.observe(q_star)), 0.0, q_star)
    assert aut.terminal(np.full(7, np.nan), aut.plant.observe(np.full(7, np.nan))) is Outcome.NON_FINITE
