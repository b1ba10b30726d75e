"""Waking the blind modes: a moved target wakes predict and odometry (they converge with the
event camera, as they do not with the frame camera); the paper scenarios keep their stories."""

import numpy as np
import pytest

from ebvs_hybrid.engines.api import simulate
from ebvs_hybrid.hybrid.automaton import Automaton
from ebvs_hybrid.hybrid.modes import Mode
from ebvs_hybrid.hybrid.wake import WAKE_REGION, ego_features, motion_gap, target_estimate, wake_jump
from ebvs_hybrid.model.sensor import SensorModel
from ebvs_hybrid.scenario.definition import load_scenario

EVENT = SensorModel(kind="event-camera")


def story(r):
    return r.outcome, [(c.feature, c.region, c.direction) for c in r.events if c.region != WAKE_REGION]


@pytest.mark.parametrize("strategy", ["predict", "odometry"])
def test_moving_target_converges_with_the_event_camera(strategy):
    sc = load_scenario("moving-target")
    assert simulate(sc, strategy=strategy, engine="sampled").outcome == "local_minimum"  # blind to the push
    r = simulate(sc.replace(sensor=EVENT), strategy=strategy, engine="sampled")
    assert r.outcome == "converged"
    wakes = [c for c in r.crossings if c.region == WAKE_REGION]
    assert wakes and all(c.event and c.direction == "in" for c in wakes)
    push = sc.target_motion_spec["push_time_s"]
    assert push < wakes[0].t < push + 0.1  # within a few frames of the push
    i = int(np.searchsorted(r.t, wakes[0].t))
    assert r.mode[i] == "ON"  # the wake is a jump into ON, counted by the jump counter
    assert r.j[i] > r.j[i - 1]


@pytest.mark.parametrize("name, strategy", [("paper-5.2", "predict"), ("paper-5.1", "hold")])
def test_paper_stories_are_kept(name, strategy):
    sc = load_scenario(name)
    a = simulate(sc, strategy=strategy, engine="sampled")
    b = simulate(sc.replace(sensor=EVENT), strategy=strategy, engine="sampled")
    assert story(a) == story(b)
    assert b.extra["event_camera"].wakes == 0


def test_ego_belief_is_the_truth_on_a_static_target():
    """Why the arm's own motion does not wake: ``s_ego`` at any joints is where the marks are."""
    sc = load_scenario("paper-5.2")
    aut = Automaton(sc, "predict")
    w = target_estimate(aut, aut.plant.observe(sc.q0).uv, sc.q0)
    for q in np.linspace(sc.q0, sc.q_star, 5):
        assert motion_gap(aut.plant.observe(q).uv, ego_features(aut, w, q)[0])[0] < 1e-6


def test_wake_jump_logs_a_motion_event():
    sc = load_scenario("paper-5.2")
    aut = Automaton(sc, "hold")
    obs = aut.plant.observe(sc.q0)
    d = aut.record_image(aut.initial_state(obs), obs, aut.twist(aut.initial_state(obs), 0.0, obs))
    d = aut.enter(d, Mode.OFF_HOLD, 0.2)
    d2, log = wake_jump(aut, d, 0.4, 2)
    assert d2.mode is Mode.ON and d2.j == d.j + 1 and d2.locked_until == pytest.approx(0.4 + sc.dwell)
    assert [(c.feature, c.region, c.direction, c.event, c.j) for c in log] == [(3, "motion", "in", True, d.j + 1)]
