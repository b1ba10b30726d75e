"""The continuous engine: a hybrid arc over ``(t, j)`` integrated by ``solve_ivp``.

Flows are integrated by :func:`scipy.integrate.solve_ivp`; the region guards, the
convergence test and the fault margins are its terminal ``events``; each located crossing
ends the segment, the automaton's jump is applied, and integration restarts from the jump
state.

**The guarantee.** Every visit of a feature into or out of a region that goes deeper than
``hybrid.guard_resolution_px`` (default 1e-6 px) is reported, however short, with respect
to the integrator's dense output (the same holds for the convergence test and the
feature-left-image fault); the step bound ``hybrid.max_step_s`` changes the cost, not the
crossings. How, and what the rate bound assumes: :mod:`ebvs_hybrid.engines.guard_scan`.

The solve_ivp pitfalls and how each is handled:

- *Events are only checked at step ends*, so a guard that goes in and out within one step
  is missed by the events alone. After every segment the certified scan
  (:class:`~ebvs_hybrid.engines.guard_scan.GuardScan`) goes over each accepted step of the
  dense output: a step far from every boundary is certified from the values at its ends
  (which the events computed already); elsewhere it bisects until it has either excluded
  a visit deeper than the resolution or found a point on the other side, then locates the
  first crossing with ``brentq`` on the dense output. The segment is cut there (the state
  from the dense output), recorded up to that time only, and the crossing is applied as a
  located event. ``max_step`` (default ``T/2``) now only bounds the step for accuracy.
- *A guard that is zero at a restart fires at once*: every guard's ``direction`` is set from
  the discrete membership (a feature inside only watches for ``+ → -``), and at the
  restart time a guard's value is given the sign its membership says, so a root located a
  hair short of the boundary can neither re-fire nor hide the next crossing (the scan uses
  the same mask).
- *Only the first of simultaneous terminal events is reported*: after every stop all
  guards are evaluated again and every one whose sign disagrees with its membership is
  applied at the same time, in a fixed priority order (feature, then region).
- *A terminal event fires on a sign change only*: a segment that starts already past a
  fault or within tolerance (a start that is done, or a fault reached at the instant of a
  crossing) ends at its start, in the sampled engine's order: faults (in ``FAULTS`` order),
  then convergence.
- *Grazing contacts give zero or two crossings*, never one: membership is only ever
  changed by sign changes, so it stays consistent with the guards after a touch.
- *Accumulating jumps* (Zeno) end the run: ``k`` jumps within ``Δt``.

Example
-------
>>> from ebvs_hybrid.scenario import load_scenario
>>> r = run_continuous(load_scenario("paper-5.2"), "predict")
>>> r.outcome
'converged'
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from ..automaton import FAULTS, V_LOCAL_MIN, Automaton, Mode, Outcome, is_zeno
from ..errors import VVSError
from ..metrics import on_spans
from ..results import Recorder, SimulationResult
from .guard_scan import GuardScan, _Point

__all__ = ["run_continuous", "segment_events"]

_CONVERGED = "converged"
# What numpy raises on a non-finite state deep inside the flow or a guard.
_NUMERICAL = (np.linalg.LinAlgError, FloatingPointError, OverflowError, ZeroDivisionError)


def segment_events(values, member: np.ndarray, t0: float, extra=(), hysteresis: float = 0.0):
    """solve_ivp event functions for one segment.

    ``values(t, y)`` returns ``(guards (N, 2), extras)``. Region guard ``(i, k)`` watches
    ``- → +`` when the feature is outside and ``+ → -`` when inside, shifted by half the
    hysteresis (``g - h/2`` to enter, ``g + h/2`` to leave); at ``t == t0`` its value is
    forced to the side its membership says (the restart mask). ``extra`` lists
    ``(index, direction)`` of further terminal events on the ``extras`` vector.
    Each function carries ``.tag``: ``("guard", i, k)`` or ``("extra", index)``.
    """
    events = []
    N = member.shape[0]
    for i in range(N):
        for k in range(member.shape[1]):
            inside = bool(member[i, k])
            shift = 0.5 * hysteresis if inside else -0.5 * hysteresis

            def ev(t, y, i=i, k=k, inside=inside, shift=shift):
                g = values(t, y)[0][i, k] + shift
                if t == t0:
                    return abs(g) if inside else -abs(g)
                return g

            ev.terminal = True
            ev.direction = -1.0 if inside else 1.0
            ev.tag = ("guard", i, k)
            events.append(ev)
    for idx, direction in extra:

        def ev(t, y, idx=idx):
            return values(t, y)[1][idx]

        ev.terminal = True
        ev.direction = direction
        ev.tag = ("extra", idx)
        events.append(ev)
    return events


def run_continuous(
    scenario, strategy, q0=None, rtol: float = 1e-8, atol: float = 1e-10, method: str = "RK45", certify: bool = True,
) -> SimulationResult:
    """Integrate the hybrid arc. ``certify=False`` switches the scan of the steps off (the
    step-end events alone, as solve_ivp sees them: for comparisons and cost figures)."""
    aut = Automaton(scenario, strategy)
    plant = aut.plant
    T = scenario.frame_period
    q = np.array(scenario.q0 if q0 is None else q0, dtype=float)
    obs = plant.observe(q)
    d = aut.initial_state(obs)
    rec = Recorder()
    logged_all, jump_times = [], []
    cache = {"key": None}
    scan = GuardScan(aut, scenario.guard_resolution_px)
    points: dict = {}  # (t, y bytes) -> _Point, this segment's step ends (where the events ran)

    def observe(t, y):
        key = (t, y.tobytes())
        if cache["key"] != key:
            o = plant.observe(y, t)
            cache.update(key=key, obs=o, guards=None, extras=None, y=y.copy())
        return cache["obs"]

    def values(t, y):
        o = observe(t, y)
        if cache["guards"] is None:
            # extras: [convergence margin (+ when converged), fault margins...]; the camera
            # Jacobian is kept for the scan's rate bound at this step end.
            J = scenario.robot.jacobc(y, scenario.eMc)
            cache["guards"] = aut.regions.guards(o.uv)
            cache["extras"] = np.concatenate([[aut.convergence_margin(o)], aut.fault_margins(y, o, J)])
            points[cache["key"]] = _Point(float(t), cache["y"], o, J)
        return cache["guards"], cache["extras"]

    def point(t, y):
        """A step end (or a cut) for the rate bound: cached, with its Jacobian."""
        p = points.get((t, y.tobytes()))
        if p is None:
            p = _Point(float(t), np.array(y, dtype=float), plant.observe(y, t))
            points[(t, p.y.tobytes())] = p
        return p

    def light_point(t, y):
        """A bisection or root-finding point: the observation only."""
        return _Point(float(t), y, plant.observe(y, t))

    extra = [(0, 1.0)] + [(1 + m, -1.0) for m in range(len(FAULTS))]

    def record(t, y, d):
        o = observe(t, y)
        if np.all(np.isfinite(y)):
            v, s_ctrl = aut.command(d, t, o)
        else:
            v, s_ctrl = np.full(6, np.nan), None
        rec.add(t, d.j, y, o.uv, v, d.mode, s_ctrl)

    t = 0.0
    outcome = None
    record(t, q, d)
    while outcome is None:
        # A locked detector (first frame, dwell) decides when the lock ends: stop there.
        t_end = min(scenario.t_max, d.locked_until) if aut.locked(d, t) else scenario.t_max
        seg_d = d
        if not np.all(np.isfinite(q)):  # e.g. a start given with NaN joints: solve_ivp refuses it
            outcome = Outcome.NON_FINITE
            break
        # A terminal event fires on a sign change only: a segment that starts already past
        # a fault or within tolerance (the start, or a fault reached at the same instant as
        # a crossing) ends here, in the sampled engine's order (faults, then convergence).
        outcome = _done_at(aut, q, observe(t, q))
        if outcome is not None:
            break

        reached = [t]  # the latest time the flow was evaluated (where a failure is reported)

        def flow(tt, y):
            qd = plant.joint_rates(y, aut.twist(seg_d, tt, observe(tt, y)))
            reached[0] = max(reached[0], tt)
            return qd

        events = segment_events(values, d.member, t, extra, scenario.hysteresis_px)
        points.clear()
        try:
            sol = solve_ivp(
                flow, (t, t_end), q, method=method, events=events, max_step=scenario.step_bound, rtol=rtol, atol=atol,
                dense_output=certify,
            )
            hit = None
            if certify and sol.status != -1:
                # Crossings between step ends that the events cannot see (module docstring).
                with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
                    hit = scan.first_crossing(sol, d.member, t, point, light_point)
        except _NUMERICAL:
            # A trial step reached a non-finite state and the flow or a guard failed on it
            # (an SVD of NaNs): the run ends there, at the last time the flow was evaluated.
            t = float(reached[0])
            outcome = Outcome.NON_FINITE
            break
        fired = [ev.tag for ev, te in zip(events, sol.t_events) if len(te)]
        unscanned = fired and fired[0][0] == "extra" and fired[0][1] not in (0, 1 + FAULTS.index(Outcome.LEFT_IMAGE))
        if hit is not None and (not unscanned or hit.t <= sol.t[-1]):
            # The scan's crossing comes first: the segment ends there.
            for tk, yk in zip(sol.t[1:], sol.y.T[1:]):
                if tk < hit.t:
                    record(tk, yk, d)
            t, q = hit.t, hit.y.copy()
            record(t, q, d)
            if hit.index == scan.conv_index:
                outcome = Outcome.CONVERGED
                break
            if hit.index == scan.border_index:
                outcome = Outcome.LEFT_IMAGE
                break
            fired = [("guard", *scan.region_of(hit.index))]
        else:
            for tk, yk in zip(sol.t[1:], sol.y.T[1:]):
                record(tk, yk, d)
            t, q = float(sol.t[-1]), sol.y[:, -1].copy()
            if sol.status == -1 or not np.all(np.isfinite(q)):
                outcome = Outcome.NON_FINITE
                break
        if not fired:  # reached t_end
            if t < scenario.t_max:
                # A lock is over: the detector decides on the present membership.
                j_before = d.j
                try:
                    d, logged = _apply(aut, d, t, q, observe(t, q), None)
                except VVSError:
                    outcome = Outcome.VVS_FAILURE
                    break
                logged_all.extend(logged)
                if d.j != j_before:
                    jump_times.extend([t] * (d.j - j_before))
                    record(t, q, d)
                continue
            v = rec.v[-1]
            outcome = Outcome.LOCAL_MINIMUM if np.linalg.norm(v) < V_LOCAL_MIN else Outcome.TIMEOUT
            break
        tag = fired[0]
        if tag[0] == "extra":
            outcome = Outcome.CONVERGED if tag[1] == 0 else FAULTS[tag[1] - 1]
            break
        j_before = d.j
        try:
            d, logged = _apply(aut, d, t, q, observe(t, q), (tag[1], tag[2]))
        except VVSError:
            outcome = Outcome.VVS_FAILURE
            break
        logged_all.extend(logged)
        jump_times.extend([t] * (d.j - j_before))
        record(t, q, d)
        if is_zeno(jump_times, scenario.zeno_jumps, scenario.zeno_window):
            outcome = Outcome.ZENO
    if outcome is Outcome.CONVERGED:
        t = _inside_the_tolerance(aut, d, rec, t)
    # Images: each ON span takes its frames at the scenario's rate, and at least one image
    # (the one that showed the event that opened it, even for a span of zero length).
    images = sum(max(1, int(round((t1 - t0) / T))) for t0, t1, _ in on_spans(np.array(rec.t), np.array(rec.mode)))
    return SimulationResult.of_run(
        aut, "continuous", crossings=logged_all, outcome=outcome, t_final=t,
        images_processed=images, frames=int(round(t / T)) + 1, **rec.columns(),
    )


def _inside_the_tolerance(aut: Automaton, d, rec, t: float) -> float:
    """Converged means ``‖s - s*‖∞ < tolerance`` at the last sample, on both engines. A
    located root of the convergence margin can sit ~1e-13 px outside: flow on for the least
    ``δ`` (1e-12 s, 1e-11 s, ...) that enters, as one more sample of the arc."""
    q = rec.q[-1]
    obs = aut.plant.observe(q, t)
    if aut.convergence_margin(obs) > 0:
        return t
    v, s_ctrl = aut.command(d, t, obs)
    qd = aut.plant.joint_rates(q, v)
    for delta in 10.0 ** np.arange(-12.0, -5.0):
        q2 = q + delta * qd
        o2 = aut.plant.observe(q2, t + delta)
        if aut.convergence_margin(o2) > 0:
            rec.add(t + delta, d.j, q2, o2.uv, v, d.mode, s_ctrl)
            return t + delta
    return t


def _done_at(aut: Automaton, q: np.ndarray, obs) -> Outcome | None:
    """The outcome of a state that is already past a fault (first in :data:`FAULTS` order)
    or within tolerance, else None."""
    if not np.all(np.isfinite(obs.P_c)):
        return Outcome.NON_FINITE
    margins = aut.fault_margins(q, obs)
    if np.any(margins < 0):
        return FAULTS[int(np.argmax(margins < 0))]
    if aut.convergence_margin(obs) > 0:
        return Outcome.CONVERGED
    return None


def _apply(aut: Automaton, d, t, q, obs, fired):
    """The jump at a located stop: the fired guard flips (trusting its direction, not the
    sign of a root a hair short of the boundary); every other guard whose sign disagrees
    with its membership crossed at the same instant and flips too."""
    member = aut.update_membership(d.member, aut.regions.guards(obs.uv))
    if fired is not None:
        member[fired] = not d.member[fired]
    if d.mode is Mode.ON and t > d.t_entry:
        # The last command the robot received: an ON visit of zero length (possible only
        # with no minimum dwell) delivered nothing, and the held command stays as it was.
        d = aut.record_image(d, obs, aut.twist(d, t, obs))
    return aut.jump(d, t, member, obs)
