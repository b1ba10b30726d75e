"""The plant: the PA-10 carrying the camera at ``eMc``, looking at a static target ``wMo``.

It gives what the true camera sees, ``cMo(q) = inv(wMe(q) eMc) wMo`` and the features
``s = pr_ξ(cMo oP)`` (DESIGN.md §2), and turns a commanded camera twist into joint rates.

Example
-------
>>> from ebvs_hybrid.scenario import load_scenario
>>> sc = load_scenario("paper-5.1")
>>> plant = Plant.from_scenario(sc)
>>> obs = plant.observe(sc.q_star)
>>> bool(abs(obs.uv - sc.s_star).max() < 1e-9)
True
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import geometry as sm
from .camera import PinholeCamera
from .robot import DHRobot

__all__ = ["Plant", "Observation"]


@dataclass(frozen=True)
class Observation:
    """What the camera sees at one instant: ``cMo``, camera-frame points ``P_c`` (3, N),
    pixels ``uv`` (2, N) and depths ``Z`` (N,)."""

    cMo: np.ndarray
    P_c: np.ndarray
    uv: np.ndarray

    @property
    def Z(self) -> np.ndarray:
        return self.P_c[2]


@dataclass(frozen=True)
class Plant:
    robot: DHRobot
    camera: PinholeCamera
    eMc: np.ndarray
    wMo: np.ndarray
    P_o: np.ndarray

    @classmethod
    def from_scenario(cls, sc) -> "Plant":
        return cls(sc.robot, sc.camera, sc.eMc, sc.wMo, sc.P_o)

    def wMc(self, q) -> np.ndarray:
        """Camera pose in the world, ``wMe(q) eMc``."""
        return self.robot.fkine(q) @ self.eMc

    def observe(self, q) -> Observation:
        cMo = sm.inv(self.wMc(q)) @ self.wMo
        P_c = sm.transform_points(cMo, self.P_o)
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = self.camera.project(P_c)
        return Observation(cMo=cMo, P_c=P_c, uv=uv)

    def joint_rates(self, q, v_c) -> np.ndarray:
        """``q̇ = cJ(q)⁺ v_c``: the robot's resolved-rate controller (camera twist in the
        camera frame)."""
        return self.robot.joint_rates(q, v_c, self.eMc)
