"""The continuous engine's own RK45 loop (:mod:`ebvs_hybrid.engines.continuous.rk45`).

Its contract is scipy's integrator with solve_ivp's event location, without solve_ivp:
the same steps and values as :class:`scipy.integrate.RK45` stepping the same flow, the
terminal event located where solve_ivp locates it. Held here against scipy itself on an
analytic ODE (``y₀' = -y₀, y₁' = y₀ - y₁``: ``y₀ = e^{-t}``, ``y₁ = t e^{-t}``, the
guard ``y₀ - 1/2`` ends the segment at ``ln 2``) and on the arm's flow in each mode, with
the automaton's numpy functions and with the compiled kernel's fused step.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.integrate import RK45, solve_ivp

from ebvs_hybrid.engines.continuous.compiled_model import CompiledModel
from ebvs_hybrid.engines.continuous.ivp import WATCHED_EXTRAS, SegmentSpec, integrate_solve_ivp
from ebvs_hybrid.engines.continuous.models import ReferenceModel
from ebvs_hybrid.engines.continuous.rk45 import integrate_rk45, python_step
from ebvs_hybrid.hybrid.automaton import Automaton, Mode


class Decay:
    """The analytic ODE as a continuous-engine model (one feature; its band guard is
    ``y₀ - 1/2``, its square guard and every extra a constant 1: never crossed)."""

    def __init__(self, level=0.5):
        self.sc = SimpleNamespace(q0=np.array([1.0, 0.0]), s_star=np.zeros((2, 1)))
        self.points: dict = {}
        self.level = level
        self.evals = 0

    def flow(self, t, y):
        self.evals += 1
        return np.array([-y[0], y[0] - y[1]])

    def values(self, t, y):
        return np.array([[y[0] - self.level, 1.0]]), np.ones(len(WATCHED_EXTRAS))

    def end(self, t, y):
        guards, extras = self.values(t, y)
        return {
            "guards": guards.ravel(),
            "extras": extras,
            "uv": np.zeros(2),
            "Pc": np.zeros(3),
            "v": np.zeros(6),
            "s_ctrl": np.zeros(2),
            "ratio": math.nan,
            "A": np.zeros((2, 2)),
        }

    def command(self, t, y):
        return np.zeros(6), np.zeros((2, 1))

    def rate_ratio(self, t, y, v):
        return math.nan

    def observe(self, t, y):
        return SimpleNamespace(uv=np.zeros((2, 1)))


def spec_of(q0, member, t0=0.0, t_end=2.0, max_step=0.25, rtol=1e-6, atol=1e-9, hysteresis=0.0):
    return SegmentSpec(
        t0, t_end, np.asarray(q0, dtype=float), member, hysteresis, tuple(x for _, x in WATCHED_EXTRAS),
        max_step, rtol, atol, "RK45", certify=False,
    )  # fmt: skip


def scipy_steps(f, spec, n_steps=None):
    """``(t, y)`` of scipy's RK45 stepping ``f`` from the segment's start, ``n_steps`` steps
    (default: to its end)."""
    solver = RK45(f, spec.t0, spec.q0, spec.t_end, max_step=spec.max_step, rtol=spec.rtol, atol=spec.atol)
    ts, ys = [solver.t], [solver.y.copy()]
    while solver.status == "running" and (n_steps is None or len(ts) <= n_steps):
        solver.step()
        ts.append(solver.t)
        ys.append(solver.y.copy())
    return np.array(ts), np.array(ys)


# ------------------------------------------------------------------ the analytic ODE
@pytest.mark.parametrize("rtol, atol, max_step", [(1e-6, 1e-9, 0.25), (1e-10, 1e-12, np.inf), (1e-3, 1e-6, 0.05)])
def test_the_steps_are_scipys_on_an_analytic_ode(rtol, atol, max_step):
    """No event (the guard's level below reach): the samples are scipy's step ends, bit for
    bit, and the values are the solution's to the tolerance."""
    model = Decay(level=-1.0)
    spec = spec_of(model.sc.q0, np.array([[True, True]]), max_step=max_step, rtol=rtol, atol=atol)
    seg = integrate_rk45(model, spec)
    ts, ys = scipy_steps(model.flow, spec)
    assert seg.status == 0 and seg.fired == []
    assert np.array_equal(seg.t, ts) and np.array_equal(seg.y, ys)
    exact = np.stack([np.exp(-seg.t), seg.t * np.exp(-seg.t)], axis=1)
    np.testing.assert_allclose(seg.y, exact, rtol=0, atol=max(100 * rtol, 1e-9))


@pytest.mark.parametrize("rtol, atol", [(1e-6, 1e-9), (1e-10, 1e-12)])
def test_the_event_is_located_where_solve_ivp_locates_it(rtol, atol):
    """The band guard ``y₀ - 1/2`` (the feature inside, watching ``+ → -``) ends the
    segment at ``ln 2``: at solve_ivp's event time to 1e-12 s, with its samples."""
    model = Decay()
    spec = spec_of(model.sc.q0, np.array([[True, True]]), rtol=rtol, atol=atol)
    seg = integrate_rk45(model, spec)
    assert seg.status == 1 and seg.fired == [("guard", 0, 0)]
    assert seg.t[-1] == pytest.approx(math.log(2), abs=1e-4 * rtol**0.5)
    ev = lambda t, y: y[0] - 0.5
    ev.terminal, ev.direction = True, -1
    sol = solve_ivp(model.flow, (0.0, 2.0), model.sc.q0, events=ev, max_step=0.25, rtol=rtol, atol=atol)
    assert seg.t[-1] == pytest.approx(sol.t_events[0][0], abs=1e-12)
    np.testing.assert_allclose(seg.t, sol.t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(seg.y, sol.y.T, rtol=0, atol=1e-12)
    # the engine's solve_ivp integrator on the same model and segment
    other = integrate_solve_ivp(model, spec)
    assert other.fired == seg.fired and np.allclose(other.t, seg.t, rtol=0, atol=1e-12)


def test_a_guard_at_zero_at_the_restart_does_not_fire():
    """A segment restarted on the boundary (``y₀ = 1/2``, the membership already flipped
    to outside) integrates to its end: the restart mask, as solve_ivp's events have it."""
    model = Decay()
    spec = spec_of([0.5, 0.0], np.array([[False, True]]), t0=math.log(2), t_end=2.0)
    seg = integrate_rk45(model, spec)
    assert seg.status == 0 and seg.t[-1] == 2.0


def test_python_step_is_scipys_step():
    """One Dormand-Prince step with its error norm, as scipy's ``rk_step`` and ``_estimate_error_norm``."""
    from scipy.integrate._ivp.rk import rk_step

    model = Decay()
    y, f, h = np.array([0.9, 0.1]), model.flow(0.1, np.array([0.9, 0.1])), 0.3
    y_new, K, err = python_step(model, 0.1, y, f, h, 1e-6, 1e-9)
    K_ref = np.empty((RK45.n_stages + 1, 2))
    K_ref[0] = f
    y_ref, f_ref = rk_step(model.flow, 0.1, y, f, h, RK45.A, RK45.B, RK45.C, K_ref)
    assert np.array_equal(y_new, y_ref) and np.array_equal(K, K_ref) and np.array_equal(K[-1], f_ref)
    scale = 1e-9 + np.maximum(np.abs(y), np.abs(y_new)) * 1e-6
    assert err == pytest.approx(np.linalg.norm(K.T @ RK45.E * h / scale) / np.sqrt(2), rel=1e-14)


# ------------------------------------------------------------------ the arm's flow
def arm_model(sc, strategy, mode, compiled):
    aut = Automaton(sc, strategy)
    obs = aut.plant.observe(sc.q0)
    d = aut.initial_state(obs)
    d = aut.record_image(d, obs, aut.twist(d, 0.0, obs))
    d = aut.enter(d, mode, 0.0, obs)  # the reset into the mode (ON: none)
    model = CompiledModel(aut) if compiled else ReferenceModel(aut)
    model.set_state(d)
    return model, d


@pytest.mark.parametrize("bounded", [True, False], ids=["step-bound", "error-controlled"])
@pytest.mark.parametrize("compiled", [False, True], ids=["reference", "compiled"])
@pytest.mark.parametrize("strategy, mode", [("ibvs", Mode.ON), ("hold", Mode.OFF_HOLD), ("predict", Mode.OFF_PREDICT)])
def test_the_arms_flow_takes_scipys_steps(paper51, strategy, mode, compiled, bounded):
    """paper-5.1's start (ON; OFF_HOLD and OFF_PREDICT from the first image) up to the
    segment's first event: the loop's step ends are scipy RK45's on the model's own flow.
    With the automaton's numpy functions they are the same bits. The compiled kernel's
    fused step adds its stages in C, so its error norm differs in the last bits: with the
    step bound of the scenario (the engine's setting) the steps are the same to 1e-12 s;
    where the error controls the step, the step sizes move by ~1e-10 relative
    (tests/arcs.py), the times to 1e-9 s."""
    model, d = arm_model(paper51, strategy, mode, compiled)
    assert model.d.mode is mode
    max_step, rtol, atol = (paper51.step_bound, 1e-8, 1e-10) if bounded else (np.inf, 1e-6, 1e-9)
    spec = spec_of(paper51.q0, d.member, t_end=0.3, max_step=max_step, rtol=rtol, atol=atol)
    seg = integrate_rk45(model, spec)
    assert seg.status in (0, 1) and len(seg.t) >= 3
    steps = seg.t if seg.status == 0 else seg.t[:-1]  # an event's sample is no step end
    ts, ys = scipy_steps(model.flow, spec, len(steps) - 1)
    assert len(ts) == len(steps)
    if not compiled:
        assert np.array_equal(steps, ts) and np.array_equal(seg.y[: len(steps)], ys)
    tol = 1e-12 if bounded else 1e-9
    np.testing.assert_allclose(steps, ts, rtol=0, atol=tol)
    np.testing.assert_allclose(seg.y[: len(steps)], ys, rtol=0, atol=tol)


def test_the_servos_state_takes_scipys_steps(paper51):
    """With the joint-velocity servo (a 20 ms lag and the acceleration limit) the state is
    ``y = [q; w]`` (14 rows): the fused step's rows, stages and error norm are sized by it;
    each of the loop's steps is scipy's step (:func:`python_step`, held to scipy's
    ``rk_step`` above) of the compiled model's own flow from the same state by the same
    ``h``. (The step sizes themselves are compared in neither direction: while the clip binds,
    ``w`` is linear and ``q`` quadratic, RK45 is exact and its error norm is rounding, so the
    sizes it picks differ in the last bits' way.)"""
    sc = paper51.replace(lag_s=0.02, acceleration=True)
    model, d = arm_model(sc, "hold", Mode.ON, True)
    y0 = np.concatenate([sc.q0, np.zeros(sc.q0.size)])
    spec = spec_of(y0, d.member, t_end=0.3, max_step=sc.step_bound, rtol=1e-8, atol=1e-10)
    seg = integrate_rk45(model, spec)
    assert seg.status in (0, 1) and len(seg.t) >= 3 and seg.y.shape[1] == 14
    steps = len(seg.t) - 1 if seg.status == 0 else len(seg.t) - 2  # an event's sample is no step end
    for k in range(steps):
        t, y = float(seg.t[k]), seg.y[k]
        y_new, K, err = python_step(model, t, y, model.flow(t, y), float(seg.t[k + 1]) - t, 1e-8, 1e-10)
        np.testing.assert_allclose(seg.y[k + 1], y_new, rtol=0, atol=1e-13)
        assert err < 1
    assert np.max(np.abs(seg.y[-1, 7:])) > 0.01  # the rates moved from rest
