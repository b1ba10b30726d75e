"""One flow segment integrated by scipy's ``solve_ivp``, the integrator of record: the guards as terminal events (:func:`segment_events`), the certified scan over its accepted steps, the segment's samples.

The faster path with the same numbers is :mod:`~ebvs_hybrid.engines.continuous.rk45`; the arc that strings segments and jumps together is :mod:`~ebvs_hybrid.engines.continuous.driver`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from ebvs_hybrid.engines.continuous.brackets import restart_event
from ebvs_hybrid.engines.continuous.rk45 import Segment, model_samples
from ebvs_hybrid.engines.continuous.scan_steps import cheap_settled, first_crossing
from ebvs_hybrid.hybrid.modes import Outcome
from ebvs_hybrid.hybrid.termination import EXTRAS


def _tagged(fn, direction: float, tag: tuple):
    """``fn`` as a terminal solve_ivp event watching ``direction``, carrying ``.tag``."""
    fn.terminal, fn.direction, fn.tag = True, direction, tag
    return fn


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

            direction = -1.0 if inside else 1.0

            def ev(t, y, i=i, k=k, direction=direction, shift=shift):
                return restart_event(values(t, y)[0][i, k] + shift, direction, t, t0)

            events.append(_tagged(ev, direction, ("guard", i, k)))
    for idx, direction in extra:

        def extra_ev(t, y, idx=idx):
            return values(t, y)[1][idx]

        events.append(_tagged(extra_ev, direction, ("extra", idx)))
    return events


@dataclass(frozen=True)
class SegmentSpec:
    """One flow segment to integrate: from ``(t0, q0)`` to ``t_end`` with the membership
    ``member`` (the event directions and the restart mask), and the solver's settings."""

    t0: float
    t_end: float
    q0: np.ndarray
    member: np.ndarray
    hysteresis: float
    extra_dirs: tuple
    max_step: float
    rtol: float
    atol: float
    method: str
    certify: bool


def wake_event(model, t0: float):
    """The wake guard ``g_wake`` as a terminal event watching ``+ → -`` (tag ``("wake",)``),
    with the restart mask at ``t0``."""

    def ev(t, y):
        return restart_event(model.wake_value(t, y), -1.0, t, t0)

    return _tagged(ev, -1.0, ("wake",))


# The terminal margins' events (termination.EXTRAS): convergence on its rise, a fault on its fall.
WATCHED_EXTRAS = tuple((i, 1.0 if o is Outcome.CONVERGED else -1.0) for i, o in enumerate(EXTRAS))


def integrate_solve_ivp(model, spec: SegmentSpec) -> Segment:
    """One segment by ``solve_ivp`` with the guards as terminal events, then the certified
    scan of its dense output (module docstring)."""
    events = segment_events(model.values, spec.member, spec.t0, WATCHED_EXTRAS, spec.hysteresis)
    if (
        getattr(getattr(model, "scan", None), "wake", None) is not None
    ):  # the event camera's wake guard (armed by the driver)
        events.append(wake_event(model, spec.t0))
    model.points.clear()
    sol = solve_ivp(
        model.flow,
        (spec.t0, spec.t_end),
        spec.q0,
        method=spec.method,
        events=events,
        max_step=spec.max_step,
        rtol=spec.rtol,
        atol=spec.atol,
        dense_output=spec.certify,
    )
    hit = None
    if spec.certify and sol.status != -1:
        # Crossings between step ends that the events cannot see (module docstring).
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            hit = _scan_solution(model, sol, spec)
    fired = [ev.tag for ev, te in zip(events, sol.t_events) if len(te)]
    t, y = sol.t, sol.y.T
    return Segment(t, y, fired, sol.status, hit, lambda k0, k1: model_samples(model, t[k0:k1], y[k0:k1]))


def _scan_solution(model, sol, spec: SegmentSpec):
    """The scan of every step of ``sol`` (the last one up to its interpolant's end): the
    cheap test on all steps at once (:mod:`~ebvs_hybrid.engines.continuous.scan_steps`) where the dense
    output is a Runge-Kutta polynomial, else step by step (``GuardScan.first_crossing``)."""
    scan = model.scan
    if sol.sol is None:
        return None
    interps = sol.sol.interpolants
    per_step = model.aut.plant.time_varying or scan.wake is not None  # ∂s/∂t, the wake margin: _scan_step's
    if per_step or not all(type(i).__name__ == "RkDenseOutput" for i in interps):
        return scan.first_crossing(sol, spec.member, spec.t0, model.point, model.light_point)
    ts = np.append(sol.sol.ts[:-1], float(interps[-1].t_max))
    last = ts[-1] == sol.t[-1]
    pts = [model.point(float(ts[k]), sol.y[:, k]) for k in range(len(ts) - 1)]
    pts.append(model.point(float(ts[-1]), sol.y[:, -1] if last else interps[-1](ts[-1])))
    for p in pts:
        if p.m is None:
            p.m = scan.margins(spec.member, p.obs)
    A = np.array([scan.jacobian(p) for p in pts])
    Q = np.array([i.Q for i in interps])[:, : scan.nq]  # q's rows (the servo's rates follow, when a state)
    settled = cheap_settled(ts, Q, A, np.array([p.m for p in pts]), scan.eps)
    return first_crossing(
        scan, spec.member, spec.t0, settled, lambda k: (interps[k], pts[k], pts[k + 1]), model.point, model.light_point
    )
