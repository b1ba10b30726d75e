"""Features' prediction along a straight-line camera path (seed §4.2, eq. 7–10).

The path goes from ``cMo_s`` (VVS on the last real image) to ``cMo_e`` (VVS on ``s*``):
translation lerp and rotation SLERP of the target's pose in the camera frame, with the
path parameter ``α(τ) = 1 - exp(-τ/β)`` (eq. 9), ``τ`` the time since prediction started.

**Deviation from the seed.** Eq. (7)–(8) put the *end* pose at ``α = 0`` while eq. (9) gives
``α = 0`` at ``τ = 0``, so read literally the prediction would jump to ``s*`` at once. We
implement the text's intent (docs/design.md, *The hybrid automaton*): ``cMo(α) = [SLERP(R_s, R_e; α), t_s + α (t_e - t_s)]``,
the start pose at ``τ = 0`` and the end pose as ``τ → ∞``. The predicted features are
``s(τ) = pr_ξ(cMo(α(τ)) oP)`` (eq. 10).

**The path of the camera** (:class:`PredictionPath`). Interpolating the translation of
``cMo`` (``seed``, eq. 7 as written) moves the camera *centre* on a curve whenever the
rotation changes: the centre in the target frame is ``ᵒp_c = -R(α)ᵀ t(α)``. ``camera-line``
keeps the same rotation ``R(α)`` and moves the centre on the straight chord,
``ᵒp_c(α) = ᵒp_s + α (ᵒp_e - ᵒp_s)``, so ``t(α) = -R(α) ᵒp_c(α)``: the straight trajectory
the seed's §5.2 describes.

Example
-------
>>> import numpy as np
>>> from ebvs_hybrid.model.camera import PinholeCamera
>>> from ebvs_hybrid.model.geometry import transl
>>> cam = PinholeCamera(550, 550, 320, 240, 640, 480)
>>> P_o = np.array([[-0.05, 0.05, 0.05, -0.05], [-0.05, -0.05, 0.05, 0.05], [0, 0, 0, 0.0]])
>>> pred = FeaturePredictor(cam, P_o, transl(0.05, 0, 0.6), transl(0, 0, 0.5), beta=0.4)
>>> bool(np.allclose(pred.pose(0.0), transl(0.05, 0, 0.6)))
True
"""

from __future__ import annotations

from enum import Enum

import numpy as np

from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.jit.ops import NUMPY
from ebvs_hybrid.model import geometry as sm
from ebvs_hybrid.model.camera import PinholeCamera
from ebvs_hybrid.servo import path_params

__all__ = ["FeaturePredictor", "PredictionPath"]


class PredictionPath(str, Enum):
    """The blind-zone path: ``seed`` lerps the translation of ``cMo`` (eq. 7-8 as written);
    ``camera-line`` moves the camera centre on the straight chord in the target frame."""

    SEED = "seed"
    CAMERA_LINE = "camera-line"


class FeaturePredictor:
    """Predicted camera pose and features along the path ``cMo_start → cMo_end``."""

    def __init__(
        self,
        camera: PinholeCamera,
        P_o,
        cMo_start,
        cMo_end,
        beta: float,
        path: PredictionPath | str = PredictionPath.SEED,
    ):
        if not (np.isfinite(beta) and beta > 0):
            raise ModelError("control.beta_s", beta, "a time constant > 0 s")
        self.camera = camera
        self.P_o = np.asarray(P_o, dtype=float)
        self.cMo_start = np.asarray(cMo_start, dtype=float)
        self.cMo_end = np.asarray(cMo_end, dtype=float)
        self.beta = float(beta)
        self.path = PredictionPath(path)
        self._pp: np.ndarray | None = None
        self._pp_list: list | None = None

    @property
    def params(self) -> np.ndarray:
        """The path's 25 parameters (:func:`~ebvs_hybrid.servo.path_params.predictor_params`), on first use."""
        if self._pp is None:
            pp = path_params.predictor_params(self)
            pp.setflags(write=False)
            self._pp = pp
        return self._pp

    def _params_list(self) -> list:
        if self._pp_list is None:
            self._pp_list = self.params.tolist()
        return self._pp_list

    def _path(self, tau):
        pp = self._params_list()
        return path_params.path_pose(NUMPY, pp, self.alpha(tau), self.path is PredictionPath.CAMERA_LINE)

    def alpha(self, tau: float) -> float:
        """Path parameter ``α = 1 - exp(-τ/β)`` (seed eq. 9), 0 at entry, → 1."""
        return -np.expm1(-max(float(tau), 0.0) / self.beta)

    def pose(self, tau: float) -> np.ndarray:
        """Predicted ``cMo`` at time ``τ`` after entry (seed eq. 7–8, start pose at α = 0;
        :func:`~ebvs_hybrid.servo.path_params.path_pose`)."""
        R, t = self._path(tau)
        return sm.se3(np.array(R, dtype=float), np.array(t, dtype=float))

    def chord_deviation_mm(self, samples: int = 201) -> float:
        """The largest distance (mm) of the predicted camera centre from the straight chord
        between the path's start and end centres, over ``α ∈ [0, 1]``."""
        a = np.linspace(0.0, 1.0, samples)
        tau = -self.beta * np.log1p(-np.minimum(a, 1 - 1e-12))
        P = np.array([self.centre(self.pose(x)) for x in tau])
        return sm.chord_distance(P, self.centre(self.cMo_start), self.centre(self.cMo_end)) * 1e3

    @staticmethod
    def centre(cMo: np.ndarray) -> np.ndarray:
        """The camera centre in the target frame, ``ᵒp_c = -cRoᵀ ᶜt_o``."""
        return -cMo[:3, :3].T @ cMo[:3, 3]

    def points(self, tau: float) -> np.ndarray:
        """Predicted camera-frame points ``(3, N)`` (:func:`~ebvs_hybrid.servo.path_params.path_points`)."""
        pp = self._params_list()
        cl = self.path is PredictionPath.CAMERA_LINE
        return np.array(path_params.path_points(NUMPY, pp, self.alpha(tau), self.P_o.tolist(), cl), dtype=float)

    def features(self, tau: float) -> np.ndarray:
        """Predicted image features ``s(τ)`` ``(2, N)`` (seed eq. 10)."""
        return self.camera.project(self.points(tau))
