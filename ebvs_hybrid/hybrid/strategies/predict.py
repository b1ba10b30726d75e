"""``predict``: IBVS on features predicted along a straight camera path (seed §4, Fig. 5).

At entry: ``cMo_s = VVS(p_s)`` on the last real features (eq. 2-5), the path to
``cMo_e = VVS(s*)`` (eq. 7-8) with ``α(τ) = 1 - exp(-τ/β)`` (eq. 9), ``τ`` from the time of
the last image; the law runs on ``s(τ) = pr(cMo(α(τ)) oP)`` (eq. 10): the flow
``Flow.STRAIGHT_PATH``, which the compiled kernels have (a subclass with its own
``predictor``, such as ``predict-fov``, flows on its own view).
"""

from __future__ import annotations

from dataclasses import dataclass

from ebvs_hybrid.hybrid.modes import Mode
from ebvs_hybrid.hybrid.strategies.base import Flow, StrategyPlugin
from ebvs_hybrid.servo.vvs import estimate_pose


@dataclass(frozen=True)
class Predict(StrategyPlugin):
    def predictor(self, aut, cMo_start):
        """The blind-zone predictor from ``cMo_start`` to the goal."""
        return aut.straight_predictor(cMo_start)

    def enter(self, aut, d, t, resumed):
        if resumed and d.predictor is not None:
            return d.replace(mode=self.off_mode, t_entry=t)
        start = estimate_pose(aut.camera_model, aut.scenario.P_o, d.last_uv, cMo0=aut.cMo_end())
        # The path starts at the last image's pose, so τ counts from when it was taken.
        return d.replace(mode=self.off_mode, predictor=self.predictor(aut, start.cMo), pred_t0=d.last_t, t_entry=t)

    def view(self, aut, d, t, obs):
        P_c = d.predictor.points(t - d.pred_t0)
        return aut.camera_model.project(P_c), P_c[2]


PREDICT = Predict(
    "predict",
    Mode.OFF_PREDICT,
    "EBVS, prediction (seed Fig. 5)",
    "tab:purple",
    predicts=True,
    help="IBVS on features predicted along a straight path (VVS)",
    marker="^",
    off_flow=Flow.STRAIGHT_PATH,  # its view is the predictor of Automaton.straight_predictor
)
