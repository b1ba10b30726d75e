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

__all__ = ["KernelSpec", "frame_math", "predictor_params", "prediction_params", "CasadiOps", "CasadiKernel", "NumpyVM", "supports", "casadi_kernel", "FLAGS", "SIGMA_DLS"]

_COLUMN_BLOCK = 16  # columns per block of the compiled column loop (its buffers stay in L1)
SIGMA_DLS = 0.02  # robot.dls_inverse's sigma_min: no damping above it
FLAGS = ("fin_qp", "fin_uv", "changed", "any_on", "cert_j", "cert_l", "m_z", "m_border", "m_limit", "m_retreat", "err")
_FOLD = 1e-15  # |cos α|, |sin α| below this are exact zeros of the link table


# ------------------------------------------------------------------------ scalar backends
class CasadiOps:
    """Scalars are CasADi SX expressions (booleans as 0/1)."""

    def __init__(self):
        import casadi as ca

        self.ca = ca
        self.sqrt, self.sin, self.cos, self.fabs = ca.sqrt, ca.sin, ca.cos, ca.fabs
        # fmin/fmax ignore NaN; frames with a non-finite pixel are redone exactly (fin_uv).
        self.fmin, self.fmax = ca.fmin, ca.fmax
        self.where = ca.if_else
        self.and_, self.or_ = ca.logic_and, ca.logic_or

    def ne(self, a, b):
        return a != b

    def finite(self, x):
        return self.ca.fabs(x) < self.ca.inf


# ------------------------------------------------------- constant folding of Python floats
def _c(x) -> bool:
    return isinstance(x, (float, int)) and not isinstance(x, bool)


def _m(a, b):
    if _c(a) and _c(b):
        return float(a) * float(b)
    if _c(b):
        a, b = b, a
    if _c(a):
        if a == 0.0:
            return 0.0
        if a == 1.0:
            return b
        if a == -1.0:
            return -b
    return a * b


def _a(a, b):
    if _c(a) and a == 0.0:
        return b
    if _c(b) and b == 0.0:
        return a
    return a + b


def _s(a, b):
    if _c(b) and b == 0.0:
        return a
    if _c(a) and a == 0.0:
        return -b
    return a - b


def _d(a, b):
    if _c(a) and a == 0.0:
        return 0.0
    return a / b


def _dot(xs, ys):
    acc = 0.0
    for x, y in zip(xs, ys):
        acc = _a(acc, _m(x, y))
    return acc


def _all(ops, xs):
    acc = xs[0]
    for x in xs[1:]:
        acc = ops.and_(acc, x)
    return acc


def _any(ops, xs):
    acc = xs[0]
    for x in xs[1:]:
        acc = ops.or_(acc, x)
    return acc


def _chol_solve(ops, A, b):
    """Solve ``A x = b`` (A symmetric, lower triangle used) by Cholesky; returns ``(x,
    pivots)``: ``A`` is positive definite iff every pivot is > 0 (else x is NaN)."""
    n = len(A)
    L = [[0.0] * n for _ in range(n)]
    piv = []
    for j in range(n):
        dj = A[j][j]
        for k in range(j):
            dj = _s(dj, _m(L[j][k], L[j][k]))
        piv.append(dj)
        L[j][j] = ops.sqrt(dj)
        for i in range(j + 1, n):
            s = A[i][j]
            for k in range(j):
                s = _s(s, _m(L[i][k], L[j][k]))
            L[i][j] = _d(s, L[j][j])
    y = [0.0] * n
    for i in range(n):
        s = b[i]
        for k in range(i):
            s = _s(s, _m(L[i][k], y[k]))
        y[i] = _d(s, L[i][i])
    x = [0.0] * n
    for i in reversed(range(n)):
        s = y[i]
        for k in range(i + 1, n):
            s = _s(s, _m(L[k][i], x[k]))
        x[i] = _d(s, L[i][i])
    return x, piv


def _gram(rows_a, rows_b):
    """``Σ_r a_r b_rᵀ`` entries for lists of row vectors (the lower triangle is enough)."""
    n = len(rows_a[0])
    G = [[0.0] * n for _ in range(n)]
    for i in range(n):
        for j in range(i + 1):
            G[i][j] = _dot([r[i] for r in rows_a], [r[j] for r in rows_b])
            G[j][i] = G[i][j]
    return G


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
    X, Y, Zc = [], [], []
    for j in range(N):
        Pw = [spec.P_w[0][j], spec.P_w[1][j], spec.P_w[2][j]]
        X.append(_a(_dot(R[0], Pw), p[0]))
        Y.append(_a(_dot(R[1], Pw), p[1]))
        Zc.append(_a(_dot(R[2], Pw), p[2]))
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
    Xp, Yp, Zp = [], [], []
    for j in range(N):
        Po = [spec.P_o[0][j], spec.P_o[1][j], spec.P_o[2][j]]
        Xp.append(_a(_dot(Rp[0], Po), tp[0]))
        Yp.append(_a(_dot(Rp[1], Po), tp[1]))
        Zp.append(_a(_dot(Rp[2], Po), tp[2]))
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
    "frame_period", "interaction", "beta", "tolerance_px", "t_max", "zeno_jumps", "zeno_window", "max_step",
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


def _columns_source(function) -> str:
    """C source of ``<name>_columns``: the function evaluated on ``m`` columns of row-major
    ``(nnz, ld)`` arrays, one call of the generated function per column (the same machine
    code as a single call, so the same bits), column ``cols[c]`` (or ``c`` when ``cols`` is
    NULL) read from every input and written to every output."""
    name = function.name()
    nin, nout = function.n_in(), function.n_out()
    nnz_in = [function.nnz_in(i) for i in range(nin)]
    nnz_out = [function.nnz_out(i) for i in range(nout)]
    off_in = np.concatenate([[0], np.cumsum(nnz_in)]).astype(int).tolist()
    off_out = np.concatenate([[0], np.cumsum(nnz_out)]).astype(int).tolist()
    arr = lambda xs: "{" + ", ".join(str(int(x)) for x in xs) + "}"  # noqa: E731
    nin_tot, nout_tot = max(1, off_in[-1]), max(1, off_out[-1])
    n_arg, n_res = max(nin, function.sz_arg()), max(nout, function.sz_res())
    # Blocks of B columns are gathered into (and scattered from) contiguous buffers: reading
    # one column of a hundred rows at a time would touch a hundred pages per column.
    return f"""
/* ebvs_hybrid: the function on many columns (kernels._columns_source) */
#include <stdlib.h>
#define EBVS_B {_COLUMN_BLOCK}
static const casadi_int ebvs_nnz_in[{nin}] = {arr(nnz_in)}, ebvs_off_in[{nin}] = {arr(off_in[:-1])};
static const casadi_int ebvs_nnz_out[{nout}] = {arr(nnz_out)}, ebvs_off_out[{nout}] = {arr(off_out[:-1])};
CASADI_SYMBOL_EXPORT int {name}_columns(casadi_int m, const casadi_int* cols, const casadi_real* const* in,
                                        const casadi_int* in_ld, casadi_real* const* out, const casadi_int* out_ld) {{
  casadi_real *xin, *xout;
  casadi_real w[{max(1, function.sz_w())}];
  casadi_int iw[{max(1, function.sz_iw())}];
  const casadi_real* arg[{n_arg}];
  casadi_real* res[{n_res}];
  casadi_int b, nb, c, i, k;
  xin = (casadi_real*) malloc(sizeof(casadi_real) * EBVS_B * ({nin_tot} + {nout_tot}));
  if (!xin) return 1;
  xout = xin + EBVS_B * {nin_tot};
  for (i = 0; i < {n_arg}; ++i) arg[i] = 0;
  for (i = 0; i < {n_res}; ++i) res[i] = 0;
  for (b = 0; b < m; b += EBVS_B) {{
    nb = m - b < EBVS_B ? m - b : EBVS_B;
    for (i = 0; i < {nin}; ++i)
      for (k = 0; k < ebvs_nnz_in[i]; ++k) {{
        const casadi_real* row = in[i] + k * in_ld[i];
        casadi_real* dst = xin + ebvs_off_in[i] + k;
        if (cols) for (c = 0; c < nb; ++c) dst[c * {nin_tot}] = row[cols[b + c]];
        else for (c = 0; c < nb; ++c) dst[c * {nin_tot}] = row[b + c];
      }}
    for (c = 0; c < nb; ++c) {{
      for (i = 0; i < {nin}; ++i) arg[i] = xin + c * {nin_tot} + ebvs_off_in[i];
      for (i = 0; i < {nout}; ++i) res[i] = xout + c * {nout_tot} + ebvs_off_out[i];
      if ({name}(arg, res, iw, w, 0)) {{ free(xin); return 1; }}
    }}
    for (i = 0; i < {nout}; ++i)
      if (out[i])
        for (k = 0; k < ebvs_nnz_out[i]; ++k) {{
          casadi_real* row = out[i] + k * out_ld[i];
          const casadi_real* src = xout + ebvs_off_out[i] + k;
          if (cols) for (c = 0; c < nb; ++c) row[cols[b + c]] = src[c * {nout_tot}];
          else for (c = 0; c < nb; ++c) row[b + c] = src[c * {nout_tot}];
        }}
  }}
  free(xin);
  return 0;
}}
"""


_VLANES = 2  # doubles per vector of the lane loop (SSE2 / NEON width: no -m flags needed)
_V_BINARY = {"OP_ADD": "+", "OP_SUB": "-", "OP_MUL": "*", "OP_DIV": "/"}
_V_COMPARE = {"OP_LT": "<", "OP_LE": "<=", "OP_EQ": "==", "OP_NE": "!="}


def _lanes_source(function) -> str:
    """C source of ``<name>_vcolumns`` (the signature of ``<name>_columns``): the function's
    instruction list, one line of C per instruction on GCC vectors of :data:`_VLANES`
    doubles, so the compiler evaluates that many columns with each instruction. Every
    instruction is the same IEEE operation as in CasADi's scalar code (``+ - * /``, sqrt,
    comparisons and logic as 1.0/0.0, ``c ? x : 0`` as a bit mask), ``sin``/``cos`` are the C
    library's, lane by lane; ``fmin``/``fmax`` follow glibc's (``minsd``/``maxsd``: the second
    operand on a tie, the other one for a NaN), which ``<name>_vcheck()`` compares with the
    C library's at load
    (:class:`ColumnLoop` uses the lanes only when it returns 0 and a test batch agrees with
    the scalar loop bit for bit)."""
    import casadi as ca

    code = {getattr(ca, k): k for k in dir(ca) if k.startswith("OP_")}
    name, V = function.name(), _VLANES
    nin, nout = function.n_in(), function.n_out()
    nnz_in = [function.nnz_in(i) for i in range(nin)]
    nnz_out = [function.nnz_out(i) for i in range(nout)]
    off_in = np.concatenate([[0], np.cumsum(nnz_in)]).astype(int).tolist()
    off_out = np.concatenate([[0], np.cumsum(nnz_out)]).astype(int).tolist()
    body = []
    for k in range(function.n_instructions()):
        op = code[function.instruction_id(k)]
        i, o = function.instruction_input(k), function.instruction_output(k)
        if op == "OP_INPUT":
            body.append(f"  memcpy(&w[{o[0]}], x + {off_in[i[0]] + i[1]} * EBVS_LB, sizeof(ebvs_vd));")
        elif op == "OP_OUTPUT":
            body.append(f"  memcpy(y + {off_out[o[0]] + o[1]} * EBVS_LB, &w[{i[0]}], sizeof(ebvs_vd));")
        elif op == "OP_CONST":
            c = float(function.instruction_constant(k))
            lit = "INFINITY" if c == math.inf else "-INFINITY" if c == -math.inf else "NAN" if c != c else repr(c)
            body.append(f"  w[{o[0]}] = ebvs_splat({lit});")
        elif op in _V_BINARY:
            body.append(f"  w[{o[0]}] = w[{i[0]}] {_V_BINARY[op]} w[{i[1]}];")
        elif op in _V_COMPARE:
            body.append(f"  w[{o[0]}] = ebvs_b2d(w[{i[0]}] {_V_COMPARE[op]} w[{i[1]}]);")
        elif op == "OP_AND":
            body.append(f"  w[{o[0]}] = ebvs_b2d((w[{i[0]}] != 0.0) & (w[{i[1]}] != 0.0));")
        elif op == "OP_OR":
            body.append(f"  w[{o[0]}] = ebvs_b2d((w[{i[0]}] != 0.0) | (w[{i[1]}] != 0.0));")
        elif op == "OP_NOT":
            body.append(f"  w[{o[0]}] = ebvs_b2d(w[{i[0]}] == 0.0);")
        elif op == "OP_IF_ELSE_ZERO":
            body.append(f"  w[{o[0]}] = (ebvs_vd)((ebvs_vl)w[{i[1]}] & (w[{i[0]}] != 0.0));")
        elif op == "OP_NEG":
            body.append(f"  w[{o[0]}] = -w[{i[0]}];")
        elif op == "OP_SQ":
            body.append(f"  w[{o[0]}] = w[{i[0]}] * w[{i[0]}];")
        elif op == "OP_TWICE":
            body.append(f"  w[{o[0]}] = w[{i[0]}] + w[{i[0]}];")
        elif op == "OP_INV":
            body.append(f"  w[{o[0]}] = ebvs_splat(1.0) / w[{i[0]}];")
        elif op == "OP_ASSIGN":
            body.append(f"  w[{o[0]}] = w[{i[0]}];")
        elif op in ("OP_SQRT", "OP_SIN", "OP_COS", "OP_FABS"):
            body.append(f"  w[{o[0]}] = ebvs_v{op[3:].lower()}(w[{i[0]}]);")
        elif op in ("OP_FMIN", "OP_FMAX"):
            body.append(f"  w[{o[0]}] = ebvs_v{op[3:].lower()}(w[{i[0]}], w[{i[1]}]);")
        else:
            raise NotImplementedError(f"lane loop: CasADi instruction {op}")
    arr = lambda xs: "{" + ", ".join(str(int(x)) for x in xs) + "}"  # noqa: E731
    lane_loop = "".join(f"r[{l}] = F(x[{l}]); " for l in range(V))
    body_s = "\n".join(body)
    return f"""
/* ebvs_hybrid: the function on vectors of {V} columns (kernels._lanes_source) */
#include <string.h>
#include <math.h>
#define EBVS_LB {_COLUMN_BLOCK}
typedef double ebvs_vd __attribute__((vector_size({8 * V})));
typedef long long ebvs_vl __attribute__((vector_size({8 * V})));
static inline ebvs_vd ebvs_splat(double c) {{ ebvs_vd r; {"".join(f"r[{l}] = c; " for l in range(V))}return r; }}
static inline ebvs_vd ebvs_b2d(ebvs_vl m) {{ return __builtin_convertvector(-m, ebvs_vd); }}
#define EBVS_LANES(NAME, F) static inline ebvs_vd NAME(ebvs_vd x) {{ ebvs_vd r; {lane_loop}return r; }}
EBVS_LANES(ebvs_vsqrt, sqrt)
EBVS_LANES(ebvs_vsin, sin)
EBVS_LANES(ebvs_vcos, cos)
EBVS_LANES(ebvs_vfabs, fabs)
static inline ebvs_vd ebvs_vfmin(ebvs_vd x, ebvs_vd y) {{ ebvs_vl m = (x < y) | (y != y); return (ebvs_vd)(((ebvs_vl)x & m) | ((ebvs_vl)y & ~m)); }}
static inline ebvs_vd ebvs_vfmax(ebvs_vd x, ebvs_vd y) {{ ebvs_vl m = (x > y) | (y != y); return (ebvs_vd)(((ebvs_vl)x & m) | ((ebvs_vl)y & ~m)); }}
CASADI_SYMBOL_EXPORT int {name}_vcheck(void) {{
  /* volatile: the C library's fmin/fmax at run time, not the compiler's folding of them */
  static volatile double v[] = {{0.0, -0.0, 1.0, -1.0, 2.5, INFINITY, -INFINITY, NAN, -NAN, 4.9e-324, -4.9e-324, 1e308}};
  int bad = 0; size_t a, b, n = sizeof(v) / sizeof(v[0]);
  for (a = 0; a < n; ++a)
    for (b = 0; b < n; ++b) {{
      double va = v[a], vb = v[b];
      ebvs_vd x = ebvs_splat(va), y = ebvs_splat(vb), lo = ebvs_vfmin(x, y), hi = ebvs_vfmax(x, y);
      double l0 = fmin(va, vb), h0 = fmax(va, vb), l1 = lo[0], h1 = hi[0];
      if (memcmp(&l0, &l1, sizeof(double)) || memcmp(&h0, &h1, sizeof(double))) {{
        if (!(l0 != l0 && l1 != l1 && h0 != h0 && h1 != h1)) ++bad;  /* NaN payloads may differ */
      }}
    }}
  return bad;
}}
static void {name}_lanes(const casadi_real* x, casadi_real* y) {{
  ebvs_vd w[{max(1, function.sz_w())}];
{body_s}
}}
static const casadi_int ebvs_vnnz_in[{nin}] = {arr(nnz_in)}, ebvs_voff_in[{nin}] = {arr(off_in[:-1])};
static const casadi_int ebvs_vnnz_out[{nout}] = {arr(nnz_out)}, ebvs_voff_out[{nout}] = {arr(off_out[:-1])};
CASADI_SYMBOL_EXPORT int {name}_vcolumns(casadi_int m, const casadi_int* cols, const casadi_real* const* in,
                                         const casadi_int* in_ld, casadi_real* const* out, const casadi_int* out_ld) {{
  casadi_real *xin, *xout;
  casadi_int b, nb, c, i, k, src;
  xin = (casadi_real*) malloc(sizeof(casadi_real) * EBVS_LB * ({max(1, off_in[-1])} + {max(1, off_out[-1])}));
  if (!xin) return 1;
  xout = xin + EBVS_LB * {max(1, off_in[-1])};
  for (b = 0; b < m; b += EBVS_LB) {{
    nb = m - b < EBVS_LB ? m - b : EBVS_LB;
    for (i = 0; i < {nin}; ++i)
      for (k = 0; k < ebvs_vnnz_in[i]; ++k) {{
        const casadi_real* row = in[i] + k * in_ld[i];
        casadi_real* dst = xin + (ebvs_voff_in[i] + k) * EBVS_LB;
        for (c = 0; c < EBVS_LB; ++c) {{
          src = b + (c < nb ? c : nb - 1);  /* lanes past the end repeat the last column */
          dst[c] = row[cols ? cols[src] : src];
        }}
      }}
    for (c = 0; c < nb; c += {V}) {name}_lanes(xin + c, xout + c);
    for (i = 0; i < {nout}; ++i)
      if (out[i])
        for (k = 0; k < ebvs_vnnz_out[i]; ++k) {{
          casadi_real* row = out[i] + k * out_ld[i];
          const casadi_real* s = xout + (ebvs_voff_out[i] + k) * EBVS_LB;
          if (cols) for (c = 0; c < nb; ++c) row[cols[b + c]] = s[c];
          else for (c = 0; c < nb; ++c) row[b + c] = s[c];
        }}
  }}
  free(xin);
  return 0;
}}
"""


class ColumnLoop:
    """``<name>_columns`` of a compiled kernel through ctypes: ``loop(ins, outs, cols=None)``
    evaluates the function on every column (or the columns ``cols``) of the ``(nnz_i, m)``
    float64 arrays ``ins``, writing the same columns of ``outs`` (None: not written). Every
    array must have unit stride along its columns."""

    def __init__(self, so_path, function):
        import ctypes

        self._lib = ctypes.CDLL(so_path)
        fn = getattr(self._lib, function.name() + "_columns")
        P, I = ctypes.c_void_p, ctypes.c_longlong
        fn.argtypes = [I, P, ctypes.POINTER(P), ctypes.POINTER(I), ctypes.POINTER(P), ctypes.POINTER(I)]
        fn.restype = ctypes.c_int
        self._fn = fn
        self.n_in, self.n_out = function.n_in(), function.n_out()
        self.nnz_in = [function.nnz_in(i) for i in range(self.n_in)]
        self.nnz_out = [function.nnz_out(i) for i in range(self.n_out)]
        self._Pin, self._Iin = P * self.n_in, I * self.n_in
        self._Pout, self._Iout = P * self.n_out, I * self.n_out
        self.scalar_fn, self.lanes = fn, False
        try:
            vfn = getattr(self._lib, function.name() + "_vcolumns")
            check = getattr(self._lib, function.name() + "_vcheck")
        except AttributeError:
            return
        vfn.argtypes, vfn.restype = fn.argtypes, fn.restype
        check.restype = ctypes.c_int
        if check() == 0 and self._lanes_agree(vfn):
            self._fn, self.lanes = vfn, True

    def _lanes_agree(self, vfn) -> bool:
        """The lane loop gives the scalar loop's bits on a test batch (normal values, NaN,
        ±0, ±inf in every input): else it is not used."""
        rng = np.random.default_rng(12345)
        m = 4 * _COLUMN_BLOCK + 3
        ins = []
        for z in self.nnz_in:
            a = rng.normal(0.0, 1.5, (z, m))
            special = rng.random((z, m))
            a[special < 0.03] = np.nan
            a[(special >= 0.03) & (special < 0.05)] = -0.0
            a[(special >= 0.05) & (special < 0.06)] = np.inf
            a[(special >= 0.06) & (special < 0.07)] = 0.0
            a[:, :_COLUMN_BLOCK] = np.abs(a[:, :_COLUMN_BLOCK])  # some columns without the specials' signs
            ins.append(a)
        ref = [np.empty((z, m)) for z in self.nnz_out]
        got = [np.empty((z, m)) for z in self.nnz_out]
        cols = np.arange(m)[::-1].copy()
        for fn_, outs, cc in ((self.scalar_fn, ref, None), (vfn, got, None)):
            self._fn = fn_
            self(ins, outs, cc)
        sub = [np.full((z, m), 7.0) for z in self.nnz_out]
        self._fn = vfn
        self(ins, sub, cols[:m // 2])
        self._fn = self.scalar_fn
        with np.errstate(invalid="ignore"):
            same = all(np.array_equal(a, b, equal_nan=True) and np.array_equal(np.signbit(a) | np.isnan(a), np.signbit(b) | np.isnan(b))
                       for a, b in zip(ref, got))
            part = all(np.array_equal(a[:, cols[:m // 2]], b[:, cols[:m // 2]], equal_nan=True) for a, b in zip(ref, sub))
        return bool(same and part)

    @staticmethod
    def _ld(a, nnz):
        """The row stride (in elements) of ``a``, checked."""
        if not (isinstance(a, np.ndarray) and a.dtype == np.float64 and a.ndim == 2 and a.shape[0] == nnz
                and (a.shape[1] <= 1 or a.strides[1] == 8) and a.strides[0] % 8 == 0):
            raise ValueError("ColumnLoop: (nnz, m) float64 arrays with unit column stride")
        return a.strides[0] // 8

    def __call__(self, ins, outs, cols=None):
        in_ld = [self._ld(a, z) for a, z in zip(ins, self.nnz_in)]
        out_ld = [0 if o is None else self._ld(o, z) for o, z in zip(outs, self.nnz_out)]
        width = min([a.shape[1] for a in ins] + [o.shape[1] for o in outs if o is not None])
        if cols is None:
            m = ins[0].shape[1]
            if width < m:
                raise ValueError("ColumnLoop: arrays of different widths")
        else:
            cols = np.ascontiguousarray(cols, dtype=np.int64)
            m = cols.size
            if m and (cols.min() < 0 or cols.max() >= width):
                raise IndexError("ColumnLoop: column out of range")
        if m == 0:
            return
        rc = self._fn(m, None if cols is None else cols.ctypes.data,
                      self._Pin(*[a.ctypes.data for a in ins]), self._Iin(*in_ld),
                      self._Pout(*[None if o is None else o.ctypes.data for o in outs]), self._Iout(*out_ld))
        if rc:
            raise RuntimeError("ColumnLoop: the kernel failed")


def _compile(function):
    """``(external, columns)``: the function as C compiled by the system's C compiler
    (``cc -O2 -ffp-contract=off``: IEEE operations one by one, so bit for bit the SX virtual
    machine's results) loaded by CasADi, and its :class:`ColumnLoop` (the same code on many
    columns); cached on disk by the hash of the source (``$EBVS_KERNEL_CACHE``, default
    ``~/.cache/ebvs_hybrid``). ``(None, None)`` when there is no compiler, when it fails, or
    when ``EBVS_JIT=0``: the caller then uses the virtual machine (about 5× slower a call,
    same numbers)."""
    import hashlib
    import os
    import shutil
    import subprocess
    import tempfile

    import casadi as ca

    if os.environ.get("EBVS_JIT", "1") == "0":
        return None, None
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if cc is None:
        return None, None
    try:
        cache = os.environ.get("EBVS_KERNEL_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "ebvs_hybrid")
        os.makedirs(cache, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=cache) as tmp:
            cg = ca.CodeGenerator("kernel.c", {"with_header": False})
            cg.add(function)
            cg.generate(tmp + os.sep)
            with open(os.path.join(tmp, "kernel.c"), "rb") as fh:
                base = fh.read() + _columns_source(function).encode()
            try:
                variants = [base + _lanes_source(function).encode(), base]
            except Exception:  # noqa: BLE001 - an instruction the lane loop lacks: the scalar loop only
                variants = [base]
            flags = ["-O2", "-fPIC", "-shared", "-fno-fast-math", "-ffp-contract=off"]
            for n_try, src in enumerate(variants):  # with the lane loop; without it if that fails
                key = hashlib.sha256(src + " ".join(flags).encode() + ca.__version__.encode()).hexdigest()[:24]
                so = os.path.join(cache, f"ebvs_kernel_{key}.so")
                if os.path.exists(so):
                    break
                with open(os.path.join(tmp, "kernel.c"), "wb") as fh:
                    fh.write(src)
                out = os.path.join(tmp, "kernel.so")
                try:
                    subprocess.run([cc, *flags, os.path.join(tmp, "kernel.c"), "-o", out, "-lm"], check=True,
                                   capture_output=True, timeout=120)
                except subprocess.CalledProcessError:
                    if n_try + 1 < len(variants):
                        continue
                    raise
                os.replace(out, so)  # atomic: a concurrent process sees the whole file or none
                break
        ext = ca.external(function.name(), so)
    except Exception:  # no usable compiler or cache: the virtual machine is exact too
        return None, None
    try:
        loop = ColumnLoop(so, function)
    except Exception:
        loop = None
    return ext, loop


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
class NumpyVM:
    """Runs the instruction list of a scalar SX :class:`casadi.Function` on numpy arrays,
    one element per run: every instruction is one numpy ufunc writing into a preallocated
    work row, so ``N`` runs cost the same number of Python-level calls as one.

    ``__call__(inputs, n)`` takes one ``(nnz_i, n)`` array per function input and returns one
    ``(nnz_o, n)`` array per output (views of buffers reused by the next call).
    """

    _BINARY = {
        "OP_ADD": np.add, "OP_SUB": np.subtract, "OP_MUL": np.multiply, "OP_DIV": np.divide,
        "OP_FMIN": np.fmin, "OP_FMAX": np.fmax, "OP_LT": np.less, "OP_LE": np.less_equal,
        "OP_EQ": np.equal, "OP_NE": np.not_equal, "OP_AND": np.logical_and, "OP_OR": np.logical_or,
    }
    _UNARY = {
        "OP_NEG": np.negative, "OP_SQRT": np.sqrt, "OP_SIN": np.sin, "OP_COS": np.cos, "OP_FABS": np.abs,
        "OP_ASSIGN": np.positive,
    }

    def __init__(self, function):
        import casadi as ca

        self.function = function
        code = {getattr(ca, k): k for k in dir(ca) if k.startswith("OP_")}
        prog = []
        for k in range(function.n_instructions()):
            op = code[function.instruction_id(k)]
            ins, outs = function.instruction_input(k), function.instruction_output(k)
            if op == "OP_INPUT":
                prog.append(("in", outs[0], ins[0], ins[1]))
            elif op == "OP_OUTPUT":
                prog.append(("out", ins[0], outs[0], outs[1]))
            elif op == "OP_CONST":
                prog.append(("const", outs[0], float(function.instruction_constant(k))))
            elif op in self._BINARY:
                prog.append(("bin", self._BINARY[op], outs[0], ins[0], ins[1]))
            elif op in self._UNARY:
                prog.append(("un", self._UNARY[op], outs[0], ins[0]))
            elif op == "OP_SQ":
                prog.append(("bin", np.multiply, outs[0], ins[0], ins[0]))
            elif op == "OP_TWICE":
                prog.append(("bin", np.add, outs[0], ins[0], ins[0]))
            elif op == "OP_INV":
                prog.append(("inv", outs[0], ins[0]))
            elif op == "OP_NOT":
                prog.append(("not", outs[0], ins[0]))
            elif op == "OP_IF_ELSE_ZERO":
                prog.append(("ifz", outs[0], ins[0], ins[1]))
            else:
                raise NotImplementedError(f"NumpyVM: CasADi instruction {op}")
        self.prog = prog
        self.sz_w = function.sz_w()
        self.out_sizes = [function.nnz_out(i) for i in range(function.n_out())]
        self._bufs = {}

    def __call__(self, inputs, n):
        if n not in self._bufs:
            if len(self._bufs) >= 4:
                self._bufs.clear()
            W = np.zeros((self.sz_w, n))
            self._bufs[n] = (list(W), [np.zeros((m, n)) for m in self.out_sizes])
        w, outs = self._bufs[n]
        with np.errstate(all="ignore"):
            for ins in self.prog:
                kind = ins[0]
                if kind == "bin":
                    ins[1](w[ins[3]], w[ins[4]], out=w[ins[2]])
                elif kind == "un":
                    ins[1](w[ins[3]], out=w[ins[2]])
                elif kind == "const":
                    w[ins[1]].fill(ins[2])
                elif kind == "in":
                    np.copyto(w[ins[1]], inputs[ins[2]][ins[3]])
                elif kind == "out":
                    np.copyto(outs[ins[2]][ins[3]], w[ins[1]])
                elif kind == "inv":
                    np.divide(1.0, w[ins[2]], out=w[ins[1]])
                elif kind == "not":
                    np.equal(w[ins[2]], 0.0, out=w[ins[1]])
                else:  # ifz
                    zero = w[ins[2]] == 0.0  # before o is written: o may be c's row
                    if ins[1] != ins[3]:
                        np.copyto(w[ins[1]], w[ins[3]])
                    np.copyto(w[ins[1]], 0.0, where=zero)  # c ? y : 0, also for y = NaN
        return outs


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
