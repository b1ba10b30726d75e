"""Specifications on runs: the signals of an arc and their STL robustness (rtamt). The grammar
(the signals' names, the built-ins, a formula's validation) is :mod:`ebvs_hybrid.scenario.spec_grammar`.

The signals
-----------
Every run gives these signals, one value per recorded sample (:func:`signals`); a formula
may use any of them by name:

==================  =======  ============================================================
name                unit     value at a sample
==================  =======  ============================================================
``margin_1..N``     px       feature i's distance to the image border, ``min(u, W-u, v, H-v)``
``margin``          px       the smallest of ``margin_1..N``
``error``           px       ``‖s - s*‖∞`` on the true image
``mode``            -        0 ON, 1 OFF_HOLD, 2 OFF_PREDICT, 3 OFF_ODOMETRY
``off``             -        1 in an OFF mode, 0 in ON
``off_time``        s        ``t - t_s`` in an OFF span that began at ``t_s`` (0 in ON)
``depth``           m        the smallest depth of the target's points in the camera frame
``sigma_min``       -        the smallest singular value of the camera Jacobian ``cJ(q)``
``joint_margin``    rad      the smallest distance of a joint to its limits
``t``               s        the time itself
==================  =======  ============================================================

Samples with a non-finite value (the last sample of a ``non_finite_state`` run) are left
out, as :func:`~ebvs_hybrid.hybrid.metrics.border_margin` leaves them out of
``min_border_margin_px``.

The built-in specifications (:func:`builtin_specs`, ``T_max`` and ``tol`` from the scenario)::

    visible      always (margin_1 >= 0 and margin_2 >= 0 and ... and margin_N >= 0)
    converges    eventually[0, T_max] (error <= tol)
    off_bounded  always (off_time <= 1.0)            every OFF span ends within 1 s
    in_front     always (depth >= Z_MIN)             Z_MIN = 0.01 m (automaton.Z_MIN)

``off_bounded`` measures the time since the span began, so its robustness is ``1 s - the
longest OFF span`` (in seconds; on the continuous arc the span ends at the jump back to ON,
on the sampled engine at its last OFF frame, so a span of n frames counts ``(n-1)T``); with the ``off`` indicator the same property reads
``always ((off >= 0.5) -> eventually[0,1] (off <= 0.5))`` (robustness ±0.5 only).

Robustness
----------
rtamt's robustness ``ρ`` of the formula at the run's first sample: for ``always (x >= c)``
``ρ = min_k x_k - c``, for ``eventually[0,T] (x <= c)`` ``ρ = max_{t_k <= T} (c - x_k)``,
``and`` is ``min``, ``or`` is ``max``, ``not`` is ``-``. A run *satisfies* the formula when
``ρ >= 0`` (the built-ins' predicates are non-strict; ``ρ = 0`` is the boundary: the
continuous engine ends a converged run a hair past ``error = tol``, so its ``converges`` is
``ρ ≈ +1e-12``, while on the sampled engine it is ``tol`` minus the last frame's error).

- **Sampled engine**: discrete time, ``rtamt.StlDiscreteTimeSpecification`` with sampling
  period ``T`` (the frames ``t_k = kT``; a time bound in a formula must be a multiple of T).
- **Continuous engine**: dense time, ``rtamt.StlDenseTimeSpecification`` on the recorded
  arc, linearly interpolated between samples (so ``always`` sees the samples' extremes, not
  the integrator's dense output between them). **Jumps**: at a jump the arc holds two
  samples with the same ``t`` (before and after, HyEQ's convention) and rtamt needs strictly
  increasing times, so each sample's time is raised to the next float above the previous
  sample's when it is not already above it (:func:`dense_times`): the pre-jump value stays
  at ``t``, the post-jump value sits one ulp later (a few ulps for several jumps at one
  instant). Both sides are seen; the signals that are functions of ``q`` (margins, error,
  depth, σ_min, joint margin) are equal on both sides since ``q`` does not jump, while
  ``mode``, ``off`` and ``off_time`` step in one ulp.

Example
-------
>>> import ebvs_hybrid
>>> from ebvs_hybrid.scenario.definition import load_scenario
>>> sc = load_scenario("paper-5.1")
>>> r = ebvs_hybrid.simulate(sc, strategy="hold", engine="sampled")
>>> [(c["name"], round(c["robustness"], 3), c["satisfied"]) for c in check(r, sc)][:2]
[('visible', 23.006, True), ('converges', 0.02, True)]
"""

from __future__ import annotations

import math

import numpy as np

from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.hybrid.automaton import Mode
from ebvs_hybrid.model import geometry as sm
from ebvs_hybrid.scenario.spec_grammar import (
    Spec,
    allowed,
    builtin_specs,
    evaluate_formula,
    rtamt_message,
    scenario_signals,
    scenario_specs,
)

__all__ = ["signals", "dense_times", "robustness", "check", "robustness_columns"]

MODE_CODE = {Mode.ON.value: 0, Mode.OFF_HOLD.value: 1, Mode.OFF_PREDICT.value: 2, Mode.OFF_ODOMETRY.value: 3}


# ------------------------------------------------------------------------ signals
def signals(result, sc) -> tuple[np.ndarray, dict]:
    """``(t, {name: (K,) array})``: the signals (:func:`scenario_signals`) at the run's finite
    samples (see the module docstring)."""
    from ebvs_hybrid.servo.plant import Plant

    t = np.asarray(result.t, dtype=float)
    uv = np.asarray(result.features, dtype=float)
    W, H = result.extra.get("image_size", (sc.camera.width, sc.camera.height))
    with np.errstate(invalid="ignore"):
        margins = np.minimum.reduce([uv[:, 0], W - uv[:, 0], uv[:, 1], H - uv[:, 1]])  # (K, N)
        error = np.max(np.abs(uv - np.asarray(result.s_star)), axis=(1, 2))
    mode = np.array([MODE_CODE[str(m)] for m in result.mode], dtype=float)
    off = (mode != 0).astype(float)
    off_time = np.zeros_like(t)
    start = 0.0
    for k in range(len(t)):
        if off[k]:
            start = t[k] if k == 0 or not off[k - 1] else start
            off_time[k] = t[k] - start
    depth, sigma, joints = _geometry(sc, Plant.from_scenario(sc), np.asarray(result.q, dtype=float), t)
    sig = {f"margin_{i + 1}": margins[:, i] for i in range(margins.shape[1])}
    sig.update(
        margin=margins.min(axis=1),
        error=error,
        mode=mode,
        off=off,
        off_time=off_time,
        depth=depth,
        sigma_min=sigma,
        joint_margin=joints,
        t=t,
    )
    keep = np.all(np.isfinite(np.vstack([sig[n] for n in scenario_signals(sc)])), axis=0)
    return t[keep], {n: v[keep] for n, v in sig.items()}


def _geometry(sc, plant, Q: np.ndarray, t: np.ndarray):
    """``(depth, σ_min, joint margin)`` at every sample (NaN where ``q`` is not finite), all
    samples at once: ``Plant.observe``'s points, ``robot.jacobc``'s camera Jacobian and
    ``robot.limit_margin``, on stacks of the link poses ``wT_i = wT_(i-1) A_i(q_i)``."""
    robot = sc.robot
    K, n = Q.shape
    ok = np.all(np.isfinite(Q), axis=1)
    depth, sigma, joints = (np.full(K, np.nan) for _ in range(3))
    if not ok.any():
        return depth, sigma, joints
    q = Q[ok]
    a, d, _, off = robot.dh.T
    th = q + off
    ct, st = np.cos(th), np.sin(th)
    ca, sa = np.cos(robot.dh[:, 2]), np.sin(robot.dh[:, 2])
    A = np.zeros(th.shape + (4, 4))  # (k, n, 4, 4), as DHRobot.link_poses
    A[..., 0, 0], A[..., 0, 1], A[..., 0, 2], A[..., 0, 3] = ct, -st * ca, st * sa, a * ct
    A[..., 1, 0], A[..., 1, 1], A[..., 1, 2], A[..., 1, 3] = st, ct * ca, -ct * sa, a * st
    A[..., 2, 1], A[..., 2, 2], A[..., 2, 3], A[..., 3, 3] = sa, ca, d, 1.0
    chain = [np.broadcast_to(np.eye(4), (len(q), 4, 4))]
    for i in range(n):
        chain.append(chain[-1] @ A[:, i])
    T = np.stack(chain, axis=1)  # (k, n + 1, 4, 4)
    z, o, on = T[:, :-1, :3, 2], T[:, :-1, :3, 3], T[:, -1, :3, 3]
    J0 = np.concatenate([np.cross(z, on[:, None, :] - o), z], axis=2).transpose(0, 2, 1)  # (k, 6, n)
    Rt = T[:, -1, :3, :3].transpose(0, 2, 1)
    Je = np.concatenate([Rt @ J0[:, :3], Rt @ J0[:, 3:]], axis=1)
    with np.errstate(all="ignore"):
        sigma[ok] = np.linalg.svd(sm.twist_transform(sm.inv(sc.eMc)) @ Je, compute_uv=False)[:, -1]
        wMc = T[:, -1] @ sc.eMc
        wMo = np.stack([plant.target_pose(tk) for tk in t[ok]]) if plant.time_varying else plant.wMo[None]
        P_w = wMo[:, :3, :3] @ plant.P_o + wMo[:, :3, 3:4]  # (k or 1, 3, N)
        Z = np.einsum("kr,krj->kj", wMc[:, :3, 2], P_w - wMc[:, :3, 3:4])  # the camera's z axis · (P - camera centre)
        depth[ok] = np.min(Z, axis=1)
    joints[ok] = np.min(np.minimum(q - robot.qlim[0], robot.qlim[1] - q), axis=1)
    return depth, sigma, joints


def dense_times(t) -> np.ndarray:
    """Strictly increasing times for the dense-time monitor: each time raised to the next
    float above the previous one where it is not already above it (a jump's two samples at
    ``t`` become ``t`` and ``nextafter(t, +inf)``).

    >>> dense_times([0.0, 1.0, 1.0, 1.0, 2.0]).tolist() == [0.0, 1.0, math.nextafter(1.0, 2), math.nextafter(math.nextafter(1.0, 2), 2), 2.0]
    True
    """
    out = np.array(t, dtype=float)
    for k in range(1, len(out)):
        if not out[k] > out[k - 1]:
            out[k] = math.nextafter(out[k - 1], math.inf)
    return out


def _period(result) -> float | None:
    return float(result.frame_period) if result.engine == "sampled" else None


def robustness(spec: Spec, result, sc, sig=None) -> float:
    """rtamt's robustness of ``spec`` on ``result``'s signals (``sig``: :func:`signals`'
    output when the caller has it): discrete time on the sampled engine, dense time on the
    continuous one. NaN when the run has no finite sample."""
    t, values = signals(result, sc) if sig is None else sig
    if len(t) == 0:
        return math.nan
    period = _period(result)
    if period is None:
        t = dense_times(t)
    try:
        return evaluate_formula(spec.formula, t, values, period)
    except Exception as exc:
        raise ModelError("--spec", spec.formula, f"{allowed(tuple(values))} (rtamt: {rtamt_message(exc)})") from None


def check(result, sc, specs=None) -> list[dict]:
    """``[{name, formula, robustness, satisfied}]`` for ``specs`` (default
    :func:`scenario_specs`); ``satisfied`` is ``robustness >= 0``."""
    specs = scenario_specs(sc) if specs is None else specs
    sig = signals(result, sc)
    out = []
    for s in specs:
        rho = robustness(s, result, sc, sig)
        rho += 0.0  # no -0.0
        out.append({"name": s.name, "formula": s.formula, "robustness": rho, "satisfied": bool(rho >= 0)})
    return out


def robustness_columns(result, sc) -> dict:
    """``{robustness_<name>: ρ}`` for the built-in specs (a sweep row's columns)."""
    return {f"robustness_{c['name']}": c["robustness"] for c in check(result, sc, builtin_specs(sc))}
