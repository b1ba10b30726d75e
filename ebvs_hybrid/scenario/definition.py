"""Scenarios: the robot, camera, target, regions, gains and start of one servoing task.

A scenario is a frozen dataclass validated where it is built, read from a TOML file
(``models/scenarios/*.toml`` for the built-ins). The target is defined so that ``s*`` is
exactly reachable (docs/design.md, *The plant*): the desired features ``s_d`` are back-projected at depth
``Z*`` from the camera at the desired joint configuration ``q*``; the target frame ``o`` has
its origin at the points' centroid and the desired camera's axes.

Example
-------
>>> sc = load_scenario("paper-5.2")
>>> sc.s_star.shape, round(sc.gain, 3)
((2, 4), 2.5)
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.hybrid.modes import Engine, Strategy
from ebvs_hybrid.hybrid.regions import Regions
from ebvs_hybrid.model import geometry as sm
from ebvs_hybrid.model.actuator import Saturation
from ebvs_hybrid.model.camera import PinholeCamera
from ebvs_hybrid.model.model_files import (
    Fields,
    builtin_names,
    builtin_path,
    camera_to_table,
    exact_degrees,
    load_camera,
    load_robot,
    read_toml,
    robot_to_table,
)
from ebvs_hybrid.model.robot import DHRobot
from ebvs_hybrid.model.sensor import SensorModel
from ebvs_hybrid.scenario.fields import FIELD, FIELDS, SECTIONS
from ebvs_hybrid.scenario.spec_grammar import check_scenario_specs
from ebvs_hybrid.scenario.target_points import FEATURES_ALLOWED, FEATURES_FIELD, check_features, features_from_list
from ebvs_hybrid.servo.control import AdaptiveGain, HoldFrame, Interaction
from ebvs_hybrid.servo.prediction import PredictionPath
from ebvs_hybrid.servo.uncertainty import Uncertainty

__all__ = ["Scenario", "load_scenario", "scenario_names", "scenario_to_toml"]


@dataclass(frozen=True)
class Scenario:
    """One servoing task. Angles in radians, lengths in metres, times in seconds, pixels."""

    name: str
    robot: DHRobot
    camera: PinholeCamera
    eMc: np.ndarray  # 4×4 camera pose in the flange frame
    s_star: np.ndarray  # (2, N) desired features, px
    Z_star: float  # depth of the target plane at the desired pose, m
    q_star: np.ndarray  # (n,) joints at the desired pose
    q0: np.ndarray  # (n,) initial joints
    band_px: float = 60.0
    square_px: float = 60.0
    lam: float = 0.1  # IBVS gain per iteration (the seed's λ)
    frame_period: float = 0.04  # T, s
    interaction: Interaction = Interaction.CURRENT
    beta: float | None = None  # prediction time constant, s; None → T/λ
    tolerance_px: float = 0.5
    t_max: float = 30.0
    zeno_jumps: int = 50  # k jumps ...
    zeno_window: float = 0.01  # ... within Δt seconds stop the run as Zeno
    max_step: float | None = None  # continuous engine's step bound, s; None → T/2
    guard_resolution_px: float = 1e-6  # continuous engine: every visit deeper than this is reported, px
    min_dwell: float | None = None  # least time between mode switches, s; None → T
    hysteresis_px: float = 0.0  # width of the guards' hysteresis, px
    delay_s: float = 0.0  # s: a command from an image taken at t acts from t + delay (+ processing)
    processing_s: float = 0.0  # s per processed image
    processing_px_s: float = 0.0  # s per pixel of the region of interest
    roi_margin_px: float = 20.0  # px around the features' bounding box
    joint_sigma_deg: float = 2.0  # Monte Carlo perturbation of q0
    limits: bool = False  # saturate the joint rates at robot.qd_max (model/actuator.py); built-ins: true
    saturation: Saturation = Saturation.SCALE  # how: the whole vector scaled, or each joint clipped
    lag_s: float = 0.0  # s: the joint-velocity servo's first-order lag τ (model/actuator.py: servo_step); 0 = none
    acceleration: bool = False  # clip the joint accelerations at robot.qdd_max (assumed figures: off by default)
    description: str = ""
    strategy: str = "predict"  # the strategy the scenario is meant for (the CLI's default)
    engine: str = Engine.CONTINUOUS.value  # the engine it is meant for (simulate's and check's default)
    uncertainty: Uncertainty = Uncertainty()  # noise and calibration errors of the controller
    sensor: SensorModel = SensorModel()  # the [sensor] table: a frame camera, or an event camera (model/sensor.py)
    smooth_mu: float = 0.0  # 1/s: decay μ of exp(-μ(t - t_s))·(v(t_s⁻) - v_ON(t_s)) after an OFF→ON switch; 0 = off
    adaptive_gain: tuple | None = None  # (λ0, λ∞, λ'0) per iteration: λ(‖e‖∞); None = constant λ
    target_motion_spec: dict | None = None  # [target.motion] table (model/moving_target.py)
    hold_frame: HoldFrame = HoldFrame.CAMERA  # what OFF_HOLD keeps: the camera twist or the flange's base-frame twist
    image_every: int = 4  # periodic: IBVS on every m-th frame
    sigma: float = 0.5  # threshold, self-triggered: σ of |s - s_k| >= σ |s - s*|
    trigger_safety: float = 1.25  # self-triggered: safety factor ρ on the feature speed bound
    prediction_path: PredictionPath = (
        PredictionPath.SEED
    )  # the blind path: eq. (7)-(8) as written, or the camera on a line
    specs: tuple = ()  # ((name, formula), ...): the [[spec]] tables, STL over the signals of ebvs_hybrid.scenario.spec_grammar
    # Derived in __post_init__:
    wMo: np.ndarray = field(init=False, repr=False, compare=False)
    P_o: np.ndarray = field(init=False, repr=False, compare=False)
    regions: Regions = field(init=False, repr=False, compare=False)
    target_motion: object = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        """Validate every field (one line naming the field, its value and the range on the
        first bad one) and derive the regions, the target points and pose, and its motion."""
        self._check_objects()
        self._check_joints()
        s = self._check_features()
        # The scalar fields, declared once in scenario.fields.FIELDS (in dependency order).
        for spec in FIELDS:
            self._set(spec.attr, spec.check(getattr(self, spec.attr), self))
        self._set(
            "Z_star", _real("target.desired_depth_m", self.Z_star, lambda x: 0.05 <= x <= 20, "a depth in 0.05..20 m")
        )
        if not isinstance(self.strategy, str) or self.strategy not in Strategy:
            raise ModelError("strategy", self.strategy, "one of " + ", ".join(s.value for s in Strategy))
        if not isinstance(self.engine, str) or self.engine not in {e.value for e in Engine}:
            raise ModelError("engine", self.engine, "one of " + ", ".join(e.value for e in Engine))
        self._set("engine", Engine(self.engine).value)
        self._check_adaptive_gain()
        if self.limits and self.robot.qd_max is None:
            raise ModelError("actuator.limits", True, f"false for robot {self.robot.name!r}, which has no qd_max_deg_s")
        if self.acceleration and self.robot.qdd_max is None:
            raise ModelError(
                "actuator.acceleration", True, f"false for robot {self.robot.name!r}, which has no qdd_max_deg_s2"
            )
        if not isinstance(self.uncertainty, Uncertainty):
            raise ModelError("uncertainty", self.uncertainty, "an Uncertainty")
        if not isinstance(self.sensor, SensorModel):
            raise ModelError("sensor", self.sensor, "a SensorModel")
        eMc = self._check_mount()
        self._set("regions", Regions(self.camera.width, self.camera.height, self.band_px, self.square_px, s))
        # The target: s* back-projected at depth Z* from the desired camera pose.
        P_c = self.camera.backproject(s, self.Z_star)
        centroid = P_c.mean(axis=1)
        self._set("P_o", P_c - centroid[:, None])
        self.sensor.check_scene(self.frame_period, self.P_o)
        self._set("wMo", self.robot.fkine(self.q_star) @ eMc @ sm.transl(*centroid))
        motion = None
        if self.target_motion_spec is not None:
            from ebvs_hybrid.model.moving_target import build_motion

            motion = build_motion(self.target_motion_spec, self.wMo, self.t_max)
        self._set("target_motion", motion)
        self._set("specs", check_scenario_specs(self.specs, self.frame_period, s.shape[1]))
        self._check_start_view(eMc)

    def _set(self, key: str, value) -> None:
        object.__setattr__(self, key, value)  # frozen: validation normalises in place once

    def _check_objects(self) -> None:
        for key, kind in (("name", str), ("description", str), ("robot", DHRobot), ("camera", PinholeCamera)):
            if not isinstance(getattr(self, key), kind):
                raise ModelError(key, getattr(self, key), f"a {kind.__name__}")

    def _check_joints(self) -> None:
        for key in ("q_star", "q0"):
            self._set(key, _joints(_FIELD[key], getattr(self, key), self.robot))

    def _check_features(self) -> np.ndarray:
        s = check_features(_array(FEATURES_FIELD, self.s_star, FEATURES_ALLOWED))
        self._set("s_star", s)
        return s

    def _check_adaptive_gain(self) -> None:
        if self.adaptive_gain is None:
            return
        ag = self.adaptive_gain
        if not isinstance(ag, (tuple, list)) or len(ag) != 3:
            raise ModelError("switching.adaptive_gain", ag, "three numbers (lambda_0, lambda_inf, slope_0), or None")
        lam0, lam_inf, slope = (
            _real("switching.adaptive_gain", x, lambda x: x > 0, "three finite numbers > 0") for x in ag
        )
        if not (0 < lam_inf < lam0 <= 1):
            raise ModelError(
                "switching.adaptive_gain", [lam0, lam_inf], "0 < lambda_inf < lambda_0 <= 1 (per iteration)"
            )
        AdaptiveGain(lam0 / self.frame_period, lam_inf / self.frame_period, slope / self.frame_period)

    def _check_mount(self) -> np.ndarray:
        eMc = _array("camera_mount", self.eMc, "a rigid 4x4 transform")
        if (
            eMc.shape != (4, 4)
            or not np.all(np.isfinite(eMc))
            or not np.allclose(eMc[:3, :3] @ eMc[:3, :3].T, np.eye(3), atol=1e-9)
            or np.linalg.det(eMc[:3, :3]) < 0
            or not np.allclose(eMc[3], [0.0, 0.0, 0.0, 1.0], rtol=0, atol=1e-12)
            or np.max(np.abs(eMc[:3, 3])) > 5
        ):
            raise ModelError(
                "camera_mount", eMc.tolist(), "a rigid 4x4 transform (a rotation, a translation within 5 m)"
            )
        self._set("eMc", eMc)
        return eMc

    def _check_start_view(self, eMc: np.ndarray) -> None:
        P_c0 = sm.transform_points(sm.inv(self.robot.fkine(self.q0) @ eMc) @ self.wMo, self.P_o)
        if np.any(P_c0[2] <= 0.01):
            raise ModelError(
                "initial.q_deg", np.degrees(self.q0).round(3).tolist(), "a start with the target in front of the camera"
            )
        uv0 = self.camera.project(P_c0)
        if np.any(self.camera.border_margin(uv0) <= 0):
            raise ModelError(
                "initial.q_deg",
                np.degrees(self.q0).round(3).tolist(),
                f"a start with all {uv0.shape[1]} features inside the image",
            )

    # ----------------------------------------------------------------- derived quantities
    @property
    def gain(self) -> float:
        """Continuous-time IBVS gain ``k = λ / T`` in 1/s (see :mod:`ebvs_hybrid.servo.control`)."""
        return self.lam / self.frame_period

    @property
    def beta_s(self) -> float:
        """Prediction time constant β (s); default ``T/λ = 1/k``, the loop's own."""
        return self.beta if self.beta is not None else self.frame_period / self.lam

    @property
    def gain_schedule(self) -> AdaptiveGain | None:
        """The adaptive gain in 1/s (per-iteration values divided by ``T``), or None."""
        if self.adaptive_gain is None:
            return None
        lam0, lam_inf, slope = self.adaptive_gain
        T = self.frame_period
        return AdaptiveGain(lam0 / T, lam_inf / T, slope / T)

    @property
    def dwell(self) -> float:
        """Minimum dwell between switches (s); default one frame period, as the real loop."""
        return self.min_dwell if self.min_dwell is not None else self.frame_period

    @property
    def first_lock(self) -> float:
        """How long the first image keeps the detector in ON (s): the dwell, so that hybrid
        time does not depend on ``T``; one frame period when the dwell is 0 (the first image
        must give a command before any OFF mode can hold or predict from it)."""
        return self.dwell if self.dwell > 0 else self.frame_period

    @property
    def step_bound(self) -> float:
        return self.max_step if self.max_step is not None else self.frame_period / 2

    def replace(self, **changes) -> Scenario:
        """A copy with some fields changed, validated again; a name that is not a field one
        can set (a typo, a derived field such as ``wMo``) is a :class:`ModelError`."""
        settable = [f.name for f in dataclasses.fields(self) if f.init]
        for name in changes:
            if name not in settable:
                raise ModelError(name, changes[name], "a field of Scenario.replace: " + ", ".join(settable))
        return dataclasses.replace(self, **changes)

    def with_frame_period(self, T: float) -> Scenario:
        """The same continuous-time loop sampled at period ``T``: ``λ`` scales with ``T`` so
        that ``k = λ/T`` and β stay fixed."""
        T = FIELD["frame_period"].check(T, self)
        return self.replace(frame_period=T, lam=self.gain * T, beta=self.beta_s)

    # --------------------------------------------------------------------------- I/O
    @classmethod
    def from_dict(cls, data: dict) -> Scenario:
        f = Fields(data, "")
        name = f.string("name")
        description = f.string("description", "")
        strategy = f.string("strategy", "predict", choices=[s.value for s in Strategy])
        engine = f.string("engine", Engine.CONTINUOUS.value, choices=[e.value for e in Engine])
        robot_spec = f.raw("robot", "pa10")
        robot = load_robot(robot_spec) if isinstance(robot_spec, str) else load_robot(robot_spec, "robot")
        cam_spec = f.raw("camera", "webcam-640x480")
        camera = load_camera(cam_spec) if isinstance(cam_spec, str) else load_camera(cam_spec, "camera")
        n = robot.n
        mount = f.sub("camera_mount", required=False)
        t = mount.vector("translation_m", 3, default=[0.0, 0.0, 0.0], lo=-5, hi=5)
        rpy = np.radians(mount.vector("rpy_deg", 3, default=[0.0, 0.0, 0.0], lo=-360, hi=360))
        mount.done()
        eMc = sm.transl(*t) @ sm.rpy2tr(*rpy)
        tgt = f.sub("target")
        s_star = features_from_list(tgt.raw("desired_features_px"))
        Z_star = tgt.number("desired_depth_m", gt=0)
        q_star = np.radians(tgt.vector("desired_q_deg", n, lo=-720, hi=720))
        motion = tgt.raw("motion", None)
        if motion is not None and not isinstance(motion, dict):
            raise ModelError("target.motion", motion, "a table")
        tgt.done()
        ini = f.sub("initial")
        q0 = np.radians(ini.vector("q_deg", n, lo=-720, hi=720))
        ini.done()
        subs = {sec: f.sub(sec, required=False) for sec in SECTIONS}
        scalars = {spec.attr: subs[spec.section].raw(spec.key, spec.to_toml(spec.default)) for spec in FIELDS}
        unc = f.sub("uncertainty", required=False)
        uncertainty = Uncertainty(
            pixel_noise_px=unc.number("pixel_noise_px", 0.0, ge=0),
            noise_seed=unc.integer("noise_seed", 0, ge=0, le=2**63 - 1),
            focal_error=unc.number("focal_error", 0.0),
            depth_error=unc.number("depth_error", 0.0),
            emc_translation_error_m=tuple(unc.vector("emc_translation_error_m", 3, default=[0.0] * 3)),
            emc_rpy_error_deg=tuple(unc.vector("emc_rpy_error_deg", 3, default=[0.0] * 3)),
        )
        unc.done()
        sensor = SensorModel.from_fields(f.sub("sensor", required=False))
        sw = subs["switching"]
        adaptive = None
        if sw.has("adaptive_gain"):
            ag = sw.sub("adaptive_gain")
            adaptive = (ag.number("lambda_0", gt=0), ag.number("lambda_inf", gt=0), ag.number("slope_0", gt=0))
            ag.done()
        for sub in subs.values():
            sub.done()
        specs = f.raw("spec", ())
        f.done()
        return cls(
            name=name,
            description=description,
            robot=robot,
            camera=camera,
            eMc=eMc,
            s_star=s_star,
            Z_star=Z_star,
            q_star=q_star,
            q0=q0,
            strategy=strategy,
            engine=engine,
            uncertainty=uncertainty,
            sensor=sensor,
            adaptive_gain=adaptive,
            target_motion_spec=motion,
            specs=specs,
            **scalars,
        )

    def to_dict(self) -> dict:
        """A self-contained TOML-ready table (robot and camera inline) that
        :meth:`from_dict` reads back to an equal scenario."""
        d: dict[str, Any] = {
            "name": self.name,
            "description": self.description,
            "strategy": self.strategy,
            "robot": robot_to_table(self.robot),
            "camera": camera_to_table(self.camera),
            "camera_mount": {"translation_m": self.eMc[:3, 3].tolist(), "rpy_deg": exact_degrees(sm.tr2rpy(self.eMc))},
            "target": {
                "desired_features_px": self.s_star.T.reshape(-1).tolist(),
                "desired_depth_m": self.Z_star,
                "desired_q_deg": exact_degrees(self.q_star),
            },
            "initial": {"q_deg": exact_degrees(self.q0)},
        }
        if (
            self.engine != Engine.CONTINUOUS.value
        ):  # the default unwritten: the files (and sweep fingerprints) of before stay
            d["engine"] = self.engine
        for spec in FIELDS:
            value = getattr(self, spec.attr)
            if value is not None:
                d.setdefault(spec.section, {})[spec.key] = spec.to_toml(value)
        if self.adaptive_gain is not None:
            lam0, lam_inf, slope = self.adaptive_gain
            d["switching"]["adaptive_gain"] = {"lambda_0": lam0, "lambda_inf": lam_inf, "slope_0": slope}
        if not self.uncertainty.is_nominal or self.uncertainty.noise_seed:
            d["uncertainty"] = self.uncertainty.to_table()
        if self.sensor != SensorModel():
            d["sensor"] = self.sensor.to_table()
        if self.target_motion_spec is not None:
            d["target"]["motion"] = self.target_motion_spec
        if self.specs:
            d["spec"] = [{"name": n, "formula": f} for n, f in self.specs]
        return d


_FIELD = {"q_star": "target.desired_q_deg", "q0": "initial.q_deg"}


def _joints(field: str, value, robot) -> np.ndarray:
    """``value`` as the robot's ``n`` finite joint angles strictly inside its limits."""
    n = robot.n
    q = _array(field, value, f"{n} finite joint angles")
    if q.shape != (n,) or not np.all(np.isfinite(q)):
        raise ModelError(field, q.tolist(), f"{n} finite joint angles")
    _check_limits(field, q, robot.qlim)
    return q


def _check_limits(field: str, q: np.ndarray, qlim: np.ndarray) -> None:
    """The first joint outside its open limits, named with its value unrounded (degrees)."""
    for i in range(q.shape[0]):
        lo, hi = qlim[0, i], qlim[1, i]
        if not lo < q[i] < hi:
            raise ModelError(
                f"{field}[{i}]",
                float(np.degrees(q[i])),
                f"joint {i + 1} strictly inside its limits ({float(np.degrees(lo))!r}, {float(np.degrees(hi))!r}) deg",
            )


def _array(field: str, value, allowed: str) -> np.ndarray:
    """``value`` as a float array, or a one-line error (a ragged list, a string...)."""
    if is_complex(value):  # float() would drop the imaginary part without a word
        raise ModelError(field, value, allowed + " (real numbers)")
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ModelError(field, value, allowed) from None


def is_complex(value) -> bool:
    """Whether ``value`` (a number or an array-like) holds complex numbers."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError, OverflowError):  # ragged: refused as such by the caller
        return False
    if arr.dtype == object:
        return any(isinstance(x, (complex, np.complexfloating)) for x in arr.ravel())
    return bool(np.iscomplexobj(arr))


def _real(field: str, value, ok, allowed: str) -> float:
    """A finite real number for which ``ok`` holds, as a float; else a one-line error."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ModelError(field, value, allowed)
    try:
        x = float(value)
    except OverflowError:
        raise ModelError(field, value, allowed) from None
    if not (np.isfinite(x) and ok(x)):
        raise ModelError(field, value, allowed)
    return x


def scenario_names() -> list[str]:
    """Names of the built-in scenarios."""
    return builtin_names("scenarios")


def load_scenario(name_or_path: Scenario | str | os.PathLike) -> Scenario:
    """A built-in scenario by name (``paper-5.1``, ``paper-5.2``, …) or a TOML file path."""
    if isinstance(name_or_path, Scenario):
        return name_or_path
    text = str(name_or_path)
    if text in scenario_names():
        return Scenario.from_dict(read_toml(builtin_path("scenarios", text), "scenario"))
    path = Path(text)
    try:
        exists = path.exists()
    except (OSError, ValueError):  # a name too long for the file system, a NUL byte
        exists = False
    if not path.suffix == ".toml" and not exists:
        raise ModelError("scenario", text, "a built-in name (" + ", ".join(scenario_names()) + ") or a .toml file")
    return Scenario.from_dict(read_toml(path, "scenario"))


def scenario_to_toml(sc: Scenario) -> str:
    """TOML text that ``load_scenario`` (and ``ebvs simulate FILE``) accepts unchanged."""
    import tomli_w

    return tomli_w.dumps(sc.to_dict())
