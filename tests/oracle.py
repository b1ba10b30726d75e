"""A brute-force oracle for the continuous engine's crossings (independent of its code).

For each flow segment of a recorded arc (between two jumps) the oracle starts from the
arc's own state at the segment's start, rebuilds the discrete state by replaying the
automaton's jumps (:meth:`Automaton.jump`, with the last ON command remembered as the
model defines it), and integrates the segment's flow

    q̇ = Plant.joint_rates(q, Automaton.twist(d, t, Plant.observe(q, t)))

with its own fixed-step classical RK4 at a small step ``dt``. It evaluates all 2N region
guards after every step and lists every sign change (a crossing's time by linear
interpolation of the guard between the two steps). It shares no code with
``ebvs_hybrid.engines`` (no solve_ivp, no event functions, no scan), so a crossing the
engine steps over shows up as a crossing the oracle lists and the engine does not.

What it resolves: a visit longer than about ``2 dt`` (it needs a sample inside); its times
are good to a small fraction of ``dt``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ebvs_hybrid.hybrid.automaton import Automaton, Mode
from ebvs_hybrid.hybrid.regions import REGION_NAMES
from ebvs_hybrid.hybrid.wake import WAKE_REGION, wake_jump


@dataclass(frozen=True)
class Segment:
    t0: float  # start (the post-jump sample)
    t1: float  # end: the next jump, or the end of the run
    q0: np.ndarray
    d: object  # the discrete state during the flow
    ends_with: tuple  # the engine's crossings at the jump that ends it: (t, feature, region, direction)


def rk4_step(f, t: float, q: np.ndarray, dt: float) -> np.ndarray:
    """One classical Runge-Kutta step ``q(t) → q(t + dt)``."""
    k1 = f(t, q)
    k2 = f(t + dt / 2, q + dt / 2 * k1)
    k3 = f(t + dt / 2, q + dt / 2 * k2)
    k4 = f(t + dt, q + dt * k3)
    return q + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def segments(aut: Automaton, r) -> list[Segment]:
    """The arc's flow segments with their discrete states, replaying the jumps recorded in
    ``r`` (jump samples: two consecutive samples with the same ``t`` and a larger ``j``)."""
    plant = aut.plant
    t, j, q = np.asarray(r.t), np.asarray(r.j), np.asarray(r.q)
    d = aut.initial_state(plant.observe(q[0], 0.0))
    out, start = [], 0
    for k in range(1, len(t)):
        if j[k] == j[k - 1]:
            continue
        cs = [c for c in r.crossings if j[k - 1] < c.j <= j[k]]
        out.append(
            Segment(
                float(t[start]), float(t[k]), q[start], d, tuple((c.t, c.feature, c.region, c.direction) for c in cs)
            )
        )
        obs = plant.observe(q[k], float(t[k]))
        if cs and cs[0].region == WAKE_REGION:  # the event camera's wake (hybrid/wake.py): into ON
            d, _ = wake_jump(aut, d, float(t[k]), cs[0].feature - 1, obs if aut.scenario.smooth_mu > 0 else None)
            assert d.j == j[k], "replay disagrees with the recorded jump counter"
            start = k
            continue
        member = d.member.copy()
        for c in cs:
            member[c.feature - 1, REGION_NAMES.index(c.region)] = c.direction == "in"
        if d.mode is Mode.ON and t[k] > d.t_entry:
            # The model's held command is the last command an ON image gave.
            d = aut.record_image(d, obs, aut.twist(d, float(t[k]), obs))
        d, _ = aut.jump(d, float(t[k]), member, obs)
        assert d.j == j[k], "replay disagrees with the recorded jump counter"
        start = k
    out.append(Segment(float(t[start]), float(r.t_final), q[start], d, ()))
    return out


def segment_crossings(aut: Automaton, seg: Segment, dt: float, t_stop: float) -> list[tuple]:
    """Every sign change of the 2N region guards along the segment's flow from ``seg.t0``
    to ``t_stop``: ``(t, feature (1-based), region, direction)``."""
    plant, regions = aut.plant, aut.regions
    h = 0.5 * aut.scenario.hysteresis_px
    member = seg.d.member.copy()

    def flow(tt, qq):
        return plant.joint_rates(qq, aut.twist(seg.d, tt, plant.observe(qq, tt)))

    found = []
    tk, qk = seg.t0, np.array(seg.q0, dtype=float)
    g_prev = regions.guards(plant.observe(qk, tk).uv)
    while tk < t_stop:
        step = min(dt, t_stop - tk)
        qk = rk4_step(flow, tk, qk, step)
        tk = tk + step
        g = regions.guards(plant.observe(qk, tk).uv)
        crossed = np.where(member, g < -h, g > h)
        for i, kk in np.argwhere(crossed):
            a, b = g_prev[i, kk], g[i, kk]
            level = -h if member[i, kk] else h
            frac = (level - a) / (b - a) if b != a else 1.0
            frac = min(max(frac, 0.0), 1.0)
            found.append(
                (float(tk - step + frac * step), int(i) + 1, REGION_NAMES[kk], "out" if member[i, kk] else "in")
            )
            member[i, kk] = not member[i, kk]
        g_prev = g
    return sorted(found)


def check_arc(
    aut: Automaton,
    r,
    dt: float = 2.5e-4,
    dt_on: float | None = None,
    t_until: float | None = None,
    off_only: bool = False,
    tol: float = 1e-4,
):
    """``(engine, oracle)``: the crossings of the arc ``r`` up to ``t_until`` (default: the
    run's end) as the engine logged them and as the oracle finds them, over every flow
    segment (or only the OFF ones: ``off_only``) that starts before ``t_until``; the RK4
    step is ``dt`` in OFF modes and ``dt_on`` (default ``dt``) in ON, where the closed loop
    drives the features steadily.

    A segment that ends with a jump on a crossing is integrated ``tol`` past its end (the
    crossing that ends it may lie a hair beyond, by the oracle's own error); a crossing the
    next segment finds again within ``tol`` is listed once."""
    t_until = r.t_final if t_until is None else t_until
    engine, oracle = [], []
    for seg in segments(aut, r):
        if seg.t0 > t_until:
            break
        if off_only and seg.d.mode is Mode.ON:
            continue
        engine.extend(c for c in seg.ends_with if c[0] <= t_until)
        t_stop = min(seg.t1 + (tol if seg.ends_with else 0.0), t_until)
        step = dt if (dt_on is None or seg.d.mode is not Mode.ON) else dt_on
        for c in segment_crossings(aut, seg, step, t_stop):
            if c[0] > seg.t1 + tol:
                break
            if any(abs(c[0] - o[0]) <= tol and c[1:] == o[1:] for o in oracle[-8:]):
                continue  # the same crossing, seen from both sides of a segment boundary
            oracle.append(c)
    return engine, oracle


def assert_same_crossings(engine: list[tuple], oracle: list[tuple], tol: float = 1e-4):
    """Same crossings in the same order: feature, region, direction equal, times within tol."""
    msg = (
        f"\nengine: {[(round(c[0], 6), *c[1:]) for c in engine]}\noracle: {[(round(c[0], 6), *c[1:]) for c in oracle]}"
    )
    assert len(engine) == len(oracle), msg
    for e, o in zip(engine, oracle):
        assert e[1:] == o[1:] and abs(e[0] - o[0]) <= tol, msg
