"""The sampled engine: the real frame loop (DESIGN.md §5).

A camera frame every ``T`` s. At frame ``k`` (time ``t_k = kT``):

1. the event generator compares each feature's region membership in the *true* image with
   frame ``k-1`` and logs the crossings; the detector picks the mode (frame 0 is always ON;
   after a switch the mode is kept for the minimum dwell);
2. faults and convergence are checked on the true image;
3. the law gives ``v_c``: from the real image in ON (one image processed), from the held
   command in OFF_HOLD, from the prediction at ``τ = t_k - t_0`` in OFF_PREDICT (``t_0`` its start);
4. the robot's controller turns ``v_c`` into ``q̇ = cJ(q_k)⁺ v_c`` and holds it for the
   frame (zero-order hold on the joint rates): ``q_{k+1} = q_k + T q̇``.

Example
-------
>>> from ebvs_hybrid.scenario import load_scenario
>>> r = run_sampled(load_scenario("paper-5.1"), "hold")
>>> r.outcome
'converged'
"""

from __future__ import annotations

import numpy as np

from ..automaton import FAULTS, V_LOCAL_MIN, Automaton, Mode, Outcome, is_zeno
from ..errors import VVSError
from ..results import Recorder, SimulationResult

__all__ = ["run_sampled", "run_sampled_reference"]


def run_sampled(scenario, strategy, q0=None) -> SimulationResult:
    """Run the frame loop: the fast loop of :mod:`ebvs_hybrid.engines.fast_sampled` (one
    compiled kernel call a frame) where it covers the scenario and strategy, else
    :func:`run_sampled_reference`. Both give the same model; the tests hold them together."""
    from .kernels import supports

    if supports(scenario, strategy):
        from .fast_sampled import run_sampled_fast

        res = run_sampled_fast(scenario, strategy, q0)
        if res is not None:
            return res
    return run_sampled_reference(scenario, strategy, q0)


def run_sampled_reference(scenario, strategy, q0=None) -> SimulationResult:
    """The reference frame loop, written straight from the automaton (the semantics)."""
    aut = Automaton(scenario, strategy)
    plant = aut.plant
    T = scenario.frame_period
    q = np.array(scenario.q0 if q0 is None else q0, dtype=float)
    obs = plant.observe(q)
    d = aut.initial_state(obs)
    rec = Recorder()
    logged_all, jump_times = [], []
    images = 0
    outcome = None
    k_max = int(np.ceil(scenario.t_max / T))
    k = 0
    while True:
        t = k * T
        if not np.all(np.isfinite(q)) or not np.all(np.isfinite(obs.P_c)):
            outcome = Outcome.NON_FINITE
            break
        if k > 0:
            member = aut.update_membership(d.member, aut.regions.guards(obs.uv))
            if aut.needs_jump(d, t, member):
                j_before = d.j
                try:
                    d, logged = aut.jump(d, t, member, obs)
                except VVSError:
                    outcome = Outcome.VVS_FAILURE
                    break
                logged_all.extend(logged)
                jump_times.extend([t] * (d.j - j_before))
                if is_zeno(jump_times, scenario.zeno_jumps, scenario.zeno_window):
                    outcome = Outcome.ZENO
                    break
        margins = aut.fault_margins(q, obs)
        if np.any(margins < 0):
            outcome = FAULTS[int(np.argmax(margins < 0))]
            break
        v, s_ctrl = aut.command(d, t, obs)
        if d.mode is Mode.ON:
            d = aut.record_image(d, obs, v)
            images += 1
        rec.add(t, d.j, q, obs.uv, v, d.mode, s_ctrl)
        if aut.convergence_margin(obs) > 0:
            outcome = Outcome.CONVERGED
            break
        if k >= k_max:
            outcome = Outcome.LOCAL_MINIMUM if np.linalg.norm(v) < V_LOCAL_MIN else Outcome.TIMEOUT
            break
        q = q + T * plant.joint_rates(q, v)
        obs = plant.observe(q, (k + 1) * T)
        k += 1
    if outcome is not Outcome.CONVERGED and (not rec.t or rec.t[-1] != k * T):
        # The run ended before the sample at t_k was recorded: keep the state it ended in.
        rec.add(k * T, d.j, q, obs.uv, np.full(6, np.nan), d.mode)
    return SimulationResult.of_run(
        aut, "sampled", crossings=logged_all, outcome=outcome, t_final=k * T,
        images_processed=images, frames=k + 1, **rec.columns(),
    )
