"""``odometry``: IBVS on features predicted from the joint readings (beyond the paper).

At entry ``ŵMo = wMe(q_s) eMc VVS(p_s)`` (the target in the world, estimated once at the
last image); while blind ``s = pr(cMw(q) ŵMo oP)`` with the controller's kinematics
(:func:`~ebvs_hybrid.servo.odometry.odometry_points`): closed loop on the kinematics instead
of open loop in time. Its flow is ``Flow.ODOMETRY``, which the compiled kernels have.
"""

from __future__ import annotations

from dataclasses import dataclass

from ebvs_hybrid.hybrid.modes import Mode
from ebvs_hybrid.hybrid.strategies.base import Flow, StrategyPlugin
from ebvs_hybrid.hybrid.wake import ego_features, target_estimate


@dataclass(frozen=True)
class Odometry(StrategyPlugin):
    def enter(self, aut, d, t, resumed):
        if resumed and d.wMo_est is not None:
            return d.replace(mode=self.off_mode, t_entry=t)
        return d.replace(mode=self.off_mode, wMo_est=target_estimate(aut, d.last_uv, d.last_q), t_entry=t)

    def view(self, aut, d, t, obs):
        return ego_features(aut, d.wMo_est, obs.q)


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
