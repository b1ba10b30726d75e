"""The sampled engine's backends: what computes the numbers of a frame.

The driver (:class:`~ebvs_hybrid.engines.sampled.frame_loop.FrameLoop`) owns the frame clock and the
discrete state of its runs; every frame it asks its backend for the frame's values, then
applies the automaton's rules to them (membership, jumps, faults, convergence). Three
backends, one contract (:class:`FrameBackend`):

- ``reference`` (:class:`ReferenceBackend`): the automaton's own numpy functions, run by
  run; covers every scenario and strategy;
- ``compiled`` (:class:`~ebvs_hybrid.engines.sampled.compiled.CompiledBackend`): the frame kernel of
  :mod:`~ebvs_hybrid.engines.codegen.frame_kernel` compiled to C, one call for a single run and a C loop
  over the columns of many;
- ``vm`` (:class:`~ebvs_hybrid.engines.sampled.compiled.VMBackend`): the same kernel's instruction
  list run by numpy (what ``compiled`` does without a C compiler, the same bits).

``backend="auto"`` picks the fastest that covers the scenario and strategy
(:func:`select_backend`); an explicit backend that does not cover them is a
:class:`~ebvs_hybrid.errors.ModelError`.
"""

from __future__ import annotations

import numpy as np

from ebvs_hybrid.engines.sampled.compiled import CompiledBackend, VMBackend
from ebvs_hybrid.engines.sampled.frame_backend import FrameBackend, FrameOutputs
from ebvs_hybrid.errors import ModelError

__all__ = ["ReferenceBackend", "select_backend", "backend_names", "AUTO_ORDER"]


class ReferenceBackend(FrameBackend):
    """The automaton's numpy functions, run by run: ``Plant.observe``, ``Regions.guards``,
    ``Automaton.fault_margins``, ``Automaton.command`` and ``Plant.joint_rates`` (every
    scenario and strategy)."""

    name = "reference"

    def __init__(self, aut, states, full: bool = True):
        super().__init__(aut, states, full)
        self.resize()

    def resize(self):
        sc = self.aut.scenario
        self.out = FrameOutputs.allocate(self.states.size, sc.q0.shape[0], sc.s_star.shape[1])

    def evaluate(self, t: float, cols=None) -> FrameOutputs:
        cols = range(self.states.size) if cols is None else np.asarray(cols).tolist()
        for c in cols:
            self._column(c, t)
        return self.out

    def _column(self, c: int, t: float):
        aut, st, out = self.aut, self.states, self.out
        q = st.q[:, c].copy()
        obs = aut.plant.observe(q, t)
        out.finite[c] = bool(np.all(np.isfinite(q)) and np.all(np.isfinite(obs.P_c)))
        out.uv[:, c], out.Pc[:, c] = obs.uv.ravel(), obs.P_c.ravel()
        out.v[:, c] = out.s_ctrl[:, c] = out.qn[:, c] = np.nan
        out.ratio[c] = np.nan
        if not out.finite[c]:
            out.guards[:, c] = out.margins[:, c] = out.err[c] = out.meas[:, c] = np.nan
            return
        out.guards[:, c] = aut.regions.guards(obs.uv).ravel()
        out.margins[:, c] = margins = aut.fault_margins(q, obs, z_retreat=float(st.zr[0, c]))
        out.err[c] = aut.error_inf(obs.uv)
        out.meas[:, c] = aut.measure(obs).ravel()
        if np.any(margins < 0):
            return  # the run ends at this frame: no command (Automaton.command may not be defined)
        v, s_ctrl = aut.command(st.state_of(c), t, obs)
        out.v[:, c], out.s_ctrl[:, c] = v, np.asarray(s_ctrl, dtype=float).ravel()
        qd_c = aut.plant.commanded_rates(q, v)
        if st.qd is None:
            out.qn[:, c] = q + aut.scenario.frame_period * aut.plant.actuated(qd_c)
        else:  # the servo's rate state over the frame (Plant.servo_step)
            out.qdn[:, c], dq = aut.plant.servo_step(st.qd[:, c], qd_c, aut.scenario.frame_period)
            out.qn[:, c] = q + dq
        out.ratio[c] = aut.plant.command_ratio(qd_c)


def _backends() -> dict:
    return {"compiled": CompiledBackend, "vm": VMBackend, "reference": ReferenceBackend}


AUTO_ORDER = ("compiled", "vm", "reference")  # fastest first


def backend_names() -> tuple:
    return ("auto",) + AUTO_ORDER


def select_backend(backend, scenario, strategy) -> type[FrameBackend]:
    """The backend class for ``backend`` (a name, ``"auto"`` the fastest that covers the
    scenario and strategy); a :class:`ModelError` naming ``backend`` when it is unknown or
    does not cover them."""
    table = _backends()
    name = getattr(backend, "name", backend)
    if name == "auto":
        return next(table[k] for k in AUTO_ORDER if table[k].covers(scenario, strategy))
    if name not in table:
        raise ModelError("backend", backend, "one of " + ", ".join(backend_names()))
    reason = table[name].why_not(scenario, strategy)
    if reason is not None:
        ok = [k for k in AUTO_ORDER if table[k].covers(scenario, strategy)]
        raise ModelError("backend", name, f"a backend that covers this run ({reason}): auto, {', '.join(ok)}")
    return table[name]
