"""``predict-fov``: ``predict`` on a path planned with CasADi to keep the predicted
features a margin away from the band (:mod:`ebvs_hybrid.servo.fov_prediction`): the plan is
the reset's (IPOPT, once per blind phase), the prediction along it the flow
``Flow.PLANNED_PATH`` (:func:`~ebvs_hybrid.servo.fov_path.planned_path_pose`), which the
compiled kernels have."""

from __future__ import annotations

from dataclasses import dataclass

from ebvs_hybrid.hybrid.modes import Mode
from ebvs_hybrid.hybrid.strategies.base import Flow
from ebvs_hybrid.hybrid.strategies.predict import Predict


@dataclass(frozen=True)
class PredictFov(Predict):
    def predictor(self, aut, cMo_start):
        from ebvs_hybrid.servo.fov_prediction import FovPredictor

        sc = aut.scenario
        pred = FovPredictor(aut.camera_model, sc.P_o, cMo_start, aut.cMo_end(), sc.beta_s, sc.regions)
        aut.plans.append(
            {
                "planned": pred.planned,
                "straight_margin_px": pred.straight_margin_px,
                "planned_margin_px": pred.planned_margin_px,
            }
        )
        return pred


PREDICT_FOV = PredictFov(
    "predict-fov",
    Mode.OFF_PREDICT,
    "EBVS, prediction on a planned path",
    "tab:brown",
    "-.",
    predicts=True,
    help="prediction on a path planned to keep the features in view",
    marker="v",
    off_flow=Flow.PLANNED_PATH,  # its predictor's path is servo.fov_path's, which the kernels trace
)
