"""The per-frame arithmetic of the sampled engine's compiled backend, written once and
evaluated two ways.

:func:`frame_math` is the whole numeric part of one frame (the outputs of the backend
contract, :class:`~ebvs_hybrid.engines.sampled.frame_backend.FrameBackend`) for the nominal model (static
target, the controller's model equal to the truth):

- the camera-frame kinematics in **one backward pass** over a precomputed per-link constant
  table: ``cT_7 = inv(eMc)``, ``cT_{i} = cT_{i+1} inv(A_i(q_i))``, which gives the base pose in
  the camera frame (so ``P_c = cMw · wP`` with the world points precomputed) and, for free,
  each joint axis ``z_i`` and origin ``o_i`` in the camera frame: the camera Jacobian's
  column ``i`` is ``[o_i × z_i; z_i]`` (= ``robot.jacobc``);
- pixels, depths, the region guards, the fault margins, ``‖s - s*‖∞``;
- the law ``v = -k L̂⁺ (s - s*)`` with ``L̂⁺ e = (L̂ᵀL̂)⁻¹ L̂ᵀ e`` by a Cholesky solve and one
  step of iterative refinement (``L̂`` is 2N×6 of full column rank; a non-positive pivot flags
  the frame for the exact ``np.linalg.pinv``), on the real features (ON) or on the predicted ones (OFF_PREDICT:
  ``cMo(α) = [R_s exp(α ω), t_s + α (t_e - t_s)]``, the straight-line path of
  :class:`~ebvs_hybrid.servo.prediction.FeaturePredictor`), or the held command (OFF_HOLD: the
  camera twist itself, or with ``hold_base`` the camera twist at ``q`` of the held flange
  twist in the base frame, ``v_c = [cRw v_e − (cRw ω) × ᶜp_e; cRw ω]``);
- the robot's rate controller ``q̇ = Jᵀ (J Jᵀ)⁻¹ v``. That is ``robot.dls_inverse`` exactly
  when ``σ_min(J) ≥ 0.02`` (no damping), and the frame *certifies* it: the Cholesky
  factorisation of ``J Jᵀ - 0.02² I`` has positive pivots iff ``λ_min(J Jᵀ) > 0.02²``. A
  frame without the certificate (near a singularity) is redone by the backend with the exact
  SVD (damping, and the fault test ``σ_min < 1e-3`` of ``Automaton.fault_margins``);
- the flag :attr:`Flag.ROUTINE`: nothing in this frame needs the driver (every value finite
  and certified, no membership change by the automaton's rule with its dead zone
  (:func:`ebvs_hybrid.hybrid.jumps.update_membership`), no wish of the detector to switch, no
  fault, not converged), an exact shortcut the driver may take.

It is traced once per scenario into a CasADi ``SX`` expression graph, compiled into a
:class:`casadi.Function` (about 2000 scalar instructions). A single run calls that function
through its zero-copy buffer interface (:class:`CasadiKernel`, ~1 µs a call); many runs call
the same compiled code on many columns at once (:class:`~ebvs_hybrid.jit.runtime.ColumnLoop`:
a C loop in the same library, running the generated function column by column, or its
instruction list on vectors of two columns with the same IEEE operations, used only when it
agrees bit for bit), or without a compiler *the same instruction list* on numpy arrays with
one element per run (:class:`~ebvs_hybrid.jit.runtime.NumpyVM`). A run gives bit for bit the
same numbers either way (every instruction is one IEEE operation; ``sin``, ``cos`` and
``sqrt`` of numpy and of the C library agree on this platform, which the tests check).
Constants of the model (DH table, camera, target, gains) are folded in as Python floats:
multiplications by exact 0, 1 and -1 are never emitted, so the PA-10's ``α = ±90°`` links
cost a permutation. (``cos(±π/2) = 6e-17`` is folded to 0: a change of the model of 6e-17.)

Inputs (:func:`input_names`): ``q`` (n), ``mem`` (2N, the membership before the frame,
feature-major ``[band, square]``), ``sel`` (:data:`SELECTORS`), ``vh`` (6, the held
command), ``pp`` (25, the path parameters of :mod:`~ebvs_hybrid.servo.path_params`),
``alpha`` (1), ``zr`` (1, the retreat depth), ``sm`` (8, the switch smoothing's ``[t, t_s,
v_offset]``, read only when the spec has ``smooth_mu``), ``nz`` (2N, this frame's pixel noise
``u1..uN, v1..vN``, read only when the spec has ``noise``), ``pw`` (3N, the moving target's
world points ``wMo(t) P_o`` at the frame, ``X1..XN, Y1..YN, Z1..ZN``, when the spec has
``moving``), ``pe`` (3N, the odometry's estimated world points ``ŵMo P_o``, when the spec has
``odometry``: then ``pred`` selects OFF_ODOMETRY's law on
:func:`~ebvs_hybrid.servo.odometry.odometry_points` instead of the path's), ``pd`` (6(K + 1),
the planned path's waypoints ``δ_k`` row by row, when the spec has ``planned = K``: the path
is then :func:`~ebvs_hybrid.servo.fov_path.planned_path_points` of ``pp`` and ``pd``). Outputs (:data:`OUTPUTS`): ``uv`` (2N: ``u1..uN,
v1..vN``), ``s_ctrl`` (2N, the features the law used), ``z_ctrl`` (N, their depths), ``Pc``
(3N: ``X1..XN, Y1..YN, Z1..ZN``), ``v`` (6), ``qn`` (n, ``q + T q̇``; with the servo's rate state, 2n: ``[q + ∫w; w(T)]``, ``w`` the input ``qd``), ``guards`` (2N,
feature-major ``[band, square]``), ``flags`` (:class:`Flag`) and ``J`` (6n, the camera
Jacobian row-major).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import threading
import weakref
from enum import IntEnum
from typing import Any

import numpy as np

from ebvs_hybrid.engines.codegen import kernel_parts as kp
from ebvs_hybrid.hybrid import jumps, regions
from ebvs_hybrid.jit.ops import CasadiOps, all_of, any_of, fmin_all, is_const
from ebvs_hybrid.jit.runtime import compile_function, jit_enabled
from ebvs_hybrid.model import actuator, geometry, robot
from ebvs_hybrid.servo import control, fov_path, odometry, path_params, uncertainty

__all__ = [
    "KernelSpec",
    "frame_math",
    "CasadiKernel",
    "casadi_kernel",
    "scenario_kernel",
    "Flag",
    "SELECTORS",
    "INPUTS",
    "input_names",
    "OUTPUTS",
    "SIGMA_DLS",
]

SIGMA_DLS = 0.02  # robot.dls_inverse's sigma_min: no damping above it
DLS_DAMPING = 0.05  # robot.dls_inverse's damping_max
INPUTS = ("q", "mem", "sel", "vh", "pp", "alpha", "zr")  # and the options' (input_names)


def input_names(
    smooth: bool, noise: bool, moving: bool = False, odometry: bool = False, planned: int = 0, servo: bool = False
) -> tuple:
    """The kernel's inputs: :data:`INPUTS`, then ``sm`` with switch smoothing, ``nz`` with
    pixel noise, ``pw`` with a moving target, ``pe`` with the odometry flow, ``pd`` with the
    planned path and ``qd`` (the joint rates' state ``w``) with the servo's lag or acceleration
    limit (absent otherwise: the default kernel copies no unused rows).

    >>> input_names(False, True)[-2:]
    ('zr', 'nz')
    """
    opts = (("sm", smooth), ("nz", noise), ("pw", moving), ("pe", odometry), ("pd", planned), ("qd", servo))
    return INPUTS + tuple(name for name, on in opts if on)


OUTPUTS = ("uv", "s_ctrl", "z_ctrl", "Pc", "v", "qn", "guards", "flags", "J", "ratio")
SELECTORS = ("hold", "pred", "hold_base", "has_off")  # rows of the input ``sel`` (1.0 / 0.0)


class Flag(IntEnum):
    """Rows of the output ``flags``."""

    FIN_QP = 0  # the joints and the camera-frame points are finite
    FIN_UV = 1  # every pixel is finite
    ROUTINE = 2  # nothing for the driver in this frame (see the module docstring)
    CERT_J = 3  # σ_min(cJ) ≥ 0.02: the rates are the undamped ones, the singularity margin > 0
    CERT_L = 4  # L̂ᵀL̂ positive definite (the law's Cholesky solve is valid)
    M_Z = 5  # the fault margins, in FAULTS order:
    M_BORDER = 6
    M_LIMIT = 7
    M_SINGULAR = 8  # 1.0 with CERT_J (σ_min ≥ 0.02 > 1e-3), else NaN (the backend computes it)
    M_RETREAT = 9
    ERR = 10  # ‖s - s*‖∞ (px)


# ------------------------------------------------------------------------------ the spec
@dataclasses.dataclass(frozen=True)
class KernelSpec:
    """The constants of one scenario that the kernel folds in (all Python floats)."""

    links: tuple  # per link (a, d, cos α, sin α, offset)
    cMe: tuple  # (R rows, p) of inv(eMc); p is the flange origin in the camera frame
    P_w: tuple  # world points, 3 rows of N
    P_o: tuple  # target-frame points (prediction), 3 rows of N
    cam: tuple  # fx, fy, cx, cy, W, H
    s_star: tuple  # 2 rows of N
    band: float
    half_square: float
    dead_zone: float  # the membership's ε (jumps.dead_zone)
    qlim: tuple  # (lo, hi)
    gain: float
    T: float
    tolerance: float
    interaction: str
    L_star: tuple  # 2N x 6 (rows u1, v1, ...)
    L_star_pinv: tuple  # 6 x 2N
    z_min: float
    path: str = "seed"  # "seed" | "camera-line"
    adaptive: tuple | None = None  # (k0, k∞, k'0) of the adaptive gain (1/s), None: the constant gain
    smooth_mu: float = 0.0  # μ of the switch smoothing (1/s), 0: none (the input sm unread)
    cam_model: tuple | None = None  # the controller's intrinsics (focal error), None: cam
    depth_scale: float = 1.0  # the controller's depths in L̂ are Z · depth_scale (depth error)
    cMe_model: tuple | None = None  # (R rows, p) of inv(eMc_model), the controller's hand-eye; None: cMe
    moving: bool = False  # a moving target: the world points are the input pw (P_w is wMo(0)'s)
    noise: bool = False  # pixel noise: the law's features are u + nz (the input nz unread without)
    qd_max: tuple | None = None  # the robot's joint speed limits (rad/s), None: none known
    saturation: str | None = None  # "scale" | "clip" when the limits are on, None: the ideal arm
    odometry: bool = False  # the odometry flow: pred selects the law on the prediction from pe, not the path
    planned: int = 0  # K of the planned path (predict-fov): the path bent by the waypoints pd; 0: the straight one
    lag_s: float = 0.0  # the joint-velocity servo's lag τ (s); with qdd_max: the rate state w (input qd)
    qdd_max: tuple | None = None  # the joints' acceleration limits (rad/s²) when applied, None: not

    @classmethod
    def from_scenario(cls, sc, law=None, odometry: bool = False, planned: int = 0) -> KernelSpec:
        """The spec of ``sc`` (``odometry``: the strategy's OFF flow is ``Flow.ODOMETRY``;
        ``planned``: ``Flow.PLANNED_PATH`` with ``K`` segments)."""
        from ebvs_hybrid.hybrid.jumps import dead_zone

        return cls(
            **kp.scenario_constants(sc, law),
            dead_zone=dead_zone(sc.hysteresis_px),
            T=float(sc.frame_period),
            moving=sc.target_motion is not None,
            odometry=bool(odometry),
            planned=int(planned),
            lag_s=float(sc.lag_s),
            qdd_max=tuple(sc.robot.qdd_max.tolist()) if sc.acceleration else None,
        )

    @property
    def servo(self) -> bool:
        """The joint rates are a state (``Plant.rate_state``): ``qn`` is then ``[q + ∫w; w(T)]``."""
        return self.lag_s > 0.0 or self.qdd_max is not None

    @property
    def inputs(self) -> tuple:
        """The kernel's input names (:func:`input_names`)."""
        return input_names(bool(self.smooth_mu), self.noise, self.moving, self.odometry, self.planned, self.servo)

    @property
    def ctl_cam(self) -> tuple:
        """The intrinsics the controller believes (the law's ``L̂``, the predicted projection)."""
        return self.cam if self.cam_model is None else self.cam_model

    @property
    def n(self) -> int:
        return len(self.links)

    @property
    def npts(self) -> int:
        return len(self.P_w[0])


# ---------------------------------------------------------------------------- the frame
# The maths is the one definition of every engine (docs/design.md, *One model*; the pieces of
# ebvs_hybrid.hybrid.pieces), looked up through its module at trace time.


def _image_values(ops, spec, q, mem, u, v, Zc):
    """Guards (feature-major), the membership hint, the fault margins and ``‖s - s*‖∞``."""
    N, eps = spec.npts, spec.dead_zone
    guards, border, changed, new_mem, errs = [], [], [], [], []
    for j in range(N):
        gb, gs, dmin, du, dv = regions.guard_values(
            ops, spec.cam[4:6], spec.band, spec.half_square, u[j], v[j], spec.s_star[0][j], spec.s_star[1][j]
        )
        border.append(dmin)
        errs += [du, dv]
        for g, m in ((gb, mem[2 * j]), (gs, mem[2 * j + 1])):
            guards.append(g)
            nm = jumps.schmitt(ops, m, g, eps)
            new_mem.append(nm)
            changed.append(ops.ne(nm, m))
    lo, hi = spec.qlim
    margins = [
        fmin_all(ops, Zc) - spec.z_min,
        fmin_all(ops, border),
        fmin_all(ops, [ops.fmin(q[i] - lo[i], hi[i] - q[i]) for i in range(spec.n)]),
    ]
    err = errs[0]
    for x in errs[1:]:
        err = ops.fmax(err, x)
    return guards, any_of(ops, changed), any_of(ops, new_mem), margins, err


def _predicted_points(ops, spec, q, pp, alpha, pe, pd):
    """The camera-frame points the law works on where ``pred`` is set: the straight path's at
    ``α`` (OFF_PREDICT), or with the spec's ``odometry`` those of the estimated world points
    ``pe`` seen from the controller's chain at ``q`` (OFF_ODOMETRY; a strategy has one OFF flow)."""
    if spec.odometry:
        N = spec.npts
        cMe = spec.cMe if spec.cMe_model is None else spec.cMe_model
        return odometry.odometry_points(ops, spec.links, cMe, q, [pe[:N], pe[N : 2 * N], pe[2 * N :]])
    if spec.planned:  # predict-fov's path: the seed's line (FovPredictor.line) bent by δ(α)
        delta = [pd[6 * k : 6 * k + 6] for k in range(spec.planned + 1)]
        return fov_path.planned_path_points(ops, pp, alpha, delta, spec.P_o, False)
    return path_params.path_points(ops, pp, alpha, spec.P_o, spec.path == "camera-line")


def frame_math(
    ops, spec: KernelSpec, q, mem, sel, vh, pp, alpha, z_retreat, sm=None, nz=None, pw=None, pe=None, pd=None, qd=None
) -> dict:
    """One frame (the inputs and outputs of the module docstring; lists of scalars)."""
    N = spec.npts
    hold, pred, hold_base, has_off = sel
    R, p, cols = robot.camera_chain(ops, spec.links, spec.cMe, q)  # R, p: cMw
    P_w = spec.P_w if pw is None else [pw[:N], pw[N : 2 * N], pw[2 * N :]]  # the moving target's wMo(t) P_o
    X, Y, Zc = kp.transform(R, p, P_w)
    u, v = kp.project(spec.cam, X, Y, Zc)
    fin_qp = all_of(ops, [ops.finite(x) for x in list(q) + X + Y + Zc])
    fin_uv = all_of(ops, [ops.finite(x) for x in u + v])
    guards, changed, any_on, margins, err = _image_values(ops, spec, q, mem, u, v, Zc)
    zsum = Zc[0]
    for z in Zc[1:]:
        zsum = zsum + z
    margins.append(z_retreat - zsum / float(N))
    Xp, Yp, Zp = _predicted_points(ops, spec, q, pp, alpha, pe, pd)
    up, vp = kp.project(spec.ctl_cam, Xp, Yp, Zp)
    um = uncertainty.measured_features(ops, u + v, nz if spec.noise else None)  # the controller's features
    us = [ops.where(pred, up[j], um[j]) for j in range(N)]
    vs = [ops.where(pred, vp[j], um[N + j]) for j in range(N)]
    Zm = uncertainty.depth_estimate(ops, Zc, spec.depth_scale)  # the controller's depths
    Zs = [ops.where(pred, Zp[j], Zm[j]) for j in range(N)]
    v_law, law_ok = kp.law(ops, spec, us, vs, Zs)
    cert_l = 1.0 if law_ok is True else ops.or_(hold, law_ok)
    Rm, c_pe, cols_m = kp.controller_chain(ops, spec, q, R, cols)
    held = geometry.held_twist(Rm, c_pe, vh)
    vel = [ops.where(hold, ops.where(hold_base, held[a], vh[a]), v_law[a]) for a in range(6)]
    if spec.smooth_mu:  # sm = [t, t_s, v_offset]; the offset is zero outside ON (RunStates.store): v + 0
        vel = control.smoothed_twist(ops, spec.smooth_mu, sm[0] - sm[1], vel, sm[2:8])
    qd_c, cert_j = kp.rates(ops, spec, cols, cols_m, vel, False)
    performed, ratio = kp.actuate(ops, spec, qd_c)
    if spec.servo:  # the rate state over the frame (actuator.servo_step): qn = [q + ∫w; w(T)]
        w_T, dq = actuator.servo_step(ops, qd, performed, spec.T, spec.lag_s, spec.qdd_max)
        qn = [q[i] + dq[i] for i in range(spec.n)] + w_T
    else:
        qn = [q[i] + spec.T * performed[i] for i in range(spec.n)]
    J = [cols[i][a] for a in range(6) for i in range(spec.n)]
    mode_on = (hold + pred) == 0.0
    wants_switch = ops.and_(has_off, ops.ne(mode_on, any_on))
    quiet = [fin_qp, fin_uv, changed == 0.0, wants_switch == 0.0, cert_j, cert_l, spec.tolerance - err <= 0.0]
    margins.insert(3, ops.where(cert_j, 1.0, math.nan))  # FAULTS order: the singularity's, certified
    routine = all_of(ops, quiet + [m >= 0.0 for m in margins])
    flags = [fin_qp, fin_uv, routine, cert_j, cert_l, *margins, err]
    s_ctrl = [ops.where(hold, math.nan, x) for x in us + vs]  # no law runs in OFF_HOLD
    return {
        "uv": u + v,
        "s_ctrl": s_ctrl,
        "z_ctrl": Zs,
        "Pc": X + Y + Zc,
        "v": vel,
        "qn": qn,
        "guards": guards,
        "flags": flags,
        "J": J,
        "ratio": [ratio],
    }


# ------------------------------------------------------------------- the compiled kernel
class CasadiKernel:
    """A compiled :func:`frame_math` with its input and output buffers: ``ins`` (one array
    per name of ``spec.inputs``) and ``outs`` (one per :data:`OUTPUTS`), each ``(size, 1)``; write the
    inputs, call :meth:`ev`, read the outputs. :meth:`bind` points the buffers at other
    ``(size, 1)`` arrays (no copy)."""

    def __init__(self, spec: KernelSpec):
        import casadi as ca

        ops = CasadiOps()
        n, N = spec.n, spec.npts
        sizes = {
            "q": n,
            "mem": 2 * N,
            "sel": len(SELECTORS),
            "vh": 6,
            "pp": path_params.N_PATH,
            "alpha": 1,
            "zr": 1,
            "sm": 8,
            "nz": 2 * N,
            "pw": 3 * N,
            "pe": 3 * N,
            "pd": 6 * (spec.planned + 1),
            "qd": n,
        }
        names = spec.inputs
        syms = [ca.SX.sym(k, sizes[k]) for k in names]
        el = lambda x: [x[i] for i in range(x.numel())]
        sym = dict(zip(names, syms))
        q, mem, sel, vh, pp, al, zr = (sym[k] for k in INPUTS)
        opt = {k: el(sym[k]) if k in sym else None for k in ("sm", "nz", "pw", "pe", "pd", "qd")}
        out = frame_math(ops, spec, el(q), el(mem), el(sel), el(vh), el(pp), al, zr, **opt)
        outs = [ca.vertcat(*[ca.SX(x) if is_const(x) else x for x in out[k]]) for k in OUTPUTS]
        self.function = ca.Function("ebvs_frame", syms, outs, list(names), list(OUTPUTS), {"cse": True})
        self.spec = spec
        self.in_sizes = [sizes[k] for k in names]
        self.out_sizes = [self.function.nnz_out(i) for i in range(len(OUTPUTS))]
        self.compiled, self.columns = compile_function(self.function)
        self._buf: Any
        self._buf, self.ev = (self.compiled or self.function).buffer()
        self.bind([np.zeros((z, 1)) for z in self.in_sizes], [np.zeros((z, 1)) for z in self.out_sizes])

    def bind(self, ins, outs):
        """Use the C-contiguous arrays ``ins`` and ``outs`` (sizes of ``spec.inputs`` and
        :data:`OUTPUTS`, one column) as the buffers of :meth:`ev`."""
        for i, a in enumerate(ins):
            self._buf.set_arg(i, memoryview(a))
        for i, a in enumerate(outs):
            self._buf.set_res(i, memoryview(a))
        self.ins, self.outs = list(ins), list(outs)


# A kernel holds its bound buffers (bind), so it is one thread's: two threads running batches
# at once (a dask worker with several threads) each get their own, keyed by the thread's id;
# and by jit_enabled(), so that a process which switches $EBVS_JIT gets the kernel it asks for.
@functools.lru_cache(maxsize=32)
def _kernel_for(spec: KernelSpec, thread: int, jit: bool) -> CasadiKernel:
    return CasadiKernel(spec)


_BY_SCENARIO: dict = {}  # (id(scenario), thread, ..., jit) -> (weak reference, kernel): a run's set-up without the spec's hash


def scenario_kernel(sc, odometry: bool = False, planned: int = 0) -> CasadiKernel | None:
    """:func:`casadi_kernel` of ``KernelSpec.from_scenario(sc, odometry=odometry,
    planned=planned)``, remembered for the scenario object (and this thread)."""
    key = (id(sc), threading.get_ident(), bool(odometry), int(planned), jit_enabled())
    hit = _BY_SCENARIO.get(key)
    if hit is not None and hit[0]() is sc:
        return hit[1]
    kern = casadi_kernel(KernelSpec.from_scenario(sc, odometry=odometry, planned=planned))
    if len(_BY_SCENARIO) >= 64:
        _BY_SCENARIO.clear()
    _BY_SCENARIO[key] = (weakref.ref(sc), kern)
    return kern


def casadi_kernel(spec: KernelSpec) -> CasadiKernel | None:
    """The compiled kernel of ``spec`` (cached per thread: a kernel's buffers are its
    caller's), or None when CasADi is not installed."""
    try:
        import casadi  # noqa: F401
    except ImportError:
        return None
    return _kernel_for(spec, threading.get_ident(), jit_enabled())
