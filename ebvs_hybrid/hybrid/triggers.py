"""When to process an image: the trigger rules of event-triggered control, on a frame clock.

The strategies ``periodic``, ``threshold`` and ``self-triggered``
(:mod:`ebvs_hybrid.hybrid.strategies.triggered`) decide *when* the controller looks at an image,
not what it does while blind: at an image it runs IBVS (eq. 1) on the real features, and
between images it holds that command (a zero-order hold of the camera twist, ``OFF_HOLD``).
Images are only available at the frame instants ``t_k = kT``, so every rule answers, at a
frame, "process this one?" (periodic event-triggered control, Heemels, Johansson and Tabuada,
CDC 2012, §IV); ``s_k`` are the features of the last processed image as measured, ``s`` those of
the present frame and ``‖·‖`` the Euclidean norm over the ``2N`` coordinates (pixels).

- :class:`Periodic` (``control.image_every = m``): every ``m``-th frame, ``t_{i+1} = t_i + mT``.
- :class:`Threshold` (``control.sigma = σ``; Tabuada, IEEE TAC 2007, eq. (10), checked at the
  frames): a frame is processed when ``‖s − s_k‖ ≥ σ ‖s − s*‖``.
- :class:`SelfTriggered` (``control.sigma = σ``, ``control.trigger_safety = ρ``; Heemels et al.
  2012, §V): at an image the next one is scheduled from that image alone and nothing is
  watched in between. Under the held twist ``v_k`` the features move at ``ṡ = L(s, Z) cJ(q) q̇``
  with ``q̇`` the rates the joints *perform*; ``r_k`` is the image's rate bound
  (:meth:`SelfTriggered.image_rate`) and ``ρ ≥ 1`` a safety factor for the change of ``L`` (and
  of ``Z``, ``cJ``) along the hold, ``‖s(t) − s_k‖ ≤ ρ r_k (t − t_k)``. Since
  ``‖s − s*‖ ≥ ‖s_k − s*‖ − ‖s − s_k‖``, the threshold rule cannot fire before
  ``τ_k = σ/(1+σ) · ‖s_k − s*‖ / (ρ r_k)``; the next image is the last frame no later than
  ``t_k + τ_k``, and at least the next frame: ``t_{k+1} = t_k + max(1, ⌊τ_k/T⌋) T``.

  **The rate under the arm's limits.** ``r_k = max ‖L̂(s_k, Ẑ_k) u‖`` over the camera twists
  the arm can perform along the hold, as the plant computes them at ``q_k`` (``Plant.actuated``,
  ``Plant.camera_twist``): ``u = v_k`` itself, the twist of the saturated rates
  ``cJ a(cJ⁺ v_k)`` when the command is beyond the speed limits, and, when the joint rate is a
  state (the servo, ``Plant.rate_state``), the twist of the rates in transit ``cJ w_k``. With
  the limits off that is ``‖L̂ v_k‖`` (the ideal arm); with ``saturation = "scale"`` the
  saturated twist is ``v_k / r`` (``r > 1``; up to the damping of ``cJ⁺`` near a singularity),
  so again ``‖L̂ v_k‖``, which also bounds the hold while the ratio changes, and it is not
  computed; with ``"clip"`` the direction changes and ``‖L̂ cJ a(cJ⁺ v_k)‖`` can
  exceed ``‖L̂ v_k‖`` (paper-5.1 at ``λ = 0.5``, commands 2.8× joint 2's limit: the features ran
  up to 1.9–2.2× faster than ``‖L̂ v_k‖``, 2.2–4.0× with a 20 ms servo lag, and at most
  1.04 ``r_k``: tests/test_triggers.py, on both engines' recorded features).
  **Guarantee:** ``r_k ≥ ‖ṡ(t_k⁺)‖``, the features' true speed just after the image, whenever
  ``L̂ = L`` and the believed hand-eye transform is the true one (the arm's first rates are
  ``a(cJ⁺ v_k)``, or ``w_k`` with the servo); with a pure servo lag the rates then run on the
  segment from ``w_k`` to ``a(cJ⁺ v_k)``, whose twists' image rates at ``(s_k, q_k)`` are at most
  the larger end (convexity). Everything else along the hold (``L``, ``Z``, ``cJ`` and the
  clip changing with ``q``; with the acceleration limit the joints reaching their command at
  different times) is what ``ρ`` covers, not a proof.

A :class:`Sampler` is one run's clock of image instants; both engines drive it the same way
(the sampled engine at each frame, the continuous engine by ending a flow segment at each
instant it must check, the way it ends one at the end of a dwell lock).

Example
-------
>>> import numpy as np
>>> s_star = np.zeros((2, 4))
>>> rule = Threshold(0.4)
>>> rule.wants(np.full((2, 4), 10.0), np.full((2, 4), 6.0), s_star)  # |s - s_k| = 4 >= 0.4 |s - s*| = 0.4 * 10
True
>>> SelfTriggered(0.5, 2.0).frames_to_next(e_norm=30.0, rate=100.0, T=0.04)  # 0.05 s: one frame
1
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.model.actuator import Saturation

__all__ = ["TriggerRule", "Periodic", "Threshold", "SelfTriggered", "Sampler", "error_norm"]

_EPS = 1e-9  # relative slack of τ/T against float noise (a τ of exactly n frames gives n)


def error_norm(a: np.ndarray, b: np.ndarray) -> float:
    """``‖a − b‖`` over all ``2N`` coordinates (pixels)."""
    return float(np.linalg.norm(np.asarray(a, dtype=float) - np.asarray(b, dtype=float)))


class TriggerRule:
    """A rule: at a frame ``wants`` says whether to process it, after an image
    ``frames_after_image`` says how many frames on the next check is."""

    def wants(self, s: np.ndarray, s_k: np.ndarray, s_star: np.ndarray) -> bool:
        return True

    def frames_after_image(self, aut, s_k: np.ndarray, Z_k: np.ndarray, v_k: np.ndarray, q_k=None, w_k=None) -> int:
        return 1


@dataclass(frozen=True)
class Periodic(TriggerRule):
    """IBVS on every ``m``-th frame (``m = 1``: ``ibvs``)."""

    m: int

    def __post_init__(self):
        if not isinstance(self.m, int) or self.m < 1:
            raise ModelError("control.image_every", self.m, "an integer >= 1")

    def frames_after_image(self, aut, s_k, Z_k, v_k, q_k=None, w_k=None) -> int:
        return self.m


@dataclass(frozen=True)
class Threshold(TriggerRule):
    """Tabuada's relative rule on the image error, checked at every frame:
    process when ``‖s − s_k‖ ≥ σ ‖s − s*‖`` (``σ = 0``: every frame, ``ibvs``)."""

    sigma: float

    def wants(self, s, s_k, s_star) -> bool:
        return error_norm(s, s_k) >= self.sigma * error_norm(s, s_star)


@dataclass(frozen=True)
class SelfTriggered(TriggerRule):
    """The next image from this one alone: ``τ_k = σ/(1+σ) ‖s_k − s*‖ / (ρ r_k)``, ``r_k`` the
    :meth:`image_rate` (the features' speed just after the image, under the arm's limits)."""

    sigma: float
    safety: float

    def frames_to_next(self, e_norm: float, rate: float, T: float) -> int:
        """``max(1, ⌊τ/T⌋)`` frames for ``‖s_k − s*‖ = e_norm`` and ``r_k = rate``."""
        if rate <= 0 or not math.isfinite(rate):
            return 1 if not math.isfinite(rate) else 1 << 30  # a still camera: nothing can move
        tau = self.sigma / (1.0 + self.sigma) * e_norm / (self.safety * rate)
        return max(1, int(math.floor(tau / T * (1 + _EPS))))

    @staticmethod
    def image_rate(aut, s_k, Z_k, v_k, q_k, w_k=None) -> float:
        """``r_k = max_u ‖L̂(s_k, Ẑ_k) u‖`` over the twists the arm can perform for the held
        ``v_k`` at the joints ``q_k`` (module docstring): ``v_k``, the twist of its saturated
        rates when the limits cut it, that of the servo's rates ``w_k`` (None: no rate state)."""
        plant, v_k = aut.plant, np.asarray(v_k, dtype=float)
        twists = [v_k]
        if plant.qd_max is not None and Saturation(plant.saturation) is Saturation.CLIP:  # scale: v_k / r
            qd_c = plant.commanded_rates(q_k, v_k)
            performed = plant.actuated(qd_c)
            if not np.array_equal(performed, qd_c):  # within the limits: the twist is v_k itself
                twists.append(plant.camera_twist(q_k, performed))
        if w_k is not None and plant.rate_state:
            twists.append(plant.camera_twist(q_k, w_k))
        L = aut.camera_model.interaction_matrix(s_k, Z_k)
        return max(float(np.linalg.norm(L @ u)) for u in twists)

    def frames_after_image(self, aut, s_k, Z_k, v_k, q_k=None, w_k=None) -> int:
        rate = self.image_rate(aut, s_k, Z_k, v_k, q_k, w_k)
        return self.frames_to_next(error_norm(s_k, aut.scenario.s_star), rate, aut.scenario.frame_period)


class Sampler:
    """One run's image clock for a rule: frame indices, so both engines agree exactly.

    ``due(k)``: frame ``k`` is a check instant; ``decide(k, s)``: whether to process it (the
    first frame always is); ``imaged(aut, k, s_k, Z_k, v_k, q_k, w_k)``: an image was processed
    at ``k`` with the arm at ``q_k`` (joint rates ``w_k`` when they are a state), schedule the
    next check; ``skipped(k)``: frame ``k`` was checked and not processed (the
    next frame is the next check). ``images`` lists the processed frames and ``scheduled``
    the check frame each image scheduled (the self-triggered bound's test reads them)."""

    def __init__(self, rule: TriggerRule, s_star: np.ndarray):
        self.rule, self.s_star = rule, np.asarray(s_star, dtype=float)
        self.next_check = 0
        self.s_k: np.ndarray | None = None
        self.images: list[int] = []
        self.scheduled: list[int] = []

    def due(self, k: int) -> bool:
        return k >= self.next_check

    def decide(self, k: int, s: np.ndarray) -> bool:
        return self.s_k is None or self.rule.wants(s, self.s_k, self.s_star)

    def imaged(self, aut, k: int, s_k: np.ndarray, Z_k: np.ndarray, v_k: np.ndarray, q_k=None, w_k=None) -> None:
        self.s_k = np.array(s_k, dtype=float)
        self.images.append(k)
        self.next_check = k + self.rule.frames_after_image(aut, self.s_k, np.asarray(Z_k, dtype=float), v_k, q_k, w_k)
        self.scheduled.append(self.next_check)

    def skipped(self, k: int) -> None:
        self.next_check = k + 1
