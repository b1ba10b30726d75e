"""The continuous engine's flow, guards and rate bounds, traced once per scenario and compiled.

Three :class:`casadi.Function` s are built from the same scalar code (CasADi ``SX``, model
constants folded in as Python floats, the scalar helpers of :mod:`ebvs_hybrid.jit.runtime`),
compiled by the system C compiler into one shared library cached on disk under a key of the
spec and of the tracing code (:func:`library`: a warm process loads it without tracing),
each called through its zero-copy buffer interface (~1-2 µs of Python a call):

``point(t, y, m)`` — everything the engine needs at one state ``y``, for the mode ``m``
(``y = q``, or with the spec's ``servo`` the joints and their rates, ``y = [q; w]``, whose
flow ``[w; ẇ]`` is :func:`~ebvs_hybrid.model.actuator.servo_rate` of the saturated command):

- the camera-frame kinematics in one backward pass (``cMw`` and the camera Jacobian
  ``cJ(q)``, column ``i`` = ``[o_i × z_i; z_i]``), the points ``P_c = cMw wP`` (for a moving
  target ``wP = wMo(t) oP``, :func:`~ebvs_hybrid.model.moving_target.target_pose` of the
  plate's pose at the evaluation's time, an input: :func:`target_slot`) and pixels
  ``s = (fx X/Z + cx, fy Y/Z + cy)``;
- the camera twist of the mode (:data:`MODE_LAYOUT`): ON ``v = -k L̂⁺ (s - s*)`` on the true
  features; OFF_HOLD the held camera twist ``v_hold``, or (``hold_base``) the held flange
  twist of the base frame seen from the camera, ``v = [cRw v_e + ᶜp_e × (cRw ω); cRw ω]``
  (= :func:`ebvs_hybrid.model.geometry.camera_twist`); OFF_PREDICT the law on the features of the
  straight path at ``α = 1 - exp(-max(t - t_0, 0)/β)``: ``cMo(α) = [R_s exp(α ω), t(α)]``,
  ``t(α) = t_s + α (t_e - t_s)`` (``seed``) or ``-R(α)(ᵒp_s + α (ᵒp_e - ᵒp_s))``
  (``camera-line``), as :class:`~ebvs_hybrid.servo.prediction.FeaturePredictor`;
  ``L̂⁺ e = (L̂ᵀL̂)⁻¹ L̂ᵀ e`` by a Cholesky solve and one step of iterative refinement;
- the joint rates ``q̇ = Jᵀ (J Jᵀ)⁻¹ v`` (one refinement step), which is
  :func:`~ebvs_hybrid.model.robot.dls_inverse` exactly when ``σ_min(J) > 0.02``: the certificate
  ``cert_j`` (positive Cholesky pivots of ``J Jᵀ - 0.02² I``); ``cert_l``: ``L̂ᵀL̂`` positive
  definite. An evaluation without both certificates is redone by the caller with the
  reference functions; the command's rate ratio ``r = maxᵢ |q̇_c,i| / q̇_max,i`` before the
  saturation (``ratio``, :func:`~ebvs_hybrid.model.actuator.rate_ratio`; NaN for a robot
  without speed limits), which the speed-limit metrics read at the arc's samples;
- the region guards ``g_band = band - min(u, W - u, v, H - v)``, ``g_square = square/2 -
  max(|u - u*|, |v - v*|)`` (feature-major), the *extras* ``[tol - ‖s - s*‖∞, min Z - Z_min,
  min border margin, joint-limit margin, σ-margin, z_retreat - mean Z]`` (the σ-margin is
  1.0 when ``cert_j`` holds, else NaN: the caller computes ``σ_min(cJ) - 1e-3``);
- the scan's image Jacobian ``A = L(s, Z) cJ(q)`` (2N × n, rows ``u1, v1, ...``);
- with an event camera (the spec's ``wake_px``), the wake guard of :mod:`~ebvs_hybrid.hybrid.wake`
  on the believed world points ``ŵP`` before the time slots (:func:`wake_offset`): the
  features they give through the controller's chain and intrinsics, ``s_ego``, the margin
  ``g_wake = wake_px - ‖s - s_ego‖∞`` (:func:`~ebvs_hybrid.hybrid.wake.wake_margin`), the gaps
  ``d = s - s_ego`` and their Jacobian ``A - A_ego``, ``A_ego = L̂(s_ego, Z_ego) cĴ(q)`` (the
  scan's rate bound of the wake margin); empty outputs for a frame camera.

``step(t, h, prev, m, ...)`` — one Dormand–Prince 5(4) step exactly as scipy's ``RK45``
(its tableau ``A, B, C, E`` read from the class): ``K_0 = f``, ``K_s = F(t + c_s h, y + h
Σ_j a_sj K_j)``, ``y_new = y + h Σ_s b_s K_s``, ``K_6 = F(t + h, y_new)``, the error norm
``‖h Σ_s e_s K_s / (atol + max(|y|, |y_new|) rtol)‖₂ / √n``, the certificates of all seven
evaluations, the point outputs at ``y_new`` (one *row*, :func:`row_layout`; the previous
row ``prev`` gives ``y``, ``f`` and the event values), and the step end's event values
``ev = [g + shift, extras]`` with ``active = any((g_prev ≤ 0 ≤ ev) ∧ dir > 0 ∨ (g_prev ≥ 0
≥ ev) ∧ dir < 0)`` (solve_ivp's ``find_active_events``), and the certified scan's verdict on
the step (:mod:`~ebvs_hybrid.engines.codegen.scan_kernel`: settled, or bracketed with its crossing
margins, or neither).

``dense(x, h, y_a, Q, side)`` — the scan's watched margins and the pixels on a step's dense
output ``y(x) = y_a + h Σ_j Q_j x^(j+1)`` (:func:`dense_math`; its root finders' one call).
"""

from __future__ import annotations

import dataclasses
import math

from ebvs_hybrid.engines.codegen import kernel_parts as kp
from ebvs_hybrid.engines.codegen.flow_layout import (
    MODE_LAYOUT,
    MODE_SIZE,
    N_EXTRAS,
    ROW_PARTS,
    TIME_SLOTS,
    dense_size,
    mode_size,
    noise_slot,
    row_layout,
    target_slot,
    wake_offset,
)
from ebvs_hybrid.engines.codegen.scan_kernel import step_tests
from ebvs_hybrid.engines.compiled_coverage import odometry_flow, planned_waypoints
from ebvs_hybrid.hybrid import regions, wake
from ebvs_hybrid.hybrid.strategies.base import Flow
from ebvs_hybrid.jit.ops import add, all_of, dot, fmax_all, fmin_all, mul
from ebvs_hybrid.model import actuator, geometry, moving_target, robot
from ebvs_hybrid.servo import control, fov_path, odometry, path_params, uncertainty

__all__ = [
    "ContinuousSpec",
    "row_layout",
    "flow_math",
    "point_math",
    "step_math",
    "dense_math",
    "STEP_INPUTS",
    "STEP_OUTPUTS",
    "POINT_OUTPUTS",
    "MODE_LAYOUT",
    "MODE_SIZE",
    "mode_size",
    "target_slot",
    "noise_slot",
    "dense_size",
    "TIME_SLOTS",
    "N_EXTRAS",
    "SIGMA_DLS",
    "wake_offset",
]

SIGMA_DLS = 0.02  # robot.dls_inverse's sigma_min: no damping above it
POINT_OUTPUTS = (
    "qd",
    "v",
    "s_ctrl",
    "ratio",
    "uv",
    "Pc",
    "guards",
    "extras",
    "A",
    "J",
    "flags",
    "wake",
    "gap",
    "Aw",
)  # flags: cert_j, cert_l, finite; wake, gap, Aw: the wake guard's (empty without an event camera)


# ------------------------------------------------------------------------------ the spec
@dataclasses.dataclass(frozen=True)
class ContinuousSpec:
    """The constants of one scenario that the functions fold in (Python floats)."""

    links: tuple  # per link (a, d, cos α, sin α, offset)
    cMe: tuple  # (R rows, p) of inv(eMc)
    P_w: tuple  # world points, 3 rows of N
    P_o: tuple  # target-frame points, 3 rows of N
    cam: tuple  # fx, fy, cx, cy, W, H
    s_star: tuple
    band: float
    half_square: float
    qlim: tuple
    gain: float
    tolerance: float
    interaction: str
    L_star: tuple
    L_star_pinv: tuple
    z_min: float
    path: str  # "seed" | "camera-line"
    adaptive: tuple | None = None  # (k0, k∞, k'0) of the adaptive gain (1/s), None: the constant gain
    smooth_mu: float = 0.0  # μ of the switch smoothing (1/s), 0: none
    cam_model: tuple | None = None  # the controller's intrinsics (focal error), None: cam
    depth_scale: float = 1.0  # the controller's depths in L̂ are Z · depth_scale (depth error)
    cMe_model: tuple | None = None  # (R rows, p) of inv(eMc_model), the controller's hand-eye; None: cMe
    qd_max: tuple | None = None  # the robot's joint speed limits (rad/s), None: none known
    saturation: str | None = None  # "scale" | "clip" when the limits are on, None: the ideal arm
    odometry: bool = False  # the odometry flow: pred selects the law on the prediction from m's ŵP, not the path
    planned: int = 0  # K of the planned path (predict-fov): the line bent by m's waypoints; 0: the straight one
    wake_px: float | None = None  # the event camera's wake guard (hybrid/wake.py) on m's ŵP; None: a frame camera
    target0: tuple | None = None  # (R rows, p) of a moving target's rest pose wMo0 (its plate's pose in m); None: P_w
    noise: bool = False  # pixel noise: ON's law on u + n, n the frame's draw in m (noise_slot)
    servo: tuple | None = None  # (τ, q̈_max or None) of the joint-velocity servo: the state y = [q; w]; None: y = q

    @classmethod
    def from_automaton(cls, aut) -> ContinuousSpec:
        sc = aut.scenario
        c = kp.scenario_constants(sc, aut.law)
        # what the strategy's flows never read is left at its default (one kernel for all)
        if Flow.STRAIGHT_PATH not in aut.plugin.flows():
            c["path"] = "seed"
        if aut.off_mode is None:  # no OFF→ON switch to smooth
            c["smooth_mu"] = 0.0
        return cls(
            **c,
            odometry=odometry_flow(aut),
            planned=planned_waypoints(aut),
            wake_px=float(sc.sensor.wake_px) if sc.sensor.is_event_camera else None,
            target0=None if sc.target_motion is None else sc.target_motion.rest,
            servo=(float(aut.plant.lag_s), aut.plant.qdd_max) if aut.plant.rate_state else None,
        )

    @property
    def ctl_cam(self) -> tuple:
        """The intrinsics the controller believes (the law's ``L̂``, the predicted projection)."""
        return self.cam if self.cam_model is None else self.cam_model

    @property
    def n(self) -> int:
        return len(self.links)

    @property
    def ny(self) -> int:
        """The state's length: the joints, and with the servo their rates (``y = [q; w]``)."""
        return 2 * self.n if self.servo else self.n

    @property
    def npts(self) -> int:
        return len(self.P_w[0])


# ------------------------------------------------------------------------ the pieces
# The maths is the one definition of every engine (docs/design.md, *One model*), looked up
# through its module at trace time: robot.camera_chain, camera.project and
# camera.interaction_rows, control.ibvs_twist, robot.rates, path_params.path_points,
# geometry.held_twist, regions.guard_values.


# ------------------------------------------------------------------------ flow and point
def _world_points(ops, spec, plate):
    """The target's points in the world frame: the constants ``P_w``, or for a moving target
    ``wMo(t) P_o`` with ``wMo(t)`` :func:`~ebvs_hybrid.model.moving_target.target_pose` of the
    plate's pose ``plate = (x, y, θ)`` at the evaluation's time."""
    if spec.target0 is None:
        return spec.P_w
    return kp.transform(*moving_target.target_pose(ops, *spec.target0, *plate), spec.P_o)


def _predicted_points(ops, spec, t, q, m):
    """The camera-frame points of the law where ``pred`` is set: the straight path's at ``α =
    1 - exp(-max(t - t_0, 0)/β)`` (OFF_PREDICT), or with the spec's ``odometry`` those of the
    estimated world points after :data:`MODE_SIZE` seen from the controller's chain at ``q``,
    or with ``planned`` the planned path of the waypoints after :data:`MODE_SIZE`."""
    L = MODE_LAYOUT
    if spec.odometry:
        N = spec.npts
        pe = m[MODE_SIZE : MODE_SIZE + 3 * N]
        cMe = spec.cMe if spec.cMe_model is None else spec.cMe_model
        return odometry.odometry_points(ops, spec.links, cMe, q, [pe[:N], pe[N : 2 * N], pe[2 * N :]])
    tau = ops.fmax(t - m[L["t0"]], 0.0)
    alpha = -ops.expm1(-(tau / m[L["beta"]]))
    if spec.planned:  # predict-fov's path: the seed's line (FovPredictor.line) bent by δ(α)
        delta = [m[MODE_SIZE + 6 * k : MODE_SIZE + 6 * k + 6] for k in range(spec.planned + 1)]
        return fov_path.planned_path_points(ops, m[L["pp"]], alpha, delta, spec.P_o, False)
    return path_params.path_points(ops, m[L["pp"]], alpha, spec.P_o, spec.path == "camera-line")


def flow_math(ops, spec, t, y, m, slot: int = 0) -> dict:
    """The flow ``ẏ`` (``"qd"``) at ``(t, y)`` in the mode ``m`` (:data:`MODE_LAYOUT`) and what it
    computed on the way (kinematics, true image); ``slot``: which of a moving target's plate
    poses in ``m`` is the one at ``t`` (:func:`target_slot`). The state is the joints ``q``
    (``ẏ = q̇ = saturate(q̇_c)``) or with the servo ``y = [q; w]``, ``ẏ = [w; ẇ]``,
    ``ẇ`` :func:`~ebvs_hybrid.model.actuator.servo_rate` of the saturated command."""
    L = MODE_LAYOUT
    q = y[: spec.n]
    hold, pred, hold_base = m[L["hold"]], m[L["pred"]], m[L["hold_base"]]
    R, p, cols = robot.camera_chain(ops, spec.links, spec.cMe, q)
    plate = m[target_slot(spec, slot)] if spec.target0 is not None else None
    X, Y, Z = kp.transform(R, p, _world_points(ops, spec, plate))
    u, v = kp.project(spec.cam, X, Y, Z)
    Xp, Yp, Zp = _predicted_points(ops, spec, t, q, m)
    up, vp = kp.project(spec.ctl_cam, Xp, Yp, Zp)
    N = len(u)
    um = uncertainty.measured_features(ops, u + v, m[noise_slot(spec, slot)] if spec.noise else None)
    us = [ops.where(pred, up[j], um[j]) for j in range(N)]
    vs = [ops.where(pred, vp[j], um[N + j]) for j in range(N)]
    Zm = uncertainty.depth_estimate(ops, Z, spec.depth_scale)  # the controller's depths
    Zs = [ops.where(pred, Zp[j], Zm[j]) for j in range(N)]
    v_law, law_ok = kp.law(ops, spec, us, vs, Zs)
    cert_l = 1.0 if law_ok is True else ops.or_(hold, law_ok)
    vh = m[L["vh"]]
    Rm, c_pe, cols_m = kp.controller_chain(ops, spec, q, R, cols)
    held = geometry.held_twist(Rm, c_pe, vh)
    vel = [ops.where(hold, ops.where(hold_base, held[a], vh[a]), v_law[a]) for a in range(6)]
    if spec.smooth_mu:  # the offset is zero outside ON (CompiledModel.set_state): v + 0
        vel = control.smoothed_twist(ops, spec.smooth_mu, t - m[L["ts"]], vel, m[L["vo"]])
    qd_c, cert_j = kp.rates(ops, spec, cols, cols_m, vel, True)
    qd, ratio = kp.actuate(ops, spec, qd_c)
    if spec.servo is not None:  # the rates are a state that follows the command: [w; ẇ]
        w = list(y[spec.n :])
        qd = w + actuator.servo_rate(ops, w, qd, *spec.servo)
    s_ctrl = []
    for x in us + vs:
        s_ctrl.append(ops.where(hold, math.nan, x))
    fin = all_of(ops, [ops.finite(x) for x in list(y) + X + Y + Z + qd])
    return {
        "qd": qd,
        "v": vel,
        "s_ctrl": s_ctrl,
        "ratio": [ratio],
        "uv": u + v,
        "Pc": X + Y + Z,
        "cols": cols,
        "R": R,
        "u": u,
        "vv": v,
        "Z": Z,
        "cert": ops.and_(ops.and_(cert_j, cert_l), fin),
        "cert_j": cert_j,
        "cert_l": cert_l,
        "fin": fin,
    }


def _image_values(ops, spec, u, v):
    """``(guards, ‖s - s*‖∞, border margin)``: the region guards (feature-major ``[band,
    square]``) and the two scalars of the true image."""
    guards, border, errs = [], [], []
    for j in range(len(u)):
        gb, gs, dmin, du, dv = regions.guard_values(
            ops, spec.cam[4:6], spec.band, spec.half_square, u[j], v[j], spec.s_star[0][j], spec.s_star[1][j]
        )
        border.append(dmin)
        errs += [du, dv]
        guards += [gb, gs]
    return guards, fmax_all(ops, errs), fmin_all(ops, border)


def _wake_values(ops, spec, q, m, u, v, A, R, cols) -> dict:
    """The wake guard at ``q`` (module docstring): ``wake`` ``[g_wake]``, ``gap`` ``d = s -
    s_ego`` (rows ``u1, v1, ...``) and ``Aw = A - A_ego`` (2N × n, row-major)."""
    if spec.wake_px is None:
        return {"wake": [], "gap": [], "Aw": []}
    N, n, at = spec.npts, spec.n, wake_offset(spec)
    pe = m[at : at + 3 * N]
    cMe = spec.cMe if spec.cMe_model is None else spec.cMe_model
    Xb, Yb, Zb = odometry.odometry_points(ops, spec.links, cMe, q, [pe[:N], pe[N : 2 * N], pe[2 * N :]])
    ub, vb = kp.project(spec.ctl_cam, Xb, Yb, Zb)
    s = [c for j in range(N) for c in (u[j], v[j])]
    sb = [c for j in range(N) for c in (ub[j], vb[j])]
    _, _, cols_m = kp.controller_chain(ops, spec, q, R, cols)
    Lb = kp.interaction(spec.ctl_cam, ub, vb, Zb)
    Aw = [A[r * n + i] - dot(Lb[r], [cols_m[i][c] for c in range(6)]) for r in range(2 * N) for i in range(n)]
    return {"wake": [wake.wake_margin(ops, spec.wake_px, s, sb)], "gap": [a - b for a, b in zip(s, sb)], "Aw": Aw}


def point_math(ops, spec, t, y, m, slot: int = 0) -> dict:
    """:func:`flow_math` and the guards, extras and ``A = L(s, Z) cJ`` (module docstring)."""
    f = flow_math(ops, spec, t, y, m, slot)
    q = y[: spec.n]
    u, v, Z, cols = f["u"], f["vv"], f["Z"], f["cols"]
    guards, err, border = _image_values(ops, spec, u, v)
    lo, hi = spec.qlim
    zsum = Z[0]
    for z in Z[1:]:
        zsum = zsum + z
    extras = [
        spec.tolerance - err,
        fmin_all(ops, Z) - spec.z_min,
        border,
        fmin_all(ops, [ops.fmin(q[i] - lo[i], hi[i] - q[i]) for i in range(spec.n)]),
        ops.where(f["cert_j"], 1.0, math.nan),
        m[MODE_LAYOUT["zr"]] - zsum / float(len(Z)),
    ]
    Lrows = kp.interaction(spec.cam, u, v, Z)  # the scan's: the true image
    A = [dot(Lrows[r], [cols[i][c] for c in range(6)]) for r in range(len(Lrows)) for i in range(spec.n)]
    J = [cols[i][a] for a in range(6) for i in range(spec.n)]
    flags = [f["cert_j"], f["cert_l"], f["fin"]]
    wk = _wake_values(ops, spec, q, m, u, v, A, f["R"], cols)
    return {**f, "guards": guards, "extras": extras, "A": A, "J": J, "flags": flags, **wk}


def dense_math(ops, spec, din) -> list:
    """The scan's margins on a step's dense output: ``din = [x, h, h/2 (hysteresis), y_a
    (n), Q (n × 4, row-major), side (2N: +1 inside, -1 outside)]`` and with a moving target
    the plate's pose ``(x, y, θ)`` at the time of ``x``, ``y(x) = y_a + h Σ_j
    Q_j x^(j+1)`` (scipy's ``RkDenseOutput``), then ``[side · g + h/2 (2N), ‖s - s*‖∞ - tol,
    border margin, u1, v1, u2, v2, ...]``."""
    n, N = spec.n, spec.npts
    x, h, hh = din[0], din[1], din[2]
    y0, Q, side = din[3 : 3 + n], din[3 + n : 3 + 5 * n], din[3 + 5 * n : 3 + 5 * n + 2 * N]
    plate = din[3 + 5 * n + 2 * N : 3 + 5 * n + 2 * N + 3]
    p = [x, x * x]
    p += [p[1] * x, p[1] * x * x]
    q = [add(mul(h, dot(Q[4 * i : 4 * i + 4], p)), y0[i]) for i in range(n)]
    R, pw, _ = robot.camera_chain(ops, spec.links, spec.cMe, q)
    X, Y, Z = kp.transform(R, pw, _world_points(ops, spec, plate))
    u, v = kp.project(spec.cam, X, Y, Z)
    guards, err, border = _image_values(ops, spec, u, v)
    margins = [add(mul(sd, g), hh) for sd, g in zip(side, guards)] + [err - spec.tolerance, border]
    return margins + [c for j in range(N) for c in (u[j], v[j])]


def step_math(ops, spec, tableau, t, h, prev, m, par, shift, direction) -> dict:
    """One RK45 step from the row ``prev`` (its ``y``, ``f = K_6`` and ``ev``): the new row
    and ``ctl = [error norm, all seven evaluations certified, an event is active, settled,
    bracketed, crossing margins (2N + 2)]`` (the scan's tests: :mod:`~ebvs_hybrid.engines.codegen.scan_kernel`;
    ``par = [rtol, atol, ε, first step of the segment, h/2]``)."""
    A, B, C, E, P = tableau
    n, N, ny = spec.n, spec.npts, spec.ny  # the joints, the points, the state (2n with the servo)
    lay = row_layout(n, N, ny)
    y, g_prev = prev[lay["y"]], prev[lay["ev"]]
    K = [list(prev[lay["f"]])]
    cert = 1.0
    for s in range(1, len(C)):
        dy = [mul(dot([A[s][j] for j in range(s)], [K[j][i] for j in range(s)]), h) for i in range(ny)]
        fs = flow_math(ops, spec, t + mul(C[s], h), [add(y[i], dy[i]) for i in range(ny)], m, s)
        K.append(fs["qd"])
        cert = ops.and_(cert, fs["cert"])
    y_new = [add(y[i], mul(h, dot(list(B), [K[j][i] for j in range(len(B))]))) for i in range(ny)]
    pt = point_math(ops, spec, t + h, y_new, m, TIME_SLOTS - 1)
    K.append(pt["qd"])
    cert = ops.and_(cert, pt["cert"])
    rtol, atol = par[0], par[1]
    acc = 0.0
    for i in range(ny):
        e_i = mul(dot(list(E), [K[j][i] for j in range(len(E))]), h)
        x = e_i / (atol + ops.fmax(ops.fabs(y[i]), ops.fabs(y_new[i])) * rtol)
        acc = add(acc, x * x)
    err = ops.sqrt(acc) / (ny**0.5)
    ev = [add(g, s) for g, s in zip(pt["guards"], shift)] + pt["extras"]
    active = 0.0
    for gp, g, d in zip(g_prev, ev, direction):
        up = ops.and_(ops.and_(gp <= 0, g >= 0), d > 0)
        down = ops.and_(ops.and_(gp >= 0, g <= 0), d < 0)
        active = ops.or_(active, ops.or_(up, down))
    Q = [
        [dot([K[j][i] for j in range(len(K))], [P[j][c] for j in range(len(K))]) for c in range(len(P[0]))]
        for i in range(ny)
    ]
    tests = step_tests(
        ops,
        spec,
        h,
        Q[:n],  # the joints' rows: the scan bounds the rate q̇ the joints perform
        prev[lay["A"]],
        pt["A"],
        g_prev,
        prev[lay["extras"]],
        ev,
        pt["extras"],
        prev[lay["uv"]],
        pt["uv"],
        direction,
        par,
    )
    parts = {"y": y_new, "K": [K[j][i] for j in range(len(K)) for i in range(ny)], "ev": ev, **pt}
    row = [x for name in ROW_PARTS for x in parts[name]]
    return {"row": row, "ctl": [err, cert, active, *tests]}


# ------------------------------------------------------------------- the functions' signatures
STEP_INPUTS = ("t", "h", "prev", "m", "par", "shift", "dir")
STEP_OUTPUTS = ("row", "ctl")
