"""The arm's speed limits (ebvs_hybrid/model/actuator.py): the saturation rules, the same on
numpy and CasADi, in every engine and backend; performed rates within the limits, checked
against the runs' own joint trajectories (finite differences: an oracle the saturation code
does not compute); the ideal arm unchanged."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ebvs_hybrid import ModelError, load_scenario, simulate, simulate_batch
from ebvs_hybrid.engines.continuous.driver import run_continuous
from ebvs_hybrid.engines.sampled.batch import METRIC_NAMES
from ebvs_hybrid.jit.ops import NUMPY, CasadiOps
from ebvs_hybrid.model.actuator import Saturation, rate_ratio, saturate, servo_rate, servo_step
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


def test_200_random_starts_stay_within_the_limits_on_the_continuous_engine():
    """The same 200 random starts on the certified arc (the compiled model, tens of ms a run):
    the joints' finite differences within q̇_max, and the limits did act."""
    sc = load_scenario("paper-5.1")
    worst_cmd = 0.0
    for s in random_starts("paper-5.1", 200, scale=3.0):
        r = simulate(s, strategy="hold", engine="continuous")
        assert _performed_ratio(r, sc.robot.qd_max) <= 1.0 + 1e-9
        worst_cmd = max(worst_cmd, r.metrics["max_joint_rate_ratio"])
    assert worst_cmd > 1.0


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


# ------------------------------------------------------------------ the servo (lag, acceleration)
QDD_MAX = tuple(5.0 * x for x in QD_MAX)  # the robot file's assumption: top speed in 0.2 s


def test_a_step_command_decays_exponentially_and_the_ramp_runs_at_qdd_max():
    """Analytic oracles: from rest, a step ``c`` through the lag alone is ``c (1 - e^{-t/τ})``
    (joints ``c (t - τ (1 - e^{-t/τ}))``); through the limit alone (τ = 0) a ramp of slope
    ``q̈_max`` that stops at ``c``; both together: the ramp until ``|c - w| = q̈_max τ``, then the
    exponential from there."""
    tau, c, h = 0.02, 0.7, 0.013
    w, dq = servo_step(NUMPY, [0.0], [c], h, tau, None)
    assert w[0] == pytest.approx(c * (1 - math.exp(-h / tau)), rel=1e-14)
    assert dq[0] == pytest.approx(c * (h - tau * (1 - math.exp(-h / tau))), rel=1e-12)
    a = 5.0
    for t in (0.01, 0.1, 0.139):  # before the ramp reaches c = 0.7 at 0.14 s
        w, dq = servo_step(NUMPY, [0.0], [c], t, 0.0, (a,))
        assert w[0] == pytest.approx(a * t, rel=1e-14) and dq[0] == pytest.approx(a * t * t / 2, rel=1e-14)
    w, dq = servo_step(NUMPY, [0.0], [c], 0.3, 0.0, (a,))
    assert w[0] == c and dq[0] == pytest.approx(c * c / (2 * a) + c * (0.3 - c / a), rel=1e-14)
    t1 = (c - a * tau) / a  # the knee: |c - w| = a τ
    w, _ = servo_step(NUMPY, [0.0], [c], t1 + 0.01, tau, (a,))
    assert w[0] == pytest.approx(c - a * tau * math.exp(-0.01 / tau), rel=1e-13)
    w, _ = servo_step(NUMPY, [0.0], [-c], t1, tau, (a,))  # downwards alike
    assert w[0] == pytest.approx(-a * t1, rel=1e-13)


@settings(max_examples=40, deadline=None)
@given(
    st.floats(-3, 3),
    st.floats(-3, 3),
    st.sampled_from([0.001, 0.02, 0.3]),
    st.sampled_from([None, 0.5, 5.0, 50.0]),
    st.floats(1e-3, 0.2),
)
def test_the_closed_form_is_the_ode_solution(w0, c, tau, a, h):
    """``servo_step`` against a tight numerical integration of ``servo_rate`` (with ``q``),
    and |ẇ| within ``q̈_max`` along the way."""
    from scipy.integrate import solve_ivp

    qdd = None if a is None else (a,)
    rhs = lambda t, y: [y[1], servo_rate(NUMPY, [y[1]], [c], tau, qdd)[0]]
    sol = solve_ivp(rhs, (0.0, h), [0.0, w0], method="DOP853", rtol=1e-12, atol=1e-13, max_step=h / 50)
    w, dq = servo_step(NUMPY, [w0], [c], h, tau, qdd)
    assert float(w[0]) == pytest.approx(sol.y[1, -1], abs=1e-8)
    assert float(dq[0]) == pytest.approx(sol.y[0, -1], abs=1e-9)
    if a is not None:
        assert abs(float(w[0]) - w0) <= a * h * (1 + 1e-12)


@settings(max_examples=30, deadline=None)
@given(rates, rates, st.sampled_from([0.0, 0.02]), st.booleans())
def test_casadi_traces_the_same_servo(w0, c, tau, limited):
    import casadi as ca

    qdd = QDD_MAX if limited else None
    if tau == 0.0 and qdd is None:
        return  # no servo: the rate is the command (no state)
    x, y = ca.SX.sym("w", 7), ca.SX.sym("c", 7)
    w, dq = servo_step(CasadiOps(), [x[i] for i in range(7)], [y[i] for i in range(7)], 0.04, tau, qdd)
    f = ca.Function("f", [x, y], [ca.vertcat(*w), ca.vertcat(*dq)])
    got_w, got_dq = (np.array(z).ravel() for z in f(w0, c))
    ref_w, ref_dq = servo_step(NUMPY, w0, c, 0.04, tau, qdd)
    np.testing.assert_allclose(got_w, ref_w, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(got_dq, ref_dq, rtol=1e-13, atol=1e-13)


def _max_accel_ratio(r, qdd_max):
    """``max |Δw/Δt| / q̈_max`` of the recorded rate state (the mean value theorem: at most the
    largest |ẇ|), over samples at least 1 µs apart."""
    w = r.extra["joint_rate"]
    dt = np.diff(r.t)
    keep = dt > 1e-6
    return float(np.nanmax(np.abs(np.diff(w, axis=0)[keep] / dt[keep, None]) / qdd_max))


@pytest.mark.parametrize("engine", ["sampled", "continuous"])
def test_runs_with_the_acceleration_limit_stay_within_it(engine):
    sc = load_scenario("paper-5.1").replace(lag_s=0.02, acceleration=True)
    r = simulate(sc, strategy="hold", engine=engine)
    assert r.converged
    assert _max_accel_ratio(r, sc.robot.qdd_max) <= 1.0 + 1e-6
    assert _performed_ratio(r, sc.robot.qd_max) <= 1.0 + 1e-9  # the speed limit still holds
    commanded, performed = r.joint_rates()
    np.testing.assert_array_equal(performed[0], 0.0)  # the arm starts at rest
    assert np.nanmax(np.abs(commanded - performed)) > 0.1  # the performed rate is the state, not the command


@pytest.mark.parametrize("engine", ["sampled", "continuous"])
def test_paper_hold_with_a_20ms_lag_still_tells_its_story(engine):
    """paper-5.1/hold with a 20 ms servo lag (the speed limits on, no acceleration limit):
    still converged, six events in the same order (band exit first, square entry last)."""
    sc = load_scenario("paper-5.1")
    ref = simulate(sc, strategy="hold", engine=engine)
    r = simulate(sc.replace(lag_s=0.02), strategy="hold", engine=engine)
    assert r.converged and len(r.events) == len(ref.events) == 6
    assert [(e.feature, e.region, e.direction) for e in r.events] == [
        (e.feature, e.region, e.direction) for e in ref.events
    ]


def test_the_compiled_frame_kernel_steps_the_servo_as_the_reference():
    sc = load_scenario("paper-5.1").replace(lag_s=0.02, acceleration=True)
    ref = simulate(sc, strategy="hold", engine="sampled", backend="reference")
    for backend in ("compiled", "vm"):
        r = simulate(sc, strategy="hold", engine="sampled", backend=backend)
        assert r.outcome == ref.outcome and r.frames == ref.frames
        np.testing.assert_allclose(r.q, ref.q, rtol=0, atol=1e-11)
        np.testing.assert_allclose(r.extra["joint_rate"], ref.extra["joint_rate"], rtol=0, atol=1e-10)


@pytest.mark.parametrize("backend", ["compiled", "reference"])
def test_a_batch_with_the_servo_is_its_single_runs_bit_for_bit(backend):
    sc = load_scenario("paper-5.1").replace(lag_s=0.03, acceleration=True)
    q0s = np.array([s.q0 for s in random_starts("paper-5.1", 4, scale=2.0)] + [sc.q0])
    b = simulate_batch(sc, strategy="hold", q0=q0s, backend=backend)
    for i, q in enumerate(q0s):
        r = simulate(sc.replace(q0=q), strategy="hold", engine="sampled", backend=backend)
        m = r.metrics
        for k in METRIC_NAMES:
            got = b.metrics[k][i]
            got = got.item() if hasattr(got, "item") else got
            want = m["time_in_mode"][k[13:]] if k.startswith("time_in_mode_") else m[k]
            want = math.nan if want is None else want
            assert got == want or (got != got and want != want), (i, k)
        assert [(c.t, c.feature, c.region) for c in b.crossings[i]] == [(c.t, c.feature, c.region) for c in r.crossings]


def test_without_the_servo_nothing_changes():
    """lag_s = 0, acceleration off: no rate state anywhere (the kernel's inputs, the run
    state, the result), so the behaviour is the algebraic q̇ = saturate(q̇_c) as before."""
    from ebvs_hybrid.engines.codegen.frame_kernel import INPUTS, KernelSpec

    sc = load_scenario("paper-5.1")
    assert KernelSpec.from_scenario(sc).inputs == INPUTS and not KernelSpec.from_scenario(sc).servo
    r = simulate(sc, strategy="hold", engine="sampled")
    assert "joint_rate" not in r.extra
    assert "qd" in KernelSpec.from_scenario(sc.replace(lag_s=0.01)).inputs


@pytest.mark.parametrize(
    "changes, allowed",
    [
        (dict(lag_s=-0.01), "[0, "),
        (dict(lag_s=float("nan")), "[0, "),
        (dict(lag_s=100.0), "t_max"),
        (dict(acceleration="yes"), "true or false"),
    ],
)
def test_bad_servo_fields_are_one_line_naming_the_field(changes, allowed):
    sc = load_scenario("paper-5.1")
    with pytest.raises(ModelError) as e:
        sc.replace(**changes)
    msg = str(e.value)
    assert f"actuator.{next(iter(changes))}" in msg and "\n" not in msg
    if allowed != "t_max":
        assert allowed in msg
    else:
        assert f"{sc.t_max:g}" in msg


def test_the_continuous_engine_needs_a_lag_with_the_acceleration_limit():
    sc = load_scenario("paper-5.1").replace(acceleration=True)
    with pytest.raises(ModelError, match="actuator.lag_s"):
        simulate(sc, strategy="hold", engine="continuous")
    assert simulate(sc, strategy="hold", engine="sampled").converged  # τ = 0 there: the ramp, then the command


def test_cli_lag_flag(capsys):
    from ebvs_hybrid.cli.main import main

    assert main(["simulate", "paper-5.1", "--strategy", "hold", "--engine", "sampled", "--lag", "-1"]) == 2
    err = capsys.readouterr().err
    assert "--lag" in err and len(err.strip().splitlines()) == 1
    assert main(["simulate", "paper-5.1", "--strategy", "hold", "--engine", "sampled", "--lag", "0.02", "--json"]) == 0


def test_the_continuous_servo_runs_alike_on_both_models():
    """The compiled flow kernel models the servo (its state ``[q; w]``): ``auto`` takes it, and
    its arc is the reference model's (a 20 ms lag alone: a smooth flow, so the arcs agree
    sample by sample to 1e-9; the acceleration limit's run: tests/test_continuous_backends.py)."""
    from arcs import assert_same_arc

    from ebvs_hybrid.engines.continuous.backends import select_model
    from ebvs_hybrid.engines.continuous.driver import run_continuous
    from ebvs_hybrid.hybrid.automaton import Automaton

    sc = load_scenario("paper-5.1").replace(lag_s=0.02)
    aut = Automaton(sc, "hold")
    assert select_model("auto", aut).name == "compiled"
    ref = run_continuous(sc, "hold", backend="reference")
    for integrator in ("rk45", "solve_ivp"):
        r = run_continuous(sc, "hold", backend="compiled", integrator=integrator)
        assert_same_arc(ref, r, aut)
        # the arc's samples sit up to ~1e-7 s apart (tests/arcs.py): the rates compared at the end
        np.testing.assert_allclose(r.extra["joint_rate"][-1], ref.extra["joint_rate"][-1], rtol=0, atol=1e-9)


@pytest.mark.parametrize(
    "backend, integrator", [("compiled", "rk45"), ("compiled", "solve_ivp"), ("reference", "rk45")]
)
@pytest.mark.parametrize("name, strategy", [("paper-5.1", "hold"), ("moving-target", "predict")])
def test_the_continuous_engines_recorded_rate_ratio_is_the_plants_at_every_sample(name, strategy, backend, integrator):
    """The continuous engine records the command's rate ratio at each sample as its model
    computes it (the compiled kernel's ``ratio`` output on the fused rows); the oracle is the
    plant's numpy recomputation from the recorded joints and twist (``Plant.rate_ratio``)."""
    sc = load_scenario(name).replace(t_max=2.0)
    r = run_continuous(sc, strategy, backend=backend, integrator=integrator)
    plant = r.extra["plant"]
    oracle = np.array(
        [
            plant.rate_ratio(q, v) if np.all(np.isfinite(q)) and np.all(np.isfinite(v)) else np.nan
            for q, v in zip(r.q, r.twist)
        ]
    )
    assert r.rate_ratio is not None and r.rate_ratio.shape == r.t.shape
    np.testing.assert_array_equal(np.isnan(r.rate_ratio), np.isnan(oracle))
    np.testing.assert_allclose(r.rate_ratio, oracle, rtol=1e-9, atol=0.0)
    assert np.nanmax(r.rate_ratio) > 0.1  # the arm moved: the ratio is not trivially zero
