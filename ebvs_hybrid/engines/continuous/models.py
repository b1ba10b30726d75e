"""What computes the continuous engine's numbers: the *model* of a run (its backend).

The engine (:mod:`ebvs_hybrid.engines.continuous.driver`) owns the hybrid arc: segments, jumps,
outcomes. A model evaluates, for the discrete state of the current segment
(:meth:`set_state`), at any ``(t, q)``:

- ``flow(t, q)``: ``q̇ = Automaton.flow_map(d, t, q)`` (``Plant.joint_rates`` of ``Automaton.twist``);
  with the servo's rate state (``Plant.rate_state``: a lag or the acceleration limit) the
  state is ``y = [q; w]`` and the flow ``[w; sat_{q̈_max}((saturate(q̇_c) - w)/τ)]``
  (``Plant.servo_rate``; the compiled model's kernel traces the same function), every other
  function reading ``q = y[:n]``;
- ``values(t, q)``: the region guards ``(N, 2)`` and the extras ``[tolerance - ‖s - s*‖∞,
  fault margins in FAULTS order]`` (solve_ivp's event functions read them);
- ``command(t, q)``: ``Automaton.command`` (the recorded twist and controller features);
- ``rate_ratio(t, q, v)``: the rate ratio of the command for that twist (``Plant.rate_ratio``,
  what the speed-limit metrics read at every sample);
- ``observe(t, q)``: the :class:`~ebvs_hybrid.servo.plant.Observation` the jumps read;
- ``done_at(t, q)``: ``Automaton.terminal`` at a segment's start (the one termination order);
- ``end(t, q)``: all of the above for a step end in one dict (the rows of the RK45 loop),
  with the scan's image Jacobian ``A = L(s, Z) cJ(q)``;
- ``point`` / ``light_point``: the certified scan's points (:mod:`~ebvs_hybrid.engines.continuous.guard_scan`);
- ``arm(d, t)``: the event camera's ideal sensor for the segment starting at ``t``
  (:func:`~ebvs_hybrid.hybrid.wake.wake_watch`, None when not armed), and ``wake_value(t, q)``
  its margin ``g_wake`` (the segment's wake event and the scan's margin ``2N + 2``).

Two models: :class:`ReferenceModel` (the automaton's numpy functions; every scenario and
strategy) and :class:`CompiledModel` (one call of the compiled kernel of
:mod:`~ebvs_hybrid.engines.codegen.flow_kernel` per evaluation, and the fused RK45 step;
it covers every strategy plug-in whose flows the kernel has, on every scenario option,
:func:`~ebvs_hybrid.engines.continuous.backends.why_not`). An evaluation the kernel cannot
certify (near a singularity, ``σ_min(cJ) ≤ 0.02``: damped least squares; a singular
``L̂ᵀL̂``; a non-finite value) is redone by the reference functions, so both models are the
same model.
"""

from __future__ import annotations

import numpy as np

from ebvs_hybrid.engines.continuous.guard_scan import GuardScan, ScanPoint
from ebvs_hybrid.hybrid.automaton import Outcome
from ebvs_hybrid.hybrid.wake import wake_watch
from ebvs_hybrid.servo.plant import Observation

__all__ = ["ReferenceModel"]


class ReferenceModel:
    """The automaton's own numpy functions (the semantics; every scenario and strategy)."""

    name = "reference"

    def __init__(self, aut):
        self.aut, self.plant, self.sc = aut, aut.plant, aut.scenario
        self.scan = GuardScan(aut, self.sc.guard_resolution_px)
        self.points: dict = {}  # (t, q bytes) -> ScanPoint: this segment's step ends
        self.d = None
        self.n = self.sc.q0.shape[0]
        self.rate_state = self.plant.rate_state  # y = [q; w]: the joint rates are a state (7 more)
        self.reached = 0.0  # the latest time a flow evaluation succeeded
        self._key, self._obs, self._vals = None, None, None

    def set_state(self, d):
        self.d = d

    def joints(self, y):
        """``q`` of the state ``y`` (``y[:n]`` with the rate state, else ``y`` itself)."""
        return y[: self.n] if self.rate_state else y

    def observe(self, t, y) -> Observation:
        key = (t, y.tobytes())
        if key != self._key:
            self._key, self._obs, self._vals = key, self.plant.observe(self.joints(y), t), None
        return self._obs

    def flow(self, t, y):
        if self.rate_state:
            q, w = y[: self.n], y[self.n :]
            qd_c = self.plant.commanded_rates(q, self.aut.twist(self.d, t, self.observe(t, y)))
            qd = np.concatenate([w, self.plant.servo_rate(w, qd_c)])
        else:
            qd = self.aut.flow_map(self.d, t, y, self.observe(t, y))
        self.reached = max(self.reached, t)
        return qd

    def arm(self, d, t):
        """Arm the wake guard for the segment starting at ``t`` in ``d`` (or disarm it)."""
        self.scan.wake = wake_watch(self.aut, d, t)
        return self.scan.wake

    def wake_value(self, t, y) -> float:
        """``g_wake`` at ``(t, y)`` (the segment's armed sensor)."""
        return self.scan.wake.margin(self.observe(t, y).uv, y)

    def values(self, t, y):
        """``(guards (N, 2), extras (6,))``; the step end is kept for the scan with its ``cJ``."""
        o = self.observe(t, y)
        if self._vals is None:
            q = self.joints(y)
            J = self.sc.robot.jacobc(q, self.sc.eMc)
            extras = np.concatenate([[self.aut.convergence_margin(o)], self.aut.fault_margins(q, o, J)])
            self._vals = (self.aut.regions.guards(o.uv), extras)
            self.points[self._key] = ScanPoint(float(t), np.array(y, dtype=float), o, J)
        return self._vals

    def command(self, t, y):
        """``(v, s_ctrl)`` recorded at a sample (NaN at a non-finite state)."""
        if not np.all(np.isfinite(y)):
            return np.full(6, np.nan), np.full(self.sc.s_star.shape, np.nan)
        v, s = self.aut.command(self.d, t, self.observe(t, y))
        return v, s

    def rate_ratio(self, t, y, v) -> float:
        """``maxᵢ |q̇_c,i| / q̇_max,i`` of the command ``q̇_c = cJ⁺ v`` at ``(t, y)`` for the
        recorded twist ``v`` (``Plant.rate_ratio``; NaN at a non-finite state or twist, or for
        a robot without speed limits)."""
        q = self.joints(y)
        if self.plant.robot.qd_max is None or not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            return float("nan")
        return self.plant.rate_ratio(q, v)

    def end(self, t, y) -> dict:
        """A step end: guards (2N), extras, uv (2N), Pc (3N), v, s_ctrl (2N), ratio (1), A (2N, n)."""
        guards, extras = self.values(t, y)
        p = self.points[self._key]
        v, s = self.command(t, y)
        with np.errstate(invalid="ignore", over="ignore"):
            A = self.scan.jacobian(p)
        return {
            "guards": guards.ravel(),
            "extras": extras,
            "uv": p.obs.uv.ravel(),
            "Pc": p.obs.P_c.ravel(),
            "v": v,
            "s_ctrl": np.asarray(s, dtype=float).ravel(),
            "ratio": self.rate_ratio(t, y, v),
            "A": A,
        }

    def point(self, t, y) -> ScanPoint:
        """A step end (or a cut) for the scan's rate bound: cached, with its Jacobian."""
        p = self.points.get((t, y.tobytes()))
        if p is None:
            p = ScanPoint(float(t), np.array(y, dtype=float), self.plant.observe(self.joints(y), t))
            self.points[(t, p.y.tobytes())] = p
        return p

    def light_point(self, t, y) -> ScanPoint:
        """A bisection or root-finding point: the observation only."""
        return ScanPoint(float(t), y, self.plant.observe(self.joints(y), t))

    def done_at(self, t, q, vvs_failed: bool = False, zeno: bool = False) -> Outcome | None:
        """The outcome of the state ``(t, q)`` (``Automaton.terminal``: non-finite, the
        verdicts of the jump taken there, a fault, convergence), else None."""
        return self.aut.terminal(self.joints(q), self.observe(t, q), vvs_failed=vvs_failed, zeno=zeno)
