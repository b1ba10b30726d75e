"""Scenarios: the robot, camera, target, regions, gains and start of one servoing task.

A scenario is a frozen dataclass validated where it is built, read from a TOML file
(``models/scenarios/*.toml`` for the built-ins). The target is defined so that ``s*`` is
exactly reachable (DESIGN.md §3): the desired features ``s_d`` are back-projected at depth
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
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import geometry as sm
from .camera import PinholeCamera
from .control import Interaction
from .errors import ModelError
from .models_io import (
    Fields,
    builtin_names,
    builtin_path,
    camera_to_table,
    load_camera,
    load_robot,
    read_toml,
    robot_to_table,
)
from .regions import Regions
from .robot import DHRobot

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
    min_dwell: float | None = None  # least time between mode switches, s; None → T
    hysteresis_px: float = 0.0  # width of the guards' hysteresis, px
    joint_sigma_deg: float = 2.0  # Monte Carlo perturbation of q0
    description: str = ""
    strategy: str = "predict"  # the strategy the scenario is meant for (the CLI's default)
    # Derived in __post_init__:
    wMo: np.ndarray = field(init=False, repr=False, compare=False)
    P_o: np.ndarray = field(init=False, repr=False, compare=False)
    regions: Regions = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 - frozen dataclass
        n = self.robot.n
        set_("interaction", Interaction(self.interaction))
        for key in ("q_star", "q0"):
            q = np.asarray(getattr(self, key), dtype=float)
            if q.shape != (n,) or not np.all(np.isfinite(q)):
                raise ModelError(_FIELD[key], q.tolist(), f"{n} finite joint angles")
            if np.any(q <= self.robot.qlim[0]) or np.any(q >= self.robot.qlim[1]):
                raise ModelError(_FIELD[key], np.degrees(q).round(3).tolist(), "joint angles inside the robot's limits")
            set_(key, q)
        s = np.asarray(self.s_star, dtype=float)
        if s.ndim != 2 or s.shape[0] != 2 or s.shape[1] != 4:
            raise ModelError("target.desired_features_px", s.tolist(), "8 numbers u1, v1, ..., u4, v4 (four points)")
        set_("s_star", s)
        checks = [
            ("target.desired_depth_m", self.Z_star, 0.05 <= self.Z_star <= 20, "a depth in 0.05..20 m"),
            ("control.lambda", self.lam, 0 < self.lam <= 1, "a gain per iteration in (0, 1]"),
            ("control.frame_period_s", self.frame_period, 1e-5 <= self.frame_period <= 10, "a period in 1e-5..10 s"),
            ("termination.tolerance_px", self.tolerance_px, 0 < self.tolerance_px < self.square_px / 2, f"a tolerance in (0, {self.square_px / 2:g}) px"),
            ("termination.t_max_s", self.t_max, 0 < self.t_max <= 3600, "a duration in (0, 3600] s"),
            ("hybrid.zeno_window_s", self.zeno_window, 0 < self.zeno_window <= 10, "a window in (0, 10] s"),
            ("perturbation.joint_sigma_deg", self.joint_sigma_deg, 0 <= self.joint_sigma_deg <= 90, "a standard deviation in 0..90 deg"),
        ]
        if self.beta is not None:
            checks.append(("control.beta_s", self.beta, 0 < self.beta <= 1000, "a time constant in (0, 1000] s"))
        checks.append(("hybrid.hysteresis_px", self.hysteresis_px, 0 <= self.hysteresis_px < self.square_px / 2, f"a width in [0, {self.square_px / 2:g}) px"))
        if self.min_dwell is not None:
            checks.append(("hybrid.min_dwell_s", self.min_dwell, 0 <= self.min_dwell <= self.t_max, "a dwell in [0, t_max] s"))
        if self.max_step is not None:
            checks.append(("hybrid.max_step_s", self.max_step, 0 < self.max_step <= self.t_max, "a step in (0, t_max] s"))
        if self.strategy not in ("ibvs", "hold", "predict"):
            raise ModelError("strategy", self.strategy, "one of ibvs, hold, predict")
        if not (isinstance(self.zeno_jumps, int) and 2 <= self.zeno_jumps <= 100_000):
            raise ModelError("hybrid.zeno_jumps", self.zeno_jumps, "an integer in 2..100000")
        for name, val, ok, allowed in checks:
            if not (np.isfinite(val) and ok):
                raise ModelError(name, val, allowed)
        eMc = np.asarray(self.eMc, dtype=float)
        if eMc.shape != (4, 4) or not np.allclose(eMc[:3, :3] @ eMc[:3, :3].T, np.eye(3), atol=1e-9):
            raise ModelError("camera_mount", eMc.tolist(), "a rigid 4x4 transform")
        set_("eMc", eMc)
        set_("regions", Regions(self.camera.width, self.camera.height, self.band_px, self.square_px, s))
        # The target: s* back-projected at depth Z* from the desired camera pose.
        P_c = self.camera.backproject(s, self.Z_star)
        centroid = P_c.mean(axis=1)
        set_("P_o", P_c - centroid[:, None])
        set_("wMo", self.robot.fkine(self.q_star) @ eMc @ sm.transl(*centroid))
        P_c0 = sm.transform_points(sm.inv(self.robot.fkine(self.q0) @ eMc) @ self.wMo, self.P_o)
        if np.any(P_c0[2] <= 0.01):
            raise ModelError("initial.q_deg", np.degrees(self.q0).round(3).tolist(), "a start with the target in front of the camera")
        uv0 = self.camera.project(P_c0)
        if np.any(self.camera.border_margin(uv0) <= 0):
            raise ModelError("initial.q_deg", np.degrees(self.q0).round(3).tolist(), "a start with all four features inside the image")

    # ----------------------------------------------------------------- derived quantities
    @property
    def gain(self) -> float:
        """Continuous-time IBVS gain ``k = λ / T`` in 1/s (see :mod:`ebvs_hybrid.control`)."""
        return self.lam / self.frame_period

    @property
    def beta_s(self) -> float:
        """Prediction time constant β (s); default ``T/λ = 1/k``, the loop's own."""
        return self.beta if self.beta is not None else self.frame_period / self.lam

    @property
    def dwell(self) -> float:
        """Minimum dwell between switches (s); default one frame period, as the real loop."""
        return self.min_dwell if self.min_dwell is not None else self.frame_period

    @property
    def step_bound(self) -> float:
        return self.max_step if self.max_step is not None else self.frame_period / 2

    @property
    def cMo_star(self) -> np.ndarray:
        return sm.transl(*(self.camera.backproject(self.s_star, self.Z_star).mean(axis=1)))

    def replace(self, **changes) -> "Scenario":
        """A copy with some fields changed, validated again."""
        return dataclasses.replace(self, **changes)

    def with_frame_period(self, T: float) -> "Scenario":
        """The same continuous-time loop sampled at period ``T``: ``λ`` scales with ``T`` so
        that ``k = λ/T`` and β stay fixed."""
        return self.replace(frame_period=T, lam=self.gain * T, beta=self.beta_s)

    # --------------------------------------------------------------------------- I/O
    @classmethod
    def from_dict(cls, data: dict) -> "Scenario":
        f = Fields(data, "")
        name = f.string("name")
        description = f.string("description", "")
        strategy = f.string("strategy", "predict", choices=["ibvs", "hold", "predict"])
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
        s_flat = tgt.vector("desired_features_px", 8, lo=-1e5, hi=1e5)
        Z_star = tgt.number("desired_depth_m", gt=0)
        q_star = np.radians(tgt.vector("desired_q_deg", n, lo=-720, hi=720))
        tgt.done()
        ini = f.sub("initial")
        q0 = np.radians(ini.vector("q_deg", n, lo=-720, hi=720))
        ini.done()
        reg = f.sub("regions", required=False)
        band = reg.number("band_px", 60.0, gt=0)
        square = reg.number("square_px", 60.0, gt=0)
        reg.done()
        ctl = f.sub("control", required=False)
        lam = ctl.number("lambda", 0.1, gt=0, le=1)
        T = ctl.number("frame_period_s", 0.04, gt=0)
        inter = ctl.string("interaction", "current", choices=[i.value for i in Interaction])
        beta = ctl.number("beta_s", None, gt=0)
        ctl.done()
        term = f.sub("termination", required=False)
        tol = term.number("tolerance_px", 0.5, gt=0)
        t_max = term.number("t_max_s", 30.0, gt=0)
        term.done()
        hyb = f.sub("hybrid", required=False)
        zj = hyb.integer("zeno_jumps", 50, ge=2, le=100_000)
        zw = hyb.number("zeno_window_s", 0.01, gt=0)
        max_step = hyb.number("max_step_s", None, gt=0)
        min_dwell = hyb.number("min_dwell_s", None, ge=0)
        hysteresis = hyb.number("hysteresis_px", 0.0, ge=0)
        hyb.done()
        pert = f.sub("perturbation", required=False)
        sigma = pert.number("joint_sigma_deg", 2.0, ge=0)
        pert.done()
        f.done()
        return cls(
            name=name, description=description, robot=robot, camera=camera, eMc=eMc,
            s_star=s_flat.reshape(4, 2).T, Z_star=Z_star, q_star=q_star, q0=q0,
            band_px=band, square_px=square, lam=lam, frame_period=T, interaction=inter,
            beta=beta, tolerance_px=tol, t_max=t_max, zeno_jumps=zj, zeno_window=zw,
            max_step=max_step, min_dwell=min_dwell, hysteresis_px=hysteresis, joint_sigma_deg=sigma,
            strategy=strategy,
        )

    def to_dict(self) -> dict:
        """A self-contained TOML-ready table (robot and camera inline) that
        :meth:`from_dict` reads back to an equal scenario."""
        rpy = np.degrees(sm.tr2rpy(self.eMc))
        d = {
            "name": self.name,
            "description": self.description,
            "strategy": self.strategy,
            "robot": robot_to_table(self.robot),
            "camera": camera_to_table(self.camera),
            "camera_mount": {"translation_m": self.eMc[:3, 3].tolist(), "rpy_deg": rpy.round(12).tolist()},
            "target": {
                "desired_features_px": self.s_star.T.reshape(-1).tolist(),
                "desired_depth_m": self.Z_star,
                "desired_q_deg": np.degrees(self.q_star).round(12).tolist(),
            },
            "initial": {"q_deg": np.degrees(self.q0).round(12).tolist()},
            "regions": {"band_px": self.band_px, "square_px": self.square_px},
            "control": {"lambda": self.lam, "frame_period_s": self.frame_period, "interaction": self.interaction.value},
            "termination": {"tolerance_px": self.tolerance_px, "t_max_s": self.t_max},
            "hybrid": {"zeno_jumps": self.zeno_jumps, "zeno_window_s": self.zeno_window, "hysteresis_px": self.hysteresis_px},
            "perturbation": {"joint_sigma_deg": self.joint_sigma_deg},
        }
        if self.beta is not None:
            d["control"]["beta_s"] = self.beta
        if self.max_step is not None:
            d["hybrid"]["max_step_s"] = self.max_step
        if self.min_dwell is not None:
            d["hybrid"]["min_dwell_s"] = self.min_dwell
        return d


_FIELD = {"q_star": "target.desired_q_deg", "q0": "initial.q_deg"}


def scenario_names() -> list[str]:
    """Names of the built-in scenarios."""
    return builtin_names("scenarios")


def load_scenario(name_or_path) -> Scenario:
    """A built-in scenario by name (``paper-5.1``, ``paper-5.2``, …) or a TOML file path."""
    if isinstance(name_or_path, Scenario):
        return name_or_path
    text = str(name_or_path)
    if text in scenario_names():
        return Scenario.from_dict(read_toml(builtin_path("scenarios", text), "scenario"))
    path = Path(text)
    if not path.suffix == ".toml" and not path.exists():
        raise ModelError("scenario", text, "a built-in name (" + ", ".join(scenario_names()) + ") or a .toml file")
    return Scenario.from_dict(read_toml(path, "scenario"))


def scenario_to_toml(sc: Scenario) -> str:
    """TOML text that ``load_scenario`` (and ``ebvs simulate FILE``) accepts unchanged."""
    import tomli_w

    return tomli_w.dumps(sc.to_dict())
