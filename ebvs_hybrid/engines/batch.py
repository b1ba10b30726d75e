"""The sampled engine over N runs at once: ``simulate_batch``.

Every run of a batch is the single run ``run_sampled(scenario.replace(q0=q0_i), strategy)``
(the rows of ``ebvs sweep``), computed together: all runs share the frame clock ``t_k = kT``,
so each frame is one evaluation of the frame kernel on arrays with one column per active run:
the compiled kernel's C loop over the columns (:class:`~ebvs_hybrid.casadi_jit.ColumnLoop`:
the single-run kernel's own machine code, or its instruction list on vectors of two columns
with the same IEEE operations), or without a compiler
:class:`~ebvs_hybrid.casadi_jit.NumpyVM` (the same instructions on numpy arrays); either
way the numbers are bit for bit those of the single-run engine. Each run keeps its own
discrete state (mode, membership, held command, last image, prediction and its start time,
dwell lock, jump counter) and leaves the batch when it is done (converged, a fault, timeout);
the others go on, on compacted arrays.

The jumps are vectorised too (the crossings in the automaton's fixed order feature, region;
the event flags; the detector with its dwell lock; the resets; the Zeno test). The runs that
enter OFF_PREDICT at a frame get their VVS together (:func:`~ebvs_hybrid.vvs.estimate_poses`,
each pose bit for bit :meth:`Automaton.enter`'s) and their path parameters together
(:func:`~ebvs_hybrid.engines.kernels.prediction_params`); frames the kernel cannot certify (a
non-finite pixel, ``σ_min(cJ) < 0.02``, a singular ``L̂ᵀL̂``) are finished with the same exact
functions as in the single-run engine (the SVD, damped least squares, ``np.linalg.pinv``, the
automaton's NaN-propagating guards). What the metrics need is kept as it happens (border
margin, crossing and event counts, the mode of every sample) and the metrics are computed
once at the end, as ``compute_metrics`` computes them.

Example
-------
>>> import ebvs_hybrid
>>> b = ebvs_hybrid.simulate_batch("paper-5.2", n=3, seed=1, strategy="predict")
>>> b.metrics["outcome"].shape
(3,)
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..automaton import FAULTS, RETREAT_FACTOR, SIGMA_SINGULAR, V_LOCAL_MIN, Automaton, DiscreteState, Mode, Outcome, Strategy, is_zeno
from ..errors import ModelError
from ..prediction import FeaturePredictor
from ..regions import REGION_NAMES, Crossing
from ..vvs import estimate_poses
from .fast_sampled import LOCK_EPS, MODES, kernel_observation
from .kernels import SIGMA_DLS, KernelSpec, NumpyVM, casadi_kernel, prediction_params, supports

__all__ = ["simulate_batch", "BatchResult", "METRIC_NAMES", "INVALID_START"]

INVALID_START = "invalid_start"
METRIC_NAMES = (
    "converged", "outcome", "final_error_px", "t_final", "n_events", "n_crossings", "mode_switches",
    "off_intervals", "time_in_mode_ON", "time_in_mode_OFF_HOLD", "time_in_mode_OFF_PREDICT", "frames",
    "images_processed", "min_border_margin_px", "min_inter_event_time",
)
_INT_METRICS = ("n_events", "n_crossings", "mode_switches", "off_intervals", "frames", "images_processed")
_ON, _HOLD, _PRED = 0, 1, 2
# Below this many active runs the compiled kernel (its C loop over the columns), else the
# numpy VM: the C loop is the faster at every size, so the VM runs only without a compiler
# (or when a test lowers this).
SMALL_BATCH = sys.maxsize


@dataclass
class BatchResult:
    """N runs of one scenario and strategy.

    ``metrics`` maps each name of :data:`METRIC_NAMES` to an array of length N with the
    single run's ``result.metrics`` value (``time_in_mode`` split per mode). For a start the
    scenario rejects (outcome ``"invalid_start"``) the counts are -1 and the floats NaN;
    ``min_inter_event_time`` is NaN for a run with fewer than two events (None in the
    single-run metrics). ``valid`` marks the simulated runs; ``crossings[i]`` is run i's
    crossing log (``events(i)``: the seed's events, as ``result.events``).
    """

    scenario: str
    strategy: str
    q0: np.ndarray
    metrics: dict
    valid: np.ndarray
    crossings: list = field(repr=False)

    @property
    def n(self) -> int:
        return len(self.valid)

    def events(self, i: int) -> list:
        return [c for c in self.crossings[i] if c.event]

    def run_metrics(self, i: int) -> dict:
        """Run i's metrics as plain Python values (``events`` included)."""
        m = {k: v[i].item() if hasattr(v[i], "item") else v[i] for k, v in self.metrics.items()}
        m["events"] = [c.as_dict() for c in self.events(i)]
        return m


# --------------------------------------------------------------------------- validity
def _valid_starts(sc, q0s, uv0, Pc0):
    """Which starts ``sc.replace(q0=q)`` accepts. The q0-dependent checks of
    ``Scenario.__post_init__`` (finite, strictly inside the limits, the target in front of
    the camera and wholly in the image) on the kernel's frame-0 values, and the exact
    ``replace`` itself for the starts within 1e-6 of a boundary."""

    lo, hi = sc.robot.qlim
    fin = np.all(np.isfinite(q0s), axis=1)
    inside = fin & ~np.any(q0s <= lo, axis=1) & ~np.any(q0s >= hi, axis=1)
    W, H = sc.camera.width, sc.camera.height
    u, v = uv0[:4], uv0[4:]
    Z = Pc0[8:12]
    border = np.minimum.reduce([u, W - u, v, H - v]).min(axis=0)
    zmin = Z.min(axis=0)
    ok = inside & (zmin > 0.01) & (border > 0)
    close = inside & (~np.isfinite(border) | ~np.isfinite(zmin) | (np.abs(zmin - 0.01) < 1e-6) | (np.abs(border) < 1e-6))
    for i in np.flatnonzero(close):
        try:
            sc.replace(q0=q0s[i])
            ok[i] = True
        except ModelError:
            ok[i] = False
    return ok


# ------------------------------------------------------------------------- the engine
def simulate_batch(scenario, n=None, seed=0, q0=None, strategy=None, scale=1.0) -> BatchResult:
    """Run ``n`` perturbed starts of ``scenario`` (drawn as the sweep does:
    :func:`ebvs_hybrid.perturbation.draw_perturbations` with ``seed`` and ``scale``), or the starts
    ``q0`` (an ``(N, 7)`` array, radians), with ``strategy`` (default the scenario's) on the
    sampled engine, all at once. Returns a :class:`BatchResult`."""
    from ..scenario import load_scenario

    sc = load_scenario(scenario)
    strategy = Strategy(sc.strategy if strategy is None else getattr(strategy, "value", strategy))
    if q0 is None:
        if n is None:
            raise ModelError("n", n, "a number of runs (or q0, an (N, 7) array of starts)")
        from ..perturbation import draw_perturbations

        q0s = sc.q0[None, :] + np.radians(draw_perturbations(sc, n, seed, scale))
    else:
        q0s = np.array(q0, dtype=float)
        if q0s.ndim == 1:
            q0s = q0s[None, :]
        if q0s.ndim != 2 or q0s.shape[1] != sc.q0.shape[0] or len(q0s) < 1:
            raise ModelError("q0", q0s.shape, f"an (N, {sc.q0.shape[0]}) array of starts")
    if not supports(sc, strategy) or casadi_kernel(KernelSpec.from_scenario(sc)) is None:
        return _batch_by_runs(sc, strategy, q0s)
    return _Batch(sc, strategy, q0s).run()


def _batch_by_runs(sc, strategy, q0s) -> BatchResult:
    """The same result from single runs (for scenarios the kernel does not cover)."""
    from .sampled import run_sampled

    out = _empty_metrics(len(q0s))
    crossings, valid = [[] for _ in q0s], np.zeros(len(q0s), bool)
    for i, q in enumerate(q0s):
        try:
            sc_i = sc.replace(q0=q)
        except ModelError:
            continue
        valid[i] = True
        r = run_sampled(sc_i, strategy)
        m = r.metrics
        for k in METRIC_NAMES:
            if k.startswith("time_in_mode_"):
                out[k][i] = m["time_in_mode"].get(k[len("time_in_mode_"):], 0.0)
            elif k == "min_inter_event_time":
                out[k][i] = np.nan if m[k] is None else m[k]
            else:
                out[k][i] = m[k]
        crossings[i] = list(r.crossings)
    return BatchResult(sc.name, strategy.value, q0s, out, valid, crossings)


def _empty_metrics(N):
    m = {}
    for k in METRIC_NAMES:
        if k == "converged":
            m[k] = np.zeros(N, bool)
        elif k == "outcome":
            m[k] = np.full(N, INVALID_START, dtype=object)
        elif k in _INT_METRICS:
            m[k] = np.full(N, -1, dtype=np.int64)
        else:
            m[k] = np.full(N, np.nan)
    return m


_OUTCOMES = [INVALID_START] + [o.value for o in Outcome]
_CODE = {o: i + 1 for i, o in enumerate(Outcome)}
_PARTIAL_SKIP = (1, 2, 7)  # s_ctrl, Pc, J: written only for the columns that need them
_ZENO_RING_MAX = 64  # frames a Zeno window may span for the vectorised count (else per-run lists)


class _Batch:
    def __init__(self, sc, strategy, q0s):
        self.sc, self.strategy, self.q0s = sc, strategy, q0s
        self.aut = Automaton(sc, strategy)
        self.spec = KernelSpec.from_scenario(sc, self.aut.law)
        self.kern = casadi_kernel(self.spec)
        self.out_sizes = [self.kern.function.nnz_out(i) for i in range(self.kern.function.n_out())]
        self._vm = None

    @property
    def vm(self):
        if self._vm is None:
            self._vm = NumpyVM(self.kern.function)
        return self._vm

    # ------------------------------------------------------------------ helpers
    def _new_outs(self, m):
        return [np.empty((sz, m)) for sz in self.out_sizes]

    def _eval(self, ins, outs, cols=None, full=True):
        """The kernel on the columns ``cols`` (all when None) of the inputs, into the same
        columns of ``outs``: the compiled kernel's C loop over the columns (fewer than
        :data:`SMALL_BATCH`), else the numpy VM (the same bits; used without a compiler).
        ``full=False`` leaves ``s_ctrl``, ``Pc`` and ``J`` unwritten (only the frames the
        kernel cannot finish need them: :meth:`_full` writes them for those columns)."""
        m = ins[0].shape[1] if cols is None else len(cols)
        if m == 0:
            return
        kern = self.kern
        if not full:
            outs = [None if i in _PARTIAL_SKIP else o for i, o in enumerate(outs)]
        if m < SMALL_BATCH and kern.compiled is not None:
            if kern.columns is not None:
                kern.columns(ins, outs, cols)
            else:
                self._eval_columns(ins, outs, np.arange(m) if cols is None else cols)
            return
        res = self.vm(ins if cols is None else [a[:, cols] for a in ins], m)
        for o, r in zip(outs, res):
            if o is None:
                continue
            if cols is None:
                o[:] = r
            else:
                o[:, cols] = r

    def _eval_columns(self, ins, outs, cols):
        kern = self.kern
        bufs_in = (kern.q, kern.mem, kern.sel, kern.vh, kern.pp, kern.alpha, kern.zr)
        bufs_out = (kern.uv, kern.s_ctrl, kern.Pc, kern.v, kern.qn, kern.mem_out, kern.flags, kern.J)
        for c in np.asarray(cols).tolist():
            for b, a in zip(bufs_in, ins):
                b[:] = a[:, c]
            kern.ev()
            for o, b in zip(outs, bufs_out):
                if o is not None:
                    o[:, c] = b

    def _state_of(self, i, t, member=None):
        """The DiscreteState of active column i (for the automaton's reference functions)."""
        aut, st, s, npts = self.aut, self.st, self.s, self.spec.npts
        r = int(st["run"][i])
        lk = int(st["last_k"][i])
        predictor = None
        start = self.pred_start.get(r)
        if start is not None and st["has_pred"][i]:
            sc = self.sc
            predictor = FeaturePredictor(aut.camera_model, sc.P_o, start, aut.cMo_end(), sc.beta_s)
        d = DiscreteState(
            mode=MODES[st["mode"][i]], member=(s["MEM"][:, i] > 0.5).reshape(npts, 2) if member is None else member,
            j=int(st["j"][i]), locked_until=float(st["locked_until"][i]), t_entry=float(st["t_entry"][i]),
            pred_t0=float(st["pred_t0"][i]), predictor=predictor,
        )
        if lk >= 0:
            d = d.replace(last_uv=self.last_uv[:, i].reshape(2, npts).copy(), last_t=lk * self.sc.frame_period,
                          v_last=self.last_v[:, i].copy())
        return d

    def run(self) -> BatchResult:
        sc, aut, spec = self.sc, self.aut, self.spec
        N0 = len(self.q0s)
        T = sc.frame_period
        k_max = int(np.ceil(sc.t_max / T))
        K = k_max + 1
        n_j, npts = spec.n, spec.npts
        off = aut.off_mode
        off_code = None if off is None else MODES.index(off)
        tol = sc.tolerance_px
        W, H = sc.camera.width, sc.camera.height
        s_star = np.asarray(sc.s_star, dtype=float)

        # frame 0 of every start: validity, initial membership, retreat depth
        s = self.s = {
            "Q": self.q0s.T.copy(), "MEM": np.zeros((2 * npts, N0)), "SEL": np.zeros((2, N0)),
            "VH": np.zeros((6, N0)), "PP": np.zeros((19, N0)), "AL": np.zeros((1, N0)), "ZR": np.full((1, N0), np.inf),
        }
        s["PP"][9] = 1.0
        outs0 = self._new_outs(N0)
        self._eval(list(s.values()), outs0)
        uv0, Pc0 = outs0[0], outs0[2]
        valid = _valid_starts(sc, self.q0s, uv0, Pc0)
        runs = np.flatnonzero(valid)
        for key in s:
            s[key] = np.take(s[key], runs, axis=1)
        uv0, Pc0 = uv0[:, runs], Pc0[:, runs]
        A = len(runs)
        # initial_state: membership = guards > 0 (no hysteresis), as Regions.membership
        u, v = uv0[:npts], uv0[npts:]
        dmin = np.minimum(np.minimum(u, W - u), np.minimum(v, H - v))
        g_band = sc.regions.band - dmin
        g_sq = sc.regions.square / 2 - np.maximum(np.abs(u - s_star[0][:, None]), np.abs(v - s_star[1][:, None]))
        mem = np.empty((2 * npts, A))
        mem[0::2], mem[1::2] = g_band > 0.0, g_sq > 0.0
        s["MEM"] = mem
        s["ZR"][0] = RETREAT_FACTOR * np.maximum(sc.Z_star, Pc0[2 * npts:].max(axis=0))
        # per-run discrete state (columns follow the active runs)
        st = self.st = {
            "run": runs.copy(), "mode": np.zeros(A, np.int8), "j": np.zeros(A, np.int64), "locked_until": np.full(A, sc.first_lock),
            "t_entry": np.zeros(A), "pred_t0": np.zeros(A), "beta": np.full(A, sc.beta_s), "has_pred": np.zeros(A, bool),
            "images": np.zeros(A, np.int64), "border": np.full(A, np.inf), "last_k": np.full(A, -1, np.int64),
        }
        self.last_uv, self.last_v = np.zeros((2 * npts, A)), np.zeros((6, A))  # the last processed image, its command
        self.pred_start = {}  # run -> cMo_start of its running prediction
        # the Zeno test: jumps per frame of the frames a window can span (a ring), or lists
        depth = int(np.ceil(sc.zeno_window / T)) + 2
        self.ring = np.zeros((depth, A), np.int32) if depth <= _ZENO_RING_MAX else None
        self.jump_times = {}
        # what the metrics need, per run (over all N0 starts)
        self.crossings = CrossingLogs(N0)
        self.n_cross = np.zeros(N0, np.int64)
        self.n_ev = np.zeros(N0, np.int64)
        self.last_ev_t = np.full(N0, np.nan)
        self.min_iet = np.full(N0, np.inf)
        mode_rec = np.zeros((N0, K), np.int8)
        final_uv = np.full((2 * npts, N0), np.nan)
        code_of = np.zeros(N0, np.int8)  # index into _OUTCOMES (0: invalid start)
        frames = np.full(N0, -1, np.int64)
        images = np.full(N0, -1, np.int64)
        border_min = np.full(N0, np.nan)
        c_nonfin, c_conv, c_lmin, c_tout = (_CODE[o] for o in (Outcome.NON_FINITE, Outcome.CONVERGED, Outcome.LOCAL_MINIMUM, Outcome.TIMEOUT))
        fault_codes = np.array([_CODE[o] for o in FAULTS], np.int8)
        lock_eps = 1 - LOCK_EPS
        inf_row = None
        out_bufs = self._new_outs(A)

        for k in range(K):
            t = k * T
            A = len(st["run"])
            if A == 0:
                break
            mode = st["mode"]
            predm = mode == _PRED
            if predm.any():
                s["AL"][0, predm] = -np.expm1(-np.maximum(t - st["pred_t0"][predm], 0.0) / st["beta"][predm])
            ins = [s["Q"], s["MEM"], s["SEL"], s["VH"], s["PP"], s["AL"], s["ZR"]]
            outs = [b[:, :A] for b in out_bufs]  # one allocation for the whole run
            self._eval(ins, outs, full=False)
            uvk, sck, Pck, vk, qnk, memo, fl, Jk = outs
            fin_qp, fin_uv = fl[0] != 0, fl[1] != 0
            if not fin_uv.all():  # the reference functions get the kernel's points too
                self._eval(ins, outs, np.flatnonzero(~fin_uv))
            # the sample's border margin (finite samples only, as metrics.border_margin; with
            # every pixel finite the kernel's fmin over the features is that minimum)
            if inf_row is None or inf_row.size != A:
                inf_row = np.full(A, np.inf)
            np.fmin(st["border"], np.where(fin_uv, fl[7], inf_row), out=st["border"])
            code = np.zeros(A, np.int8)  # the outcome of the runs that end at this frame
            # 1. non-finite state
            code[~fin_qp] = c_nonfin
            # 2. jumps
            if k > 0:
                alive = code == 0
                unlocked = t >= st["locked_until"] * lock_eps
                changed = fl[2] != 0
                if off_code is None:
                    retarget = mode != _ON
                else:
                    retarget = np.where(fl[3] != 0, _ON, off_code) != mode
                need = alive & fin_uv & (changed | (unlocked & retarget))
                new_mem = memo > 0.5
                for i in np.flatnonzero(alive & ~fin_uv).tolist():  # a non-finite pixel: the automaton's guards
                    obs = kernel_observation(uvk[:, i], Pck[:, i], s["Q"][:, i], t)
                    old = (s["MEM"][:, i] > 0.5).reshape(npts, 2)
                    mbr = aut.update_membership(old, aut.regions.guards(obs.uv))
                    new_mem[:, i] = mbr.ravel()
                    tgt = Mode.ON if off is None or bool(mbr.any()) else off
                    if bool(np.any(mbr != old)) or (not (t < st["locked_until"][i] * lock_eps) and tgt is not MODES[mode[i]]):
                        need[i] = True
                J = np.flatnonzero(need)
                if self.ring is not None:
                    self.ring[k % len(self.ring)] = 0
                if J.size:
                    Js = self._jumps(J, t, k, new_mem, code, off_code)
                    if Js.size:  # the new mode's twist: the kernel again on the runs that switched
                        self._eval(ins, outs, Js, full=False)
                        fin_qp, fin_uv = fl[0] != 0, fl[1] != 0
                    mode = st["mode"]
            mode_rec[st["run"], k] = mode
            alive = code == 0
            cert_j = fl[4] != 0
            hold = mode == _HOLD
            fast_v = fin_uv & (hold | (fl[5] != 0))
            exact = np.flatnonzero(alive & fin_uv & ~(cert_j & fast_v))
            if exact.size:  # frames the kernel cannot finish: its points and Jacobian
                self._eval(ins, outs, exact)
            # 3. faults
            m_z, m_b, m_l, m_r = fl[6], fl[7], fl[8], fl[9]
            fast = alive & fin_uv & cert_j
            fcode = np.zeros(A, np.int8)
            for fi, mg in ((4, m_r), (2, m_l), (1, m_b), (0, m_z)):  # the first failing in FAULTS order wins
                fcode[mg < 0] = fault_codes[fi]
            code[fast] = fcode[fast]
            slow = np.flatnonzero(alive & ~(fin_uv & cert_j))
            if slow.size:
                unc = slow[fin_uv[slow]]  # no certificate: the exact σ_min
                if unc.size:
                    sig = _singular_margins(Jk[:, unc], n_j)
                    for i, sg in zip(unc.tolist(), sig.tolist()):
                        mg = np.array([m_z[i], m_b[i], m_l[i], sg, m_r[i]])
                        if np.any(mg < 0):
                            code[i] = fault_codes[int(np.argmax(mg < 0))]
                for i in slow[~fin_uv[slow]].tolist():
                    obs = kernel_observation(uvk[:, i], Pck[:, i], s["Q"][:, i], t)
                    mg = aut.fault_margins(s["Q"][:, i], obs)
                    if np.any(mg < 0):
                        code[i] = fault_codes[int(np.argmax(mg < 0))]
            alive = code == 0
            # 4. the twist and the step
            for i in np.flatnonzero(alive & ~fast_v).tolist():
                obs = kernel_observation(uvk[:, i], Pck[:, i], s["Q"][:, i], t)
                vv, _ = aut.command(self._state_of(i, t), t, obs)
                vk[:, i] = vv
            need_qn = np.flatnonzero(alive & ~(fast_v & cert_j))
            if need_qn.size:
                qnk[:, need_qn] = s["Q"][:, need_qn] + T * _dls_rates(Jk[:, need_qn], n_j, vk[:, need_qn])
            # 5. record: images processed, the last image and its command
            on = alive & (mode == _ON)
            st["images"] += on
            st["last_k"][on] = k
            np.copyto(self.last_uv, uvk, where=on)
            np.copyto(self.last_v, vk, where=on)
            # 6. convergence, timeout
            with np.errstate(invalid="ignore"):
                conv = alive & fin_uv & (tol - fl[10] > 0)
            for i in np.flatnonzero(alive & ~fin_uv).tolist():
                obs = kernel_observation(uvk[:, i], Pck[:, i], s["Q"][:, i], t)
                conv[i] = aut.convergence_margin(obs) > 0
            code[conv] = c_conv
            if k >= k_max:
                left = np.flatnonzero(code == 0)
                lm = np.array([np.linalg.norm(vk[:, i]) < V_LOCAL_MIN for i in left.tolist()], dtype=bool)
                code[left] = np.where(lm, c_lmin, c_tout)
            # the runs that end here, then the step and the compaction
            done = code != 0
            if done.any():
                idx = np.flatnonzero(done)
                r = st["run"][idx]
                code_of[r] = code[idx]
                frames[r] = k + 1
                final_uv[:, r] = uvk[:, idx]
                images[r] = st["images"][idx]
                b = st["border"][idx]
                border_min[r] = np.where(np.isinf(b), np.nan, b)
                keep = np.flatnonzero(~done)
                s["Q"] = qnk  # (taken below: the output buffers are reused)
                for key in s:
                    s[key] = np.take(s[key], keep, axis=1)  # C-contiguous, as the kernel's loop wants
                for key in st:
                    st[key] = st[key][keep]
                self.last_uv, self.last_v = np.take(self.last_uv, keep, axis=1), np.take(self.last_v, keep, axis=1)
                if self.ring is not None:
                    self.ring = np.take(self.ring, keep, axis=1)
            else:
                np.copyto(s["Q"], qnk)
        return self._metrics(valid, code_of, frames, images, border_min, final_uv, mode_rec, s_star, T)

    # --------------------------------------------------------------------- jumps
    def _jumps(self, J, t, k, new_mem, code, off_code):
        """The jumps of the active columns ``J`` at frame k (``automaton.jump`` on arrays):
        crossings logged in the fixed order, resets, VVS for the runs entering OFF_PREDICT,
        the dwell lock, the Zeno test. Runs that end (VVS failure, Zeno) get their ``code``.
        Returns the columns that switched mode."""
        aut, sc, st, s = self.aut, self.sc, self.st, self.s
        old = s["MEM"][:, J] > 0.5
        new = new_mem[:, J]
        ch = old != new
        nJ = len(J)
        # crossings in slot order (feature, then region): j numbers and event flags
        cur = old.copy()
        jj = st["j"][J].copy()
        ncross = ch.sum(axis=0)
        cross = []  # per slot: (columns m, j, direction in, event)
        for slot in np.flatnonzero(ch.any(axis=1)).tolist():
            c = ch[slot]
            before = cur.any(axis=0)
            cur[slot] = np.where(c, new[slot], cur[slot])
            after = cur.any(axis=0)
            jj = jj + c
            ms = np.flatnonzero(c)
            cross.append((slot, ms, jj[ms], new[slot, ms], (before != after)[ms]))
        mode_old = st["mode"][J]
        locked = t < st["locked_until"][J] * (1 - LOCK_EPS)
        target = np.zeros(nJ, np.int8) if off_code is None else np.where(new.any(axis=0), _ON, off_code).astype(np.int8)
        mode_new = np.where(locked, mode_old, target).astype(np.int8)
        sw = mode_new != mode_old
        jj = jj + (sw & (ncross == 0))
        # resets: VVS for the runs entering OFF_PREDICT (not a resumed prediction)
        failed = np.zeros(nJ, bool)
        resumed = (mode_old == _ON) & (t == st["t_entry"][J]) & (jj > 0) & st["has_pred"][J]
        enter = np.flatnonzero(sw & (mode_new == _PRED) & ~resumed)
        if enter.size:
            cols = J[enter]
            cMo_end = aut.cMo_end()
            # Automaton.enter: VVS from the goal pose on the last image's features (as measured)
            cMo, ok = estimate_poses(aut.camera_model, sc.P_o, self.last_uv[:, cols], cMo_end)
            failed[enter[~ok]] = True
            good = cols[ok]
            if good.size:
                for r, T0 in zip(st["run"][good].tolist(), cMo[ok]):
                    self.pred_start[r] = T0
                s["PP"][:, good] = prediction_params(cMo[ok], cMo_end)
                st["pred_t0"][good] = st["last_k"][good] * sc.frame_period
                st["beta"][good] = sc.beta_s
                st["has_pred"][good] = True
        # VVS failures: the jump did not happen (its crossings are not logged), the run ends
        if failed.any():
            code[J[failed]] = _CODE[Outcome.VVS_FAILURE]
        okm = ~failed
        Jo = J[okm]
        st["j"][Jo] = jj[okm]
        s["MEM"][:, Jo] = new[:, okm]
        Js = Jo[sw[okm]]
        mn = mode_new[okm][sw[okm]]
        st["mode"][Js] = mn
        st["t_entry"][Js] = t
        st["locked_until"][Js] = t + sc.dwell
        s["SEL"][0, Js] = mn == _HOLD
        s["SEL"][1, Js] = mn == _PRED
        hold_in = Js[mn == _HOLD]
        s["VH"][:, hold_in] = self.last_v[:, hold_in]
        pred_in = Js[mn == _PRED]
        if pred_in.size:
            s["AL"][0, pred_in] = -np.expm1(-np.maximum(t - st["pred_t0"][pred_in], 0.0) / st["beta"][pred_in])
        # the crossing logs and the event counts of the runs whose jump happened
        runs_J = st["run"][J]
        n_ev = np.zeros(nJ, np.int64)
        for slot, ms, js, ins_, evs in cross:
            keep = okm[ms]
            ms, js, ins_, evs = ms[keep], js[keep], ins_[keep], evs[keep]
            n_ev[ms] += evs
            self.crossings.add(t, runs_J[ms], js, slot, ins_, evs)
        rj = runs_J[okm]
        self.n_cross[rj] += ncross[okm]
        ev_m = np.flatnonzero(okm & (n_ev > 0))
        if ev_m.size:
            re_ = runs_J[ev_m]
            prev = self.n_ev[re_] > 0
            gap = np.where(prev, t - self.last_ev_t[re_], np.inf)
            gap = np.where(n_ev[ev_m] >= 2, np.minimum(gap, 0.0), gap)  # two events at t: t - t
            self.min_iet[re_] = np.minimum(self.min_iet[re_], gap)
            self.last_ev_t[re_] = t
            self.n_ev[re_] += n_ev[ev_m]
        # Zeno: the last zeno_jumps jumps within zeno_window (automaton.is_zeno)
        cnt = ncross + (sw & (ncross == 0))  # the jumps of this frame
        zj, zw = sc.zeno_jumps, sc.zeno_window
        jumped = np.flatnonzero(okm & (cnt > 0))
        if jumped.size:
            cols = J[jumped]
            if self.ring is not None:
                D = len(self.ring)
                self.ring[k % D, cols] += cnt[jumped].astype(np.int32)
                win = np.zeros(cols.size, np.int64)
                for f in range(max(0, k - D + 1), k + 1):
                    if t - f * sc.frame_period <= zw:
                        win += self.ring[f % D, cols]
                zeno = cols[win >= zj]
            else:
                zeno = []
                for i, c_ in zip(cols.tolist(), cnt[jumped].tolist()):
                    lst = self.jump_times.setdefault(int(st["run"][i]), [])
                    lst.extend([t] * c_)
                    if is_zeno(lst, zj, zw):
                        zeno.append(i)
                zeno = np.array(zeno, np.int64)
            if len(zeno):
                code[zeno] = _CODE[Outcome.ZENO]
        return Js

    # ------------------------------------------------------------------- metrics
    def _metrics(self, valid, code_of, frames, images, border_min, final_uv, mode_rec, s_star, T):
        metrics = _empty_metrics(len(valid))
        runs = np.flatnonzero(valid)
        out_names = np.array(_OUTCOMES, dtype=object)
        metrics["outcome"][runs] = out_names[code_of[runs]]
        metrics["converged"][runs] = code_of[runs] == _CODE[Outcome.CONVERGED]
        fr = frames[runs]
        metrics["frames"][runs] = fr
        metrics["t_final"][runs] = (fr - 1) * T
        metrics["images_processed"][runs] = images[runs]
        s_flat = np.concatenate([s_star[0], s_star[1]])[:, None]
        with np.errstate(invalid="ignore"):
            metrics["final_error_px"][runs] = np.max(np.abs(final_uv[:, runs] - s_flat), axis=0)
        metrics["min_border_margin_px"][runs] = border_min[runs]
        metrics["n_crossings"][runs] = self.n_cross[runs]
        metrics["n_events"][runs] = self.n_ev[runs]
        metrics["min_inter_event_time"][runs] = np.where(self.n_ev[runs] >= 2, self.min_iet[runs], np.nan)
        Kmax = int(frames[runs].max()) if runs.size else 1  # the samples any run reached
        mode_rec = mode_rec[:, :Kmax]
        dt_all = np.diff(np.arange(Kmax) * T)
        # the mode codes of each run's samples (frames[r] of them): switches, OFF intervals
        # and the time in each mode as compute_metrics computes them
        step = max(1, (1 << 22) // max(Kmax, 1))
        for a in range(0, runs.size, step):
            rr = runs[a:a + step]
            codes = mode_rec[rr]
            n = frames[rr]
            kk = np.arange(Kmax)
            inside = kk[None, :] < n[:, None]
            pair = kk[None, :-1] < (n - 1)[:, None]  # samples k and k+1 both inside
            metrics["mode_switches"][rr] = np.sum((codes[:, 1:] != codes[:, :-1]) & pair, axis=1)
            off_ = (codes != _ON) & inside
            metrics["off_intervals"][rr] = off_[:, 0].astype(np.int64) + np.sum(off_[:, 1:] & ~off_[:, :-1], axis=1)
            head = codes[:, :-1]
            for c, m in enumerate(MODES):
                sel = (head == c) & pair
                metrics["time_in_mode_" + m.value][rr] = _masked_row_sums(dt_all, sel) if sel.any() else 0.0
        self.crossings.close()
        return BatchResult(self.sc.name, self.strategy.value, self.q0s, metrics, valid, self.crossings)


class CrossingLogs(Sequence):
    """The crossing logs of a batch, ``logs[i]`` run i's list of :class:`Crossing` (in the
    order the single run logs them), kept as arrays while the batch runs and built per run
    on first access (a sweep reads only the counts)."""

    def __init__(self, n):
        self._n = n
        self._chunks = []  # (t, runs, j, slot, into, event) per slot of a frame's jumps
        self._lists = {}
        self._order = None

    def add(self, t, runs, j, slot, into, event):
        if len(runs):
            self._chunks.append((t, runs, j, slot, into, event))

    def close(self):
        """The arrays of all crossings, grouped by run (stable: chronological, then the
        fixed feature/region order within a frame)."""
        if self._chunks:
            runs = np.concatenate([c[1] for c in self._chunks])
            cols = (np.concatenate([np.full(len(c[1]), c[0]) for c in self._chunks]), runs,
                    np.concatenate([c[2] for c in self._chunks]),
                    np.concatenate([np.full(len(c[1]), c[3], np.int64) for c in self._chunks]),
                    np.concatenate([c[4] for c in self._chunks]), np.concatenate([c[5] for c in self._chunks]))
        else:
            cols = (np.zeros(0), np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, bool), np.zeros(0, bool))
        order = np.argsort(cols[1], kind="stable")
        self._cols = [c[order] for c in cols]
        self._bounds = np.searchsorted(self._cols[1], np.arange(self._n + 1))
        self._chunks = []

    def __len__(self):
        return self._n

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(self._n))]
        i = range(self._n)[i]
        lst = self._lists.get(i)
        if lst is None:
            a, b = self._bounds[i], self._bounds[i + 1]
            t, _, j, slot, into, ev = (c[a:b].tolist() for c in self._cols)
            lst = self._lists[i] = [Crossing(tt, jj, sl // 2 + 1, REGION_NAMES[sl % 2], "in" if d else "out", e)
                                    for tt, jj, sl, d, e in zip(t, j, slot, into, ev)]
        return lst


def _masked_row_sums(x, mask):
    """``[float(np.sum(x[mask[r]])) for r]`` bit for bit, without a loop over the rows:
    ``np.add.reduceat`` over each row's selected values preceded by a 0.0 is ``0.0 +``
    numpy's pairwise sum of the segment, which is what ``np.sum`` computes (tests check)."""
    R = mask.shape[0]
    if R == 0:
        return np.zeros(0)
    m2 = np.concatenate([np.ones((R, 1), bool), mask], axis=1)
    vals = np.concatenate([np.zeros((R, 1)), np.broadcast_to(x, mask.shape)], axis=1)[m2]
    starts = np.concatenate([[0], np.cumsum(m2.sum(axis=1))[:-1]])
    return np.add.reduceat(vals, starts)


def _singular_margins(J_cols, n):
    """``singular_margin`` of each column of ``J_cols`` (``(6n, m)``, row-major ``cJ``): the
    stacked SVD is the per-matrix LAPACK call, so the same bits."""
    Js = np.ascontiguousarray(J_cols.T).reshape(-1, 6, n)
    with np.errstate(invalid="ignore"):
        return np.linalg.svd(Js, compute_uv=False)[:, -1] - SIGMA_SINGULAR


def _dls_rates(J_cols, n, v_cols):
    """``dls_rates`` of each column (``robot.dls_inverse`` on stacked matrices: the same
    LAPACK and BLAS calls per matrix, so the same bits); ``(n, m)``."""
    Js = np.ascontiguousarray(J_cols.T).reshape(-1, 6, n)
    U, sv, Vt = np.linalg.svd(Js, full_matrices=False)
    smin = sv[:, -1]
    mu2 = np.where(smin >= SIGMA_DLS, 0.0, 0.05**2 * (1.0 - (smin / SIGMA_DLS) ** 2))
    Dinv = (np.swapaxes(Vt, 1, 2) * (sv / (sv * sv + mu2[:, None]))[:, None, :]) @ np.swapaxes(U, 1, 2)
    return (Dinv @ np.ascontiguousarray(v_cols.T)[:, :, None])[:, :, 0].T
