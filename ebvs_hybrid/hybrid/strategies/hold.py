"""``hold``: keep the last velocity while blind (seed §3, Fig. 2).

With ``control.hold_frame = "base"`` the held quantity is the flange twist in the base
frame that the last ON command asked for, ``v_hold = wVc(q_s) v_last``
(:func:`~ebvs_hybrid.model.geometry.flange_twist`, the controller's hand-eye model), so the
flange moves on a straight line at constant velocity; with ``"camera"`` the camera twist
itself is held.
"""

from __future__ import annotations

from dataclasses import dataclass

from ebvs_hybrid.hybrid.modes import Mode
from ebvs_hybrid.hybrid.strategies.base import StrategyPlugin
from ebvs_hybrid.model import geometry as sm
from ebvs_hybrid.servo.control import HoldFrame


@dataclass(frozen=True)
class Hold(StrategyPlugin):
    def enter(self, aut, d, t, resumed):
        if aut.scenario.hold_frame is HoldFrame.BASE:
            # flange_twist at fkine(last_q) eMc, element by element (as the batch computes it for many runs)
            wRc = sm.compose_rotations(aut.scenario.robot.rotations(d.last_q[:, None]), aut.eMc_model[:3, :3])
            return d.replace(
                mode=self.off_mode, t_entry=t, v_hold=sm.flange_twists(wRc, aut.eMc_model, d.v_last[:, None])[:, 0]
            )
        return d.replace(mode=self.off_mode, t_entry=t)


HOLD = Hold(
    "hold",
    Mode.OFF_HOLD,
    "EBVS, hold (seed Fig. 2)",
    "tab:orange",
    help="the last command held while blind",
    marker="o",
)
