"""The trigger rules and the image clock (ebvs_hybrid.hybrid.triggers), against hand-worked cases."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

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
    k = aut.plugin.rule(aut.scenario).frames_after_image(aut, s, Z, v)
    tau = 0.8 / 1.8 * error_norm(s, paper51.s_star) / rate
    assert k == max(1, int(np.floor(tau / paper51.frame_period + 1e-6)))
