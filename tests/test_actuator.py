"""The arm's speed limits (ebvs_hybrid/model/actuator.py): the saturation rules, the same on
numpy and CasADi, in every engine and backend; performed rates within the limits, checked
against the runs' own joint trajectories (finite differences: an oracle the saturation code
does not compute); the ideal arm unchanged."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ebvs_hybrid import ModelError, load_scenario, simulate, simulate_batch
from ebvs_hybrid.jit.ops import NUMPY, CasadiOps
from ebvs_hybrid.model.actuator import Saturation, rate_ratio, saturate
from tests.helpers import random_starts

QD_MAX = (1.0, 1.0, 2.0, 2.0, 6.283185307179586, 6.283185307179586, 6.283185307179586)
rates = st.lists(st.floats(-50, 50, allow_nan=False), min_size=7, max_size=7)


@settings(max_examples=200, deadline=None)
@given(rates)
def test_scale_keeps_the_direction_and_meets_the_tightest_limit(qd):
    out = np.array(saturate(NUMPY, qd, QD_MAX, Saturation.SCALE))
    r = float(rate_ratio(NUMPY, qd, QD_MAX))
    assert np.all(np.abs(out) <= np.array(QD_MAX) * (1 + 1e-15))
    if r <= 1.0:
        assert out.tolist() == list(qd)  # within the limits: untouched, bit for bit
    else:
        np.testing.assert_allclose(out * r, qd, rtol=1e-14, atol=1e-300)  # one common factor
        assert max(abs(out) / np.array(QD_MAX)) == pytest.approx(1.0, rel=1e-15)


@settings(max_examples=200, deadline=None)
@given(rates)
def test_clip_clips_each_joint_on_its_own(qd):
    out = np.array(saturate(NUMPY, qd, QD_MAX, Saturation.CLIP))
    np.testing.assert_array_equal(out, np.clip(qd, -np.array(QD_MAX), np.array(QD_MAX)))


@settings(max_examples=60, deadline=None)
@given(rates, st.sampled_from(list(Saturation)))
def test_casadi_traces_the_same_rule(qd, mode):
    import casadi as ca

    x = ca.SX.sym("x", 7)
    ops = CasadiOps()
    f = ca.Function("f", [x], [ca.vertcat(*saturate(ops, [x[i] for i in range(7)], QD_MAX, mode))])
    got = np.array(f(qd)).ravel()
    np.testing.assert_allclose(got, saturate(NUMPY, qd, QD_MAX, mode), rtol=1e-15, atol=0)


def test_the_pa10_file_carries_its_limits_and_a_scenario_needs_them():
    sc = load_scenario("paper-5.1")
    assert sc.limits and sc.saturation is Saturation.SCALE
    np.testing.assert_allclose(sc.robot.qd_max, QD_MAX, rtol=1e-15)
    assert sc.robot.qdd_max is not None and np.all(sc.robot.qdd_max > 0)
    from ebvs_hybrid.model.robot import DHRobot

    bare = DHRobot("bare", sc.robot.dh, sc.robot.qlim)
    with pytest.raises(ModelError, match="actuator.limits"):
        sc.replace(robot=bare)
    assert sc.replace(robot=bare, limits=False).robot.qd_max is None
    with pytest.raises(ModelError, match="actuator.saturation"):
        sc.replace(saturation="squash")
    with pytest.raises(ModelError, match="actuator.limits"):
        sc.replace(limits="yes")


def _performed_ratio(r, qd_max):
    """``max |Δq/Δt| / q̇_max`` over the run's samples: by the mean value theorem at most the
    largest performed rate (finite differences of the joints the engine integrated)."""
    dt = np.diff(r.t)
    keep = dt > 1e-9
    dq = np.diff(r.q, axis=0)[keep] / dt[keep, None]
    return float(np.nanmax(np.abs(dq) / qd_max))


@pytest.mark.parametrize("engine", ["sampled", "continuous"])
@pytest.mark.parametrize("name, strategy", [("paper-5.1", "hold"), ("paper-5.2", "predict")])
def test_paper_runs_stay_within_the_speed_limits(name, strategy, engine):
    sc = load_scenario(name)
    ideal = simulate(sc.replace(limits=False), strategy=strategy, engine=engine)
    limited = simulate(sc, strategy=strategy, engine=engine)
    m = limited.metrics
    if name == "paper-5.1":  # the ideal arm's command is beyond joint 2's limit (1.41x, 1.19x)
        assert m["max_joint_rate_ratio"] > 1.0 and m["saturated_time_s"] > 0.0
        assert _performed_ratio(ideal, sc.robot.qd_max) > 1.0
    else:  # paper-5.2's command stays within the limits: the limits change nothing
        assert m["max_joint_rate_ratio"] < 1.0 and m["saturated_time_s"] == 0.0
        np.testing.assert_array_equal(limited.q, ideal.q)
    assert _performed_ratio(limited, sc.robot.qd_max) <= 1.0 + 1e-9
    commanded, performed = limited.joint_rates()
    assert np.nanmax(np.abs(performed) / sc.robot.qd_max) <= 1.0 + 1e-12
    assert np.nanmax(np.abs(commanded[:-1]) / sc.robot.qd_max) == pytest.approx(m["max_joint_rate_ratio"], rel=1e-12)


def test_200_random_starts_stay_within_the_limits_on_the_sampled_engine():
    """Every run of 200 random starts of paper-5.1 (hold): the joints' finite differences within
    q̇_max; the batch reports the same commanded ratio as the single runs."""
    starts = random_starts("paper-5.1", 200, scale=3.0)
    q0 = np.array([s.q0 for s in starts])
    sc = load_scenario("paper-5.1")
    qd_max = sc.robot.qd_max
    batch = simulate_batch(sc, strategy="hold", q0=q0)
    worst = 0.0
    for i, s in enumerate(starts):
        r = simulate(s, strategy="hold", engine="sampled")
        worst = max(worst, _performed_ratio(r, qd_max))
        if i < 20:
            m = r.metrics
            assert batch.metrics["max_joint_rate_ratio"][i] == pytest.approx(m["max_joint_rate_ratio"], rel=1e-9)
            assert batch.metrics["saturated_time_s"][i] == pytest.approx(m["saturated_time_s"], abs=1e-12)
    assert worst <= 1.0 + 1e-9
    assert np.nanmax(batch.metrics["max_joint_rate_ratio"]) > 1.0  # the limits did act


def test_random_starts_stay_within_the_limits_on_the_continuous_engine():
    """Ten random starts on the certified arc (each a second or two: the 200 are the sampled
    engine's above, where the saturation is the same piece)."""
    sc = load_scenario("paper-5.1")
    for s in random_starts("paper-5.1", 10, scale=3.0):
        r = simulate(s, strategy="hold", engine="continuous")
        assert _performed_ratio(r, sc.robot.qd_max) <= 1.0 + 1e-9


@pytest.mark.parametrize("backend", ["reference", "compiled"])
@pytest.mark.parametrize("engine", ["sampled", "continuous"])
def test_clip_runs_alike_on_every_backend(engine, backend):
    sc = load_scenario("paper-5.1").replace(saturation="clip")
    ref = simulate(sc, strategy="hold", engine=engine, backend="reference")
    r = simulate(sc, strategy="hold", engine=engine, backend=backend)
    assert r.outcome == ref.outcome
    assert [(e.feature, e.region, e.direction) for e in r.events] == [
        (e.feature, e.region, e.direction) for e in ref.events
    ]
    np.testing.assert_allclose([e.t for e in r.events], [e.t for e in ref.events], rtol=0, atol=1e-9)
    assert _performed_ratio(r, sc.robot.qd_max) <= 1.0 + 1e-9
