"""Linearised analysis of the ON loop near ``s*``, with python-control.

Near the goal the features move as ``ė = L v_c`` with ``L = L(s*, Z*)`` and the robot
realises the commanded camera twist exactly (``cJ cJ⁺ = I`` away from singularities). With
the camera pose error ``δr ∈ R⁶`` (local coordinates at the goal) as the state,
``e = L δr`` and the IBVS law ``v_c = -k L̂⁺ e`` (seed eq. 1) give

- continuous engine: ``δṙ = -k L̂⁺ L δr``, ``e = L δr``  (so ``ė = -k L L̂⁺ e`` on the
  reachable error space);
- sampled engine, one frame ``T``: ``δr⁺ = (I - λ L̂⁺ L) δr`` with ``λ = kT``
  (``e⁺ = (I - λ L L̂⁺) e``).

With ``L̂ = L`` at the goal (every :class:`~ebvs_hybrid.servo.control.Interaction` is, at ``s*``)
all six poles sit at ``-k`` (continuous) and ``1 - λ`` (per frame): the decay rate is
``k = λ/T`` and ``-ln(1 - λ)/T`` per second. The state is 6-dimensional because ``e`` (8
numbers) of a rigid motion lies in the 6-dimensional range of ``L``; the two remaining error
directions are neither excited nor controlled.

The measured rate is the slope of ``-ln ‖s - s*‖∞`` over the final ON phase of a
simulation, from the last event (or from where the error is below ``fit_from_px``) to the
end.

Example
-------
>>> from ebvs_hybrid.scenario.definition import load_scenario
>>> a = linear_analysis(load_scenario("paper-5.2"), engine="continuous")
>>> round(a["predicted_rate"], 6)
2.5
"""

from __future__ import annotations

import control
import numpy as np

from ebvs_hybrid.servo.control import IBVSLaw

__all__ = ["closed_loop", "linear_analysis", "measured_rate"]


def closed_loop(scenario, engine: str = "continuous") -> control.StateSpace:
    """The ON loop linearised at ``s*`` as a python-control state-space system: state the
    camera pose error ``δr`` (6), output the feature error ``e`` (8, px). Discrete with
    ``dt = T`` for the sampled engine."""
    Z = np.full(scenario.s_star.shape[1], scenario.Z_star)
    law = IBVSLaw(scenario.camera, scenario.s_star, Z, scenario.gain, scenario.interaction)
    L = scenario.camera.interaction_matrix(scenario.s_star, Z)
    M = law.L_hat_pinv(scenario.s_star, Z) @ L  # L̂⁺ L (6 × 6)
    B = np.zeros((6, 1))
    D = np.zeros((L.shape[0], 1))
    if engine == "continuous":
        return control.ss(-scenario.gain * M, B, L, D)
    return control.ss(np.eye(6) - scenario.lam * M, B, L, D, scenario.frame_period)


def _rate_from_poles(sys: control.StateSpace) -> tuple[float, np.ndarray]:
    """Slowest decay rate (1/s) and the time constants (s) of every pole."""
    p = np.asarray(control.poles(sys), dtype=complex)
    if sys.isdtime():
        rates = -np.log(np.abs(p)) / sys.dt
    else:
        rates = -p.real
    return float(np.min(rates)), 1.0 / rates


def measured_rate(result, fit_from_px: float = 20.0) -> float:
    """Exponential decay rate (1/s) of ``‖s - s*‖∞`` over the final ON phase."""
    err = np.abs(result.features - result.s_star).reshape(len(result.t), -1).max(axis=1)
    on = result.mode == "ON"
    # The final ON phase: the samples after the last sample that was not ON.
    start = int(np.flatnonzero(~on)[-1]) + 1 if np.any(~on) else 0
    keep = np.arange(len(result.t)) >= start
    keep &= (err < fit_from_px) & (err > 0)
    t, e = result.t[keep], err[keep]
    if t.size < 3 or t[-1] - t[0] <= 0:
        return float("nan")
    return float(-np.polyfit(t, np.log(e), 1)[0])


def linear_analysis(scenario, engine: str = "continuous", strategy: str | None = None) -> dict:
    """Poles, time constants and the predicted decay rate of the linearised ON loop, and the
    rate measured on a simulation of the scenario (same units, 1/s)."""
    from ebvs_hybrid.engines.api import simulate

    sys = closed_loop(scenario, engine)
    rate, taus = _rate_from_poles(sys)
    result = simulate(scenario, strategy=strategy, engine=engine)
    sim = measured_rate(result)
    poles = np.asarray(control.poles(sys), dtype=complex)
    return {
        "scenario": scenario.name,
        "engine": engine,
        "strategy": result.strategy,
        "interaction": scenario.interaction.value,
        "poles": [[float(p.real), float(p.imag)] for p in poles],
        "time_constants_s": [float(x) for x in np.real(taus)],
        "predicted_rate": rate,
        "simulated_rate": sim,
        "relative_difference": abs(sim - rate) / rate if np.isfinite(sim) else None,
        "dt": sys.dt if sys.isdtime() else None,
    }
