"""The sampled engine: the real frame loop (docs/engines.md).

A camera frame every ``T`` s. At frame ``k`` (time ``t_k = kT``):

1. the event generator compares each feature's region membership in the *true* image with
   frame ``k-1`` and logs the crossings; the detector picks the mode (frame 0 is always ON;
   after a switch the mode is kept for the minimum dwell);
2. faults and convergence are checked on the true image;
3. the law gives ``v_c``: from the real image in ON (one image processed), from the held
   command in OFF_HOLD, from the prediction at ``τ = t_k - t_0`` in OFF_PREDICT (``t_0`` its start);
4. the robot's controller turns ``v_c`` into ``q̇ = cJ(q_k)⁺ v_c`` and holds it for the
   frame (zero-order hold on the joint rates): ``q_{k+1} = q_k + T q̇``; with a servo lag or
   the acceleration limit (``Plant.rate_state``) the held command drives the rate state ``w``
   instead, integrated exactly over the frame: ``q_{k+1} = q_k + ∫ w`` (``Plant.servo_step``).

A driver runs it (:class:`~ebvs_hybrid.engines.sampled.single_run.SingleRun`, the sequence of
:class:`~ebvs_hybrid.engines.sampled.frame_loop.FrameLoop` on one run) on a backend that computes each
frame's numbers (:mod:`~ebvs_hybrid.engines.sampled.backends`):
``reference`` (the automaton's numpy functions, every scenario), ``compiled`` (the compiled
frame kernel), ``vm`` (the kernel's instructions on numpy); ``auto`` the fastest that covers
the scenario and strategy.

Example
-------
>>> from ebvs_hybrid.scenario.definition import load_scenario
>>> r = run_sampled(load_scenario("paper-5.1"), "hold")
>>> r.outcome
'converged'
>>> run_sampled(load_scenario("paper-5.1"), "hold", backend="reference").frames == r.frames
True
"""

from __future__ import annotations

import numpy as np

from ebvs_hybrid.engines.sampled.backends import select_backend
from ebvs_hybrid.engines.sampled.records import RunRecord
from ebvs_hybrid.engines.sampled.single_run import SingleRun
from ebvs_hybrid.hybrid.automaton import Automaton
from ebvs_hybrid.hybrid.results import SimulationResult

__all__ = ["run_sampled", "run_sampled_reference"]


def run_sampled(scenario, strategy, q0=None, backend="auto") -> SimulationResult:
    """Run the frame loop of one run (``q0``: its start, default the scenario's) on
    ``backend`` (``"auto"``, ``"compiled"``, ``"vm"`` or ``"reference"``)."""
    aut = Automaton(scenario, strategy)
    cls = select_backend(backend, scenario, aut.strategy)
    q = np.array(scenario.q0 if q0 is None else q0, dtype=float)
    K = int(np.ceil(scenario.t_max / scenario.frame_period)) + 1
    return SingleRun(aut, cls, q, RunRecord(aut, K)).run().result()


def run_sampled_reference(scenario, strategy, q0=None) -> SimulationResult:
    """``run_sampled(..., backend="reference")``: the frame loop on the automaton's own functions."""
    return run_sampled(scenario, strategy, q0, backend="reference")
