"""``odometry``: IBVS on features predicted from the joint readings (beyond the paper).

At entry ``ŵMo = wMe(q_s) eMc VVS(p_s)`` (the target in the world, estimated once at the
last image); while blind ``s = pr(inv(wMe(q) eMc) ŵMo oP)``: closed loop on the kinematics
instead of open loop in time.
"""

from __future__ import annotations

from dataclasses import dataclass

from ebvs_hybrid.hybrid.modes import Mode
from ebvs_hybrid.hybrid.strategies.base import StrategyPlugin
from ebvs_hybrid.model import geometry as sm
from ebvs_hybrid.servo.vvs import estimate_pose


@dataclass(frozen=True)
class Odometry(StrategyPlugin):
    def enter(self, aut, d, t, resumed):
        if resumed and d.wMo_est is not None:
            return d.replace(mode=self.off_mode, t_entry=t)
        start = estimate_pose(aut.camera_model, aut.scenario.P_o, d.last_uv, cMo0=aut.cMo_end())
        wMo_est = aut.scenario.robot.fkine(d.last_q) @ aut.eMc_model @ start.cMo
        return d.replace(mode=self.off_mode, wMo_est=wMo_est, t_entry=t)

    def view(self, aut, d, t, obs):
        cMw = sm.inv(aut.scenario.robot.fkine(obs.q) @ aut.eMc_model)
        P_c = sm.transform_points(cMw @ d.wMo_est, aut.scenario.P_o)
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
)
