"""The continuous engine: a hybrid arc over ``(t, j)``, one flow segment after another.

Each flow segment is integrated by the engine's own RK45 loop
(:mod:`ebvs_hybrid.engines.continuous.rk45`, the default wherever the compiled backend covers
the run) or by :func:`scipy.integrate.solve_ivp` (the integrator of record: the default on the
reference backend, and ``integrator="solve_ivp"``); see *Backends and integrators* below. The
region guards, the convergence test and the fault margins are the segment's terminal events
(solve_ivp's ``events``, located the same way by the own loop); each located crossing ends
the segment, the automaton's jump is applied, and integration restarts from the jump state.

**The guarantee.** Every visit of a feature into or out of a region that goes deeper than
``hybrid.guard_resolution_px`` (default 1e-6 px) is reported, however short, with respect
to the integrator's dense output (the same holds for the convergence test and the
feature-left-image fault); the step bound ``hybrid.max_step_s`` changes the cost, not the
crossings. How, and what the rate bound assumes: :mod:`ebvs_hybrid.engines.continuous.guard_scan`.

The pitfalls of solve_ivp's event handling (the own RK45 loop handles events as it does), and how each is handled:

- *Events are only checked at step ends*, so a guard that goes in and out within one step
  is missed by the events alone. After every segment the certified scan
  (:class:`~ebvs_hybrid.engines.continuous.guard_scan.GuardScan`) goes over each accepted step of the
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
  crossing) ends at its start, in the one order of :mod:`~ebvs_hybrid.hybrid.termination`
  (as the sampled engine's frames): a non-finite state, the verdicts of the jump taken there
  (a failed reset, Zeno), the faults in ``FAULTS`` order, then convergence.
- *Grazing contacts give zero or two crossings*, never one: membership is only ever
  changed by sign changes, so it stays consistent with the guards after a touch.
- *Accumulating jumps* (Zeno) end the run: ``k`` jumps within ``Δt``.

**The event camera** (``[sensor] kind = "event-camera"``): in a free OFF mode the model arms
the ideal sensor at each segment's start (``model.arm``, :func:`~ebvs_hybrid.hybrid.wake.wake_watch`);
its wake margin ``g_wake = wake_px - ‖s - s_ego‖∞`` is then one more terminal event and
scanned margin, and its crossing the wake jump (:meth:`_Arc.wake`); a margin already
negative where it is armed (at a lock's end) wakes at once. On the engine's own RK45 loop
the margin is the model's at each step end (one point evaluation more a step), its steps
scanned by ``GuardScan._scan_step`` (the fused step's verdicts have no wake margin).

**Backends and integrators.** The numbers come from a *model*
(:mod:`ebvs_hybrid.engines.continuous.models`): ``backend="reference"`` the automaton's
numpy functions (every scenario and strategy), ``"compiled"`` one call of a compiled
kernel per evaluation (:mod:`ebvs_hybrid.engines.codegen.flow_kernel`; every strategy whose
flows the kernel has, :mod:`~ebvs_hybrid.engines.compiled_coverage`, on nominal scenarios),
``"auto"`` (the default) the compiled one where it covers the run. A trigger rule's image
instants and delayed commands are the driver's (:mod:`~ebvs_hybrid.engines.continuous.image_clock`),
on either model. The segments are integrated by ``solve_ivp`` (the
integrator of record: ``integrator="solve_ivp"``, and the default with the reference
backend or a method other than RK45) or by the engine's own RK45 loop
(:mod:`ebvs_hybrid.engines.continuous.rk45`: scipy's tableau, step control and event
location without solve_ivp's machinery, one compiled call a step; the default with the
compiled backend). Every combination gives the same arc (events, outcomes, values to
1e-9; ``tests/test_continuous_backends.py``). A jump restarts the integrator from the
jump state: the model, the kernel and the scan are built once per run.

Example
-------
>>> from ebvs_hybrid.scenario.definition import load_scenario
>>> r = run_continuous(load_scenario("paper-5.2"), "predict")
>>> r.outcome
'converged'
"""

from __future__ import annotations

import numpy as np

from ebvs_hybrid.engines.continuous.backends import select_model
from ebvs_hybrid.engines.continuous.image_clock import ImageClock, image_clock
from ebvs_hybrid.engines.continuous.ivp import WATCHED_EXTRAS, SegmentSpec, integrate_solve_ivp
from ebvs_hybrid.engines.continuous.rk45 import Segment, integrate_rk45, model_samples
from ebvs_hybrid.errors import ModelError, VVSError
from ebvs_hybrid.hybrid.automaton import Automaton, Mode, Outcome, is_zeno
from ebvs_hybrid.hybrid.results import SimulationResult
from ebvs_hybrid.hybrid.spans import on_spans
from ebvs_hybrid.hybrid.termination import EXTRAS, terminal
from ebvs_hybrid.hybrid.wake import wake_jump

__all__ = ["run_continuous", "INTEGRATORS"]

INTEGRATORS = ("auto", "solve_ivp", "rk45")

# What numpy raises on a non-finite state deep inside the flow or a guard.
_NUMERICAL = (np.linalg.LinAlgError, FloatingPointError, OverflowError, ZeroDivisionError)


def _integrator(integrator: str, method: str, model):
    """The segment integrator: ``rk45`` (the engine's own loop; RK45 only) or ``solve_ivp``;
    ``auto``: the own loop with the compiled model and RK45, else solve_ivp."""
    if integrator not in INTEGRATORS:
        raise ModelError("integrator", integrator, "one of " + ", ".join(INTEGRATORS))
    if integrator == "rk45" and method != "RK45":
        raise ModelError(
            "integrator", integrator, "solve_ivp or auto with method " + repr(method) + " (rk45 is RK45's loop)"
        )
    own = integrator == "rk45" or (integrator == "auto" and method == "RK45" and model.name == "compiled")
    if not own:
        return integrate_solve_ivp

    def integrate(model, spec):
        if spec.t0 >= spec.t_end:  # no step to take (solve_ivp's corner cases)
            return integrate_solve_ivp(model, spec)
        return integrate_rk45(model, spec)

    return integrate


def run_continuous(
    scenario,
    strategy,
    q0=None,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    method: str = "RK45",
    certify: bool = True,
    backend: str = "auto",
    integrator: str = "auto",
) -> SimulationResult:
    """Integrate the hybrid arc. ``certify=False`` switches the scan of the steps off (the
    step-end events alone, as solve_ivp sees them: for comparisons and cost figures);
    ``backend`` and ``integrator``: the module docstring."""
    aut = Automaton(scenario, strategy)
    if q0 is not None:  # the run's own start (its retreat depth), as each run of the sampled engine
        aut.set_start(q0)
    y0 = np.array(scenario.q0 if q0 is None else q0, dtype=float)
    if aut.plant.rate_state:  # y = [q; w], the arm at rest at the start (models.ReferenceModel.flow)
        _check_servo(scenario)
        y0 = np.concatenate([y0, np.zeros_like(y0)])
    clock = image_clock(aut)  # a trigger rule's image instants (and delayed commands), or None
    model = select_model(backend, aut)
    arc = _Arc(
        aut, model, _integrator(integrator, method, model), dict(rtol=rtol, atol=atol, method=method, certify=certify)
    )
    arc.clock = clock
    return arc.run(y0)


def _check_servo(scenario) -> None:
    """The continuous engine's servo needs ``τ > 0`` (``τ = 0`` with the acceleration limit is a
    switched ramp, the sampled engine's closed form, not an ODE)."""
    if scenario.lag_s == 0.0:
        raise ModelError("actuator.lag_s", 0.0, "> 0 on the continuous engine with actuator.acceleration on")


class _Arc:
    """One run: the loop over segments and jumps (the module docstring's pitfalls)."""

    def __init__(self, aut, model, integrate, opts: dict):
        self.aut, self.model, self.integrate, self.opts = aut, model, integrate, opts
        self.sc = aut.scenario
        self.rec = _Record()
        self.logged: list = []
        self.jump_times: list[float] = []
        self.clock: ImageClock | None = None  # a trigger rule's image instants (image_clock)

    def record(self, t, q, d):
        self.rec.add_block(np.array([t]), d.j, q[None, :], *model_samples(self.model, [t], [q]), d.mode)

    def run(self, q) -> SimulationResult:
        aut, model, sc = self.aut, self.model, self.sc
        t = 0.0
        d = aut.initial_state(model.observe(t, q))
        model.set_state(d)
        self.record(t, q, d)
        if self.clock is not None:  # the first image of a trigger rule
            d = self.clock.start(self, d, t, q)
        outcome = None
        verdicts: dict[str, bool] = {}  # the verdicts of the jump that ended the last segment (after)
        while outcome is None:
            # A locked detector (first frame, dwell) decides when the lock ends: stop there.
            t_end = min(sc.t_max, d.locked_until) if aut.locked(d, t) else sc.t_max
            if self.clock is not None:  # the next image instant or command activation is a timed stop too
                t_end = self.clock.next_stop(t, t_end)
            # A terminal event fires on a sign change only: a segment that starts in the terminal
            # set (a non-finite start, which solve_ivp refuses; a start past a fault or within
            # tolerance; a jump that failed or was Zeno) ends here, in the one order.
            outcome = terminal(finite=False) if not np.all(np.isfinite(q)) else model.done_at(t, q, **verdicts)
            if outcome is not None:
                break
            if model.arm(d, t) is not None and model.wake_value(t, q) < 0:
                # The gap is already past wake_px where the sensor is armed (a lock ended): wake now.
                d, t, outcome, verdicts = self.after(d, t, q, [("wake",)])
                continue
            model.reached = t  # the latest time the flow was evaluated (where a failure is reported)
            spec = SegmentSpec(
                t,
                t_end,
                q,
                d.member,
                sc.hysteresis_px,
                tuple(x for _, x in WATCHED_EXTRAS),
                sc.step_bound,
                certify=self.opts["certify"],
                rtol=self.opts["rtol"],
                atol=self.opts["atol"],
                method=self.opts["method"],
            )
            try:
                seg = self.integrate(model, spec)
            except _NUMERICAL:
                # A trial step reached a non-finite state and the flow or a guard failed on it
                # (an SVD of NaNs): the run ends there, at the last time the flow was evaluated.
                t, outcome = float(model.reached), terminal(finite=False)
                break
            t, q, fired, outcome = self.take(seg, d)
            if outcome is None:
                d, t, outcome, verdicts = self.after(d, t, q, fired)
        if outcome is Outcome.CONVERGED:
            t = self.inside_the_tolerance(d, t)
        return self.result(outcome, t)

    def take(self, seg: Segment, d):
        """Record a segment and find where it ends: ``(t, q, fired, outcome)``."""
        scan = self.model.scan
        fired, hit = seg.fired, seg.hit
        scanned = (EXTRAS.index(Outcome.CONVERGED), EXTRAS.index(Outcome.LEFT_IMAGE))  # the scan watches these too
        unscanned = fired and fired[0][0] == "extra" and fired[0][1] not in scanned
        if hit is not None and (not unscanned or hit.t <= seg.t[-1]):
            # The scan's crossing comes first: the segment ends there. A located event's
            # point is never kept: it is the same crossing (or a later one), and its root a
            # few ulps before the scan's would record the crossing twice.
            ends = len(seg.t) - 1 - (seg.status == 1)
            m = min(ends, int(np.searchsorted(seg.t[1:], hit.t, side="left")))
            self.rec.add_block(seg.t[1 : 1 + m], d.j, seg.y[1 : 1 + m], *seg.samples(1, 1 + m), d.mode)
            t, q = hit.t, hit.y.copy()
            self.record(t, q, d)
            if hit.index in (scan.conv_index, scan.border_index):  # a located root of a terminal margin
                return t, q, fired, Outcome.CONVERGED if hit.index == scan.conv_index else Outcome.LEFT_IMAGE
            if hit.index == scan.wake_index:
                return t, q, [("wake",)], None
            return t, q, [("guard", *scan.region_of(hit.index))], None
        K = len(seg.t)
        self.rec.add_block(seg.t[1:], d.j, seg.y[1:], *seg.samples(1, K), d.mode)
        t, q = float(seg.t[-1]), seg.y[-1].copy()
        if seg.status == -1 or not np.all(np.isfinite(q)):
            return t, q, fired, terminal(finite=False)
        return t, q, fired, None

    def after(self, d, t, q, fired):
        """The end of a segment without an outcome: the end of a lock, the end of time, a
        fault or convergence event, or a jump. ``(d, t, outcome, verdicts)``: the verdicts of
        a jump taken at ``t`` (a failed reset, Zeno), for the terminal test of the next start."""
        aut, sc, model = self.aut, self.sc, self.model
        if not fired:  # reached t_end
            if t >= sc.t_max:
                return d, t, terminal(t=t, t_max=sc.t_max, v_norm=np.linalg.norm(self.rec.last_v())), {}
            if self.clock is not None:  # an image instant or an activation (the regions are locked)
                return self.clock.stop(self, d, t, q), t, None, {}
            tag = None  # a lock is over: the detector decides on the present membership
        else:
            tag = fired[0]
            if tag[0] == "extra":  # a located root of a terminal margin
                return d, t, EXTRAS[tag[1]], {}
            if tag[0] == "wake":
                return self.wake(d, t, q)
            tag = (tag[1], tag[2])
        j_before = d.j
        try:
            d, logged = _apply(aut, d, t, q, model.observe(t, q), tag, twist=lambda: model.command(t, q)[0])
        except VVSError:
            return d, t, None, {"vvs_failed": True}
        model.set_state(d)
        self.logged.extend(logged)
        if tag is None and d.j == j_before:  # the end of a lock without a crossing: no jump to count
            return d, t, None, {}
        self.jump_times.extend([t] * (d.j - j_before))
        self.record(t, q, d)
        return d, t, None, {"zeno": is_zeno(self.jump_times, sc.zeno_jumps, sc.zeno_window)}

    def wake(self, d, t, q):
        """The wake jump at ``t`` (:func:`~ebvs_hybrid.hybrid.wake.wake_jump`): into ON, logged
        with region ``motion`` and the mark of the largest gap; as :meth:`after`'s return."""
        model, sc = self.model, self.sc
        obs = model.observe(t, q)
        feature = model.scan.wake.feature(obs.uv, q)
        d, logged = wake_jump(self.aut, d, t, feature, self.aut.plant.observe(q, t) if sc.smooth_mu > 0 else None)
        model.set_state(d)
        model.arm(d, t)  # disarmed in ON
        self.logged.extend(logged)
        self.jump_times.append(t)
        self.record(t, q, d)
        return d, t, None, {"zeno": is_zeno(self.jump_times, sc.zeno_jumps, sc.zeno_window)}

    def inside_the_tolerance(self, d, t: float) -> float:
        """Converged means ``‖s - s*‖∞ < tolerance`` at the last sample, on both engines. A
        located root of the convergence margin can sit ~1e-13 px outside: flow on for the
        least ``δ`` (1e-12 s, 1e-11 s, ...) that enters, as one more sample of the arc."""
        aut, model = self.aut, self.model
        q = self.rec.last_q()
        if aut.convergence_margin(model.observe(t, q)) > 0:
            return t
        v, s_ctrl = model.command(t, q)
        qd = model.flow(t, q)
        for delta in 10.0 ** np.arange(-12.0, -5.0):
            q2 = q + delta * qd
            o2 = model.observe(t + delta, q2)
            if aut.convergence_margin(o2) > 0:
                self.rec.add_block(
                    [t + delta],
                    d.j,
                    q2[None, :],
                    o2.uv.reshape(1, -1),
                    np.reshape(v, (1, 6)),
                    np.reshape(s_ctrl, (1, -1)),
                    np.array([model.rate_ratio(t + delta, q2, v)]),
                    d.mode,
                )
                return t + delta
        return t

    def result(self, outcome, t) -> SimulationResult:
        """Images: each ON span takes its frames at the scenario's rate, and at least one
        image (the one that showed the event that opened it, even for a span of zero length)."""
        T = self.sc.frame_period
        cols = self.rec.columns(self.sc.s_star.shape[1])
        n = self.sc.q0.shape[0]
        rates = None
        if cols["q"].shape[1] > n:  # y = [q; w]: the servo's rate state, recorded as performed
            rates, cols["q"] = cols["q"][:, n:], cols["q"][:, :n]
        images = sum(max(1, int(round((t1 - t0) / T))) for t0, t1, _ in on_spans(cols["t"], cols["mode"]))
        res = SimulationResult.of_run(
            self.aut,
            "continuous",
            crossings=self.logged,
            outcome=outcome,
            t_final=t,
            images_processed=images,
            frames=int(round(t / T)) + 1,
            **cols,
        )
        if rates is not None:
            res.extra["joint_rate"] = rates
        return res


class _Record:
    """The arc's samples, kept as blocks (one per segment) and joined at the end."""

    def __init__(self):
        self.blocks = []

    def add_block(self, t, j, q, uv, v, s_ctrl, ratio, mode):
        if len(t):
            self.blocks.append(
                (
                    np.asarray(t, dtype=float),
                    j,
                    np.asarray(q, dtype=float),
                    np.asarray(uv, dtype=float),
                    np.asarray(v, dtype=float),
                    np.asarray(s_ctrl, dtype=float),
                    mode.value,
                    np.asarray(ratio, dtype=float),
                )
            )

    def last_v(self) -> np.ndarray:
        return self.blocks[-1][4][-1]

    def last_q(self) -> np.ndarray:
        return self.blocks[-1][2][-1].copy()

    def columns(self, N: int) -> dict:
        """The arrays of :class:`~ebvs_hybrid.hybrid.results.SimulationResult` (``features`` and
        ``controller_features`` ``(K, 2, N)``)."""
        cat = lambda i: np.concatenate([b[i] for b in self.blocks])
        sizes = [len(b[0]) for b in self.blocks]
        K = sum(sizes)
        return dict(
            t=cat(0),
            j=np.repeat(np.array([b[1] for b in self.blocks], dtype=int), sizes),
            q=cat(2),
            features=cat(3).reshape(K, 2, N),
            twist=cat(4),
            mode=np.repeat(np.array([b[6] for b in self.blocks]), sizes),
            controller_features=cat(5).reshape(K, 2, N),
            rate_ratio=cat(7),
        )


def _apply(aut: Automaton, d, t, q, obs, fired, twist=None):
    """The jump at a located stop: the fired guard flips (trusting its direction, not the
    sign of a root a hair short of the boundary); every other guard whose sign disagrees
    with its membership crossed at the same instant and flips too. ``twist()``: the command
    at the stop in ``d``'s mode (default ``aut.twist``)."""
    member = aut.update_membership(d.member, aut.regions.guards(obs.uv))
    if fired is not None:
        member[fired] = not d.member[fired]
    if d.mode is Mode.ON and t > d.t_entry:
        # The last command the robot received: an ON visit of zero length (possible only
        # with no minimum dwell) delivered nothing, and the held command stays as it was.
        d = aut.record_image(d, obs, aut.twist(d, t, obs) if twist is None else twist())
    return aut.jump(d, t, member, obs)
