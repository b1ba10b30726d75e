"""What the sampled engine's drivers keep of their runs: every sample of a single run
(:class:`RunRecord`, then a :class:`~ebvs_hybrid.hybrid.results.SimulationResult`), or for a batch
what the metrics need (:class:`MetricsRecord`: the mode of every sample, the border margin,
the last image, the crossing logs as arrays, :class:`CrossingLogs`), the metrics then
computed as :func:`~ebvs_hybrid.hybrid.metrics.compute_metrics` computes them.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ebvs_hybrid.hybrid.automaton import MODES
from ebvs_hybrid.hybrid.regions import REGION_NAMES, Crossing

__all__ = ["CrossingLogs", "RunRecord", "MetricsRecord"]


GROW_FROM = 256  # frames the records hold before they first grow
SATURATED = 64  # added to a sample's mode code in MetricsRecord.mode_rec: its command is beyond a limit
assert len(MODES) < SATURATED


class CrossingLogs(Sequence):
    """The crossing logs of ``n`` runs, ``logs[i]`` run i's list of :class:`Crossing` (in the
    order the automaton logs them), kept as arrays while the runs go and built per run on
    first access (a sweep reads only the counts)."""

    def __init__(self, n):
        self._n = n
        self._chunks = []  # (t, runs, j, slots, into, event) of a frame's jumps
        self._lists = {}
        self._cols = None

    def add(self, t, runs, j, slot, into, event):
        if len(runs):
            self._chunks.append((t, runs, j, slot, into, event))

    def close(self):
        """The arrays of all crossings, grouped by run (stable: chronological, then the
        fixed feature/region order within a frame)."""
        if self._chunks:
            ch = self._chunks
            cols = (
                np.concatenate([np.full(len(c[1]), c[0]) for c in ch]),
                np.concatenate([c[1] for c in ch]),
                np.concatenate([c[2] for c in ch]),
                np.concatenate([np.broadcast_to(np.asarray(c[3], np.int64), (len(c[1]),)) for c in ch]),
                np.concatenate([c[4] for c in ch]),
                np.concatenate([c[5] for c in ch]),
            )
        else:
            cols = (np.zeros(0), *(np.zeros(0, np.int64) for _ in range(3)), np.zeros(0, bool), np.zeros(0, bool))
        order = np.argsort(cols[1], kind="stable")
        self._cols = [c[order] for c in cols]
        self._bounds = np.searchsorted(self._cols[1], np.arange(self._n + 1))
        self._chunks = []

    def counts(self) -> tuple:
        """``(n_crossings, n_events, min_inter_event_time)`` per run (NaN: fewer than two events)."""
        t, runs, ev = self._cols[0], self._cols[1], self._cols[5]
        n_cross = np.diff(self._bounds)
        n_ev = np.bincount(runs[ev], minlength=self._n).astype(np.int64)
        min_iet = np.full(self._n, np.nan)
        et, er = t[ev], runs[ev]
        same = er[1:] == er[:-1]
        if same.any():
            gaps = np.diff(et)[same]  # np.diff of each run's event times, as compute_metrics
            np.fmin.at(min_iet, er[1:][same], gaps)
        return n_cross, n_ev, min_iet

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
            lst = self._lists[i] = [
                Crossing(tt, jj, sl // 2 + 1, REGION_NAMES[sl % 2], "in" if d else "out", e)
                for tt, jj, sl, d, e in zip(t, j, slot, into, ev)
            ]
        return lst


class RunRecord:
    """Every sample of one run of at most ``K`` frames: joints, true features, twist,
    controller features, jump counter, mode (and the measured features, when they are not the
    true ones), with the run's crossings, images and end."""

    def __init__(self, aut, K: int):
        sc = aut.scenario
        n, npts = sc.q0.shape[0], sc.s_star.shape[1]
        self.aut, self.K = aut, K
        # The buffers grow as frames come (doubling, up to K): a run that converges in a few
        # frames holds a few frames, not every frame up to t_max.
        cap = min(K, GROW_FROM)
        self.Q, self.UV, self.V, self.SC = (np.empty((cap, m)) for m in (n, 2 * npts, 6, 2 * npts))
        self.MEAS = np.empty((cap, 2 * npts)) if aut.noise.sigma else self.UV
        self.J, self.M = np.empty(cap, np.int64), np.empty(cap, np.int8)
        self.RATIO = np.empty(cap)  # the command's rate ratio (FrameOutputs.ratio), as the batch records it
        self.QD = np.empty((cap, n)) if aut.plant.rate_state else None  # the servo's rate state w, when it has one
        self.crossings: list = []
        self.images, self.frames, self.outcome = 0, 0, None
        self.sensor = None  # the run's event camera (EventSensorLoop), when it has one

    def _grow(self, k: int):
        cap = min(self.K, max(2 * len(self.J), k + 1))
        shared = self.MEAS is self.UV
        for name in (
            ("Q", "UV", "V", "SC", "J", "M", "RATIO")
            + (() if shared else ("MEAS",))
            + (("QD",) if self.QD is not None else ())
        ):
            old = getattr(self, name)
            new = np.empty((cap, *old.shape[1:]), old.dtype)
            new[: len(old)] = old
            setattr(self, name, new)
        if shared:
            self.MEAS = self.UV

    def bind(self, q, out, qd=None):
        """Record from these one-column arrays: the joints, the backend's outputs and the rate
        state ``qd`` (when the servo has one)."""
        self.src = (q[:, 0], out.uv[:, 0], out.meas[:, 0], out.v[:, 0], out.s_ctrl[:, 0], out.ratio)
        self.src_qd = None if qd is None else qd[:, 0]

    def sample(self, k, j, mode, ended=False):
        """Frame ``k`` (from the bound arrays); ``ended``: the run stopped before its command
        (NaN twist and controller features, as the reference loop records)."""
        q, uv, meas, v, s_ctrl, ratio = self.src
        if k >= len(self.J):
            self._grow(k)
        self.Q[k] = q
        self.UV[k] = uv
        if self.MEAS is not self.UV:
            self.MEAS[k] = meas
        self.V[k] = np.nan if ended else v
        self.SC[k] = np.nan if ended else s_ctrl
        self.RATIO[k] = np.nan if ended else ratio[0]
        self.J[k], self.M[k] = j, mode
        if self.QD is not None:
            self.QD[k] = self.src_qd

    def finish(self, k, outcome):
        self.frames, self.outcome = k + 1, outcome

    def result(self):
        """The run as a :class:`~ebvs_hybrid.hybrid.results.SimulationResult`."""
        from ebvs_hybrid.hybrid.results import SimulationResult

        K, aut = self.frames, self.aut
        T, npts = aut.scenario.frame_period, self.UV.shape[1] // 2
        names = np.array([m.value for m in MODES])
        res = SimulationResult.of_run(
            aut,
            "sampled",
            crossings=self.crossings,
            outcome=self.outcome,
            t_final=(K - 1) * T,
            images_processed=self.images,
            frames=K,
            t=np.arange(K) * T,
            j=self.J[:K].copy(),
            q=self.Q[:K].copy(),
            features=self.UV[:K].reshape(K, 2, npts),
            twist=self.V[:K].copy(),
            mode=names[self.M[:K]],
            controller_features=self.SC[:K].reshape(K, 2, npts),
            rate_ratio=self.RATIO[:K].copy(),
        )
        if self.QD is not None:
            res.extra["joint_rate"] = self.QD[:K].copy()  # the rates performed: the servo's state w
        if self.sensor is not None:
            res.extra["event_camera"] = self.sensor
        return res


class MetricsRecord:
    """What the batch metrics need of ``N0`` runs of at most ``K`` frames.

    ``mode_rec[i, k]`` is run i's mode code at sample k (``MODES`` order), plus
    :data:`SATURATED` when that sample's command is beyond a speed limit (one write a frame for
    both). What the metrics fold over a run (the border margin, the largest rate ratio) is
    folded in the active runs' order, as the frame loop's arrays, and moved to the run's slot
    when it ends; the frame loop calls :meth:`take` when runs leave.
    """

    def __init__(self, N0: int, K: int, npts: int):
        self.K = K
        self.mode_rec = np.zeros((N0, min(K, GROW_FROM)), np.int8)  # grows with the frames (see RunRecord)
        self.border = np.full(N0, np.inf)
        self.final_uv = np.full((2 * npts, N0), np.nan)
        self.frames, self.code = np.full(N0, -1, np.int64), np.zeros(N0, np.int8)
        self.images = np.full(N0, -1, np.int64)
        self.ratio_max = np.full(N0, np.nan)
        self.crossings = CrossingLogs(N0)
        # per active run: the border so far, and the command's rate ratio (metrics.rate_metrics):
        # a frame's counts once the run goes on to the next (the last frame's command never
        # acts), so its max waits in `_pending`
        self._border = np.full(N0, np.inf)
        self._ratio_max = np.full(N0, np.nan)
        self._pending = np.full(N0, np.nan)

    def sample(self, k, sel, states, out, ended=None):
        if k >= self.mode_rec.shape[1]:
            cap = min(self.K, max(2 * self.mode_rec.shape[1], k + 1))
            grown = np.zeros((self.mode_rec.shape[0], cap), np.int8)
            grown[:, : self.mode_rec.shape[1]] = self.mode_rec
            self.mode_rec = grown
        self.mode_rec[sel, k] = states.mode + SATURATED * (out.ratio > 1.0).view(np.int8)
        if k > 0:
            np.fmax(self._ratio_max, self._pending, out=self._ratio_max)
        np.copyto(self._pending, out.ratio)
        # the sample's border margin, finite samples only (metrics.border_margin, then the finite
        # ones): the margin of FAULTS' feature_left_image, NaN with any non-finite pixel
        b = out.margins[1]
        np.fmin(self._border, np.where(np.isfinite(b), b, np.inf), out=self._border)

    def modes(self, rows, K: int):
        """``(codes, beyond)`` of the runs ``rows``' first ``K`` samples: the mode codes
        (``MODES`` order) and whether the command was beyond a speed limit."""
        rec = self.mode_rec[rows, :K]
        beyond = rec >= SATURATED
        return np.where(beyond, rec - SATURATED, rec), beyond

    def take(self, keep: np.ndarray):
        """Keep the active runs ``keep`` (as ``RunStates.take``)."""
        self._border, self._ratio_max, self._pending = self._border[keep], self._ratio_max[keep], self._pending[keep]

    def finish(self, k, runs, idx, code, states, out):
        self.border[runs] = self._border[idx]
        self.ratio_max[runs] = self._ratio_max[idx]
        self.frames[runs] = k + 1
        self.code[runs] = code[idx]
        self.images[runs] = states.images[idx]
        self.final_uv[:, runs] = out.uv[:, idx]
