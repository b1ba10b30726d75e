"""The continuous engine's compiled model: every evaluation is one call of the kernel of
:mod:`~ebvs_hybrid.engines.codegen.flow_kernel` (the contract: :mod:`~ebvs_hybrid.engines.continuous.models`).

The discrete state of a segment is written once into the kernel's mode vector
(:meth:`CompiledModel.set_state`): the selectors, the held twist (``v_last``, or the
base-frame flange twist ``v_hold``), and for OFF_PREDICT the path parameters of the
predictor (:attr:`FeaturePredictor.params <ebvs_hybrid.servo.prediction.FeaturePredictor.params>`), ``β`` and ``t_0``,
(and a planned path's waypoints), for OFF_ODOMETRY the estimated world points ``ŵMo P_o`` (:func:`~ebvs_hybrid.servo.odometry.world_points`),
and in ON after a smoothed switch its time ``t_s`` and offset; what varies with time (a moving
target's plate pose, the frame's pixel noise) is written before each evaluation, at its time
(:func:`~ebvs_hybrid.engines.codegen.flow_layout.target_slot`). With the joint-velocity servo the
state is ``y = [q; w]`` and the kernel's flow ``[w; ẇ]`` (the spec's ``servo``), as the
reference model's. What the kernel cannot certify is redone
by :class:`~ebvs_hybrid.engines.continuous.models.ReferenceModel`:

- ``cert_j`` false (``σ_min(cJ) ≤ 0.02``: the rates are damped) or ``cert_l`` false
  (``L̂ᵀL̂`` not positive definite) or a non-finite value: the flow, the command and the
  values of that evaluation are the reference's;
- the singularity margin ``σ_min(cJ) - 1e-3`` is the SVD of the kernel's ``cJ`` whenever
  ``cert_j`` is false (with it, ``σ_min > 0.02`` and the margin is reported as 1.0: an
  event function is only read for its sign away from its root).
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import RK45

from ebvs_hybrid.engines.codegen.flow_kernel import ContinuousSpec
from ebvs_hybrid.engines.codegen.flow_layout import MODE_LAYOUT as L
from ebvs_hybrid.engines.codegen.flow_layout import MODE_SIZE, TIME_SLOTS, noise_slot, target_slot, wake_offset
from ebvs_hybrid.engines.codegen.flow_library import continuous_kernel
from ebvs_hybrid.engines.continuous.guard_scan import ScanPoint
from ebvs_hybrid.engines.continuous.models import ReferenceModel
from ebvs_hybrid.hybrid.automaton import SIGMA_SINGULAR, Mode, Outcome
from ebvs_hybrid.hybrid.termination import terminal
from ebvs_hybrid.servo import odometry
from ebvs_hybrid.servo.plant import Observation

__all__ = ["CompiledModel"]

_CERT_J, _CERT_L, _FIN = 0, 1, 2


class CompiledModel:
    """The compiled kernel's evaluations (module docstring), with the reference model as
    the fallback of the evaluations it cannot certify."""

    name = "compiled"

    def __init__(self, aut):
        self.aut, self.sc = aut, aut.scenario
        self.kern = continuous_kernel(ContinuousSpec.from_automaton(aut))
        self.ref = ReferenceModel(aut)
        self.scan = self.ref.scan
        self.points = self.ref.points
        self.N, self.n = self.sc.s_star.shape[1], self.sc.q0.shape[0]
        self.d = None
        self._key = None
        self._pp: dict = {}  # id(predictor) -> (predictor, its path parameters)
        # What varies with time, written into the mode vector's slots before each evaluation:
        # a moving target's plate pose (TargetMotion.planar) and the frame's pixel noise.
        spec = self.kern.spec
        self.motion = aut.plant.motion
        self.noise = aut.noise if spec.noise else None
        self._slots = [(target_slot(spec, k), noise_slot(spec, k)) for k in range(TIME_SLOTS)]
        self._timed = self.motion is not None or self.noise is not None

    @property
    def reached(self) -> float:
        return self.ref.reached

    @reached.setter
    def reached(self, value):
        self.ref.reached = value

    def set_state(self, d):
        """Write the mode of ``d`` into the kernel's mode vector."""
        self.d = d
        self.ref.set_state(d)
        m = self.kern.m
        m[:] = 0.0
        m[L["beta"]], m[L["zr"]] = 1.0, self.aut.z_retreat
        if d.mode is Mode.OFF_HOLD:
            m[L["hold"]] = 1.0
            if d.v_hold is not None:
                m[L["hold_base"]], m[L["vh"]] = 1.0, d.v_hold
            else:
                m[L["vh"]] = d.v_last
        elif d.mode is Mode.OFF_PREDICT:
            pred = d.predictor
            hit = self._pp.get(id(pred))
            if hit is None or hit[0] is not pred:
                hit = self._pp[id(pred)] = (pred, pred.params)
            m[L["pred"]], m[L["pp"]], m[L["beta"]], m[L["t0"]] = 1.0, hit[1], pred.beta, d.pred_t0
            if self.kern.spec.planned:  # a FovPredictor: the waypoints of its plan
                m[MODE_SIZE : MODE_SIZE + pred.delta.size] = pred.delta.ravel()
        elif d.mode is Mode.OFF_ODOMETRY:  # the law on the odometry prediction of the estimate
            m[L["pred"]], m[MODE_SIZE : MODE_SIZE + 3 * self.N] = (
                1.0,
                odometry.world_points(d.wMo_est, self.sc.P_o).ravel(),
            )
        elif d.mode is Mode.ON and d.v_offset is not None:  # after a smoothed switch (Automaton.command)
            m[L["ts"]], m[L["vo"]] = d.t_entry, d.v_offset
        self._key = None

    def arm(self, d, t):
        """The wake guard of the segment (the reference model's rule; the scan is shared),
        its believed world points ``ŵP`` written before the time slots (:func:`wake_offset`)."""
        watch = self.ref.arm(d, t)
        if watch is not None:
            at = wake_offset(self.kern.spec)
            self.kern.m[at : at + 3 * self.N] = odometry.world_points(watch.wMo, self.sc.P_o).ravel()
            self._key = None
        return watch

    def wake_value(self, t, y) -> float:
        """``g_wake`` at ``(t, y)``: the kernel's (the reference's where it is not finite)."""
        p = self._eval(t, y)
        if not p["flags"][_FIN]:
            return self.ref.wake_value(t, y)
        return float(p["wake"][0])

    # ------------------------------------------------------------------ evaluations
    def _eval(self, t, y) -> dict:
        """The kernel's point outputs at ``(t, y)`` (the last call's, when it was this one:
        the kernel and its buffers are shared by every model of the same spec)."""
        key = (t, y.tobytes())
        k = self.kern
        if key != self._key or k.owner is not self:
            k.t[0] = t
            k.q[:] = y
            if self._timed:
                self._write(0, t)
            k.point()
            self._key, k.owner = key, self
        return k.p

    def step(self, t: float, h: float) -> np.ndarray:
        """The kernel's fused RK45 step from ``t`` by ``h`` (its inputs ``prev``, ``par``, ... set
        by the caller): what varies with time (a moving target's plate pose, the frame's pixel
        noise) at the stage times ``t + c_s h`` (as
        :func:`~ebvs_hybrid.engines.continuous.rk45.python_step` computes them) and at ``t + h``
        written first; its ``ctl`` output."""
        k = self.kern
        k.s_in["t"][0], k.s_in["h"][0] = t, h
        if self._timed:
            for slot, c in enumerate(RK45.C[1:], start=1):
                self._write(slot, t + c * h)
            self._write(TIME_SLOTS - 1, t + h)
        k.step()
        return k.s_out["ctl"]

    def _write(self, slot: int, t: float):
        """The time-varying inputs of evaluation ``slot`` at time ``t``."""
        plate, noise = self._slots[slot]
        if self.motion is not None:
            self.kern.m[plate] = self.motion.planar(t)
        if self.noise is not None:
            self.kern.m[noise] = self.noise(t).ravel()

    def plate(self, t: float):
        """A moving target's plate pose ``(x, y, θ)`` at ``t`` (the kernel's dense input), or None."""
        return None if self.motion is None else self.motion.planar(t)

    def _certified(self, p) -> bool:
        f = p["flags"]
        return bool(f[_CERT_J] and f[_CERT_L] and f[_FIN])

    def flow(self, t, y):
        p = self._eval(t, y)
        if self._certified(p):
            self.ref.reached = max(self.ref.reached, t)
            return p["qd"].copy()
        return self.ref.flow(t, y)

    def observe(self, t, y) -> Observation:
        p = self._eval(t, y)
        N = self.N
        return Observation(
            cMo=None,  # type: ignore[arg-type]  # the kernel returns no pose; nothing downstream reads it
            P_c=p["Pc"].reshape(3, N).copy(),
            uv=p["uv"].reshape(2, N).copy(),
            q=np.array(self.ref.joints(y), dtype=float),
            t=float(t),
        )

    def _extras(self, p) -> np.ndarray:
        ex = p["extras"].copy()
        if not p["flags"][_CERT_J]:
            with np.errstate(invalid="ignore"):
                ex[4] = float(np.linalg.svd(p["J"].reshape(6, self.n), compute_uv=False)[-1]) - SIGMA_SINGULAR
        return ex

    def values(self, t, y):
        p = self._eval(t, y)
        if not p["flags"][_FIN]:
            return self.ref.values(t, y)
        guards, extras = p["guards"].reshape(self.N, 2).copy(), self._extras(p)
        key = (t, y.tobytes())
        if key not in self.points:
            self.points[key] = self._point_of(t, y, p)
        return guards, extras

    def _point_of(self, t, y, p) -> ScanPoint:
        N = self.N
        obs = KernelObservation(
            p["uv"].reshape(2, N).copy(), p["Pc"].reshape(3, N).copy(), p["guards"].copy(), p["extras"].copy()
        )
        pt = ScanPoint(float(t), np.array(y, dtype=float), obs, A=p["A"].reshape(2 * N, self.n).copy())
        if self.scan.wake is not None:  # the wake guard's margin, gaps and A - A_ego, the kernel's
            obs.wake, obs.gap, pt.Aw = float(p["wake"][0]), p["gap"].copy(), p["Aw"].reshape(2 * N, self.n).copy()
        return pt

    def command(self, t, y):
        p = self._eval(t, y)
        if not (p["flags"][_CERT_L] and p["flags"][_FIN]):
            return self.ref.command(t, y)
        return p["v"].copy(), p["s_ctrl"].reshape(2, self.N).copy()

    def rate_ratio(self, t, y, v) -> float:
        """The kernel's rate ratio of the command at ``(t, y)`` (the reference's where the
        kernel's command is not its own: ``v`` is then the reference's twist)."""
        p = self._eval(t, y)
        if not self._certified(p):
            return self.ref.rate_ratio(t, y, v)
        return float(p["ratio"][0])

    def end(self, t, y) -> dict:
        p = self._eval(t, y)
        if not p["flags"][_FIN]:
            return self.ref.end(t, y)
        v, s = self.command(t, y)
        p = self._eval(t, y)
        return {
            "guards": p["guards"].copy(),
            "extras": self._extras(p),
            "uv": p["uv"].copy(),
            "Pc": p["Pc"].copy(),
            "v": v,
            "s_ctrl": np.asarray(s, dtype=float).ravel(),
            "ratio": self.rate_ratio(t, y, v),
            "A": p["A"].reshape(2 * self.N, self.n).copy(),
        }

    def point(self, t, y) -> ScanPoint:
        key = (t, y.tobytes())
        pt = self.points.get(key)
        if pt is None:
            p = self._eval(t, y)
            pt = self._point_of(t, y, p) if p["flags"][_FIN] else self.ref.point(t, y)
            self.points[key] = pt
        return pt

    def light_point(self, t, y) -> ScanPoint:
        p = self._eval(t, y)
        if not p["flags"][_FIN]:
            return self.ref.light_point(t, y)
        obs = KernelObservation(p["uv"].reshape(2, self.N).copy(), None, p["guards"].copy(), p["extras"].copy())
        if self.scan.wake is not None:
            obs.wake, obs.gap = float(p["wake"][0]), p["gap"].copy()
        return ScanPoint(float(t), y, obs)

    def done_at(self, t, q, vvs_failed: bool = False, zeno: bool = False) -> Outcome | None:
        p = self._eval(t, q)
        if not p["flags"][_FIN] or not np.all(np.isfinite(p["Pc"])):
            return self.ref.done_at(t, q, vvs_failed, zeno)
        ex = self._extras(p)
        return terminal(ex[1:], ex[0], vvs_failed=vvs_failed, zeno=zeno)


class KernelObservation:
    """The part of an observation the scan reads: pixels ``uv`` (2, N), points ``P_c``, and
    the guards (2N) and extras the margins are made of (GuardScan.margins), and in an armed
    segment the wake margin and the gaps ``s - s_ego`` (GuardScan.point_margins, coordinates)."""

    __slots__ = ("uv", "P_c", "guards", "extras", "wake", "gap")

    def __init__(self, uv, P_c, guards=None, extras=None):
        self.uv, self.P_c, self.guards, self.extras = uv, P_c, guards, extras
        self.wake = self.gap = None

    @property
    def Z(self):
        return self.P_c[2]
