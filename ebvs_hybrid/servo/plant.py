"""The plant: the PA-10 carrying the camera at ``eMc``, looking at a static target ``wMo``.

It gives what the true camera sees, ``cMo(q) = inv(wMe(q) eMc) wMo`` and the features
``s = pr_ξ(cMo oP)`` (docs/design.md, *Conventions*), and turns a commanded camera twist into joint rates.

Example
-------
>>> from ebvs_hybrid.scenario.definition import load_scenario
>>> sc = load_scenario("paper-5.1")
>>> plant = Plant.from_scenario(sc)
>>> obs = plant.observe(sc.q_star)
>>> bool(abs(obs.uv - sc.s_star).max() < 1e-9)
True
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ebvs_hybrid.jit.ops import NUMPY
from ebvs_hybrid.model import actuator
from ebvs_hybrid.model import geometry as sm
from ebvs_hybrid.model.actuator import Saturation
from ebvs_hybrid.model.camera import PinholeCamera
from ebvs_hybrid.model.robot import DHRobot

__all__ = ["Plant", "Observation"]


@dataclass(frozen=True)
class Observation:
    """What the camera sees at one instant ``t`` with the arm at ``q``: ``cMo``, camera-frame
    points ``P_c`` (3, N), pixels ``uv`` (2, N) and depths ``Z`` (N,)."""

    cMo: np.ndarray
    P_c: np.ndarray
    uv: np.ndarray
    q: np.ndarray | None = None
    t: float = 0.0

    @property
    def Z(self) -> np.ndarray:
        return self.P_c[2]


@dataclass(frozen=True)
class Plant:
    """The true robot, camera and target. ``eMc_model`` is the hand-eye transform the
    robot's own controller believes (default: the true one); ``motion``, when given, moves
    the target: ``motion.wMo(t)`` replaces the static ``wMo``."""

    robot: DHRobot
    camera: PinholeCamera
    eMc: np.ndarray
    wMo: np.ndarray
    P_o: np.ndarray
    eMc_model: np.ndarray | None = None
    motion: Any = None  # a TargetMotion (model/moving_target.py) or None
    qd_max: tuple | None = None  # the joints' speed limits (rad/s) when the actuators saturate, else None
    saturation: Saturation = Saturation.SCALE
    lag_s: float = 0.0  # the joint-velocity servo's lag τ (s); 0: none
    qdd_max: tuple | None = None  # the joints' acceleration limits (rad/s²) when they are applied, else None

    @classmethod
    def from_scenario(cls, sc) -> Plant:
        qd_max = tuple(sc.robot.qd_max.tolist()) if sc.limits else None
        qdd_max = tuple(sc.robot.qdd_max.tolist()) if sc.acceleration else None
        return cls(
            sc.robot,
            sc.camera,
            sc.eMc,
            sc.wMo,
            sc.P_o,
            sc.uncertainty.eMc_model(sc.eMc),
            sc.target_motion,
            qd_max,
            sc.saturation,
            sc.lag_s,
            qdd_max,
        )

    @property
    def rate_state(self) -> bool:
        """Whether the joint rate ``w`` is a state of the arm (a servo lag or the acceleration
        limit on: :func:`~ebvs_hybrid.model.actuator.servo_step`), rather than the saturated
        command itself. The state starts at 0 (the arm at rest) and a jump keeps it."""
        return self.lag_s > 0.0 or self.qdd_max is not None

    @property
    def time_varying(self) -> bool:
        return self.motion is not None

    def target_pose(self, t: float = 0.0) -> np.ndarray:
        """``wMo`` at time ``t``."""
        return self.wMo if self.motion is None else self.motion.wMo(t)

    def cMw(self, q, eMc: np.ndarray | None = None) -> np.ndarray:
        """The base in the camera frame, ``inv(wMe(q) eMc)`` (the camera chain of
        :func:`~ebvs_hybrid.model.robot.camera_chain`; ``eMc`` default the true one)."""
        return self.robot.camera_chain(q, self.eMc if eMc is None else eMc)[0]

    def wMc(self, q) -> np.ndarray:
        """Camera pose in the world, ``wMe(q) eMc``."""
        return sm.inv(self.cMw(q))

    def observe(self, q, t: float = 0.0) -> Observation:
        cMo = self.cMw(q) @ self.target_pose(t)
        P_c = sm.transform_points(cMo, self.P_o)
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = self.camera.project(P_c)
        return Observation(cMo=cMo, P_c=P_c, uv=uv, q=np.asarray(q, dtype=float), t=float(t))

    def commanded_rates(self, q, v_c) -> np.ndarray:
        """``q̇_c = cJ(q)⁺ v_c``: the robot's resolved-rate controller (camera twist in the
        camera frame), with the hand-eye transform it believes, before any saturation."""
        return self.robot.joint_rates(q, v_c, self.eMc if self.eMc_model is None else self.eMc_model)

    def joint_rates(self, q, v_c) -> np.ndarray:
        """The joint rates the arm performs for the camera twist ``v_c``: :meth:`commanded_rates`,
        saturated at ``qd_max`` when the actuators have limits (:func:`~ebvs_hybrid.model.actuator.saturate`)."""
        return self.actuated(self.commanded_rates(q, v_c))

    def actuated(self, qd_c) -> np.ndarray:
        """The rates the joints perform for the command ``qd_c``: itself for the ideal arm,
        saturated at ``qd_max`` when the actuators have limits (:func:`~ebvs_hybrid.model.actuator.saturate`)."""
        if self.qd_max is None:
            return qd_c
        return np.array(actuator.saturate(NUMPY, list(qd_c), self.qd_max, self.saturation))

    def camera_twist(self, q, qd) -> np.ndarray:
        """``v_c = cJ(q) q̇``: the camera twist (camera frame) of the joint rates ``qd``, with the
        hand-eye transform the robot's controller believes (that of :meth:`commanded_rates`)."""
        return self.robot.jacobc(q, self.eMc if self.eMc_model is None else self.eMc_model) @ np.asarray(
            qd, dtype=float
        )

    def servo_step(self, w, qd_c, h: float):
        """``(w(h), Δq)`` (numpy, one a joint or ``(n, A)`` columns): the servo's rates after
        ``h`` s of the held command ``qd_c`` (:meth:`actuated` first) from the rates ``w``, and
        the joints' motion over it (:func:`~ebvs_hybrid.model.actuator.servo_step`)."""
        c = self.actuated(qd_c)
        w_h, dq = actuator.servo_step(NUMPY, list(w), list(c), h, self.lag_s, self.qdd_max)
        return np.array(w_h, dtype=float), np.array(dq, dtype=float)

    def servo_rate(self, w, qd_c) -> np.ndarray:
        """``ẇ`` for the rates ``w`` under the command ``qd_c`` (:func:`~ebvs_hybrid.model.actuator.servo_rate`;
        ``lag_s > 0``): the continuous engine's flow of the rate state."""
        return np.array(actuator.servo_rate(NUMPY, list(w), list(self.actuated(qd_c)), self.lag_s, self.qdd_max))

    def command_ratio(self, qd_c) -> float:
        """``maxᵢ |q̇_c,i| / q̇_max,i`` of the command ``qd_c`` (above 1: beyond the robot's speed
        limits, and saturated when they are on); NaN for a robot without ``qd_max``."""
        if self.robot.qd_max is None:
            return float("nan")
        return float(actuator.rate_ratio(NUMPY, list(qd_c), tuple(self.robot.qd_max.tolist())))

    def rate_ratio(self, q, v_c) -> float:
        """:meth:`command_ratio` of the command for the camera twist ``v_c``."""
        return self.command_ratio(self.commanded_rates(q, v_c))
