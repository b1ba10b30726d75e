"""The per-frame arithmetic of the sampled engine, written once and evaluated two ways.

:func:`frame_math` is the whole numeric part of one frame of :func:`~ebvs_hybrid.engines.sampled.run_sampled`
for the nominal model (static target, the controller's model equal to the truth):

- the camera-frame kinematics in **one backward pass** over a precomputed per-link constant
  table: ``cT_7 = inv(eMc)``, ``cT_{i} = cT_{i+1} inv(A_i(q_i))``, which gives the base pose in
  the camera frame (so ``P_c = cMw · wP`` with the world points precomputed) and, for free,
  each joint axis ``z_i`` and origin ``o_i`` in the camera frame: the camera Jacobian's
  column ``i`` is ``[o_i × z_i; z_i]`` (= ``robot.jacobc``);
- pixels, depths, the region guards with the hysteresis, the fault margins, ``‖s - s*‖∞``;
- the law ``v = -k L̂⁺ (s - s*)`` with ``L̂⁺ e = (L̂ᵀL̂)⁻¹ L̂ᵀ e`` by a Cholesky solve (``L̂`` is
  8×6 of full column rank; a non-positive pivot flags the frame for the exact
  ``np.linalg.pinv``), on the real features (ON) or on the predicted ones (OFF_PREDICT:
  ``cMo(α) = [R_s exp(α ω), t_s + α (t_e - t_s)]``, the straight-line path of
  :class:`~ebvs_hybrid.prediction.FeaturePredictor`), or the held command (OFF_HOLD);
- the robot's rate controller ``q̇ = Jᵀ (J Jᵀ)⁻¹ v``. That is ``robot.dls_inverse`` exactly
  when ``σ_min(J) ≥ 0.02`` (no damping), and the frame *certifies* it: the Cholesky
  factorisation of ``J Jᵀ - 0.02² I`` has positive pivots iff ``λ_min(J Jᵀ) > 0.02²``. A
  frame without the certificate (near a singularity) is redone by the engines with the exact
  SVD (damping, and the fault test ``σ_min < 1e-3`` of ``Automaton.fault_margins``).

It is traced once per scenario into a CasADi ``SX`` expression graph, compiled into a
:class:`casadi.Function` (about 1900 scalar instructions). The single-run engine calls that
function through its zero-copy buffer interface (:class:`CasadiKernel`, ~1 µs a call); the
batch engine calls the same compiled code on many columns at once (:class:`ColumnLoop`: a C
loop in the same library, running the generated function column by column, or its
instruction list on vectors of two columns with the same IEEE operations, used only when it
agrees bit for bit), or without a compiler runs *the same instruction list* on numpy arrays
with one element per run (:class:`NumpyVM`). A run gives bit for bit the same numbers in both
engines (every instruction is one IEEE operation; ``sin``, ``cos`` and ``sqrt`` of numpy and
of the C library agree on this platform, which the tests check). Constants of the model (DH table, camera, target, gains)
are folded in as Python floats: multiplications by exact 0, 1 and -1 are never emitted, so
the PA-10's ``α = ±90°`` links cost a permutation. (``cos(±π/2) = 6e-17`` is folded to 0: a
change of the model of 6e-17.)

Outputs: ``uv`` (8: ``u1..u4, v1..v4``), ``s_ctrl`` (8, the features the law used),
``Pc`` (12: ``X1..X4, Y1..Y4, Z1..Z4``), ``v`` (6), ``qn`` (7, ``q + T q̇``), ``mem_out``
(8, the new membership, feature-major ``[band, square]``), ``flags`` (:data:`FLAGS`) and
``J`` (42, the camera Jacobian row-major).
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from ..casadi_jit import CasadiOps, NumpyVM, _a, _all, _any, _c, _chol_solve, _compile, _dot, _gram, _m, _s  # noqa: F401 - NumpyVM for the batch engine

__all__ = ["KernelSpec", "frame_math", "predictor_params", "prediction_params", "CasadiOps", "CasadiKernel", "NumpyVM", "supports", "casadi_kernel", "FLAGS", "SIGMA_DLS"]

SIGMA_DLS = 0.02  # robot.dls_inverse's sigma_min: no damping above it
FLAGS = ("fin_qp", "fin_uv", "changed", "any_on", "cert_j", "cert_l", "m_z", "m_border", "m_limit", "m_retreat", "err")
_FOLD = 1e-15  # |cos α|, |sin α| below this are exact zeros of the link table


# ------------------------------------------------------------------------------ the spec
@dataclasses.dataclass(frozen=True)
class KernelSpec:
    """The constants of one scenario that the kernel folds in (all Python floats)."""

    links: tuple  # per link (a, d, cos α, sin α, offset)
    cMe: tuple  # (R rows, p) of inv(eMc)
    P_w: tuple  # world points, 3 rows of N
    P_o: tuple  # target-frame points (prediction), 3 rows of N
    cam: tuple  # fx, fy, cx, cy, W, H
    s_star: tuple  # 2 rows of N
    band: float
    half_square: float
    half_hyst: float
    qlim: tuple  # (lo, hi)
    gain: float
    T: float
    interaction: str
    L_star: tuple  # 2N x 6 (rows u1, v1, ...)
    L_star_pinv: tuple  # 6 x 2N
    z_min: float
    sigma_singular: float

    @classmethod
    def from_scenario(cls, sc, law=None) -> "KernelSpec":
        from .. import geometry as sm
        from ..automaton import SIGMA_SINGULAR, Z_MIN
        from ..control import IBVSLaw

        def f(x):
            return tuple(np.asarray(x, dtype=float).ravel().tolist())

        def rows(x):
            return tuple(map(tuple, np.asarray(x, dtype=float).tolist()))

        def fold(x):
            x = float(x)
            return 0.0 if abs(x) < _FOLD else (1.0 if abs(x - 1) < _FOLD else (-1.0 if abs(x + 1) < _FOLD else x))

        links = []
        for a, d, al, off in np.asarray(sc.robot.dh, dtype=float).tolist():
            links.append((a, d, fold(math.cos(al)), fold(math.sin(al)), off))
        cMe = sm.inv(sc.eMc)
        P_w = sm.transform_points(sc.wMo, sc.P_o)
        cam = sc.camera
        if law is None:
            law = IBVSLaw(cam, sc.s_star, np.full(sc.s_star.shape[1], sc.Z_star), sc.gain, sc.interaction)
        return cls(
            links=tuple(links),
            cMe=(rows(cMe[:3, :3]), f(cMe[:3, 3])),
            P_w=rows(P_w),
            P_o=rows(sc.P_o),
            cam=(float(cam.fx), float(cam.fy), float(cam.cx), float(cam.cy), float(cam.width), float(cam.height)),
            s_star=rows(sc.s_star),
            band=float(sc.regions.band),
            half_square=float(sc.regions.square) / 2,
            half_hyst=0.5 * float(sc.hysteresis_px),
            qlim=rows(sc.robot.qlim),
            gain=float(sc.gain),
            T=float(sc.frame_period),
            interaction=str(getattr(sc.interaction, "value", sc.interaction)),
            L_star=rows(law._L_star),
            L_star_pinv=rows(law._L_star_pinv),
            z_min=float(Z_MIN),
            sigma_singular=float(SIGMA_SINGULAR),
        )

    @property
    def n(self) -> int:
        return len(self.links)

    @property
    def npts(self) -> int:
        return len(self.P_w[0])


# ---------------------------------------------------------------------------- the frame
def _interaction(spec, u, v, Z):
    """Rows ``[Lu_1, Lv_1, Lu_2, …]`` of the pixel interaction matrix (camera.interaction_matrix)."""
    fx, fy, cx, cy = spec.cam[:4]
    rows = []
    for j in range(len(u)):
        x = (u[j] - cx) / fx
        y = (v[j] - cy) / fy
        # (x/Z, not x·(1/Z): CasADi rewrites c·(1/Z) as c/Z, and both backends must agree bit for bit)
        xy = x * y
        rows.append([-(fx / Z[j]), 0.0, _m(fx, x / Z[j]), _m(fx, xy), _m(fx, -(1.0 + x * x)), _m(fx, y)])
        rows.append([0.0, -(fy / Z[j]), _m(fy, y / Z[j]), _m(fy, 1.0 + y * y), _m(fy, -xy), _m(fy, -x)])
    if spec.interaction == "mean":
        rows = [[_m(0.5, _a(r[c], spec.L_star[i][c])) for c in range(6)] for i, r in enumerate(rows)]
    return rows


def _law(ops, spec, u, v, Z):
    """``(v_c, pivots)`` of ``-k L̂⁺ (s - s*)``."""
    N = len(u)
    e = []
    for j in range(N):
        e.append(u[j] - spec.s_star[0][j])
        e.append(v[j] - spec.s_star[1][j])
    k = -spec.gain
    if spec.interaction == "desired":
        return [_m(k, _dot(spec.L_star_pinv[a], e)) for a in range(6)], []
    rows = _interaction(spec, u, v, Z)
    A = _gram(rows, rows)
    b = [_dot([r[a] for r in rows], e) for a in range(6)]
    x, piv = _chol_solve(ops, A, b)
    return [_m(k, xa) for xa in x], piv


def _transform(R, t, P, N):
    """``R P_j + t`` for the ``N`` columns of the constant points ``P``: lists X, Y, Z."""
    cols = [[P[0][j], P[1][j], P[2][j]] for j in range(N)]
    return tuple([_a(_dot(R[r], Pj), t[r]) for Pj in cols] for r in range(3))


def _project(spec, X, Y, Z):
    fx, fy, cx, cy = spec.cam[:4]
    return [fx * X[j] / Z[j] + cx for j in range(len(X))], [fy * Y[j] / Z[j] + cy for j in range(len(X))]


def frame_math(ops, spec: KernelSpec, q, mem, hold, pred, vh, pp, alpha, z_retreat) -> dict:
    """One frame. Inputs: joints ``q`` (n), the membership before the frame ``mem`` (2N,
    feature-major), mode selectors ``hold`` / ``pred`` (booleans), the held command ``vh``
    (6), the prediction parameters ``pp`` (19: ``R_s`` row-major, unit axis, angle, ``t_s``,
    ``t_e - t_s``), ``α`` and the retreat depth. Returns the outputs named in the module
    docstring (lists of scalars)."""
    n, N = spec.n, spec.npts
    # --- kinematics: one backward pass, camera frame
    R = [list(r) for r in spec.cMe[0]]
    p = list(spec.cMe[1])
    axes = [None] * n
    for i in reversed(range(n)):
        a, d, ca, sa, off = spec.links[i]
        th = q[i] if off == 0.0 else q[i] + off
        c, s = ops.cos(th), ops.sin(th)
        c0 = [R[r][0] for r in range(3)]
        c1 = [R[r][1] for r in range(3)]
        c2 = [R[r][2] for r in range(3)]
        # · Rx(-α)
        c1p = [_s(_m(ca, c1[r]), _m(sa, c2[r])) for r in range(3)]
        c2p = [_a(_m(sa, c1[r]), _m(ca, c2[r])) for r in range(3)]
        # · Tx(-a) Tz(-d)
        p = [_s(_s(p[r], _m(a, c0[r])), _m(d, c2p[r])) for r in range(3)]
        # · Rz(-θ)
        n0 = [_s(_m(c, c0[r]), _m(s, c1p[r])) for r in range(3)]
        n1 = [_a(_m(s, c0[r]), _m(c, c1p[r])) for r in range(3)]
        R = [[n0[r], n1[r], c2p[r]] for r in range(3)]
        axes[i] = (c2p, p)
    # R, p: cMw. Camera-frame points and pixels.
    X, Y, Zc = _transform(R, p, spec.P_w, N)
    u, v = _project(spec, X, Y, Zc)
    W, H = spec.cam[4], spec.cam[5]
    fin_qp = _all(ops, [ops.finite(x) for x in list(q) + X + Y + Zc])
    fin_uv = _all(ops, [ops.finite(x) for x in u + v])
    # --- guards, membership with hysteresis, border margins
    h = spec.half_hyst
    new_mem, border = [], []
    for j in range(N):
        dmin = ops.fmin(ops.fmin(u[j], W - u[j]), ops.fmin(v[j], H - v[j]))
        border.append(dmin)
        g_band = spec.band - dmin
        g_sq = spec.half_square - ops.fmax(ops.fabs(u[j] - spec.s_star[0][j]), ops.fabs(v[j] - spec.s_star[1][j]))
        for g, m in ((g_band, mem[2 * j]), (g_sq, mem[2 * j + 1])):
            new_mem.append(ops.where(m, g > -h, g > h))
    changed = _any(ops, [ops.ne(a, b) for a, b in zip(new_mem, mem)])
    any_on = _any(ops, new_mem)

    def fmin_all(xs):
        acc = xs[0]
        for x in xs[1:]:
            acc = ops.fmin(acc, x)
        return acc

    m_z = fmin_all(Zc) - spec.z_min
    m_border = fmin_all(border)
    lo, hi = spec.qlim
    m_limit = fmin_all([ops.fmin(q[i] - lo[i], hi[i] - q[i]) for i in range(n)])
    zsum = Zc[0]
    for z in Zc[1:]:
        zsum = zsum + z
    m_retreat = z_retreat - zsum / float(N)
    errs = []
    for j in range(N):
        errs += [ops.fabs(u[j] - spec.s_star[0][j]), ops.fabs(v[j] - spec.s_star[1][j])]
    err = errs[0]
    for x in errs[1:]:
        err = ops.fmax(err, x)
    # --- prediction: cMo(α) = [R_s Rodrigues(α·angle, axis), t_s + α (t_e - t_s)]
    Rs = [pp[0:3], pp[3:6], pp[6:9]]
    k0, k1, k2 = pp[9], pp[10], pp[11]
    th = alpha * pp[12]
    sn = ops.sin(th)
    hs = ops.sin(0.5 * th)
    vc = 2.0 * (hs * hs)  # 1 - cos θ without cancellation
    K = [[0.0, -k2, k1], [k2, 0.0, -k0], [-k1, k0, 0.0]]
    KK = [[_dot(K[r], [K[0][c], K[1][c], K[2][c]]) for c in range(3)] for r in range(3)]
    Rr = [[_a(_a(1.0 if r == c else 0.0, _m(sn, K[r][c])), _m(vc, KK[r][c])) for c in range(3)] for r in range(3)]
    Rp = [[_dot(Rs[r], [Rr[0][c], Rr[1][c], Rr[2][c]]) for c in range(3)] for r in range(3)]
    tp = [pp[13 + r] + alpha * pp[16 + r] for r in range(3)]
    Xp, Yp, Zp = _transform(Rp, tp, spec.P_o, N)
    up, vp = _project(spec, Xp, Yp, Zp)
    us = [ops.where(pred, up[j], u[j]) for j in range(N)]
    vs = [ops.where(pred, vp[j], v[j]) for j in range(N)]
    Zs = [ops.where(pred, Zp[j], Zc[j]) for j in range(N)]
    v_law, lpiv = _law(ops, spec, us, vs, Zs)
    cert_l = ops.or_(hold, _all(ops, [x > 0 for x in lpiv])) if lpiv else 1.0
    vel = [ops.where(hold, vh[a], v_law[a]) for a in range(6)]
    # --- the robot's rate controller
    cols = []
    for i in range(n):
        z, o = axes[i]
        cols.append([o[1] * z[2] - o[2] * z[1], o[2] * z[0] - o[0] * z[2], o[0] * z[1] - o[1] * z[0], z[0], z[1], z[2]])
    JJ = _gram(cols, cols)
    s2 = SIGMA_DLS * SIGMA_DLS
    _, jpiv = _chol_solve(ops, [[JJ[a][b] - s2 if a == b else JJ[a][b] for b in range(6)] for a in range(6)], [0.0] * 6)
    cert_j = _all(ops, [x > 0 for x in jpiv])
    y, _ = _chol_solve(ops, JJ, vel)
    qn = [q[i] + spec.T * _dot(cols[i], y) for i in range(n)]
    flags = [fin_qp, fin_uv, changed, any_on, cert_j, cert_l, m_z, m_border, m_limit, m_retreat, err]
    J = [cols[i][a] for a in range(6) for i in range(n)]  # cJ row-major, for the frames without the certificate
    return {"uv": u + v, "s_ctrl": us + vs, "Pc": X + Y + Zc, "v": vel, "qn": qn, "mem": new_mem, "flags": flags, "J": J}


# ------------------------------------------------------------------ which runs it covers
_HANDLED = {
    "name", "robot", "camera", "eMc", "s_star", "Z_star", "q_star", "q0", "band_px", "square_px", "lam",
    "frame_period", "interaction", "beta", "tolerance_px", "t_max", "zeno_jumps", "zeno_window", "max_step", "guard_resolution_px",
    "min_dwell", "hysteresis_px", "joint_sigma_deg", "description", "strategy",
}


def supports(sc, strategy) -> bool:
    """True when the fast engines cover this scenario and strategy: strategies ``ibvs``,
    ``hold``, ``predict``, four points, and every other scenario field at its default (a
    nominal controller model, a static target, a constant gain, no smoothing...). Anything
    else runs on the reference loop."""
    s = getattr(strategy, "value", strategy)
    if s not in ("ibvs", "hold", "predict"):
        return False
    if np.shape(sc.s_star) != (2, 4) or np.asarray(sc.robot.dh).shape[0] != np.shape(sc.q0)[0]:
        return False
    for f in dataclasses.fields(sc):
        if not f.init or f.name in _HANDLED:
            continue
        val = getattr(sc, f.name)
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            return False
        try:
            same = bool(val == default) if not isinstance(val, np.ndarray) else False
        except Exception:
            same = False
        if not same:
            return False
    if getattr(sc, "target_motion", None) is not None:
        return False
    return _unpatched()


_BYPASSED = {
    ("automaton", "Automaton"): ("command", "twist", "controller_view", "on_twist", "measure", "fault_margins",
                                  "convergence_margin", "error_inf", "update_membership", "target_mode", "locked"),
    ("plant", "Plant"): ("observe", "joint_rates", "wMc"),
    ("control", "IBVSLaw"): ("twist", "L_hat_pinv", "error"),
    ("camera", "PinholeCamera"): ("project", "interaction_matrix", "border_margin", "normalized"),
    ("regions", "Regions"): ("guards", "band_guard", "square_guard", "membership"),
    ("robot", "DHRobot"): ("fkine", "link_poses", "jacobc", "jacobe", "jacob0", "joint_rates", "limit_margin"),
    ("prediction", "FeaturePredictor"): ("pose", "points", "features", "alpha"),
}


_UNPATCHED_SEEN: list = []  # the last set of method objects found to be the library's own


def _unpatched() -> bool:
    """The kernel replaces these methods' arithmetic: it is used only while they are the
    library's own (a test that injects a fault into one of them gets the reference loop)."""
    import importlib
    import sys

    found = []
    for (mod, cls), names in _BYPASSED.items():
        module = sys.modules.get(f"ebvs_hybrid.{mod}") or importlib.import_module(f"ebvs_hybrid.{mod}")
        d = getattr(module, cls).__dict__
        found.extend([d.get(name) for name in names])
    if _UNPATCHED_SEEN and len(found) == len(_UNPATCHED_SEEN) and all(a is b for a, b in zip(found, _UNPATCHED_SEEN)):
        return True  # the very objects checked before
    it = iter(found)
    for (mod, cls), names in _BYPASSED.items():
        for name in names:
            fn = next(it)
            fn = getattr(fn, "__func__", fn)
            if fn is None or getattr(fn, "__module__", None) != f"ebvs_hybrid.{mod}" or getattr(fn, "__qualname__", None) != f"{cls}.{name}":
                return False
    _UNPATCHED_SEEN[:] = found
    return True


# ------------------------------------------------------------------- the compiled kernel
class CasadiKernel:
    """A compiled :func:`frame_math` with fixed numpy buffers: write the inputs into
    ``q, mem, sel, vh, pp, alpha, zr`` (``sel = [hold, pred]``), call :meth:`ev`, read the
    outputs ``uv, s_ctrl, Pc, v, qn, mem_out, flags, J``."""

    def __init__(self, spec: KernelSpec):
        import casadi as ca

        ops = CasadiOps()
        n, N = spec.n, spec.npts
        q = ca.SX.sym("q", n)
        mem = ca.SX.sym("mem", 2 * N)
        sel = ca.SX.sym("sel", 2)
        vh = ca.SX.sym("vh", 6)
        pp = ca.SX.sym("pp", 19)
        al = ca.SX.sym("alpha")
        zr = ca.SX.sym("zr")
        el = lambda x, m: [x[i] for i in range(m)]  # noqa: E731
        out = frame_math(ops, spec, el(q, n), el(mem, 2 * N), sel[0], sel[1], el(vh, 6), el(pp, 19), al, zr)
        names = ("uv", "s_ctrl", "Pc", "v", "qn", "mem", "flags", "J")
        onames = ("uv", "s_ctrl", "Pc", "v", "qn", "mem_out", "flags", "J")
        outs = [ca.vertcat(*[ca.SX(x) if _c(x) else x for x in out[k]]) for k in names]
        self.function = ca.Function("ebvs_frame", [q, mem, sel, vh, pp, al, zr], outs, ["q", "mem", "sel", "vh", "pp", "alpha", "zr"], list(onames), {"cse": True})
        self.q, self.mem, self.sel = np.zeros(n), np.zeros(2 * N), np.zeros(2)
        self.vh, self.pp, self.alpha, self.zr = np.zeros(6), np.zeros(19), np.zeros(1), np.zeros(1)
        self.pp[9] = 1.0  # a unit axis
        self.uv, self.s_ctrl, self.Pc = np.zeros(2 * N), np.zeros(2 * N), np.zeros(3 * N)
        self.v, self.qn, self.mem_out, self.flags = np.zeros(6), np.zeros(n), np.zeros(2 * N), np.zeros(len(FLAGS))
        self.J = np.zeros(6 * n)
        self.compiled, self.columns = _compile(self.function)
        self._buf, self.ev = (self.compiled or self.function).buffer()
        for i, a in enumerate((self.q, self.mem, self.sel, self.vh, self.pp, self.alpha, self.zr)):
            self._buf.set_arg(i, memoryview(a))
        for i, a in enumerate((self.uv, self.s_ctrl, self.Pc, self.v, self.qn, self.mem_out, self.flags, self.J)):
            self._buf.set_res(i, memoryview(a))


@functools.lru_cache(maxsize=32)
def _kernel_for(spec: KernelSpec) -> CasadiKernel:
    return CasadiKernel(spec)


def casadi_kernel(spec: KernelSpec) -> CasadiKernel | None:
    """The compiled kernel of ``spec`` (cached), or None when CasADi is not installed."""
    try:
        import casadi  # noqa: F401
    except ImportError:
        return None
    return _kernel_for(spec)


def predictor_params(predictor) -> np.ndarray:
    """The 19 prediction parameters of a :class:`~ebvs_hybrid.prediction.FeaturePredictor`:
    ``R_s`` (row-major), the unit axis and angle of ``R_sᵀ R_e`` (the rotation scipy's Slerp
    interpolates), ``t_s``, ``t_e - t_s`` (:func:`prediction_params` of one path)."""
    s, e = predictor.cMo_start, predictor.cMo_end
    return np.array(_pp_math(_SCALAR, [float(x) for x in s[:3, :3].ravel()], [float(x) for x in s[:3, 3]],
                             [float(x) for x in e[:3, :3].ravel()], [float(x) for x in e[:3, 3]]))


def prediction_params(cMo_start, cMo_end) -> np.ndarray:
    """``(19, m)``: :func:`predictor_params` of the paths from each ``cMo_start[i]`` (``(m,
    4, 4)``) to ``cMo_end`` (4×4), computed on arrays with the same IEEE operations as on
    one path's floats, so column i is bit for bit ``predictor_params`` of path i."""
    S = np.asarray(cMo_start, dtype=float)
    e = np.asarray(cMo_end, dtype=float)
    Rs = [np.ascontiguousarray(S[:, r, c]) for r in range(3) for c in range(3)]
    ts = [np.ascontiguousarray(S[:, r, 3]) for r in range(3)]
    out = _pp_math(_ARRAY, Rs, ts, [float(x) for x in e[:3, :3].ravel()], [float(x) for x in e[:3, 3]])
    return np.array([np.broadcast_to(x, (S.shape[0],)) for x in out], dtype=float)


class _ScalarOps:
    sqrt = staticmethod(math.sqrt)
    atan2 = staticmethod(math.atan2)

    @staticmethod
    def where(c, a, b):
        return a if c else b


class _ArrayOps:
    sqrt = staticmethod(np.sqrt)

    @staticmethod
    def atan2(y, x):  # the C library's atan2 (math.atan2), element by element
        return np.array([math.atan2(a, b) for a, b in zip(np.asarray(y).tolist(), np.asarray(x).tolist())], dtype=float)

    @staticmethod
    def where(c, a, b):
        return np.where(c, a, b)


_SCALAR, _ARRAY = _ScalarOps(), _ArrayOps()


def _pp_math(ops, Rs, ts, Re, te):
    """The prediction parameters from ``R_s`` (9, row-major), ``t_s``, ``R_e``, ``t_e``: only
    ``+ - * /``, ``sqrt``, comparisons and the C library's ``atan2``, the same on floats and on
    arrays. The axis-angle of ``R = R_sᵀ R_e`` from the quaternion of Shepperd's method (the
    largest of ``tr R, R_00, R_11, R_22`` picks the stable formula; any positive multiple of
    the quaternion gives the same axis and angle)."""
    S = [Rs[0:3], Rs[3:6], Rs[6:9]]
    E = [Re[0:3], Re[3:6], Re[6:9]]
    m = [[S[0][r] * E[0][c] + S[1][r] * E[1][c] + S[2][r] * E[2][c] for c in range(3)] for r in range(3)]
    tr = m[0][0] + m[1][1] + m[2][2]
    c0 = (tr >= m[0][0]) & (tr >= m[1][1]) & (tr >= m[2][2]) if ops is _ARRAY else (tr >= m[0][0] and tr >= m[1][1] and tr >= m[2][2])
    c1 = (m[0][0] >= m[1][1]) & (m[0][0] >= m[2][2]) if ops is _ARRAY else (m[0][0] >= m[1][1] and m[0][0] >= m[2][2])
    c2 = m[1][1] >= m[2][2]
    w_ = ops.where
    # (x, y, z, w) for the four cases: trace, R_00, R_11, R_22 largest
    qx = w_(c0, m[2][1] - m[1][2], w_(c1, 1.0 - tr + 2.0 * m[0][0], w_(c2, m[1][0] + m[0][1], m[0][2] + m[2][0])))
    qy = w_(c0, m[0][2] - m[2][0], w_(c1, m[0][1] + m[1][0], w_(c2, 1.0 - tr + 2.0 * m[1][1], m[1][2] + m[2][1])))
    qz = w_(c0, m[1][0] - m[0][1], w_(c1, m[0][2] + m[2][0], w_(c2, m[1][2] + m[2][1], 1.0 - tr + 2.0 * m[2][2])))
    qw = w_(c0, 1.0 + tr, w_(c1, m[2][1] - m[1][2], w_(c2, m[0][2] - m[2][0], m[1][0] - m[0][1])))
    neg = qw < 0.0  # the shorter way round (angle ≤ π), as scipy's as_rotvec
    qx, qy, qz, qw = w_(neg, -qx, qx), w_(neg, -qy, qy), w_(neg, -qz, qz), w_(neg, -qw, qw)
    nv = ops.sqrt(qx * qx + qy * qy + qz * qz)
    zero = nv == 0.0
    safe = w_(zero, 1.0, nv)
    ang = w_(zero, 0.0, 2.0 * ops.atan2(nv, qw))
    axis = [w_(zero, 1.0, qx / safe), w_(zero, 0.0, qy / safe), w_(zero, 0.0, qz / safe)]
    return list(Rs) + axis + [ang] + list(ts) + [te[k] - ts[k] for k in range(3)]


def alpha(tau: float, beta: float) -> float:
    """``α = 1 - exp(-τ/β)`` as :meth:`FeaturePredictor.alpha` (numpy's expm1, which is
    not always the C library's: the batch engine uses numpy's on arrays, the same bits)."""
    return -float(np.expm1(-max(float(tau), 0.0) / beta))


# ------------------------------------------------- the same instructions, vectorised
def singular_margin(J_flat, n) -> float:
    """``σ_min(cJ) - 1e-3``, the singularity margin of ``Automaton.fault_margins``, on the
    kernel's Jacobian."""
    from ..automaton import SIGMA_SINGULAR

    with np.errstate(invalid="ignore"):
        return float(np.linalg.svd(np.asarray(J_flat).reshape(6, n), compute_uv=False)[-1]) - SIGMA_SINGULAR


def dls_rates(J_flat, n, v) -> np.ndarray:
    """``q̇ = dls_inverse(cJ) v`` (:func:`ebvs_hybrid.robot.dls_inverse`, the robot's
    controller) on the kernel's Jacobian."""
    from ..robot import dls_inverse

    return dls_inverse(np.asarray(J_flat).reshape(6, n)) @ np.asarray(v, dtype=float)
