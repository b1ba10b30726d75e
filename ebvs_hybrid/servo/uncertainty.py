"""What the controller believes, against what is: pixel noise and calibration errors.

The plant always moves and images with the true camera and hand-eye transform. The
controller works with its own model of them (the paper assumes a perfect one; here each
assumption can be broken on purpose):

- ``pixel_noise_px``: the features extracted from each processed image carry i.i.d.
  Gaussian noise of this standard deviation, one draw per frame (frame ``k = ⌊t/T⌋``, seeded
  by ``noise_seed``), so both engines see the same noise. The event generator watches the
  true image (the emulated event camera).
- ``focal_error``: the controller's intrinsics are ``fx(1 + δ)``, ``fy(1 + δ)`` (used in
  ``L̂``, VVS and the predicted projection).
- ``emc_translation_error_m`` / ``emc_rpy_error_deg``: the controller's hand-eye estimate is
  ``eMc · transl(δt) · rpy(δr)`` (used to map camera twists to joint rates and by odometry).
- ``depth_error``: the controller's depth estimate in ``L̂`` is ``Z (1 + δ_Z)``.

Example
-------
>>> u = Uncertainty(pixel_noise_px=0.5)
>>> u.is_nominal
False
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.model import geometry as sm
from ebvs_hybrid.model.camera import PinholeCamera

__all__ = ["Uncertainty", "FrameNoise", "depth_estimate", "measured_features"]


def depth_estimate(ops, Z, depth_scale):
    """The controller's depths in ``L̂``: ``Ẑ = Z (1 + δ_Z)`` (``depth_scale = 1 + δ_Z``), the one
    definition of every engine (an array for the reference, a list of scalars for the
    kernels, which fold a scale of 1 away).

    >>> depth_estimate(None, [0.5, 1.0], 1.25)
    [0.625, 1.25]
    """
    if isinstance(Z, np.ndarray):
        return Z * depth_scale
    return list(Z) if depth_scale == 1.0 else [z * depth_scale for z in Z]


def measured_features(ops, s, noise):
    """The features the controller extracts from the true image ``s``: ``s + n`` with ``n``
    this frame's pixel noise (:class:`FrameNoise`), ``s`` itself when ``noise`` is None.

    >>> measured_features(None, [1.0, 2.0], [0.5, -0.5])
    [1.5, 1.5]
    """
    if noise is None:
        return s
    if isinstance(s, np.ndarray):
        return s + noise
    return [a + b for a, b in zip(s, noise)]


@dataclass(frozen=True)
class Uncertainty:
    pixel_noise_px: float = 0.0
    noise_seed: int = 0
    focal_error: float = 0.0
    depth_error: float = 0.0
    emc_translation_error_m: tuple = (0.0, 0.0, 0.0)
    emc_rpy_error_deg: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self):
        checks = [
            (
                "uncertainty.pixel_noise_px",
                self.pixel_noise_px,
                lambda x: 0 <= x <= 50,
                "a standard deviation in [0, 50] px",
            ),
            ("uncertainty.focal_error", self.focal_error, lambda x: -0.5 < x < 0.5, "a relative error in (-0.5, 0.5)"),
            ("uncertainty.depth_error", self.depth_error, lambda x: -0.9 < x < 9, "a relative error in (-0.9, 9)"),
        ]
        for name, val, ok, allowed in checks:
            # a real number first (a string, None or an int beyond the float range is no value)
            real = isinstance(val, (int, float, np.integer, np.floating)) and not isinstance(val, (bool, np.bool_))
            try:
                x = float(val) if real else float("nan")
            except OverflowError:
                x = float("nan")
            if not (np.isfinite(x) and ok(x)):
                raise ModelError(name, val, allowed)
        if (
            isinstance(self.noise_seed, bool)
            or not isinstance(self.noise_seed, (int, np.integer))
            or self.noise_seed < 0
        ):
            raise ModelError("uncertainty.noise_seed", self.noise_seed, "an integer >= 0")
        for name, val, lim in (
            ("emc_translation_error_m", self.emc_translation_error_m, 0.5),
            ("emc_rpy_error_deg", self.emc_rpy_error_deg, 45.0),
        ):
            try:
                arr = np.asarray(val, dtype=float) if np.size(val) == 3 else None
            except (TypeError, ValueError, OverflowError):
                arr = None
            if arr is not None and arr.shape != (3,):
                arr = None
            if arr is None or not np.all(np.isfinite(arr)) or np.any(np.abs(arr) > lim):
                raise ModelError(f"uncertainty.{name}", val, f"3 numbers of magnitude at most {lim:g}")
            object.__setattr__(self, name, tuple(float(x) for x in arr))

    @property
    def is_nominal(self) -> bool:
        return (
            self.pixel_noise_px == 0
            and self.focal_error == 0
            and self.depth_error == 0
            and not any(self.emc_translation_error_m)
            and not any(self.emc_rpy_error_deg)
        )

    def camera_model(self, camera: PinholeCamera) -> PinholeCamera:
        """The intrinsics the controller believes."""
        if self.focal_error == 0:
            return camera
        s = 1.0 + self.focal_error
        return PinholeCamera(
            camera.fx * s, camera.fy * s, camera.cx, camera.cy, camera.width, camera.height, camera.name + "-model"
        )

    def eMc_model(self, eMc: np.ndarray) -> np.ndarray:
        """The hand-eye transform the controller believes."""
        if not any(self.emc_translation_error_m) and not any(self.emc_rpy_error_deg):
            return np.array(eMc, dtype=float)  # eMc · I · I
        return eMc @ sm.transl(*self.emc_translation_error_m) @ sm.rpy2tr(*np.radians(self.emc_rpy_error_deg))

    def to_table(self) -> dict:
        return {
            "pixel_noise_px": self.pixel_noise_px,
            "noise_seed": int(self.noise_seed),
            "focal_error": self.focal_error,
            "depth_error": self.depth_error,
            "emc_translation_error_m": list(self.emc_translation_error_m),
            "emc_rpy_error_deg": list(self.emc_rpy_error_deg),
        }


@dataclass
class FrameNoise:
    """Pixel noise held for one frame: ``noise(t)`` is the same for all ``t`` in a frame and
    depends only on ``(seed, ⌊t/T⌋)``."""

    sigma: float
    seed: int
    frame_period: float
    n: int = 4
    _cache: dict = field(default_factory=dict, repr=False)

    def __call__(self, t: float) -> np.ndarray:
        if self.sigma == 0:
            return np.zeros((2, self.n))
        k = int(np.floor(t / self.frame_period + 1e-9))
        if self._cache.get("k") != k:
            self._cache.update(k=k, value=np.random.default_rng([self.seed, k]).normal(0.0, self.sigma, (2, self.n)))
        return self._cache["value"]
