"""The record of one run: a hybrid arc over hybrid time ``(t, j)`` (HyEQ's convention).

At a jump the arc holds two samples with the same ``t``: the one before (``j``) and the one
after (``j + 1``). Arrays have a leading sample axis ``K``.

Example
-------
>>> import ebvs_hybrid
>>> r = ebvs_hybrid.simulate("paper-5.2", strategy="predict", engine="sampled")
>>> r.outcome, r.q.shape[1]
('converged', 7)
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ebvs_hybrid.hybrid.metrics import chord_deviations_mm, compute_metrics
from ebvs_hybrid.hybrid.regions import Crossing
from ebvs_hybrid.hybrid.strategies import predicting_modes

__all__ = ["SimulationResult"]


@dataclass
class SimulationResult:
    scenario: str
    strategy: str
    engine: str
    t: np.ndarray  # (K,) s
    j: np.ndarray  # (K,) jump counter
    q: np.ndarray  # (K, n) rad
    features: np.ndarray  # (K, 2, N) true image features, px
    twist: np.ndarray  # (K, 6) commanded camera twist [v; ω], camera frame, m/s and rad/s
    mode: np.ndarray  # (K,) mode names
    crossings: list[Crossing]
    outcome: str
    t_final: float
    frame_period: float
    images_processed: int
    frames: int
    s_star: np.ndarray  # (2, N)
    tolerance_px: float
    controller_features: np.ndarray | None = None  # (K, 2, N) what the law used (NaN in OFF_HOLD)
    rate_ratio: np.ndarray | None = (
        None  # (K,) the command's max |q̇_c,i|/q̇max,i as the engine computed it; None: from q and twist
    )
    extra: dict = field(default_factory=dict)

    @classmethod
    def of_run(cls, aut, engine: str, *, crossings, outcome, t_final, images_processed, frames, **arrays):
        """A result of one run of automaton ``aut`` on ``engine``: the arrays (``t, j, q,
        features, twist, mode, controller_features``) and the run's end; everything the
        scenario fixes (name, frame period, ``s*``, tolerance, image size) and the
        automaton's diagnostics are filled in here."""
        sc = aut.scenario
        res = cls(
            scenario=sc.name,
            strategy=aut.strategy.value,
            engine=engine,
            crossings=crossings,
            outcome=outcome.value if hasattr(outcome, "value") else str(outcome),
            t_final=float(t_final),
            frame_period=sc.frame_period,
            images_processed=images_processed,
            frames=frames,
            s_star=sc.s_star,
            tolerance_px=sc.tolerance_px,
            **arrays,
        )
        res.extra["image_size"] = (sc.camera.width, sc.camera.height)
        res.extra["camera_pose"] = aut.plant.wMc  # wMc(q), for the blind-path diagnostics (on demand)
        res.extra["plant"] = aut.plant  # for the end-effector velocity (on demand)
        res.extra["diagnostics"] = aut.diagnostics  # computed on first use (the path figures cost milliseconds)
        return res

    @property
    def events(self) -> list[Crossing]:
        """The crossings that flipped "some feature is in ON" (the seed's events)."""
        return [c for c in self.crossings if c.event]

    @property
    def diagnostics(self) -> dict:
        """Figures beyond the metrics: the prediction error (max ``‖s_ctrl - s‖∞`` over the
        samples where the law ran on predicted features, px), the real camera path's largest
        distance from its chord in each OFF span (``chord_deviation_mm``, and its maximum
        ``max_chord_deviation_mm``; world frame) and whatever the engine or the predictor
        added (``extra["diagnostics"]``)."""
        diag = self.extra.get("diagnostics", {})
        if callable(diag):
            diag = self.extra["diagnostics"] = diag()
        out = dict(diag)
        err = None
        if self.controller_features is not None:
            pred = np.isin(self.mode, predicting_modes())
            if pred.any():
                diff = np.abs(self.controller_features[pred] - self.features[pred])
                err = float(np.nanmax(diff)) if np.isfinite(diff).any() else None
        out["prediction_error_px"] = err
        wMc = self.extra.get("camera_pose")
        if wMc is not None and len(self.t):
            finite = np.all(np.isfinite(self.q), axis=1)
            centres = np.array([wMc(q)[:3, 3] if ok else np.full(3, np.nan) for q, ok in zip(self.q, finite)])
            dev = chord_deviations_mm(self.t, self.mode, centres)
            out["chord_deviation_mm"] = dev
            out["max_chord_deviation_mm"] = max(dev) if dev else None
        return out

    def flange_twist(self) -> np.ndarray:
        """(K, 6) the end-effector (flange) twist ``[v; ω]`` in the robot base frame at each
        sample, the velocity the seed's Fig. 8-9 plot: ``J0(q) q̇`` with ``q̇ = cJ(q)⁺ v_c``
        the robot's response to the commanded camera twist (NaN where the command is)."""
        plant = self.extra.get("plant")
        out = np.full((len(self.t), 6), np.nan)
        if plant is None:
            return out
        state = self.extra.get("joint_rate")  # the servo's rate state w, when the arm has one
        for k, (q, v) in enumerate(zip(self.q, self.twist)):
            if np.all(np.isfinite(q)) and np.all(np.isfinite(v)):
                out[k] = plant.robot.jacob0(q) @ (plant.joint_rates(q, v) if state is None else state[k])
        return out

    def joint_rates(self) -> tuple[np.ndarray, np.ndarray]:
        """``(commanded, performed)``, each (K, n) rad/s: the rate controller's command
        ``q̇_c = cJ(q)⁺ v_c`` for the commanded twist at each sample, and the rates the joints
        perform, ``q̇_c`` saturated at the robot's speed limits when the scenario's are on
        (``Plant.actuated``; the same as the command for the ideal arm), or with a servo lag
        or the acceleration limit the rate state ``w`` itself (``extra["joint_rate"]``,
        :func:`~ebvs_hybrid.model.actuator.servo_step`). NaN where the state or the command is."""
        plant = self.extra.get("plant")
        n = self.q.shape[1] if self.q.ndim == 2 else 0
        cmd, done = np.full((len(self.t), n), np.nan), np.full((len(self.t), n), np.nan)
        if plant is None:
            return cmd, done
        state = self.extra.get("joint_rate")  # the servo's rate state w, when the arm has one
        for k, (q, v) in enumerate(zip(self.q, self.twist)):
            if np.all(np.isfinite(q)) and np.all(np.isfinite(v)):
                cmd[k] = plant.commanded_rates(q, v)
                done[k] = plant.actuated(cmd[k]) if state is None else state[k]
        return cmd, done

    @property
    def converged(self) -> bool:
        return self.outcome == "converged"

    @property
    def metrics(self) -> dict:
        if "metrics" not in self.extra:
            self.extra["metrics"] = compute_metrics(self)
        return self.extra["metrics"]
