"""The camera the loop is given: a frame camera (the seed's), or an event camera (``[sensor]``).

The scene an event camera sees is the target plate (a uniform square of side
``plate_size_m`` in the target's plane, centred on the marks' centroid) carrying the marks,
filled discs of diameter ``mark_diameter_m`` and Weber contrast ``mark_contrast`` (a mark's
intensity is ``I_plate (1 - c)``, so its edge spans ``|ln(1 - c)|`` in log intensity). The
contrast-threshold model of ESIM and v2e turns it into events
(:mod:`~ebvs_hybrid.model.event_camera`): ``contrast_threshold`` ``C``, rendered every
``render_step_s``, a ``refractory_s`` per pixel, a seeded background rate. ``wake_px``: the
gap between the tracked and the believed features that wakes an OFF mode
(:mod:`~ebvs_hybrid.hybrid.wake`).

Each field is checked where it is built (one line naming the field); what depends on the
scenario (the frame period, the marks' layout) by :meth:`SensorModel.check_scene`.

Example
-------
>>> s = SensorModel(kind="event-camera")
>>> s.kind.value, s.edge_levels
('event-camera', 3)
>>> SensorModel(contrast_threshold=0.0)
Traceback (most recent call last):
...
ebvs_hybrid.errors.ModelError: sensor.contrast_threshold: got 0.0; allowed: a number in (0, 5]
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np

from ebvs_hybrid.errors import ModelError

__all__ = ["Sensor", "SensorModel"]


class Sensor(str, Enum):
    """What images the scene: a frame camera, or an event camera (with its frames in ON)."""

    FRAME = "frame"
    EVENT_CAMERA = "event-camera"


# (attribute, lower bound, lower open, upper bound, unit): the number fields' ranges, once.
_RANGES = (
    ("mark_diameter_m", 0.0, True, 1.0, "m"),
    ("mark_contrast", 0.0, True, 0.99, ""),
    ("plate_size_m", 0.0, True, 10.0, "m"),
    ("contrast_threshold", 0.0, True, 5.0, ""),
    ("render_step_s", 0.0, True, 1.0, "s"),
    ("refractory_s", 0.0, False, 1.0, "s"),
    ("background_rate_hz", 0.0, False, 1000.0, "Hz per pixel"),
    ("wake_px", 0.0, True, 1000.0, "px"),
)


@dataclass(frozen=True)
class SensorModel:
    """The ``[sensor]`` table: the sensor and the event camera's scene and pixel model."""

    kind: Sensor = Sensor.FRAME
    mark_diameter_m: float = 0.01  # ≈ 11 px at 0.5 m with the 550 px webcam
    mark_contrast: float = 0.5  # dark marks: I = I_plate (1 - c)
    plate_size_m: float = 0.2
    contrast_threshold: float = 0.2  # C, in log intensity (v2e's default 0.2)
    render_step_s: float = 0.001
    refractory_s: float = 0.0
    background_rate_hz: float = 0.0
    noise_seed: int = 0
    wake_px: float = 4.0

    def __post_init__(self):
        try:
            object.__setattr__(self, "kind", Sensor(self.kind))
        except ValueError:
            raise ModelError("sensor.kind", self.kind, "one of " + ", ".join(s.value for s in Sensor)) from None
        for attr, lo, lo_open, hi, unit in _RANGES:
            val = getattr(self, attr)
            allowed = f"a number in {'(' if lo_open else '['}{lo:g}, {hi:g}]" + (f" {unit}" if unit else "")
            real = isinstance(val, (int, float, np.integer, np.floating)) and not isinstance(val, (bool, np.bool_))
            x = float(val) if real and abs(float(val)) < 1e300 else math.nan
            if not (math.isfinite(x) and (x > lo if lo_open else x >= lo) and x <= hi):
                raise ModelError(f"sensor.{attr}", val, allowed)
            object.__setattr__(self, attr, x)
        seed = self.noise_seed
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2**63:
            raise ModelError("sensor.noise_seed", seed, "an integer in 0..2**63-1")
        object.__setattr__(self, "noise_seed", int(seed))

    @property
    def is_event_camera(self) -> bool:
        return self.kind is Sensor.EVENT_CAMERA

    @property
    def edge_log_step(self) -> float:
        """``|ln(1 - c)|``: the log-intensity step across a mark's edge."""
        return -math.log1p(-self.mark_contrast)

    @property
    def edge_levels(self) -> int:
        """Events a pixel fires when a mark's edge crosses it: ``⌊|ln(1 - c)| / C⌋``."""
        return int(math.floor(self.edge_log_step / self.contrast_threshold + 1e-9))

    def check_scene(self, frame_period: float, P_o: np.ndarray) -> None:
        """The fields that depend on the scenario, for an event camera (a frame camera renders
        nothing): a render step of at most one frame period, a whole number of steps per
        frame, every mark's disc on the plate (``P_o`` the marks in the target frame, its x-y
        plane the plate's)."""
        if not self.is_event_camera:
            return
        steps = frame_period / self.render_step_s
        if self.render_step_s > frame_period * (1 + 1e-12) or abs(steps - round(steps)) > 1e-6 * steps:
            raise ModelError(
                "sensor.render_step_s",
                self.render_step_s,
                f"a step of at most one frame period ({frame_period:g} s) that divides it",
            )
        half = self.plate_size_m / 2
        reach = np.max(np.abs(np.asarray(P_o, dtype=float)[:2]), axis=0) + self.mark_diameter_m / 2
        if np.any(reach > half):
            i = int(np.argmax(reach))
            raise ModelError(
                "sensor.mark_diameter_m",
                self.mark_diameter_m,
                f"discs on the {self.plate_size_m:g} m plate (mark {i + 1} reaches {reach[i]:.4g} m from the plate's centre, in x or y)",
            )

    @classmethod
    def from_fields(cls, f) -> SensorModel:
        """The ``[sensor]`` table read by a :class:`~ebvs_hybrid.model.model_files.Fields`."""
        d = SensorModel()
        kw = {"kind": f.string("kind", d.kind.value, choices=[s.value for s in Sensor])}
        for attr, *_ in _RANGES:
            kw[attr] = f.raw(attr, getattr(d, attr))
        kw["noise_seed"] = f.raw("noise_seed", 0)
        f.done()
        return cls(**kw)

    def to_table(self) -> dict:
        out: dict = {"kind": self.kind.value}
        out.update({attr: getattr(self, attr) for attr, *_ in _RANGES})
        out["noise_seed"] = self.noise_seed
        return out
