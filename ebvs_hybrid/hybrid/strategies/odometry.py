"""``odometry``: IBVS on features predicted from the joint readings (beyond the paper).

At entry ``ŵMo = wMe(q_s) eMc VVS(p_s)`` (the target in the world, estimated once at the
last image); while blind ``s = pr(cMw(q) ŵMo oP)`` with the controller's kinematics
(:func:`~ebvs_hybrid.servo.odometry.odometry_points`): closed loop on the kinematics instead
of open loop in time. Its flow is ``Flow.ODOMETRY``, which the compiled kernels have.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ebvs_hybrid.hybrid.modes import Mode
from ebvs_hybrid.hybrid.strategies.base import Flow, StrategyPlugin
from ebvs_hybrid.jit.ops import NUMPY
from ebvs_hybrid.model import geometry as sm
from ebvs_hybrid.servo import odometry
from ebvs_hybrid.servo.vvs import estimate_pose


def controller_cMe(aut) -> tuple:
    """``(R rows, p)`` of ``inv(eMc)`` for the controller's hand-eye model."""
    cMe = sm.inv(aut.eMc_model)
    return cMe[:3, :3].tolist(), cMe[:3, 3].tolist()


@dataclass(frozen=True)
class Odometry(StrategyPlugin):
    def enter(self, aut, d, t, resumed):
        if resumed and d.wMo_est is not None:
            return d.replace(mode=self.off_mode, t_entry=t)
        start = estimate_pose(aut.camera_model, aut.scenario.P_o, d.last_uv, cMo0=aut.cMo_end())
        wMo_est = aut.scenario.robot.fkine(d.last_q) @ aut.eMc_model @ start.cMo
        return d.replace(mode=self.off_mode, wMo_est=wMo_est, t_entry=t)

    def view(self, aut, d, t, obs):
        wP = odometry.world_points(d.wMo_est, aut.scenario.P_o).tolist()
        q = np.asarray(obs.q, dtype=float).tolist()
        P_c = np.array(odometry.odometry_points(NUMPY, aut.scenario.robot.links, controller_cMe(aut), q, wP), float)
        return aut.camera_model.project(P_c), P_c[2]


ODOMETRY = Odometry(
    "odometry",
    Mode.OFF_ODOMETRY,
    "EBVS, odometry prediction",
    "tab:cyan",
    ":",
    predicts=True,
    help="IBVS on features predicted from the joint readings",
    marker="D",
    off_flow=Flow.ODOMETRY,  # its view is servo.odometry's, which the kernels trace
)
