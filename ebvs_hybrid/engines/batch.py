"""The sampled engine over N runs at once: ``simulate_batch``.

Every run of a batch is the single run ``run_sampled(scenario.replace(q0=q0_i), strategy)``
(the rows of ``ebvs sweep``), computed together: all runs share the frame clock ``t_k = kT``,
so each frame is one evaluation of the frame kernel on arrays with one column per active run
(:class:`~ebvs_hybrid.engines.kernels.NumpyVM`: the single-run kernel's own instruction list,
so the numbers are bit for bit those of the single-run engine). Each run keeps its own
discrete state (mode, membership, held command, last image, prediction and its start time,
dwell lock, jump counter) and leaves the batch when it is done (converged, a fault, timeout);
the others go on, on compacted arrays.

The jumps are vectorised too (the crossings in the automaton's fixed order feature, region;
the event flags; the detector with its dwell lock; the resets). A jump into OFF_PREDICT runs
VVS, per entering run, through :meth:`Automaton.enter` itself; frames the kernel cannot
certify (a non-finite pixel, ``σ_min(cJ) < 0.02``, a singular ``L̂ᵀL̂``) are finished per run
with the same exact functions as in the single-run engine (the SVD, damped least squares,
``np.linalg.pinv``, the automaton's NaN-propagating guards).

Example
-------
>>> import ebvs_hybrid
>>> b = ebvs_hybrid.simulate_batch("paper-5.2", n=3, seed=1, strategy="predict")
>>> b.metrics["outcome"].shape
(3,)
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..automaton import FAULTS, V_LOCAL_MIN, Automaton, DiscreteState, Mode, Outcome, Strategy, is_zeno
from ..errors import ModelError, VVSError
from ..regions import REGION_NAMES, Crossing
from .fast_sampled import LOCK_EPS, MODES, kernel_observation
from .kernels import KernelSpec, NumpyVM, casadi_kernel, dls_rates, predictor_params, singular_margin, supports

__all__ = ["simulate_batch", "BatchResult", "METRIC_NAMES", "INVALID_START"]

INVALID_START = "invalid_start"
METRIC_NAMES = (
    "converged", "outcome", "final_error_px", "t_final", "n_events", "n_crossings", "mode_switches",
    "off_intervals", "time_in_mode_ON", "time_in_mode_OFF_HOLD", "time_in_mode_OFF_PREDICT", "frames",
    "images_processed", "min_border_margin_px", "min_inter_event_time",
)
_INT_METRICS = ("n_events", "n_crossings", "mode_switches", "off_intervals", "frames", "images_processed")
_ON, _HOLD, _PRED = 0, 1, 2
_FAULT_ORDER = (0, 1, 2, 4)  # kernel margins in FAULTS order; 3, the singularity, is certified
SMALL_BATCH = 128  # below this many active runs, the compiled kernel run by run beats the VM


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
    :func:`ebvs_hybrid.sweep.draw_perturbations` with ``seed`` and ``scale``), or the starts
    ``q0`` (an ``(N, 7)`` array, radians), with ``strategy`` (default the scenario's) on the
    sampled engine, all at once. Returns a :class:`BatchResult`."""
    from ..scenario import load_scenario

    sc = load_scenario(scenario)
    strategy = Strategy(sc.strategy if strategy is None else getattr(strategy, "value", strategy))
    if q0 is None:
        if n is None:
            raise ModelError("n", n, "a number of runs (or q0, an (N, 7) array of starts)")
        from ..sweep import draw_perturbations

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


class _Batch:
    def __init__(self, sc, strategy, q0s):
        self.sc, self.strategy, self.q0s = sc, strategy, q0s
        self.aut = Automaton(sc, strategy)
        self.spec = KernelSpec.from_scenario(sc, self.aut.law)
        self.kern = casadi_kernel(self.spec)
        self.vm = NumpyVM(self.kern.function)

    # ------------------------------------------------------------------ helpers
    def _eval(self, cols):
        """Kernel outputs for the active columns ``cols`` (all when None): the numpy VM, or,
        for fewer than :data:`SMALL_BATCH` columns, the compiled kernel column by column
        (the VM's cost is about 1900 numpy calls a frame whatever the number of runs)."""
        s = self.s
        ins = [s["Q"], s["MEM"], s["SEL"], s["VH"], s["PP"], s["AL"], s["ZR"]]
        if cols is not None:
            ins = [a[:, cols] for a in ins]
        m = ins[0].shape[1]
        if m < SMALL_BATCH and self.kern.compiled is not None:
            return self._eval_columns(ins, m)
        return self.vm(ins, m)

    def _eval_columns(self, ins, m):
        kern = self.kern
        outs = [np.empty((sz, m)) for sz in self.vm.out_sizes]
        bufs_in = (kern.q, kern.mem, kern.sel, kern.vh, kern.pp, kern.alpha, kern.zr)
        bufs_out = (kern.uv, kern.s_ctrl, kern.Pc, kern.v, kern.qn, kern.mem_out, kern.flags, kern.J)
        ins_t = [a.T for a in ins]
        outs_t = [o.T for o in outs]
        ev = kern.ev
        for c in range(m):
            for b, a in zip(bufs_in, ins_t):
                b[:] = a[c]
            ev()
            for o, b in zip(outs_t, bufs_out):
                o[c] = b
        return outs

    def run(self) -> BatchResult:
        sc, aut, spec = self.sc, self.aut, self.spec
        N0 = len(self.q0s)
        T = sc.frame_period
        k_max = int(np.ceil(sc.t_max / T))
        K = k_max + 1
        n_j, npts = spec.n, spec.npts
        off = aut.off_mode
        off_code = None if off is None else MODES.index(off)
        dwell = sc.dwell
        tol = sc.tolerance_px
        W, H = sc.camera.width, sc.camera.height
        s_star = np.asarray(sc.s_star, dtype=float)
        s_flat = np.concatenate([s_star[0], s_star[1]])[:, None]

        # frame 0 of every start: validity, initial membership, retreat depth
        s = self.s = {
            "Q": self.q0s.T.copy(), "MEM": np.zeros((2 * npts, N0)), "SEL": np.zeros((2, N0)),
            "VH": np.zeros((6, N0)), "PP": np.zeros((19, N0)), "AL": np.zeros((1, N0)), "ZR": np.full((1, N0), np.inf),
        }
        s["PP"][9] = 1.0
        uv0, _, Pc0 = [np.array(o) for o in self._eval(None)[:3]]
        valid = _valid_starts(sc, self.q0s, uv0, Pc0)
        metrics = _empty_metrics(N0)
        crossings = [[] for _ in range(N0)]
        runs = np.flatnonzero(valid)
        for key in s:
            s[key] = s[key][:, runs].copy()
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
        from ..automaton import RETREAT_FACTOR

        s["ZR"][0] = RETREAT_FACTOR * np.maximum(sc.Z_star, Pc0[2 * npts:].max(axis=0))
        # per-run discrete state (columns follow the active runs)
        st = {
            "run": runs.copy(),
            "mode": np.zeros(A, np.int8),
            "j": np.zeros(A, np.int64),
            "locked_until": np.full(A, T),
            "t_entry": np.zeros(A),
            "pred_t0": np.zeros(A),
            "beta": np.full(A, sc.beta_s),
            "has_pred": np.zeros(A, bool),
            "images": np.zeros(A, np.int64),
            "border": np.full(A, np.inf),
            "last_k": np.full(A, -1, np.int64),
        }
        last = {"q": np.zeros((n_j, A)), "uv": np.zeros((2 * npts, A)), "Pc": np.zeros((3 * npts, A)), "v": np.zeros((6, A))}
        predictors = {}  # run -> FeaturePredictor
        jump_times = {}  # run -> list
        mode_rec = np.zeros((N0, K), np.int8)
        final_uv = np.full((2 * npts, N0), np.nan)
        outcome = np.full(N0, INVALID_START, dtype=object)
        frames = np.full(N0, -1, np.int64)
        images = np.full(N0, -1, np.int64)
        border_min = np.full(N0, np.nan)

        def finish(mask, oc, k, uvk):
            """Runs ``mask`` (over the active columns) end at frame k with outcome ``oc``."""
            idx = np.flatnonzero(mask)
            if not idx.size:
                return
            r = st["run"][idx]
            outcome[r] = oc.value if isinstance(oc, Outcome) else oc
            frames[r] = k + 1
            final_uv[:, r] = uvk[:, idx]
            images[r] = st["images"][idx]
            b = st["border"][idx]
            border_min[r] = np.where(np.isinf(b), np.nan, b)
            done[idx] = True

        def record_border(idx, uvk):
            """The border margin of sample k joins the minimum (finite samples only, as
            metrics.border_margin: one NaN feature makes the sample NaN)."""
            if not idx.size:
                return
            uu, vv = uvk[:npts, idx], uvk[npts:, idx]
            with np.errstate(invalid="ignore"):
                b = np.minimum.reduce([uu.min(0), (W - uu).min(0), vv.min(0), (H - vv).min(0)])
            fin = np.isfinite(b)
            st["border"][idx[fin]] = np.minimum(st["border"][idx[fin]], b[fin])

        def state_of(i, t, member=None):
            """The DiscreteState of active column i (for the automaton's reference functions)."""
            r = st["run"][i]
            lk = st["last_k"][i]
            kw = dict(
                mode=MODES[st["mode"][i]], member=(s["MEM"][:, i] > 0.5).reshape(npts, 2) if member is None else member,
                j=int(st["j"][i]), locked_until=float(st["locked_until"][i]), t_entry=float(st["t_entry"][i]),
                pred_t0=float(st["pred_t0"][i]), predictor=predictors.get(r),
            )
            d = DiscreteState(**kw)
            if lk >= 0:
                d = aut.record_image(d, kernel_observation(last["uv"][:, i], last["Pc"][:, i], last["q"][:, i], lk * T), last["v"][:, i].copy())
            return d

        for k in range(K):
            t = k * T
            A = len(st["run"])
            if A == 0:
                break
            done = np.zeros(A, bool)
            predm = st["mode"] == _PRED
            if predm.any():
                s["AL"][0, predm] = -np.expm1(-np.maximum(t - st["pred_t0"][predm], 0.0) / st["beta"][predm])
            outs = [o.copy() for o in self._eval(None)]
            uvk, sck, Pck, vk, qnk, memo, fl, Jk = outs
            fin_qp, fin_uv, changed, any_on, cert_j, cert_l = (fl[i] != 0 for i in range(6))
            m_z, m_b, m_l, m_r, err = fl[6], fl[7], fl[8], fl[9], fl[10]
            # 1. non-finite state
            nonfin = ~fin_qp
            record_border(np.flatnonzero(nonfin), uvk)
            mode_rec[st["run"][nonfin], k] = st["mode"][nonfin]
            finish(nonfin, Outcome.NON_FINITE, k, uvk)
            alive = ~done
            # 2. jumps
            if k > 0:
                thr = st["locked_until"] * (1 - LOCK_EPS)
                unlocked = t >= thr
                if off_code is None:
                    target = np.zeros(A, np.int8)
                else:
                    target = np.where(any_on, _ON, off_code).astype(np.int8)
                need = alive & fin_uv & (changed | (unlocked & (target != st["mode"])))
                new_mem = memo > 0.5
                slow = np.flatnonzero(alive & ~fin_uv)
                for i in slow:  # a non-finite pixel: the automaton's guards on the kernel's pixels
                    obs = kernel_observation(uvk[:, i], Pck[:, i], s["Q"][:, i], t)
                    old = (s["MEM"][:, i] > 0.5).reshape(npts, 2)
                    mbr = aut.update_membership(old, aut.regions.guards(obs.uv))
                    new_mem[:, i] = mbr.ravel()
                    tgt = Mode.ON if off is None or bool(mbr.any()) else off
                    if bool(np.any(mbr != old)) or (not (t < st["locked_until"][i] * (1 - LOCK_EPS)) and tgt is not MODES[st["mode"][i]]):
                        need[i] = True
                J = np.flatnonzero(need)
                if J.size:
                    Js = self._jumps(J, t, k, new_mem, uvk, Pck, st, s, last, predictors, jump_times, crossings, off,
                                     off_code, dwell, done, finish, record_border, mode_rec, state_of)
                    alive = ~done
                    if Js.size:  # the new mode's twist: the kernel again on the runs that switched
                        for full, sub in zip(outs, self._eval(Js)):
                            full[:, Js] = sub
                        fin_qp, fin_uv, changed, any_on, cert_j, cert_l = (fl[i] != 0 for i in range(6))
                        m_z, m_b, m_l, m_r, err = fl[6], fl[7], fl[8], fl[9], fl[10]
            # 3. faults
            fast = alive & fin_uv & cert_j
            margins = np.stack([m_z, m_b, m_l, np.ones(A), m_r])
            neg = fast & ((m_z < 0) | (m_b < 0) | (m_l < 0) | (m_r < 0))
            fault_code = np.full(A, -1)
            for fi in reversed(_FAULT_ORDER):
                fault_code[neg & (margins[fi] < 0)] = fi
            for i in np.flatnonzero(alive & ~(fin_uv & cert_j)):
                if fin_uv[i]:  # no certificate: the exact σ_min
                    mg = np.array([m_z[i], m_b[i], m_l[i], singular_margin(Jk[:, i], n_j), m_r[i]])
                else:
                    obs = kernel_observation(uvk[:, i], Pck[:, i], s["Q"][:, i], t)
                    mg = aut.fault_margins(s["Q"][:, i], obs)
                if np.any(mg < 0):
                    fault_code[i] = int(np.argmax(mg < 0))
            faulted = alive & (fault_code >= 0)
            if faulted.any():
                fi_all = np.flatnonzero(faulted)
                record_border(fi_all, uvk)
                mode_rec[st["run"][fi_all], k] = st["mode"][fi_all]
                for code in np.unique(fault_code[faulted]):
                    finish(faulted & (fault_code == code), FAULTS[int(code)], k, uvk)
                alive = ~done
            # 4. the twist and the step
            hold = st["mode"] == _HOLD
            fast_v = fin_uv & (hold | cert_l)
            need_qn = alive & ~(fast_v & cert_j)
            for i in np.flatnonzero(alive & ~fast_v):
                obs = kernel_observation(uvk[:, i], Pck[:, i], s["Q"][:, i], t)
                vv, _ = aut.command(state_of(i, t), t, obs)
                vk[:, i] = vv
            for i in np.flatnonzero(need_qn):
                qi = s["Q"][:, i]
                qnk[:, i] = qi + T * dls_rates(Jk[:, i], n_j, vk[:, i])
            # 5. record
            ai = np.flatnonzero(alive)
            record_border(ai, uvk)
            mode_rec[st["run"][ai], k] = st["mode"][ai]
            on = alive & (st["mode"] == _ON)
            st["images"][on] += 1
            st["last_k"][on] = k
            for key, arr in (("q", s["Q"]), ("uv", uvk), ("Pc", Pck), ("v", vk)):
                last[key][:, on] = arr[:, on]
            # 6. convergence, timeout
            with np.errstate(invalid="ignore"):
                conv = alive & fin_uv & (tol - err > 0)
            for i in np.flatnonzero(alive & ~fin_uv):
                obs = kernel_observation(uvk[:, i], Pck[:, i], s["Q"][:, i], t)
                conv[i] = aut.convergence_margin(obs) > 0
            finish(conv, Outcome.CONVERGED, k, uvk)
            alive = ~done
            if k >= k_max:
                lm = np.array([np.linalg.norm(vk[:, i]) < V_LOCAL_MIN for i in range(A)], dtype=bool) if A else np.zeros(0, bool)
                finish(alive & lm, Outcome.LOCAL_MINIMUM, k, uvk)
                finish(alive & ~lm, Outcome.TIMEOUT, k, uvk)
                alive = ~done
            s["Q"][:] = qnk
            # compaction
            if done.any():
                keep = np.flatnonzero(~done)
                for key in s:
                    s[key] = s[key][:, keep]
                for key in st:
                    st[key] = st[key][keep]
                for key in last:
                    last[key] = last[key][:, keep]
        return self._metrics(metrics, crossings, valid, outcome, frames, images, border_min, final_uv, mode_rec, s_flat, T)

    # --------------------------------------------------------------------- jumps
    def _jumps(self, J, t, k, new_mem, uvk, Pck, st, s, last, predictors, jump_times, crossings, off, off_code, dwell,
               done, finish, record_border, mode_rec, state_of):
        aut, sc = self.aut, self.sc
        npts = self.spec.npts
        old = s["MEM"][:, J] > 0.5
        new = new_mem[:, J]
        cur = old.copy()
        jj = st["j"][J].copy()
        logs = [[] for _ in J]
        ncross = np.zeros(len(J), np.int64)
        for slot in range(2 * npts):
            ch = old[slot] != new[slot]
            if not ch.any():
                continue
            before = cur.any(axis=0)
            cur[slot] = np.where(ch, new[slot], cur[slot])
            after = cur.any(axis=0)
            jj = jj + ch
            ncross += ch
            for m in np.flatnonzero(ch):
                logs[m].append(Crossing(t, int(jj[m]), slot // 2 + 1, REGION_NAMES[slot % 2], "in" if new[slot, m] else "out",
                                        event=bool(before[m] != after[m])))
        mode_old = st["mode"][J]
        locked = t < st["locked_until"][J] * (1 - LOCK_EPS)
        target = np.zeros(len(J), np.int8) if off_code is None else np.where(new.any(axis=0), _ON, off_code).astype(np.int8)
        mode_new = np.where(locked, mode_old, target).astype(np.int8)
        sw = mode_new != mode_old
        jj = jj + (sw & (ncross == 0))
        t_entry_old = st["t_entry"][J]
        failed = np.zeros(len(J), bool)
        for m in np.flatnonzero(sw & (mode_new == _PRED)):
            i = J[m]
            r = st["run"][i]
            resumed = mode_old[m] == _ON and t == t_entry_old[m] and jj[m] > 0
            if resumed and st["has_pred"][i]:
                continue
            d = state_of(i, t, member=new[:, m].reshape(npts, 2)).replace(j=int(jj[m]))
            try:
                d2 = aut.enter(d, Mode.OFF_PREDICT, t)
            except VVSError:
                failed[m] = True
                continue
            predictors[r] = d2.predictor
            st["pred_t0"][i] = d2.pred_t0
            st["beta"][i] = d2.predictor.beta
            st["has_pred"][i] = True
            s["PP"][:, i] = predictor_params(d2.predictor)
        # VVS failures: the jump did not happen (its crossings are not logged), the run ends
        if failed.any():
            fm = np.zeros(len(st["run"]), bool)
            fm[J[failed]] = True
            record_border(J[failed], uvk)
            mode_rec[st["run"][J[failed]], k] = st["mode"][J[failed]]
            finish(fm, Outcome.VVS_FAILURE, k, uvk)
        ok = ~failed
        Jo = J[ok]
        st["j"][Jo] = jj[ok]
        s["MEM"][:, Jo] = new[:, ok]
        swo = sw[ok]
        Js = Jo[swo]
        mn = mode_new[ok][swo]
        st["mode"][Js] = mn
        st["t_entry"][Js] = t
        st["locked_until"][Js] = t + dwell
        s["SEL"][0, Js] = mn == _HOLD
        s["SEL"][1, Js] = mn == _PRED
        hold_in = Js[mn == _HOLD]
        s["VH"][:, hold_in] = last["v"][:, hold_in]
        pred_in = Js[mn == _PRED]
        if pred_in.size:
            s["AL"][0, pred_in] = -np.expm1(-np.maximum(t - st["pred_t0"][pred_in], 0.0) / st["beta"][pred_in])
        zeno = np.zeros(len(st["run"]), bool)
        j_before = jj - ncross - (sw & (ncross == 0))
        for m in np.flatnonzero(ok):
            i = J[m]
            r = st["run"][i]
            crossings[r].extend(logs[m])
            cnt = int(jj[m] - j_before[m])
            if cnt:
                lst = jump_times.setdefault(r, [])
                lst.extend([t] * cnt)
                if is_zeno(lst, sc.zeno_jumps, sc.zeno_window):
                    zeno[i] = True
        if zeno.any():
            zi = np.flatnonzero(zeno)
            record_border(zi, uvk)
            mode_rec[st["run"][zi], k] = st["mode"][zi]
            finish(zeno, Outcome.ZENO, k, uvk)
        return Js

    # ------------------------------------------------------------------- metrics
    def _metrics(self, metrics, crossings, valid, outcome, frames, images, border_min, final_uv, mode_rec, s_flat, T):
        runs = np.flatnonzero(valid)
        metrics["outcome"][runs] = outcome[runs]
        metrics["converged"][runs] = outcome[runs] == Outcome.CONVERGED.value
        metrics["frames"][runs] = frames[runs]
        metrics["t_final"][runs] = (frames[runs] - 1) * T
        metrics["images_processed"][runs] = images[runs]
        with np.errstate(invalid="ignore"):
            metrics["final_error_px"][runs] = np.max(np.abs(final_uv[:, runs] - s_flat), axis=0)
        metrics["min_border_margin_px"][runs] = border_min[runs]
        Kmax = mode_rec.shape[1]
        dt_all = np.diff(np.arange(Kmax) * T)
        for r in runs:
            cr = crossings[r]
            ev_t = np.array([c.t for c in cr if c.event])
            metrics["n_crossings"][r] = len(cr)
            metrics["n_events"][r] = ev_t.size
            metrics["min_inter_event_time"][r] = float(np.min(np.diff(ev_t))) if ev_t.size >= 2 else np.nan
            codes = mode_rec[r, : frames[r]]
            metrics["mode_switches"][r] = int(np.sum(codes[1:] != codes[:-1])) if codes.size > 1 else 0
            off_ = codes != _ON
            metrics["off_intervals"][r] = int(off_[0]) + int(np.sum(off_[1:] & ~off_[:-1]))
            dt = dt_all[: codes.size - 1]
            head = codes[:-1]
            for c, m in enumerate(MODES):
                metrics["time_in_mode_" + m.value][r] = float(np.sum(dt[head == c]))
        return BatchResult(self.sc.name, self.strategy.value, self.q0s, metrics, valid, crossings)
