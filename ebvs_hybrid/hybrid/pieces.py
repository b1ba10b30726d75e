"""The scheme's maths, piece by piece: where the one definition of each lives.

Every engine and backend evaluates these functions, written once against the operations
interface of :mod:`ebvs_hybrid.jit.ops` (numpy for the reference, CasADi expressions for the
compiled kernels, which look each one up through its module when they trace). The table of
docs/design.md, *One model*, is this tuple; ``tests/test_one_model.py`` perturbs each piece and
checks that every backend of both engines changes alike.

>>> [p.name for p in PIECES][:2]
['camera chain', 'projection']
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

__all__ = ["Piece", "PIECES", "piece_modules"]


@dataclass(frozen=True)
class Piece:
    """One piece of the maths: its name, what it computes and the function that defines it."""

    name: str
    what: str
    module: str
    function: str

    def resolve(self):
        return getattr(importlib.import_module(self.module), self.function)


PIECES = (
    Piece(
        "camera chain",
        "cMw(q) and the camera Jacobian cJ(q) from the DH table",
        "ebvs_hybrid.model.robot",
        "camera_chain",
    ),
    Piece("projection", "u = fx X/Z + cx, v = fy Y/Z + cy (eq. 2)", "ebvs_hybrid.model.camera", "project"),
    Piece("interaction matrix", "L(s, Z), two rows a point", "ebvs_hybrid.model.camera", "interaction_rows"),
    Piece("L̂ choice", "current, desired or mean", "ebvs_hybrid.servo.control", "interaction_hat"),
    Piece("control law", "v_c = -k L̂⁺ (s - s*) (eq. 1, 6)", "ebvs_hybrid.servo.control", "ibvs_twist"),
    Piece(
        "adaptive gain",
        "k(x) = (k0 - k∞) exp(-k'0 x / (k0 - k∞)) + k∞, x = ‖s - s*‖∞",
        "ebvs_hybrid.servo.control",
        "adaptive_gain",
    ),
    Piece(
        "switch smoothing",
        "v + exp(-μ (t - t_s)) v_offset in ON after an OFF→ON switch",
        "ebvs_hybrid.servo.control",
        "smoothed_twist",
    ),
    Piece("pixel noise", "s = s_true + n, one draw per frame", "ebvs_hybrid.servo.uncertainty", "measured_features"),
    Piece("depth estimate", "Ẑ = Z (1 + δ_Z) in L̂", "ebvs_hybrid.servo.uncertainty", "depth_estimate"),
    Piece("joint rates", "q̇ = cJ⁺ v_c by damped least squares", "ebvs_hybrid.model.robot", "rates"),
    Piece(
        "speed limits",
        "q̇ / max(1, maxᵢ |q̇ᵢ|/q̇ᵢmax) (scale) or clip(q̇, ±q̇max)",
        "ebvs_hybrid.model.actuator",
        "saturate",
    ),
    Piece(
        "rate ratio",
        "r = maxᵢ |q̇_c,i|/q̇ᵢmax of the command: scale's divisor and the speed-limit metrics' record",
        "ebvs_hybrid.model.actuator",
        "rate_ratio",
    ),
    Piece(
        "servo rate",
        "ẇ = sat_q̈max((saturate(q̇_c) - w)/τ), q̇ = w: the joint-velocity servo's flow (continuous engine)",
        "ebvs_hybrid.model.actuator",
        "servo_rate",
    ),
    Piece(
        "servo step",
        "(w(h), ∫w) of the servo under a command held over a frame: servo_rate's exact solution (sampled engine)",
        "ebvs_hybrid.model.actuator",
        "servo_step",
    ),
    Piece("prediction path", "cMo(α), seed and camera-line (eq. 7-8)", "ebvs_hybrid.servo.path_params", "path_pose"),
    Piece(
        "planned path",
        "exp(δ(α)^) cMo_line(α), δ linear between the planner's waypoints (predict-fov)",
        "ebvs_hybrid.servo.fov_path",
        "planned_path_pose",
    ),
    Piece(
        "odometry prediction",
        "P̂_c = cMw(q) ŵMo oP with the controller's kinematics (odometry)",
        "ebvs_hybrid.servo.odometry",
        "odometry_points",
    ),
    Piece(
        "target pose",
        "wMo(t) = wMo0 transl(x, y, 0) Rz(θ) of the pushed plate's planar pose (a moving target)",
        "ebvs_hybrid.model.moving_target",
        "target_pose",
    ),
    Piece(
        "held twist",
        "the camera twist of a flange twist held in the base frame",
        "ebvs_hybrid.model.geometry",
        "held_twist",
    ),
    Piece("guards", "g_band, g_square and the border margin", "ebvs_hybrid.hybrid.regions", "guard_values"),
    Piece("membership", "the Schmitt rule with its dead zone", "ebvs_hybrid.hybrid.jumps", "schmitt"),
    Piece(
        "wake margin",
        "g_wake = wake_px - ‖s - s_ego‖∞ (the event camera's wake of an OFF mode)",
        "ebvs_hybrid.hybrid.wake",
        "wake_margin",
    ),
)


def piece_modules() -> tuple:
    """The modules that hold the pieces (their source keys the compiled kernels' caches)."""
    return tuple(importlib.import_module(m) for m in sorted({p.module for p in PIECES}))
