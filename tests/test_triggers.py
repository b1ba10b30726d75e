"""The trigger rules and the image clock (ebvs_hybrid.hybrid.triggers), against hand-worked cases."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ebvs_hybrid
from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.hybrid.automaton import Automaton
from ebvs_hybrid.hybrid.triggers import Periodic, Sampler, SelfTriggered, Threshold, error_norm

S_STAR = np.zeros((2, 4))


def test_threshold_is_tabuadas_relative_rule():
    s, s_k = np.full((2, 4), 10.0), np.full((2, 4), 6.0)  # |s - s_k| = 4 sqrt(8), |s - s*| = 10 sqrt(8)
    assert Threshold(0.4).wants(s, s_k, S_STAR)  # 4 >= 0.4 * 10 (the boundary fires)
    assert not Threshold(0.41).wants(s, s_k, S_STAR)
    assert Threshold(0.0).wants(s, s, S_STAR)  # sigma = 0: every frame, even with no motion


def test_periodic_checks_every_m_frames_and_rejects_a_bad_m():
    sm = Sampler(Periodic(3), S_STAR)
    seen = []
    for k in range(10):
        if sm.due(k) and sm.decide(k, S_STAR):
            sm.imaged(None, k, S_STAR, np.ones(4), np.zeros(6))
            seen.append(k)
    assert seen == [0, 3, 6, 9] and sm.scheduled == [3, 6, 9, 12]
    for m in (0, -1, 2.0):
        with pytest.raises(ModelError):
            Periodic(m)


def test_self_triggered_interval_by_hand():
    rule = SelfTriggered(0.5, 2.0)
    # tau = 0.5/1.5 * 30 / (2 * 10) = 0.5 s = 12.5 frames of 0.04 s: 12 frames
    assert rule.frames_to_next(30.0, 10.0, 0.04) == 12
    assert rule.frames_to_next(30.0, 1e9, 0.04) == 1  # never less than the next frame
    assert rule.frames_to_next(30.0, 0.0, 0.04) > 10**6  # a still camera: no change to wait for
    assert SelfTriggered(0.5, 1.0).frames_to_next(1.5, 1.0, 0.25) == 2  # tau = 0.5 s: exactly 2 frames


@settings(max_examples=30, deadline=None)
@given(
    st.floats(0.01, 0.99),
    st.floats(0.01, 0.99),
    st.floats(1.0, 10.0),
    st.floats(0.1, 100.0),
    st.floats(0.1, 1e3),
)
def test_self_triggered_waits_longer_with_a_larger_sigma_and_less_with_more_safety(s1, s2, rho, e, r):
    lo, hi = sorted((s1, s2))
    assert SelfTriggered(lo, rho).frames_to_next(e, r, 0.04) <= SelfTriggered(hi, rho).frames_to_next(e, r, 0.04)
    assert SelfTriggered(hi, 2 * rho).frames_to_next(e, r, 0.04) <= SelfTriggered(hi, rho).frames_to_next(e, r, 0.04)


def test_self_triggered_rate_is_the_interaction_matrix_times_the_held_twist(paper51):
    aut = Automaton(paper51.replace(sigma=0.8, trigger_safety=1.0), "self-triggered")
    obs = aut.plant.observe(paper51.q0)
    s, Z = aut.measured_view(obs)
    v = aut.on_twist(obs)
    # finite difference of the true image along the held twist, as the rate the rule uses
    h = 1e-6
    q1 = paper51.q0 + h * aut.plant.joint_rates(paper51.q0, v)
    rate = error_norm(aut.plant.observe(q1).uv, obs.uv) / h
    k = aut.plugin.rule(aut.scenario).frames_after_image(aut, s, Z, v, paper51.q0)
    tau = 0.8 / 1.8 * error_norm(s, paper51.s_star) / rate
    assert k == max(1, int(np.floor(tau / paper51.frame_period + 1e-6)))


def test_self_triggered_rate_is_the_held_twists_within_the_limits_and_under_scale(paper51):
    # within the limits (paper-5.1's first command: ratio 0.56), the ideal arm, and "scale" beyond
    # them (5x the gain: ratio 2.8; the saturated twist is v / r): ||L v|| exactly
    for sc, saturated in ((paper51, False), (paper51.replace(limits=False), False), (paper51.replace(lam=0.5), True)):
        aut = Automaton(sc, "self-triggered")
        obs = aut.plant.observe(sc.q0)
        s, Z = aut.measured_view(obs)
        v = aut.on_twist(obs)
        assert (aut.plant.rate_ratio(sc.q0, v) > 1) is saturated
        L = aut.camera_model.interaction_matrix(s, Z)
        assert SelfTriggered.image_rate(aut, s, Z, v, sc.q0) == float(np.linalg.norm(L @ v))
        performed = aut.plant.camera_twist(sc.q0, aut.plant.joint_rates(sc.q0, v))  # v / r: not longer
        assert np.linalg.norm(L @ performed) <= np.linalg.norm(L @ v) * (1 + 1e-9)
        assert not saturated or np.linalg.norm(L @ performed) < 0.5 * np.linalg.norm(L @ v)
    # "clip" at the same command: the turned twist is faster in the image
    sc = paper51.replace(lam=0.5, saturation="clip")
    aut = Automaton(sc, "self-triggered")
    obs = aut.plant.observe(sc.q0)
    s, Z = aut.measured_view(obs)
    v = aut.on_twist(obs)
    clipped = aut.plant.camera_twist(sc.q0, aut.plant.joint_rates(sc.q0, v))
    L = aut.camera_model.interaction_matrix(s, Z)
    assert SelfTriggered.image_rate(aut, s, Z, v, sc.q0) == float(np.linalg.norm(L @ clipped)) > np.linalg.norm(L @ v)


def _image_speeds(res, aut):
    """Per processed image ``k``: the largest ``||s(t) - s_k|| / (t - t_k)`` over the run's own
    samples up to the next image (finite differences of the recorded true features), the
    rule's ``r_k`` and the old ``||L v_k||``."""
    t, F, M, W = res.t, res.features, res.mode, res.extra.get("joint_rate")
    on = [i for i in np.flatnonzero(M == "ON") if not (i + 1 < len(t) and t[i + 1] == t[i] and M[i + 1] == "ON")]
    rows = []
    for a, i in enumerate(on):
        nxt = on[a + 1] if a + 1 < len(on) else len(t) - 1
        s_k, Z_k = aut.measured_view(aut.plant.observe(res.q[i]))
        r_k = SelfTriggered.image_rate(aut, s_k, Z_k, res.twist[i], res.q[i], None if W is None else W[i])
        dt = t[i + 1 : nxt + 1] - t[i]
        dist = np.linalg.norm((F[i + 1 : nxt + 1] - F[i]).reshape(len(dt), F[i].size), axis=1)
        if np.any(dt > 0):
            old = float(np.linalg.norm(aut.camera_model.interaction_matrix(s_k, Z_k) @ res.twist[i]))
            rows.append((float(np.max(dist[dt > 0] / dt[dt > 0])), r_k, old))
    return rows


@pytest.mark.parametrize("engine", ["sampled", "continuous"])
@pytest.mark.parametrize("actuator", [{"saturation": "clip"}, {"lag_s": 0.02}], ids=["clip", "servo"])
def test_self_triggered_bound_holds_on_the_runs_samples_under_clip_and_the_servo(paper51, engine, actuator):
    # paper-5.1 at 5x the gain: the commands are beyond joint 2's limit. Under "clip" the
    # performed twist turns, under the servo the rates are in transit: the features then ran
    # up to 1.9-2.2x (clip) and 2.2-4.0x (servo) faster than rho ||L v_k|| allows; the rule's
    # r_k (the performed twists) holds on every sample (measured <= 1.04 r_k)
    sc = paper51.replace(lam=0.5, **actuator)
    aut = Automaton(sc, "self-triggered")
    res = ebvs_hybrid.simulate(sc, "self-triggered", engine=engine)
    rows = _image_speeds(res, aut)
    assert res.outcome == "converged" and len(rows) >= 10
    rho = sc.trigger_safety
    assert all(measured <= rho * r_k for measured, r_k, _ in rows)
    assert any(measured > rho * old for measured, _, old in rows)  # the ideal-arm bound would fail
