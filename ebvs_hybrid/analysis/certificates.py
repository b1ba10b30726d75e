"""Certificates of one run: visibility between frames, a dwell between events, a Lyapunov
function in ON (``ebvs simulate ... --json --certificates``).

Each figure is computed on the recorded run; what it guarantees and what it does not is
spelled out with each function and in docs/analysis.md (*Certificates*).

1. **Visibility between frames.** ``max_pixel_step_px = max_k max_i ‖s_i(t_{k+1}) -
   s_i(t_k)‖∞`` over consecutive frames (the sampled engine's frames; on the continuous arc
   the features resampled at ``t_k = kT`` by linear interpolation). The border distance
   ``d_i = min(u, W-u, v, H-v)`` is 1-Lipschitz in ``‖·‖∞``, so when every step is shorter
   than the band (``band_px``) a feature cannot go from outside the band to outside the
   image between two frames: some frame sees it in the band. The a-priori figure
   ``pixel_step_bound_px = T · max_k max_i ‖L_i(s_k, Z_k) v_k‖∞`` uses the executed twist and
   the true interaction matrix at the samples (first order in T: the rate between samples
   is not bounded). ``visibility_certified`` is true when both are below ``band_px``.
2. **Time between events** (hysteresis ``h > 0``). A guard (band: ``band - d_i``, square:
   ``square/2 - ‖s_i - s_i*‖∞``) changes no faster than ``‖ṡ_i‖∞``, and with hysteresis two
   successive crossings of one guard are ``h`` apart in guard value, so they are at least
   ``inter_event_time_bound_s = h / r`` apart, ``r`` the largest guard rate along the run
   (``max(max_k max_i ‖L_i v_k‖∞, max_pixel_step_px / T)``; on the sampled engine crossings
   are only seen at frames and the per-frame steps bound the guard's change exactly, so
   there the bound is rigorous). It bounds crossings of *one* guard (chattering), not two
   events caused by different features; shown next to the observed
   ``min_same_guard_interval_s`` and ``min_inter_event_time``.
3. **Lyapunov function in ON.** ``V = ‖s - s*‖²`` (px²). Along an ON flow
   ``V̇ = 2 eᵀ L v`` (``v`` the executed twist, :func:`executed_twist`) and, with the commanded
   ``v_c = -k L̂⁺ e`` executed as ``v = E v_c`` (``E`` = :func:`arm_map`, the identity for a true
   hand-eye), ``V̇ = -2k eᵀ sym(L E L̂⁺) e ≤ -2k λ_min V``: ``lyapunov_min_eig`` is the smallest
   eigenvalue of ``sym(M) = (M + Mᵀ)/2``, ``M = L E L̂⁺``, along the run's ON samples (``L``
   the true interaction matrix, ``L̂⁺`` the controller's own, with its model errors). With N ≥ 4 points ``M`` is 2N×2N of rank 6, so
   ``λ_min ≤ 0`` (= 0 when ``L̂ = L``: a projector): the eigenvalue alone never proves
   decrease, hence ``lyapunov_on_decreasing``, checked on the run: ``V̇ ≤ 0`` at every ON
   sample and ``V`` not increasing between consecutive samples of one ON
   flow. ``lyapunov_off_growth_px2`` is the total growth ``Σ max(0, V(end) - V(start))``
   over the OFF spans (what the blind phases cost).
"""

from __future__ import annotations

import math

import numpy as np

from ebvs_hybrid.hybrid.automaton import Automaton, Mode
from ebvs_hybrid.hybrid.metrics import off_spans

__all__ = ["certificates", "pixel_steps", "pixel_rates", "lyapunov", "executed_twist", "arm_map"]

_REL = 1e-12  # relative slack of "not increasing" (rounding of V)


def _frames(result) -> tuple[np.ndarray, np.ndarray]:
    """``(t_k, s(t_k))`` at the frames: the sampled engine's samples, or the continuous
    arc resampled at ``kT`` (the post-jump sample at a jump; features do not jump)."""
    t = np.asarray(result.t, dtype=float)
    uv = np.asarray(result.features, dtype=float)
    ok = np.all(np.isfinite(uv.reshape(len(t), -1)), axis=1)
    t, uv = t[ok], uv[ok]
    if result.engine == "sampled" or len(t) < 2:
        return t, uv
    keep = np.append(t[1:] > t[:-1], True)  # the last sample of each time
    t, uv = t[keep], uv[keep]
    T = float(result.frame_period)
    tk = np.arange(0.0, t[-1] + 1e-12, T)
    flat = uv.reshape(len(t), -1)
    res = np.column_stack([np.interp(tk, t, flat[:, c]) for c in range(flat.shape[1])])
    return tk, res.reshape((len(tk),) + uv.shape[1:])


def pixel_steps(result) -> tuple[float, float | None]:
    """``(max_k max_i ‖s_i(t_{k+1}) - s_i(t_k)‖∞, t_k of that step)`` over the frames
    (0 and None for a run of one frame)."""
    t, uv = _frames(result)
    if len(t) < 2:
        return 0.0, None
    step = np.max(np.abs(np.diff(uv, axis=0)), axis=(1, 2))
    k = int(np.argmax(step))
    return float(step[k]), float(t[k])


def arm_map(plant, sc, q) -> np.ndarray:
    """``E(q) = cJ(q) dls(cĴ(q))`` (6×6): commanded camera twist → executed one (``cJ`` with
    the true hand-eye, ``cĴ`` with the one the robot's controller believes; ``E = I`` for a
    true hand-eye away from the damping zone)."""
    from ebvs_hybrid.model.robot import dls_inverse

    eMc_model = sc.eMc if plant.eMc_model is None else plant.eMc_model
    return sc.robot.jacobc(q, sc.eMc) @ dls_inverse(sc.robot.jacobc(q, eMc_model))


def executed_twist(plant, sc, q, v) -> np.ndarray:
    """The camera twist the arm really gives for the command ``v``: ``cJ(q) q̇`` with the
    true hand-eye ``eMc`` and ``q̇`` from the robot's controller (damped least squares, the
    hand-eye model it believes), so damping and hand-eye errors are accounted for."""
    return sc.robot.jacobc(q, sc.eMc) @ plant.joint_rates(q, v)


def pixel_rates(result, sc) -> np.ndarray:
    """(K,) ``max_i ‖L_i(s_k, Z_k) v_k‖∞`` (px/s) at each sample with a finite twist: the
    features' fastest coordinate rate (true ``L`` and depths, ``v_k`` the executed twist)."""
    from ebvs_hybrid.servo.plant import Plant

    plant = Plant.from_scenario(sc)
    out = np.full(len(result.t), np.nan)
    for k, (q, v) in enumerate(zip(np.asarray(result.q), np.asarray(result.twist))):
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            continue
        obs = plant.observe(q, float(result.t[k]))
        v_exec = executed_twist(plant, sc, q, v)
        out[k] = float(np.max(np.abs(sc.camera.interaction_matrix(obs.uv, obs.Z) @ v_exec)))
    return out


def _same_guard_interval(crossings) -> float | None:
    """The shortest time between two successive crossings of one guard (feature, region)."""
    last: dict[tuple[int, int], float] = {}
    best = math.inf
    for c in crossings:
        key = (c.feature, c.region)
        if key in last:
            best = min(best, c.t - last[key])
        last[key] = c.t
    return None if best == math.inf else float(best)


def lyapunov(result, sc) -> dict:
    """The Lyapunov figures of the module docstring (item 3)."""
    from ebvs_hybrid.servo.plant import Plant

    aut = Automaton(sc, result.strategy)
    plant = Plant.from_scenario(sc)
    t, j = np.asarray(result.t, dtype=float), np.asarray(result.j)
    e = (np.asarray(result.features, dtype=float) - np.asarray(result.s_star)).transpose(0, 2, 1).reshape(len(t), -1)
    V = np.sum(e * e, axis=1)
    on = np.asarray(result.mode) == Mode.ON.value
    min_eig, max_rate, decreasing = math.inf, -math.inf, True
    for k in np.flatnonzero(on).tolist():
        q, v = np.asarray(result.q[k]), np.asarray(result.twist[k])
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            continue
        obs = plant.observe(q, float(t[k]))
        L = sc.camera.interaction_matrix(obs.uv, obs.Z)
        M = L @ arm_map(plant, sc, q) @ aut.law.L_hat_pinv(*aut.measured_view(obs))
        min_eig = min(min_eig, float(np.linalg.eigvalsh(0.5 * (M + M.T))[0]))
        rate = float(2.0 * e[k] @ (L @ executed_twist(plant, sc, q, v)))
        max_rate = max(max_rate, rate)
        decreasing &= bool(rate <= _REL * max(V[k], 1.0))
    for k in range(len(t) - 1):  # consecutive samples of one ON flow
        if on[k] and on[k + 1] and j[k] == j[k + 1] and t[k + 1] > t[k] and np.isfinite(V[k + 1]):
            decreasing &= bool(V[k + 1] <= V[k] * (1 + _REL))
    growth = []
    for t0, t1, _ in off_spans(t, np.asarray(result.mode)):
        idx = np.flatnonzero((t >= t0) & (t <= t1))
        growth.append(max(0.0, float(V[idx[-1]] - V[idx[0]])))
    return {
        "lyapunov_on_decreasing": bool(decreasing),
        "lyapunov_min_eig": None if min_eig == math.inf else min_eig,
        "lyapunov_max_on_rate_px2_per_s": None if max_rate == -math.inf else max_rate,
        "lyapunov_off_growth_px2": float(sum(growth)),
        "lyapunov_off_spans": len(growth),
    }


def certificates(result, sc) -> dict:
    """All three certificates of ``result`` (a run of scenario ``sc``), as one dict."""
    T = float(result.frame_period)
    step, at = pixel_steps(result)
    rates = pixel_rates(result, sc)
    model_rate = float(np.nanmax(rates)) if np.isfinite(rates).any() else 0.0
    bound_step = T * model_rate
    h = float(sc.hysteresis_px)
    guard_rate = max(model_rate, step / T)
    out = {
        "band_px": float(sc.band_px),
        "max_pixel_step_px": step,
        "max_pixel_step_at_s": at,
        "pixel_step_bound_px": bound_step,
        "visibility_certified": bool(step < sc.band_px and bound_step < sc.band_px),
        "hysteresis_px": h,
        "max_guard_rate_px_per_s": guard_rate,
        "inter_event_time_bound_s": (h / guard_rate if guard_rate > 0 else math.inf) if h > 0 else None,
        "min_same_guard_interval_s": _same_guard_interval(result.crossings),
        "min_inter_event_time": result.metrics["min_inter_event_time"],
    }
    bound, seen = out["inter_event_time_bound_s"], out["min_same_guard_interval_s"]
    out["inter_event_certified"] = bool(bound is not None and (seen is None or seen >= bound))
    out.update(lyapunov(result, sc))
    return out
