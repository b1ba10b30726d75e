"""The scalar fields of a scenario, each declared once.

Every entry of :data:`FIELDS` names a :class:`~ebvs_hybrid.scenario.definition.Scenario` attribute,
its place in the TOML file, its type, unit, allowed range, default and a line of
documentation. The reader (:meth:`Scenario.from_dict`), the export
(:meth:`Scenario.to_dict`), the validation (``Scenario.__post_init__``), the command line's
ranges and the field table of ``docs/scenario.md`` (:func:`field_table`) all come from it.
A range may depend on fields declared before it (``termination.tolerance_px < square/2``).

Example
-------
>>> f = FIELD["lam"]
>>> f.path, f.allowed(None)
('control.lambda', 'a number in (0, 1]')
>>> f.check(0.1, None)
0.1
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from typing import Any

from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.model.actuator import Saturation
from ebvs_hybrid.servo.control import HoldFrame, Interaction
from ebvs_hybrid.servo.prediction import PredictionPath

__all__ = ["FieldSpec", "FIELDS", "FIELD", "SECTIONS", "field_table"]


@dataclass(frozen=True)
class Dep:
    """A bound that depends on other fields: ``fn(scenario)``, printed as ``text`` in docs."""

    fn: Callable[[Any], float]  # called with the Scenario being validated
    text: str

    def __call__(self, sc) -> float:
        return self.fn(sc)


Bound = float | Dep | None


@dataclass(frozen=True)
class FieldSpec:
    """One scalar field: ``attr`` on the Scenario, ``path`` (``section.key``) in TOML."""

    attr: str
    path: str
    kind: type  # float, int or an Enum
    default: object
    unit: str
    doc: str
    lo: Bound = None
    hi: Bound = None
    lo_open: bool = False
    hi_open: bool = False
    optional: bool = False  # None is allowed and means what ``doc`` says

    @property
    def section(self) -> str:
        return self.path.rpartition(".")[0]

    @property
    def key(self) -> str:
        return self.path.rpartition(".")[2]

    def bounds(self, sc) -> tuple[float | None, float | None]:
        """The range, with the bounds that depend on other fields evaluated on ``sc``."""
        lo, hi = (b(sc) if isinstance(b, Dep) else b for b in (self.lo, self.hi))
        return lo, hi

    def allowed(self, sc) -> str:
        """The one-line description of what is allowed (``sc`` None: the dependent bounds
        by name, for the docs)."""
        if issubclass(self.kind, Enum):
            return "one of " + ", ".join(m.value for m in self.kind)
        if self.kind is bool:
            return "true or false"
        lo, hi = (
            None if b is None else (b.text if sc is None else f"{b(sc):g}") if isinstance(b, Dep) else f"{b:g}"
            for b in (self.lo, self.hi)
        )
        noun = "an integer" if self.kind is int else "a number"
        unit = f" {self.unit}" if self.unit else ""
        if lo is not None and hi is not None:
            text = f"{noun} in {'(' if self.lo_open else '['}{lo}, {hi}{')' if self.hi_open else ']'}{unit}"
        elif lo is not None:
            text = f"{noun} {'>' if self.lo_open else '>='} {lo}{unit}"
        else:
            text = noun
        return text + (" (or omitted)" if self.optional else "")

    def check(self, value, sc):
        """``value`` converted to the field's type, or a one-line :class:`ModelError`."""
        if value is None and self.optional:
            return None
        if issubclass(self.kind, Enum):
            try:
                return self.kind(value)
            except ValueError:
                raise ModelError(self.path, value, self.allowed(sc)) from None
        if self.kind is bool:
            if not isinstance(value, bool):
                raise ModelError(self.path, value, self.allowed(sc))
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)) and not _is_numpy_number(value):
            raise ModelError(self.path, value, self.allowed(sc))
        if self.kind is int:
            if isinstance(value, float) or (_is_numpy_number(value) and not float(value).is_integer()):
                raise ModelError(self.path, value, self.allowed(sc))
            x = int(value)
        else:
            try:
                x = float(value)
            except OverflowError:
                raise ModelError(self.path, value, self.allowed(sc)) from None
            if not math.isfinite(x):
                raise ModelError(self.path, value, self.allowed(sc))
        lo, hi = self.bounds(sc)
        if lo is not None and (x < lo or (self.lo_open and x == lo)):
            raise ModelError(self.path, value, self.allowed(sc))
        if hi is not None and (x > hi or (self.hi_open and x == hi)):
            raise ModelError(self.path, value, self.allowed(sc))
        return x

    def to_toml(self, value):
        return value.value if isinstance(value, Enum) else value


def _is_numpy_number(x) -> bool:
    import numpy as np

    return isinstance(x, (np.integer, np.floating)) and not isinstance(x, np.bool_)


_half_square = Dep(lambda sc: sc.square_px / 2, "square/2")  # sc: the Scenario being validated
_hysteresis_max = Dep(lambda sc: min(sc.square_px / 2, sc.band_px), "min(square/2, band)")
_t_max = Dep(lambda sc: sc.t_max, "t_max")


# In dependency order: a range that reads another field comes after it.
FIELDS: tuple[FieldSpec, ...] = (
    FieldSpec(
        "band_px",
        "regions.band_px",
        float,
        60.0,
        "px",
        "width of the ON band along the image border (seed §5)",
        0.0,
        None,
        True,
    ),
    FieldSpec(
        "square_px",
        "regions.square_px",
        float,
        60.0,
        "px",
        "side of each feature's inner ON square (seed §5)",
        0.0,
        None,
        True,
    ),
    FieldSpec(
        "lam", "control.lambda", float, 0.1, "", "IBVS gain per iteration λ (eq. 1); k = λ/T in 1/s", 0.0, 1.0, True
    ),
    FieldSpec("frame_period", "control.frame_period_s", float, 0.04, "s", "camera frame period T", 1e-5, 10.0),
    FieldSpec(
        "interaction",
        "control.interaction",
        Interaction,
        Interaction.CURRENT,
        "",
        "which L̂ the law uses: L(s, Z), L(s*, Z*) or their mean",
    ),
    FieldSpec(
        "beta",
        "control.beta_s",
        float,
        None,
        "s",
        "prediction time constant β (eq. 9); omitted: T/λ",
        0.0,
        1000.0,
        True,
        optional=True,
    ),
    FieldSpec(
        "hold_frame",
        "control.hold_frame",
        HoldFrame,
        HoldFrame.CAMERA,
        "",
        "what OFF_HOLD keeps: the camera twist, or the flange's base-frame twist",
    ),
    FieldSpec(
        "image_every",
        "control.image_every",
        int,
        4,
        "frames",
        "periodic: IBVS on every m-th frame, the command held in between (1: ibvs)",
        1,
        100_000,
    ),
    FieldSpec(
        "sigma",
        "control.sigma",
        float,
        0.5,
        "",
        "threshold, self-triggered: a new image when ‖s − s_k‖ ≥ σ‖s − s*‖ (Tabuada 2007)",
        0.0,
        1.0,
        False,
        True,
    ),
    FieldSpec(
        "trigger_safety",
        "control.trigger_safety",
        float,
        1.25,
        "",
        (
            "self-triggered: ρ, the bound on the feature speed is ρ r_k, r_k = ‖L̂(s_k) v_k‖ for the ideal arm"
            " (docs/model.md, *Trigger rules and delays*)"
        ),
        1.0,
        1000.0,
    ),
    FieldSpec(
        "prediction_path",
        "prediction.path",
        PredictionPath,
        PredictionPath.SEED,
        "",
        "the blind path: eq. (7)-(8) as written, or the camera centre on the chord",
    ),
    FieldSpec(
        "tolerance_px",
        "termination.tolerance_px",
        float,
        0.5,
        "px",
        "converged when ‖s − s*‖∞ is below this",
        0.0,
        _half_square,
        True,
        True,
    ),
    FieldSpec(
        "t_max",
        "termination.t_max_s",
        float,
        30.0,
        "s",
        "the run ends (timeout or local minimum) at this time",
        0.0,
        3600.0,
        True,
    ),
    # at most 1000: a chattering continuous run costs more than linearly in its jumps (zeno-edge, hold:
    # 1000 jumps 0.5 s, 5000 jumps 3 s; 100000 extrapolates to tens of minutes)
    FieldSpec("zeno_jumps", "hybrid.zeno_jumps", int, 50, "", "k: this many jumps ...", 2, 1000),
    FieldSpec(
        "zeno_window",
        "hybrid.zeno_window_s",
        float,
        0.01,
        "s",
        "... within this window end the run as zeno",
        0.0,
        10.0,
        True,
    ),
    FieldSpec(
        "max_step",
        "hybrid.max_step_s",
        float,
        None,
        "s",
        "continuous engine's step bound (cost, not results); omitted: T/2",
        1e-6,
        _t_max,
        optional=True,
    ),
    FieldSpec(
        "guard_resolution_px",
        "hybrid.guard_resolution_px",
        float,
        1e-6,
        "px",
        "continuous engine: every visit of a feature into or out of a region deeper than this is reported",
        1e-9,
        1.0,
    ),
    FieldSpec(
        "min_dwell",
        "hybrid.min_dwell_s",
        float,
        None,
        "s",
        "least time between mode switches, and the first-image lock; omitted: T",
        0.0,
        _t_max,
        optional=True,
    ),
    FieldSpec(
        "hysteresis_px",
        "hybrid.hysteresis_px",
        float,
        0.0,
        "px",
        "width of each guard's Schmitt trigger",
        0.0,
        _hysteresis_max,
        False,
        True,
    ),
    FieldSpec(
        "smooth_mu",
        "switching.smooth_mu_per_s",
        float,
        0.0,
        "1/s",
        "decay of the OFF→ON smoothing term; 0: off",
        0.0,
        1e4,
    ),
    FieldSpec(
        "delay_s",
        "timing.delay_s",
        float,
        0.0,
        "s",
        "a command from an image taken at t acts from t + delay (+ processing); servo/latency.py",
        0.0,
        10.0,
    ),
    FieldSpec("processing_s", "timing.processing_s", float, 0.0, "s", "time to process one image", 0.0, 10.0),
    FieldSpec(
        "processing_px_s",
        "timing.processing_px_s",
        float,
        0.0,
        "s/px",
        "processing time per pixel of the region of interest (the features' box grown by roi_margin_px)",
        0.0,
        1e-3,
    ),
    FieldSpec(
        "roi_margin_px",
        "timing.roi_margin_px",
        float,
        20.0,
        "px",
        "margin of the region of interest around the features' bounding box",
        0.0,
        1e4,
    ),
    FieldSpec(
        "limits",
        "actuator.limits",
        bool,
        False,
        "",
        "saturate the joint-rate command at the robot's qd_max (model/actuator.py); the built-in scenarios: true",
    ),
    FieldSpec(
        "saturation",
        "actuator.saturation",
        Saturation,
        Saturation.SCALE,
        "",
        "how: scale the whole vector (direction kept) or clip each joint",
    ),
    FieldSpec(
        "lag_s",
        "actuator.lag_s",
        float,
        0.0,
        "s",
        "first-order joint-velocity servo lag τ: ẇ = (saturate(q̇_c) - w)/τ (model/actuator.py); 0: none",
        0.0,
        _t_max,
    ),
    FieldSpec(
        "acceleration",
        "actuator.acceleration",
        bool,
        False,
        "",
        "clip the joint accelerations at the robot's qdd_max (an assumed figure: off everywhere by default)",
    ),
    FieldSpec(
        "joint_sigma_deg",
        "perturbation.joint_sigma_deg",
        float,
        2.0,
        "deg",
        "Monte Carlo standard deviation of each start joint",
        0.0,
        90.0,
    ),
)

FIELD = {f.attr: f for f in FIELDS}
SECTIONS = tuple(dict.fromkeys(f.section for f in FIELDS))


def field_table() -> str:
    """The Markdown table of the scalar fields (``docs/scenario.md`` holds it)."""
    lines = ["| TOML field | type | default | allowed | meaning |", "|---|---|---|---|---|"]
    for f in FIELDS:
        kind = "string" if issubclass(f.kind, Enum) else {int: "integer", bool: "boolean"}.get(f.kind, "number")
        value = f.to_toml(f.default)
        text = ("true" if value else "false") if isinstance(value, bool) else repr(value).replace("'", '"')
        default = "derived" if f.default is None else f"`{text}`"
        lines.append(f"| `{f.path}` | {kind} | {default} | {f.allowed(None)} | {f.doc} |")
    return "\n".join(lines)
