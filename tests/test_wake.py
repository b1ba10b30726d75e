"""Waking the blind modes: a moved target wakes predict and odometry (they converge with the
event camera, as they do not with the frame camera); the paper scenarios keep their stories.

The continuous engine's ideal sensor (the wake guard ``g_wake``) and the sampled engine's
emulation agree on the outcome, the modes and the events (region, direction) of the paper
and moving-target scenarios, with times within :data:`WAKE_TOL_S` (three frames): a crossing
is seen by the sampled engine at the next frame (≤ T later), a wake needs ``WAKE_FRAMES = 2``
frames above ``wake_px`` (≤ T more; the tracker's error, ≤ ~1.5 px at a gap rate of ~100 px/s,
is ~15 ms of it), and a wake after an earlier switch inherits that switch's delay through the
belief's image (≤ T). Measured: 0.115 s at most (moving-target's second wake), 0.043 s on the
paper scenarios."""

import numpy as np
import pytest

from ebvs_hybrid.engines.api import simulate
from ebvs_hybrid.hybrid.automaton import Automaton
from ebvs_hybrid.hybrid.modes import Mode
from ebvs_hybrid.hybrid.wake import (
    WAKE_REGION,
    WakeWatch,
    ego_features,
    motion_gap,
    target_estimate,
    wake_jump,
    wake_margin,
    wake_watch,
)
from ebvs_hybrid.jit.ops import NUMPY
from ebvs_hybrid.model.sensor import SensorModel
from ebvs_hybrid.scenario.definition import load_scenario
from ebvs_hybrid.servo.uncertainty import Uncertainty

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


# ------------------------------------------------------------- the wake margin, written once
def test_the_margin_is_the_sampled_rule():
    rng = np.random.default_rng(3)
    for _ in range(200):
        a, b = rng.normal(0, 3, (2, 2, 4))
        gap = motion_gap(a, b)[0]
        m = wake_margin(NUMPY, 4.0, a.T.ravel(), b.T.ravel())
        assert m == pytest.approx(4.0 - gap, abs=1e-12) and ((m < 0) == (gap > 4.0))


def test_the_belief_is_the_last_image_and_its_jacobian_the_features_rate():
    sc = load_scenario("paper-5.2").replace(sensor=EVENT, uncertainty=Uncertainty(emc_translation_error_m=(0.01, 0, 0)))
    aut = Automaton(sc, "predict")
    watch = WakeWatch(aut, target_estimate(aut, aut.plant.observe(sc.q0).uv, sc.q0))
    assert watch.margin(aut.plant.observe(sc.q0).uv, sc.q0) == pytest.approx(sc.sensor.wake_px, abs=1e-6)
    q = sc.q0 + np.radians(np.linspace(3.0, -3.0, sc.q0.size))
    qd = np.linspace(0.3, -0.2, q.size)
    h = 1e-6
    fd = (watch.believed(q + h * qd)[0] - watch.believed(q - h * qd)[0]).T.ravel() / (2 * h)
    np.testing.assert_allclose(watch.jacobian(q) @ qd, fd, rtol=1e-5, atol=1e-5)
    assert watch.margin(aut.plant.observe(q).uv, q) < sc.sensor.wake_px - 0.1  # the wrong hand-eye drifts


def test_the_sensor_is_armed_in_free_off_modes_only():
    sc = load_scenario("paper-5.2").replace(sensor=EVENT)
    aut = Automaton(sc, "hold")
    obs = aut.plant.observe(sc.q0)
    d = aut.record_image(aut.initial_state(obs), obs, aut.twist(aut.initial_state(obs), 0.0, obs))
    off = aut.enter(d, Mode.OFF_HOLD, 0.2)
    assert wake_watch(aut, d, 0.2) is None  # ON
    assert wake_watch(aut, off.replace(locked_until=0.3), 0.25) is None  # locked
    assert isinstance(wake_watch(aut, off, 0.25), WakeWatch)
    assert wake_watch(Automaton(load_scenario("paper-5.2"), "hold"), off, 0.25) is None  # a frame camera


# ------------------------------------------------------------- the two engines agree
WAKE_TOL_S = 0.12  # three frames (module docstring)


def _modes(r):
    """The mode spans ``[(mode, start time)]``."""
    out = [(str(r.mode[0]), 0.0)]
    for m, t in zip(r.mode[1:], r.t[1:]):
        if str(m) != out[-1][0]:
            out.append((str(m), float(t)))
    return out


@pytest.mark.parametrize("strategy", ["hold", "predict", "odometry"])
@pytest.mark.parametrize("name", ["paper-5.1", "paper-5.2", "moving-target"])
def test_the_continuous_sensor_agrees_with_the_emulation(name, strategy):
    sc = load_scenario(name).replace(sensor=EVENT)
    a = simulate(sc, strategy=strategy, engine="continuous")
    b = simulate(sc, strategy=strategy, engine="sampled")
    assert a.outcome == b.outcome
    ma, mb = _modes(a), _modes(b)
    assert [m for m, _ in ma] == [m for m, _ in mb]
    assert [(c.region, c.direction) for c in a.events] == [(c.region, c.direction) for c in b.events]
    assert max(abs(x[1] - y[1]) for x, y in zip(ma, mb)) <= WAKE_TOL_S
    assert max(abs(x.t - y.t) for x, y in zip(a.events, b.events)) <= WAKE_TOL_S
    wakes = [c for c in a.crossings if c.region == WAKE_REGION]
    if name == "moving-target":  # the push wakes every blind mode, and predict and odometry converge
        assert wakes and all(c.event and c.direction == "in" for c in wakes)
        assert a.outcome == "converged"
    else:  # the arm's own motion wakes nothing
        assert not wakes


@pytest.mark.parametrize("name", ["paper-5.1", "paper-5.2"])
def test_a_start_at_the_goal_wakes_nothing_on_the_continuous_engine(name):
    sc = load_scenario(name).replace(sensor=EVENT)
    r = simulate(sc, strategy="predict", engine="continuous", q0=sc.q_star)
    assert r.outcome == "converged" and not r.crossings


def test_a_gap_already_past_wake_px_when_the_lock_ends_wakes_at_once():
    # moving-target with a dwell of 0.15 s: OFF starts at the first lock's end (0.15 s),
    # locked until 0.3 s; the plate, pushed at 0.2 s, moves during that lock, and the sensor,
    # armed at its end with the gap already above wake_px, wakes there at once.
    sc = load_scenario("moving-target").replace(sensor=EVENT, min_dwell=0.15)
    r = simulate(sc, strategy="hold", engine="continuous")
    mode, t_off = _modes(r)[1]
    assert mode == "OFF_HOLD" and t_off == pytest.approx(sc.dwell, abs=1e-12)
    wake = next(c for c in r.crossings if c.region == WAKE_REGION)
    assert wake.t == pytest.approx(t_off + sc.dwell, abs=1e-12)
