"""The continuous engine's own RK45 loop: scipy's integrator without solve_ivp's machinery.

One flow segment of the hybrid arc, integrated exactly as ``solve_ivp(method="RK45",
events=segment_events(...), dense_output=True)`` does it, with the same numbers:

- the set-up is scipy's own: ``f(t_0)``, the initial step (``select_initial_step``) and the
  validated tolerances as ``RK45.__init__`` computes them;
- each step is scipy's ``RungeKutta._step_impl``: the step bounded by ``max_step`` and the
  segment end, ``min_step = 10 |nextafter(t, ∞) - t|``, the Dormand–Prince stages of the
  class's tableau, the error norm ``‖h Eᵀ K / (atol + max(|y|, |y_new|) rtol)‖₂/√n``,
  accepted when ``< 1``, the factor ``min(10, 0.9 err^(-1/5))`` (at most 1 after a
  rejection), else ``max(0.2, 0.9 err^(-1/5))`` and again;
- events as solve_ivp's: the values at ``t_0`` with the restart mask, then at every step
  end; ``find_active_events``; every active one located by ``brentq`` (``xtol = rtol =
  4ε``) on the step's ``RkDenseOutput``; the earliest ends the segment there;
- the certified scan over every step (:mod:`ebvs_hybrid.engines.continuous.scan_steps`), as the
  engine applies it after solve_ivp.

With a model that has a fused step (:class:`~ebvs_hybrid.engines.continuous.compiled_model.CompiledModel`)
one step is *one* compiled call: the seven flow evaluations, the error norm, the values
at the step end, whether an event is active, and the scan's verdict on the step
(:mod:`~ebvs_hybrid.engines.codegen.scan_kernel`); Python does the step-size arithmetic and copies
one row. A step whose evaluations the kernel cannot all certify, and every step of another
model, is taken by :func:`python_step` with the model's own ``flow``. When the active
events are all on margins the scan watches (region guards, convergence, the image border),
the scan runs first and its crossing ends the segment; the events' roots are located only
when it finds none (solve_ivp locates them first, and the engine then takes the scan's).
"""

from __future__ import annotations

import inspect
import math

import numpy as np
from scipy.integrate import RK45
from scipy.integrate._ivp import common as _ivp_common
from scipy.integrate._ivp.ivp import find_active_events
from scipy.integrate._ivp.rk import RkDenseOutput
from scipy.optimize import brentq

from ebvs_hybrid.engines.codegen.flow_layout import row_layout
from ebvs_hybrid.engines.continuous.brackets import restart_event, restart_mask
from ebvs_hybrid.engines.continuous.scan_steps import bracketed_crossing, cheap_settled, watched_margins

__all__ = ["integrate_rk45", "python_step", "Segment", "model_samples"]

_EPS = np.finfo(float).eps
# The fused step's scan verdicts are used (scan_kernel); False: GuardScan._scan_step decides
# every step, as on the other models (the tests hold the two together).
KERNEL_VERDICTS = True
SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 10.0  # scipy.integrate._ivp.rk
_EXPONENT = -1 / (RK45.error_estimator_order + 1)
# scipy >= 1.13's select_initial_step(fun, t0, y0, t_bound, max_step, f0, direction, order, rtol, atol)
_DIRECT_SETUP = "t_bound" in inspect.signature(_ivp_common.select_initial_step).parameters


class Segment:
    """One flow segment: the samples ``t`` (K+1,) and ``y`` (K+1, n) (the start, every step
    end, the event point), ``fired`` (the tag of the terminal event, as
    :func:`~ebvs_hybrid.engines.continuous.ivp.segment_events` names them), ``status`` (0: the
    segment's end, 1: an event, -1: the step failed), ``hit`` (the scan's first crossing) and
    :meth:`samples` (what is recorded at samples ``k0 .. k1-1``, :func:`model_samples`)."""

    def __init__(self, t, y, fired, status, hit, samples):
        self.t, self.y, self.fired, self.status, self.hit, self._samples = t, y, fired, status, hit, samples

    def samples(self, k0: int, k1: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(uv (m, 2N), v (m, 6), s_ctrl (m, 2N), ratio (m,))`` at samples ``k0 .. k1-1``."""
        return self._samples(k0, k1)


def model_samples(model, t, y):
    """What is recorded at the states ``y[i]`` at times ``t[i]``, from the model (its current
    mode): pixels, the command, the features it used (NaN in OFF_HOLD) and the command's rate
    ratio (``model.rate_ratio``)."""
    uv, v, s, r = [], [], [], []
    for ti, yi in zip(t, y):
        vi, si = model.command(float(ti), yi)
        uv.append(model.observe(float(ti), yi).uv.ravel())
        v.append(vi)
        s.append(np.asarray(si, dtype=float).ravel())
        r.append(model.rate_ratio(float(ti), yi, vi))
    n2 = 2 * model.sc.s_star.shape[1]
    return (
        np.array(uv).reshape(-1, n2),
        np.array(v).reshape(-1, 6),
        np.array(s).reshape(-1, n2),
        np.array(r, dtype=float),
    )


def python_step(model, t, y, f, h, rtol, atol):
    """scipy's ``rk_step`` and error norm with ``model.flow``: ``(y_new, K (7, n), err)``."""
    K = np.empty((RK45.n_stages + 1, y.size))
    K[0] = f
    for s, (a, c) in enumerate(zip(RK45.A[1:], RK45.C[1:]), start=1):
        dy = np.dot(K[:s].T, a[:s]) * h
        K[s] = model.flow(t + c * h, y + dy)
    y_new = y + h * np.dot(K[:-1].T, RK45.B)
    K[-1] = model.flow(t + h, y_new)
    scale = atol + np.maximum(np.abs(y), np.abs(y_new)) * rtol
    x = (np.dot(K.T, RK45.E) * h) / scale
    return y_new, K, float(np.linalg.norm(x) / x.size**0.5)


class _Loop:
    """The state of one segment's integration (module docstring)."""

    def __init__(self, model, spec):
        self.model, self.spec = model, spec
        sc = model.sc
        self.n, self.N = sc.q0.shape[0], sc.s_star.shape[1]
        self.ny = np.size(spec.q0)  # the state: the joints, or [q; w] with the servo's rates
        self.lay = row_layout(self.n, self.N, self.ny)
        inside = spec.member.ravel()
        self.inside = inside
        self.shift = np.where(inside, 0.5, -0.5) * spec.hysteresis
        self.dirs = np.concatenate([np.where(inside, -1.0, 1.0), spec.extra_dirs])
        cap = int(min(64, 16 + 1.5 * (spec.t_end - spec.t0) / spec.max_step))  # grown by doubling
        self.rows = np.empty((cap, self.lay["size"]))
        self.ts = np.empty(cap)
        self.kern = getattr(model, "kern", None)
        # The event camera's wake guard, when the driver armed it for this segment: its margin
        # at each step end (the model's point evaluation, with the restart mask at t_0), a
        # terminal event watching + -> - and the scan's margin 2N + 2 (tag ("wake",)).
        self.armed = getattr(getattr(model, "scan", None), "wake", None) is not None
        self.wk = np.empty(cap)
        self.woke = False  # the last step crossed the wake margin

    # ----------------------------------------------------------------- event values
    def masked(self, ev: np.ndarray, t: float) -> np.ndarray:
        """Event values with solve_ivp's restart mask at ``t == t_0``."""
        if t != self.spec.t0:
            return ev
        n = self.inside.size
        return np.concatenate([restart_event(ev[:n], self.dirs[:n], t, self.spec.t0), ev[n:]])

    def event_values(self, t, y) -> np.ndarray:
        guards, extras = self.model.values(t, y)
        return self.masked(np.concatenate([guards.ravel() + self.shift, extras]), t)

    @property
    def wake_event(self) -> int:
        """The wake guard's index among the events (after the guards and the extras)."""
        return len(self.dirs)

    def event_value(self, t, y, i: int) -> float:
        """Event ``i``'s value at ``(t, y)``, the wake guard's at :attr:`wake_event` (with the
        restart mask at ``t_0``, as :func:`~ebvs_hybrid.engines.continuous.ivp.wake_event`)."""
        if i == self.wake_event:
            return restart_event(self.model.wake_value(t, y), -1.0, t, self.spec.t0)
        return float(self.event_values(t, y)[i])

    def fill_row(self, row, t, y, K):
        """A row from the model's values at a step end (the path without the fused step)."""
        lay, e = self.lay, self.model.end(t, y)
        row[lay["y"]], row[lay["K"]] = y, K.ravel()
        for name in ("uv", "Pc", "v", "s_ctrl", "ratio", "guards", "extras"):
            row[lay[name]] = e[name]
        row[lay["A"]] = e["A"].ravel()
        row[lay["ev"]] = self.masked(np.concatenate([e["guards"] + self.shift, e["extras"]]), t)

    def grow(self):
        self.rows = np.concatenate([self.rows, np.empty_like(self.rows)])
        self.ts = np.concatenate([self.ts, np.empty_like(self.ts)])
        self.wk = np.concatenate([self.wk, np.empty_like(self.wk)])
        self.code = np.concatenate([self.code, np.full_like(self.code, 2)])
        self.cross = np.concatenate([self.cross, np.zeros_like(self.cross)])

    # ----------------------------------------------------------------- the steps
    def start(self):
        """scipy's set-up (``f(t_0)``, the first step, the tolerances) and row 0."""
        spec, model = self.spec, self.model
        f0 = self.setup()
        K0 = np.zeros((RK45.n_stages + 1, self.ny))
        K0[-1] = f0
        self.ts[0] = spec.t0
        self.fill_row(self.rows[0], spec.t0, spec.q0, K0)
        if self.armed:
            self.wk[0] = restart_event(
                model.wake_value(spec.t0, np.asarray(spec.q0, dtype=float)), -1.0, spec.t0, spec.t0
            )
        # The scan's verdict on step k (ending at row k): 0 settled, 1 bracketed (its crossing
        # margins in cross[k]), 2 for GuardScan._scan_step (scan_kernel's docstring).
        self.code = np.full(len(self.ts), 2, dtype=np.int8)
        self.cross = np.zeros((len(self.ts), 2 * self.N + 2), dtype=bool)
        if self.kern is not None:
            k_in = self.kern.s_in
            k_in["par"][:] = (self.rtol, self.atol, model.scan.eps, 1.0, model.scan.half_h)
            k_in["shift"][:] = self.shift
            k_in["dir"][:] = self.dirs
            k_in["prev"][:] = self.rows[0]

    def setup(self) -> np.ndarray:
        """``f(t_0)``, and the validated tolerances, step bound and first step as
        ``RK45.__init__`` makes them (its own functions, called directly where this scipy
        has them: ``select_initial_step(fun, t0, y0, t_bound, max_step, f0, ...)``)."""
        spec, model = self.spec, self.model
        if not _DIRECT_SETUP:
            solver = RK45(
                model.flow, spec.t0, spec.q0, spec.t_end, max_step=spec.max_step, rtol=spec.rtol, atol=spec.atol
            )
            self.rtol, self.atol, self.max_step, self.h_abs = solver.rtol, solver.atol, solver.max_step, solver.h_abs
            return solver.f
        y0 = np.asarray(spec.q0, dtype=float)
        self.max_step = _ivp_common.validate_max_step(spec.max_step)
        self.rtol, self.atol = _ivp_common.validate_tol(spec.rtol, spec.atol, y0.size)
        f0 = np.asarray(model.flow(spec.t0, y0), dtype=float)
        self.h_abs = _ivp_common.select_initial_step(
            model.flow, spec.t0, y0, spec.t_end, self.max_step, f0, 1, RK45.error_estimator_order, self.rtol, self.atol
        )
        return f0

    def advance(self, k: int) -> bool:
        """One accepted step from row ``k`` into row ``k + 1`` (scipy's ``_step_impl``);
        False when the step size fell below ``min_step``. Sets ``self.active``."""
        model, lay, kern = self.model, self.lay, self.kern
        t, prev = float(self.ts[k]), self.rows[k]
        y, f = prev[lay["y"]], prev[lay["f"]]
        min_step = 10 * abs(math.nextafter(t, math.inf) - t)
        h_abs, max_step = self.h_abs, self.max_step
        h_abs = max_step if h_abs > max_step else (min_step if h_abs < min_step else h_abs)
        rejected = False
        while True:
            if h_abs < min_step:
                return False
            t_new = t + h_abs
            if t_new - self.spec.t_end > 0:
                t_new = self.spec.t_end
            h = t_new - t
            h_abs = abs(h)
            cert = False
            if kern is not None:
                ctl = model.step(t, h)
                err, cert, active = ctl[0], ctl[1], ctl[2]
                if cert:
                    model.reached = max(model.reached, t + h)
            if not cert:
                y_new, K, err = python_step(model, t, y, f, h, self.rtol, self.atol)
            if err < 1:
                factor = MAX_FACTOR if err == 0 else min(MAX_FACTOR, SAFETY * err**_EXPONENT)
                self.h_abs = h_abs * (min(1, factor) if rejected else factor)
                break
            h_abs *= max(MIN_FACTOR, SAFETY * err**_EXPONENT)
            rejected = True
        if k + 2 >= len(self.ts):
            self.grow()
            prev = self.rows[k]
        row = self.rows[k + 1]
        if cert:
            row[:] = kern.s_out["row"]
            self.active = bool(active)
            self.code[k + 1] = 0 if ctl[3] else (1 if ctl[4] else 2)
            if ctl[4]:
                self.cross[k + 1] = ctl[5:] > 0.5
        else:
            self.fill_row(row, t_new, y_new, K)
            self.active = bool(find_active_events(prev[lay["ev"]], row[lay["ev"]], self.dirs).size)
        if kern is not None:
            kern.s_in["prev"][:] = row
            kern.s_in["par"][3] = 0.0
        self.ts[k + 1] = t_new
        if self.armed:
            self.wk[k + 1] = model.wake_value(t_new, row[lay["y"]].copy())
            self.woke = _wakes(self.wk[k], self.wk[k + 1])
            self.active = self.active or self.woke
        return True


_SCANNED_EXTRAS = (0, 2)  # convergence, feature-left-image: margins the scan watches too


def integrate_rk45(model, spec) -> Segment:
    """One flow segment (``spec``: t0, t_end, q0, member, hysteresis, extra_dirs, max_step,
    rtol, atol, certify) by the loop of the module docstring. An event on a margin the scan
    watches is located only when the scan finds no crossing (else the scan's is the end)."""
    lp = _Loop(model, spec)
    model.points.clear()
    lp.start()
    k, t_end = 0, spec.t_end
    while True:
        if not lp.advance(k):
            return _finish(lp, k, -1, [], None)
        k += 1
        if lp.active:
            g, g_new = lp.rows[k - 1, lp.lay["ev"]], lp.rows[k, lp.lay["ev"]]
            active = find_active_events(g, g_new, lp.dirs)
            if lp.armed and lp.woke:  # the wake margin: scanned, like the region guards
                active = np.append(active, lp.wake_event)
            if active.size:
                n_g = lp.inside.size
                if spec.certify and all(i < n_g or i - n_g in _SCANNED_EXTRAS or i == lp.wake_event for i in active):
                    return _finish(lp, k, 1, None, None)  # located after the scan, if it finds nothing
                status, fired, t_e = _locate(lp, k)
                return _finish(lp, k, status, fired, t_e)
        if lp.ts[k] == t_end:
            return _finish(lp, k, 0, [], None)


def _wakes(g: float, g_new: float) -> bool:
    """The wake margin crossed ``+ → -`` over a step (solve_ivp's ``find_active_events``,
    direction -1)."""
    return bool(find_active_events(np.array([g]), np.array([g_new]), _DOWN).size)


_DOWN = np.array([-1.0])


def _dense(lp, k: int) -> RkDenseOutput:
    """Step ``k``'s (from ``ts[k-1]`` to ``ts[k]``) dense output, as ``RK45.dense_output``."""
    lay = lp.lay
    K = lp.rows[k, lay["K"]].reshape(RK45.n_stages + 1, lp.ny)
    return RkDenseOutput(lp.ts[k - 1], lp.ts[k], lp.rows[k - 1, lay["y"]].copy(), K.T.dot(RK45.P))


def _locate(lp, k: int):
    """solve_ivp's ``handle_events`` on step ``k``: ``(1, [tag], t_event)`` for the earliest
    root of the active events, or ``(None, [], None)``."""
    lay = lp.lay
    g, g_new = lp.rows[k - 1, lay["ev"]], lp.rows[k, lay["ev"]]
    active = find_active_events(g, g_new, lp.dirs)
    if lp.armed and _wakes(lp.wk[k - 1], lp.wk[k]):
        active = np.append(active, lp.wake_event)
    if not active.size:
        return None, [], None
    sol = _dense(lp, k)
    t_old, t_new = lp.ts[k - 1], lp.ts[k]
    roots = np.array(
        [
            brentq(lambda tt, i=i: lp.event_value(tt, sol(tt), i), t_old, t_new, xtol=4 * _EPS, rtol=4 * _EPS)
            for i in active
        ]
    )
    order = np.argsort(roots)
    idx, root = int(active[order][0]), float(roots[order][0])
    n_guards = lp.inside.size
    if idx == lp.wake_event:
        return 1, [("wake",)], root
    tag = ("guard", idx // 2, idx % 2) if idx < n_guards else ("extra", idx - n_guards)
    return 1, [tag], root


def _finish(lp, k: int, status, fired, t_e) -> Segment:
    """The segment's samples, the scan and the recorded values (``fired`` None: the event
    is located here, if the scan finds no crossing)."""
    lay, spec = lp.lay, lp.spec
    hit = None
    if spec.certify and status != -1 and k > 0:
        hit = _scan(lp, k)
        if fired is None and hit is not None:
            # The scan's crossing ends the segment (and comes before the event's root).
            t, y = lp.ts[: k + 1].copy(), lp.rows[: k + 1, lay["y"]].copy()
            return _segment(lp, t, y, ["scanned"], status, hit, n_rows=k)
    if fired is None:
        status, fired, t_e = _locate(lp, k)
    ts, ys = lp.ts[: k + 1].copy(), lp.rows[: k + 1, lay["y"]].copy()
    if status != 1:
        return _segment(lp, ts, ys, fired, status, hit, n_rows=k + 1)
    if k > 1 and t_e == ts[k - 1]:  # solve_ivp does not append a repeated time (nor scan the step)
        hit = _scan(lp, k - 1) if spec.certify else None
        return _segment(lp, ts[:k], ys[:k], fired, status, hit, n_rows=k)
    return _segment(lp, np.append(ts[:k], t_e), np.vstack([ys[:k], _dense(lp, k)(t_e)]), fired, status, hit, n_rows=k)


def _segment(lp, t, y, fired, status, hit, n_rows: int) -> Segment:
    """The :class:`Segment`; samples ``0 .. n_rows-1`` are rows, the rest come from the model."""
    lay, model, rows = lp.lay, lp.model, lp.rows

    def samples(k0: int, k1: int):
        a = min(k1, n_rows)
        part = (rows[k0:a, lay["uv"]], rows[k0:a, lay["v"]], rows[k0:a, lay["s_ctrl"]], rows[k0:a, lay["ratio"]][:, 0])
        if k1 <= n_rows:
            return part
        extra = model_samples(model, t[max(k0, n_rows) : k1], y[max(k0, n_rows) : k1])
        return tuple(np.concatenate([p, e]) for p, e in zip(part, extra))

    return Segment(t, y, fired, status, hit, samples)


def _scan(lp, n_steps: int):
    """The certified scan of steps 1..n_steps (their full extent, as the engine scans a
    solve_ivp segment), in order: with the fused step its verdicts (settled; bracketed: the
    first root of the crossing margins, :func:`~ebvs_hybrid.engines.continuous.scan_steps.bracketed_crossing`;
    else ``GuardScan._scan_step``); for another model the cheap test on all steps at once,
    then ``_scan_step``."""
    lay, model, spec = lp.lay, lp.model, lp.spec
    scan = model.scan
    if model.aut.plant.time_varying or lp.armed:  # ∂s/∂t, the wake margin: _scan_step's
        code = np.full(n_steps, 2)
    elif lp.kern is not None:
        code = lp.code[1 : n_steps + 1] if KERNEL_VERDICTS else np.full(n_steps, 2)
    else:
        rows, ts = lp.rows[: n_steps + 1], lp.ts[: n_steps + 1]
        K = rows[1:, lay["K"]].reshape(n_steps, RK45.n_stages + 1, lp.ny)[:, :, : lp.n]  # the joints' rows
        marg = watched_margins(rows[:, lay["guards"]], rows[:, lay["extras"]], spec.member, scan.half_h)
        A = rows[:, lay["A"]].reshape(n_steps + 1, 2 * lp.N, lp.n)
        code = np.where(cheap_settled(ts, np.matmul(K.transpose(0, 2, 1), RK45.P), A, marg, scan.eps), 0, 2)
    for j in np.flatnonzero(code).tolist():
        interp = _dense(lp, j + 1)
        ta, tb = float(lp.ts[j]), float(lp.ts[j + 1])
        if tb <= ta:
            continue
        fast: tuple = () if lp.kern is None or lp.armed else (_MarginsAt(lp, interp),)  # no wake margin in dense
        tiny = tb - ta <= 16 * _EPS * max(1.0, abs(ta), abs(tb))
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            if code[j] == 1 and not tiny:
                rows = lp.rows[j : j + 2]
                ma, mb = watched_margins(rows[:, lay["guards"]], rows[:, lay["extras"]], spec.member, scan.half_h)
                ma = restart_mask(ma, ta, spec.t0)
                hit = bracketed_crossing(fast[0].margin, ta, ma, tb, mb, lp.cross[j + 1], spec.t0, interp)
            else:
                pa, pb = (
                    (_armed_point(lp, j), _armed_point(lp, j + 1))
                    if lp.armed
                    else (lp_point(lp, j), lp_point(lp, j + 1))
                )
                hit = scan._scan_step(interp, spec.member, spec.t0, pa, pb, model.point, model.light_point, *fast)
        if hit is not None:
            return hit
    return None


class _MarginsAt:
    """The scan's margins on the dense output of one step (``interp``): one call of the
    kernel's ``dense`` function (:func:`~ebvs_hybrid.engines.codegen.flow_kernel.dense_math`)
    a time. ``self(t)``: ``(margins, (u1, v1, ...))``, what ``GuardScan._scan_step`` reads;
    :meth:`margin`: margin ``j`` alone (the root finders')."""

    def __init__(self, lp, interp):
        kern, n = lp.kern, lp.n
        self.kern, self.M = kern, 2 * lp.N + 2
        din = self.din = np.empty_like(kern.din)
        din[1], din[2] = interp.h, lp.model.scan.half_h
        din[3 : 3 + n], din[3 + n : 3 + 5 * n] = interp.y_old[:n], interp.Q[:n].ravel()  # the joints' rows
        din[3 + 5 * n : 3 + 5 * n + lp.inside.size] = np.where(lp.inside, 1.0, -1.0)
        self.t_old, self.h = interp.t_old, interp.h
        self.plate = lp.model.plate  # a moving target's plate pose at t (the last three inputs), or None

    def _eval(self, t: float):
        kern = self.kern
        if kern.dense_owner is not self:  # another step's inputs are in the buffer
            kern.din[:] = self.din
            kern.dense_owner = self
        kern.din[0] = (t - self.t_old) / self.h
        plate = self.plate(t)
        if plate is not None:
            kern.din[-3:] = plate
        kern.dense()
        return kern.dout

    def __call__(self, t: float):
        out = self._eval(t)
        return out[: self.M].copy(), out[self.M :].copy()

    def margin(self, t: float, j: int) -> float:
        return float(self._eval(t)[j])


def _armed_point(lp, i: int):
    """The scan's point at step end ``i`` with the wake guard's margin, gaps and ``A - A_ego``:
    the model's own (the row carries none of them)."""
    return lp.model.point(float(lp.ts[i]), lp.rows[i, lp.lay["y"]].copy())


def lp_point(lp, i: int):
    """The scan's point at step end ``i`` from its row (pixels, points, ``A``, margins)."""
    from ebvs_hybrid.engines.continuous.compiled_model import KernelObservation
    from ebvs_hybrid.engines.continuous.guard_scan import ScanPoint

    lay, r = lp.lay, lp.rows[i]
    g, ex = r[lay["guards"]].copy(), r[lay["extras"]].copy()
    obs = KernelObservation(r[lay["uv"]].reshape(2, lp.N).copy(), r[lay["Pc"]].reshape(3, lp.N).copy(), g, ex)
    m = watched_margins(g[None, :], ex[None, :], lp.spec.member, lp.model.scan.half_h)[0]
    return ScanPoint(float(lp.ts[i]), r[lay["y"]].copy(), obs, A=r[lay["A"]].reshape(2 * lp.N, lp.n).copy(), m=m)
