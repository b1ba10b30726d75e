"""A target plate that slides on the table after a push: planar rigid-body motion by pymunk.

The static-target assumption (docs/design.md, *The plant*) is what the features' prediction rests on: in
OFF_PREDICT the controller extrapolates the features from the last image *as if the target
did not move*. This module breaks that assumption in a controlled way. A scenario's table
``[target.motion]`` describes a push; :func:`build_motion` simulates the plate and returns a
:class:`TargetMotion` whose ``wMo(t)`` the plant uses instead of the static ``wMo``.

The model
---------
- **The plane.** The target frame ``o`` has its origin at the marks' centroid and its x-y
  plane in the plane of the marks (``P_o`` has ``z = 0``, :mod:`ebvs_hybrid.scenario.definition`). The
  plate lies on the table in that plane (in the paper scenarios the o-frame z axis is the
  world's -z: the plane is horizontal), so its motion is planar: the pose of the plate's
  centre ``(x, y, θ)`` in the o-frame plane, and
  ``wMo(t) = wMo0 · transl(x, y, 0) · Rz(θ)``. The plate is a uniform rectangle of
  ``plate_size_m`` centred on the marks' centroid, at rest until ``push_time_s``.
- **The push.** At ``push_time_s`` the plate is given the velocity ``push_velocity_mps``
  (o-frame x, y) and the angular velocity ``push_angular_velocity_dps`` (about the o-frame
  z axis): an impulse, so the motion starts with a velocity jump and ``wMo(t)`` stays
  continuous.
- **Friction with the table.** pymunk's top-down worlds have no ground, so Coulomb friction
  is applied in the plate's velocity callback each step: the speed drops by ``μ g dt`` and
  the angular speed by ``μ g r̄ / k² · dt`` (``r̄``: the plate's mean distance from its centre,
  ``k² = (w² + h²)/12`` its squared radius of gyration; uniform pressure), each clamped at
  zero, so the plate stops in a finite time and stays stopped (static friction holds it).
  Assumption: the translational and rotational friction are decoupled (the exact Coulomb
  force on a plate that slides *and* spins is smaller than ``μ m g``); for a pure slide the
  stopping distance is the textbook ``v²/(2 μ g)``.
- **The wall** (optional ``[target.motion.wall]``): a static segment in the plane through
  ``point_m``, along the direction ``angle_deg`` (from the o-frame x axis), ``length_m``
  long, 5 mm thick. Pymunk resolves the contact; the plate's elasticity is 1 and the wall's is
  ``restitution``, so the normal velocity reverses scaled by ``restitution`` (pymunk
  multiplies the two); ``friction`` is the plate-wall contact friction (default 0: the
  tangential velocity is kept).
- **Sampling.** The simulation steps at ``step_s`` (default 1 ms) from the push until the
  plate is at rest (or until ``t_max``) and records ``(x, y, θ)`` after every step;
  ``wMo(t)`` interpolates the samples linearly (continuous in ``t``), is ``wMo0`` before the
  push and the final pose after the plate stops. Everything is deterministic: the same
  spec gives the same samples, bit for bit (no randomness, a fixed step and a fixed
  solver iteration count); samples are cached per spec.

Example
-------
>>> import numpy as np
>>> m = build_motion({"push_time_s": 0.5, "push_velocity_mps": [0.3, 0.0], "friction": 0.3}, np.eye(4), 5.0)
>>> bool(np.allclose(m.wMo(0.4), np.eye(4)))
True
>>> round(m.planar(5.0)[0], 3)  # ≈ v²/(2μg) = 0.0153 m
0.015
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.jit.ops import NUMPY, add, mul
from ebvs_hybrid.model.model_files import Fields

__all__ = [
    "build_motion",
    "parse_spec",
    "simulate_plate",
    "target_pose",
    "MotionSpec",
    "WallSpec",
    "PlateTrajectory",
    "TargetMotion",
]

FIELD = "target.motion"
WALL_RADIUS_M = 0.005  # half the wall's thickness
MAX_STEPS = 2_000_000  # a bound on one simulation's steps (nothing may hang)


@dataclass(frozen=True)
class WallSpec:
    point: tuple  # (x, y) m, o-frame plane
    angle: float  # rad, direction of the wall line from the o-frame x axis
    length: float  # m
    restitution: float
    friction: float

    @property
    def direction(self) -> np.ndarray:
        return np.array([math.cos(self.angle), math.sin(self.angle)])

    @property
    def endpoints(self) -> tuple[tuple, tuple]:
        c, d = np.array(self.point), 0.5 * self.length * self.direction
        return tuple(c - d), tuple(c + d)


@dataclass(frozen=True)
class MotionSpec:
    push_time: float  # s
    push_velocity: tuple  # (vx, vy) m/s, o-frame plane
    push_angular_velocity: float  # rad/s about the o-frame z axis
    friction: float  # Coulomb coefficient plate-table
    gravity: float  # m/s²
    plate_size: tuple  # (w, h) m
    step: float  # s
    wall: WallSpec | None = None


def parse_spec(spec: dict, t_max: float) -> MotionSpec:
    """Validate a ``[target.motion]`` table; a bad value raises a one-line
    :class:`~ebvs_hybrid.errors.ModelError` with its dotted field name."""
    f = Fields(spec, FIELD)
    push_time = f.number("push_time_s", ge=0)
    if push_time >= t_max:
        raise ModelError(
            f.name("push_time_s"), spec["push_time_s"], f"a time in [0, {t_max:g}) s (before termination.t_max_s)"
        )
    v = f.vector("push_velocity_mps", 2, lo=-10, hi=10)
    w = f.number("push_angular_velocity_dps", 0.0, ge=-3600, le=3600)
    mu = f.number("friction", 0.3, ge=0, le=5)
    g = f.number("gravity_mps2", 9.81, gt=0, le=100)
    size = f.vector("plate_size_m", 2, default=[0.2, 0.2], lo=0.01, hi=5)
    step = f.number("step_s", 1e-3, ge=1e-5, le=0.01)
    wall = None
    if f.has("wall"):
        wf = f.sub("wall")
        point = wf.vector("point_m", 2, lo=-10, hi=10)
        angle = wf.number("angle_deg", 0.0, ge=-360, le=360)
        length = wf.number("length_m", 2.0, gt=0, le=100)
        restitution = wf.number("restitution", 0.5, ge=0, le=1)
        wall_mu = wf.number("friction", 0.0, ge=0, le=5)
        wf.done()
        wall = WallSpec(tuple(float(x) for x in point), math.radians(angle), length, restitution, wall_mu)
    f.done()
    if (t_max - push_time) / step > MAX_STEPS and mu == 0:
        raise ModelError(
            f.name("step_s"),
            spec.get("step_s", step),
            f"a step giving at most {MAX_STEPS} steps from the push to t_max (or friction > 0)",
        )
    ms = MotionSpec(
        push_time=push_time,
        push_velocity=tuple(float(x) for x in v),
        push_angular_velocity=math.radians(w),
        friction=mu,
        gravity=g,
        plate_size=tuple(float(x) for x in size),
        step=step,
        wall=wall,
    )
    if wall is not None and _wall_overlaps_plate(ms):
        raise ModelError(
            f"{FIELD}.wall.point_m",
            list(wall.point),
            f"a wall clear of the plate at rest ({size[0]:g} x {size[1]:g} m centred on the marks' centroid)",
        )
    return ms


# ---------------------------------------------------------------------- the simulation
@dataclass(frozen=True)
class PlateTrajectory:
    """Samples of the plate's planar pose and velocity from the push on."""

    t: np.ndarray  # (K,) s, from push_time by step
    pose: np.ndarray  # (K, 3) x, y m and θ rad (unwrapped), o-frame plane
    velocity: np.ndarray  # (K, 3) vx, vy m/s and ω rad/s
    t_stop: float | None  # when the plate came to rest (None: still moving at t_max)


def _mean_radius(w: float, h: float, n: int = 400) -> float:
    """Mean distance from the centre over a uniform ``w × h`` rectangle (midpoint rule)."""
    x = (np.arange(n) + 0.5) / n - 0.5
    X, Y = np.meshgrid(x * w, x * h)
    return float(np.mean(np.hypot(X, Y)))


def _space(ms: MotionSpec):
    import pymunk

    space = pymunk.Space()
    space.gravity = (0.0, 0.0)
    space.iterations = 20
    space.collision_slop = 1e-5  # m (pymunk's default, 0.1, is meant for pixels)
    space.sleep_time_threshold = float("inf")
    w, h = ms.plate_size
    mass = 1.0  # the motion does not depend on it
    body = pymunk.Body(mass, pymunk.moment_for_box(mass, (w, h)))
    body.position = (0.0, 0.0)
    plate = pymunk.Poly.create_box(body, (w, h))
    plate.elasticity = 1.0
    plate.friction = 1.0
    space.add(body, plate)
    if ms.wall is not None:
        a, b = ms.wall.endpoints
        seg = pymunk.Segment(space.static_body, a, b, WALL_RADIUS_M)
        seg.elasticity = ms.wall.restitution
        seg.friction = ms.wall.friction
        space.add(seg)
    return space, body, plate


def _wall_overlaps_plate(ms: MotionSpec) -> bool:
    space, _, plate = _space(ms)
    return bool(space.shape_query(plate))


@functools.lru_cache(maxsize=64)
def simulate_plate(ms: MotionSpec, t_max: float) -> PlateTrajectory:
    """Run the pymunk simulation of one push from ``ms.push_time`` until the plate rests or
    ``t_max``; cached per ``(spec, t_max)`` (the arrays are read-only)."""
    import pymunk

    space, body, _ = _space(ms)
    w, h = ms.plate_size
    a_lin = ms.friction * ms.gravity  # m/s²
    a_ang = a_lin * _mean_radius(w, h) / ((w * w + h * h) / 12.0)  # rad/s²

    def friction(body, gravity, damping, dt):
        pymunk.Body.update_velocity(body, (0.0, 0.0), 1.0, dt)
        vx, vy = body.velocity
        speed = math.hypot(vx, vy)
        scale = max(0.0, 1.0 - a_lin * dt / speed) if speed > 0 else 0.0
        body.velocity = (vx * scale, vy * scale)
        om = body.angular_velocity
        body.angular_velocity = math.copysign(max(0.0, abs(om) - a_ang * dt), om)

    body.velocity_func = friction
    body.velocity = ms.push_velocity
    body.angular_velocity = ms.push_angular_velocity
    dt = ms.step
    n_max = min(MAX_STEPS, int(math.ceil((t_max - ms.push_time) / dt)))
    t, pose, vel = [ms.push_time], [(0.0, 0.0, 0.0)], [(*ms.push_velocity, ms.push_angular_velocity)]
    t_stop = None
    for k in range(1, n_max + 1):
        space.step(dt)
        (x, y), th = body.position, body.angle
        (vx, vy), om = body.velocity, body.angular_velocity
        t.append(ms.push_time + k * dt)
        pose.append((x, y, th))
        vel.append((vx, vy, om))
        if vx == 0.0 and vy == 0.0 and om == 0.0:
            t_stop = t[-1]
            break
    out = PlateTrajectory(np.array(t), np.array(pose), np.array(vel), t_stop)
    for arr in (out.t, out.pose, out.velocity):
        arr.setflags(write=False)
    return out


def target_pose(ops, R0, p0, x, y, theta):
    """The target's pose ``wMo = wMo0 · transl(x, y, 0) · Rz(θ)`` as ``(R rows, p)`` from the
    rest pose ``wMo0 = [R0, p0]`` and the plate's planar pose ``(x, y, θ)`` (the one definition
    of a moving target's pose: the reference's :meth:`TargetMotion.wMo` and the flow kernel's
    world points, :mod:`~ebvs_hybrid.engines.codegen.flow_kernel`)::

        R = R0 Rz(θ),   p = R0 [x, y, 0]ᵀ + p0

    >>> R, p = target_pose(NUMPY, ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)), (0.0, 0.0, 1.0), 0.1, 0.0, 0.0)
    >>> [float(x) for x in p], [float(x) for x in R[0]]
    ([0.1, 0.0, 1.0], [1.0, 0.0, 0.0])
    """
    c, s = ops.cos(theta), ops.sin(theta)
    R = [[add(mul(r[0], c), mul(r[1], s)), add(mul(r[0], -s), mul(r[1], c)), r[2]] for r in R0]
    p = [add(add(mul(r[0], x), mul(r[1], y)), p0[i]) for i, r in enumerate(R0)]
    return R, p


class TargetMotion:
    """The target's pose over time: ``wMo(t) = wMo0 · transl(x(t), y(t), 0) · Rz(θ(t))`` (:func:`target_pose`)."""

    def __init__(self, spec: MotionSpec, wMo0: np.ndarray, trajectory: PlateTrajectory):
        self.spec = spec
        self.wMo0 = np.array(wMo0, dtype=float)
        self.trajectory = trajectory
        self.rest = (tuple(map(tuple, self.wMo0[:3, :3].tolist())), tuple(self.wMo0[:3, 3].tolist()))  # (R0, p0)

    @property
    def t_push(self) -> float:
        return self.spec.push_time

    @property
    def t_stop(self) -> float | None:
        return self.trajectory.t_stop

    def planar(self, t: float) -> tuple[float, float, float]:
        """``(x, y, θ)`` of the plate at ``t`` (o-frame plane; zero before the push)."""
        tr = self.trajectory
        x, y, th = (float(np.interp(t, tr.t, tr.pose[:, i])) for i in range(3))
        return x, y, th

    def wMo(self, t: float) -> np.ndarray:
        """The target's pose at ``t`` (:func:`target_pose` of the plate's :meth:`planar` pose)."""
        if t <= self.spec.push_time:
            return self.wMo0
        R, p = target_pose(NUMPY, *self.rest, *self.planar(t))
        out = np.eye(4)
        out[:3, :3], out[:3, 3] = R, p
        return out

    def bounces(self) -> list[float]:
        """Times at which the plate's velocity towards the wall reversed."""
        if self.spec.wall is None:
            return []
        d = self.spec.wall.direction
        n = np.array([-d[1], d[0]])
        vn = self.trajectory.velocity[:, :2] @ n
        side = np.sign(-np.array(self.spec.wall.point) @ n) or 1.0  # the plate's side
        vn = vn * side  # < 0: towards the wall
        k = np.nonzero((vn[:-1] < 0) & (vn[1:] > 0))[0]
        return [float(self.trajectory.t[i + 1]) for i in k]

    def summary(self) -> dict:
        """Push, stop, displacement and bounces, for reports."""
        x, y, th = self.trajectory.pose[-1]
        return {
            "push_time_s": self.t_push,
            "push_speed_mps": float(np.hypot(*self.spec.push_velocity)),
            "stop_time_s": self.t_stop,
            "displacement_m": float(np.hypot(x, y)),
            "rotation_deg": float(np.degrees(th)),
            "bounces": len(self.bounces()),
        }

    def __repr__(self):
        s = self.summary()
        return (
            f"TargetMotion(push at {s['push_time_s']:g} s, {s['push_speed_mps']:g} m/s, "
            f"moved {s['displacement_m']:.4f} m, {s['bounces']} bounce(s))"
        )


def build_motion(spec: dict, wMo0: np.ndarray, t_max: float) -> TargetMotion:
    """Validate ``spec`` (the ``[target.motion]`` table), simulate the plate and return its
    :class:`TargetMotion` around the static pose ``wMo0``."""
    ms = parse_spec(spec, float(t_max))
    return TargetMotion(ms, wMo0, simulate_plate(ms, float(t_max)))
