"""Two hybrid arcs of the continuous engine held together (backends, integrators).

Two runs of the same model that differ only in how the numbers are computed (numpy or
compiled C, solve_ivp or the engine's own RK45 loop) differ in the last bits of every flow
evaluation. The RK45 controller's error estimate ``h Σ e_s K_s`` is a difference of nearly
equal stages, so those bits move the *step sizes* by ~1e-7 relative where the step is
error-controlled: the sample times of two arcs differ by up to ~1e-8 s while the arcs, as
functions of time, agree to ~1e-12. :func:`arc_gaps` therefore compares each sample of one
arc with the other arc *at the same time*, and
:func:`assert_same_arc` asks for the same events (feature, region, direction, j, event
flag; times to ``tol``), the same outcome and metrics, the same hybrid time structure, and
the values to ``tol``. Two kinds of samples are left out of the comparison: a converged
run may end with one more sample ``δ ≤ 1e-6`` s after the root of the convergence margin
when the root sat a hair outside the tolerance (``continuous._Arc.inside_the_tolerance``),
and a segment's last step may be one ulp long (``t + h`` rounding just short of its end);
whether either happens depends on the last bits.
"""

from __future__ import annotations

import math

import numpy as np

_INT_METRICS = ("n_events", "n_crossings", "mode_switches", "off_intervals", "frames", "images_processed")


def _events(r):
    return [(c.j, c.feature, c.region, c.direction, c.event) for c in r.crossings]


def _kept(r) -> np.ndarray:
    """The samples of ``r`` that are compared: all but those at most 1e-12 s after the
    previous one in the same flow (solve_ivp's last step of a segment can be one ulp long,
    when ``t + h`` rounds just short of the segment's end; a root located at a restart can
    sit on it or an ulp after: which one depends on the last bits of the times)."""
    t, j = np.asarray(r.t), np.asarray(r.j)
    keep = np.ones(len(t), dtype=bool)
    keep[1:] = ~((j[1:] == j[:-1]) & (t[1:] - t[:-1] <= 1e-12))
    return np.flatnonzero(keep)


def _trim(r, k: np.ndarray, other: int) -> np.ndarray:
    """``k`` without the δ-sample of convergence when the other arc has one sample less."""
    if (
        len(k) == other + 1
        and r.outcome == "converged"
        and r.t[k[-1]] - r.t[k[-2]] <= 1e-6
        and r.j[k[-1]] == r.j[k[-2]]
    ):
        return k[:-1]
    return k


def arc_gaps(a, b, aut, ka=None, kb=None) -> dict:
    """The largest differences between the arcs ``a`` and ``b`` of the automaton ``aut``
    (same sample structure): ``t`` (sample times) and, at the same times, ``q``,
    ``features`` and ``twist``. Where a sample of ``b`` lies ``Δt = t_a - t_b`` off, ``b`` is
    carried to ``t_a`` by its own flow, ``q_b + Δt Plant.joint_rates(q_b, v_b)`` (``v_b`` the
    recorded command; the error is O(Δt²) ~ 1e-14), and its features and twist are those
    of the automaton there, in the discrete state of the sample's segment (replayed from
    ``b``'s jumps by :func:`oracle.segments`; for a trigger rule the recorded twist). With the
    joint-velocity servo the joints move at its rate state ``w`` (``b.extra["joint_rate"]``)."""
    from oracle import segments

    plant = aut.plant
    # A trigger rule's arc (its sampler switches without advancing j, which the replay keys on)
    # is ON only at frame instants, the same in both arcs, and between them holds a constant
    # camera twist: the recorded twist is the twist at the carried time.
    held = aut.plugin.sampler(aut) is not None
    states = {} if held else {seg.d.j: seg.d for seg in segments(aut, b)}
    ka = np.arange(len(a.t)) if ka is None else ka
    kb = np.arange(len(b.t)) if kb is None else kb
    w = b.extra.get("joint_rate")  # the servo's rates: q̇ = w
    gaps = {"t": float(np.max(np.abs(a.t[ka] - b.t[kb]), initial=0.0)), "q": 0.0, "features": 0.0, "twist": 0.0}
    for k, m in zip(ka, kb):
        dt = float(a.t[k] - b.t[m])
        q, uv, v = b.q[m], b.features[m], b.twist[m]
        if dt != 0.0 and np.all(np.isfinite(v)):
            q = q + dt * (plant.joint_rates(q, v) if w is None else w[m])
            obs = plant.observe(q, float(a.t[k]))
            uv, v = obs.uv, v if held else aut.twist(states[int(b.j[m])], float(a.t[k]), obs)
        for name, x, y in (("q", a.q[k], q), ("features", a.features[k], uv), ("twist", a.twist[k], v)):
            d = np.abs(np.asarray(x, dtype=float) - np.asarray(y, dtype=float))
            d = np.where(np.isnan(x) & np.isnan(y), 0.0, d)
            gaps[name] = max(gaps[name], float(np.max(d, initial=0.0)))
    return gaps


def assert_same_arc(a, b, aut, tol: float = 1e-9, t_tol: float = 1e-6, px_tol: float = 1e-6):
    """Same events, outcome, metrics and arc (module docstring); ``tol`` for times of events,
    the final time, float metrics, joints (rad) and twists; ``px_tol`` for pixels;
    ``t_tol`` for sample times."""
    assert a.outcome == b.outcome, (a.outcome, b.outcome)
    assert _events(a) == _events(b), (_events(a), _events(b))
    assert np.allclose([c.t for c in a.crossings], [c.t for c in b.crossings], rtol=0, atol=tol)
    assert abs(a.t_final - b.t_final) <= tol, (a.t_final, b.t_final)
    ma, mb = a.metrics, b.metrics
    for k in _INT_METRICS:
        assert ma[k] == mb[k], (k, ma[k], mb[k])
    for k in ("final_error_px", "min_border_margin_px", "min_inter_event_time", "t_final"):
        x, y = ma[k], mb[k]
        assert (math.isnan(x) and math.isnan(y)) or abs(x - y) <= max(tol, px_tol if k.endswith("_px") else tol), (
            k,
            x,
            y,
        )
    for m, x in ma["time_in_mode"].items():
        assert abs(x - mb["time_in_mode"][m]) <= tol, (m, x, mb["time_in_mode"][m])
    ka, kb = _kept(a), _kept(b)
    ka, kb = _trim(a, ka, len(kb)), _trim(b, kb, len(ka))
    assert len(ka) == len(kb), (len(a.t), len(b.t), len(ka), len(kb))
    assert np.array_equal(a.j[ka], b.j[kb]) and np.array_equal(a.mode[ka], b.mode[kb])
    gaps = arc_gaps(a, b, aut, ka, kb)
    assert gaps["t"] <= t_tol, gaps
    assert gaps["q"] <= tol and gaps["twist"] <= tol and gaps["features"] <= px_tol, gaps
    return gaps


def assert_same_ends(a, b, tol: float = 1e-7):
    """Same outcome, events (feature, region, direction, j, event flag), integer metrics and
    mode times, and event times, final time, final joints and float metrics to ``tol``: two
    arcs whose step sequences differ. On a moving target's C0 trajectory (the plate's pose
    is linear between pymunk samples 1 ms apart) the RK45 error estimate of a step depends
    on where its stages fall between the kinks, so a rounding difference in the flow moves
    the step sizes by ~10× per step while ON's law sees the plate move: the reference
    itself, started one ulp away, ends ~1e-9 s off (moving-target ibvs: 7e-10 s; the compiled
    model 5e-9 s). The arcs then cannot be compared sample by sample (:func:`assert_same_arc`)."""
    assert a.outcome == b.outcome, (a.outcome, b.outcome)
    assert _events(a) == _events(b), (_events(a), _events(b))
    np.testing.assert_allclose([c.t for c in a.crossings], [c.t for c in b.crossings], rtol=0, atol=tol)
    assert abs(a.t_final - b.t_final) <= tol, (a.t_final, b.t_final)
    np.testing.assert_allclose(a.q[-1], b.q[-1], rtol=0, atol=tol)
    ma, mb = a.metrics, b.metrics
    for k in _INT_METRICS:
        assert ma[k] == mb[k], (k, ma[k], mb[k])
    for k in ("final_error_px", "min_border_margin_px", "min_inter_event_time", "t_final"):
        x, y = ma[k], mb[k]
        assert (math.isnan(x) and math.isnan(y)) or abs(x - y) <= tol, (k, x, y)
    for m, x in ma["time_in_mode"].items():
        assert abs(x - mb["time_in_mode"][m]) <= tol, (m, x, mb["time_in_mode"][m])


def assert_same_model(a, b, sc, aut):
    """:func:`assert_same_arc`, or where ON's law sees a moving target's plate move
    :func:`assert_same_ends` (the RK45 step control is then rounding-sensitive: its
    docstring). ``sc``: the scenario both ran."""
    m = sc.target_motion
    if m is not None:
        end = m.t_stop if m.t_stop is not None else sc.t_max
        if np.any((np.asarray(a.t) > m.t_push) & (np.asarray(a.t) < end) & (np.asarray(a.mode) == "ON")):
            return assert_same_ends(a, b)
    return assert_same_arc(a, b, aut)
