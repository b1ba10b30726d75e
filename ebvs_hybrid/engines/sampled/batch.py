"""The sampled engine over N runs at once: ``simulate_batch``.

Every run of a batch is the single run ``run_sampled(scenario.replace(q0=q0_i), strategy,
backend=...)`` (the rows of ``ebvs sweep``), computed together: the one frame loop of the
sampled engine (:class:`~ebvs_hybrid.engines.sampled.frame_loop.FrameLoop`) drives all runs on the
shared frame clock ``t_k = kT``, each frame one evaluation of the backend on arrays with one
column per active run (the compiled kernel's C loop over the columns, bit for bit the single
run's kernel), each run with its own discrete state, leaving the arrays when it is done. What
the metrics need is kept as it happens (the mode of every sample, the border margin, the
crossings) and the metrics are computed once at the end, as ``compute_metrics`` computes them.

Example
-------
>>> import ebvs_hybrid
>>> b = ebvs_hybrid.simulate_batch("paper-5.2", n=3, seed=1, strategy="predict")
>>> b.metrics["outcome"].shape
(3,)
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from ebvs_hybrid.engines.sampled.backends import select_backend
from ebvs_hybrid.engines.sampled.frame_loop import FrameLoop
from ebvs_hybrid.engines.sampled.records import MetricsRecord
from ebvs_hybrid.engines.sampled.runs import OUTCOME_CODES
from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.hybrid.automaton import MODES, Automaton, Mode, Outcome, Strategy
from ebvs_hybrid.hybrid.metrics import INVALID_START, METRIC_NAMES, empty_metrics, mode_time_key
from ebvs_hybrid.scenario.definition import Scenario
from ebvs_hybrid.servo.latency import Latency

__all__ = ["simulate_batch", "BatchResult", "METRIC_NAMES", "INVALID_START", "runs_start_by_start"]

_OUTCOME_NAMES = np.array([INVALID_START] + [o.value for o in Outcome], dtype=object)


@dataclass
class BatchResult:
    """N runs of one scenario and strategy.

    ``metrics`` maps each name of :data:`METRIC_NAMES` to an array of length N with the
    single run's ``result.metrics`` value (:func:`~ebvs_hybrid.hybrid.metrics.metric_row`:
    ``time_in_mode`` split into one column per mode, every mode). For a start the scenario
    rejects (outcome ``"invalid_start"``) the counts are -1 and the floats NaN;
    ``min_inter_event_time`` is NaN for a run with fewer than two events, as in the single-run
    metrics. ``valid`` marks the simulated runs; ``crossings[i]`` is run i's
    crossing log (``events(i)``: the seed's events, as ``result.events``).
    """

    scenario: str
    strategy: str
    q0: np.ndarray
    metrics: dict
    valid: np.ndarray
    crossings: Sequence = field(repr=False)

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
def valid_starts(sc, q0s, uv0, Pc0):
    """Which starts ``sc.replace(q0=q)`` accepts: the q0-dependent checks of
    ``Scenario.__post_init__`` (finite, strictly inside the limits, the target in front of
    the camera and wholly in the image) on the first frame's values ``uv0`` ``(2N, m)`` and
    ``Pc0`` ``(3N, m)``, and the exact ``replace`` itself for the starts within 1e-6 of a
    boundary."""
    lo, hi = sc.robot.qlim
    npts = uv0.shape[0] // 2
    fin = np.all(np.isfinite(q0s), axis=1)
    inside = fin & ~np.any(q0s <= lo, axis=1) & ~np.any(q0s >= hi, axis=1)
    W, H = sc.camera.width, sc.camera.height
    u, v = uv0[:npts], uv0[npts:]
    Z = Pc0[2 * npts :]
    with np.errstate(invalid="ignore"):
        border = np.minimum.reduce([u, W - u, v, H - v]).min(axis=0)
        zmin = Z.min(axis=0)
        ok = inside & (zmin > 0.01) & (border > 0)
        close = inside & (
            ~np.isfinite(border) | ~np.isfinite(zmin) | (np.abs(zmin - 0.01) < 1e-6) | (np.abs(border) < 1e-6)
        )
    for i in np.flatnonzero(close):
        try:
            sc.replace(q0=q0s[i])
            ok[i] = True
        except ModelError:
            ok[i] = False
    return ok


# ------------------------------------------------------------------------- the engine
def simulate_batch(
    scenario: Scenario | str | os.PathLike,
    n: int | None = None,
    seed: int = 0,
    q0: ArrayLike | None = None,
    strategy: str | None = None,
    scale: float = 1.0,
    backend: str = "auto",
) -> BatchResult:
    """Run ``n`` perturbed starts of ``scenario`` (drawn as the sweep does:
    :func:`ebvs_hybrid.scenario.perturbation.draw_valid_perturbations` with ``seed`` and ``scale``:
    a rejected draw redrawn, run i from ``(seed, i)`` alone), or the starts
    ``q0`` (an ``(N, 7)`` array, radians), with ``strategy`` (default the scenario's) on the
    sampled engine's ``backend`` (``"auto"``, ``"compiled"``, ``"vm"``, ``"reference"``), all
    at once. Returns a :class:`BatchResult`."""
    from ebvs_hybrid.engines.work import check_batch, check_work
    from ebvs_hybrid.scenario.definition import is_complex, load_scenario

    sc = load_scenario(scenario)
    strategy = Strategy(sc.strategy if strategy is None else getattr(strategy, "value", strategy))
    check_work(sc, "sampled", batch=True)
    if q0 is None:
        if n is None:
            raise ModelError("n", n, "a number of runs (or q0, an (N, 7) array of starts)")
        from ebvs_hybrid.scenario.perturbation import draw_valid_perturbations

        if isinstance(n, (int, np.integer)) and not isinstance(n, bool):
            check_batch(int(n), "n")  # before the draws: n = 10**9 is one line, not a MemoryError
        q0s = sc.q0[None, :] + np.radians(draw_valid_perturbations(sc, n, seed, scale).dq)
    else:
        if is_complex(q0):
            raise ModelError("q0", "complex numbers", f"an (N, {sc.q0.shape[0]}) array of real starts")
        try:
            q0s = np.array(q0, dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise ModelError("q0", q0, f"an (N, {sc.q0.shape[0]}) array of starts") from None
        check_batch(len(q0s) if q0s.ndim else 1, "q0")
        if q0s.ndim == 1:
            q0s = q0s[None, :]
        if q0s.ndim != 2 or q0s.shape[1] != sc.q0.shape[0] or len(q0s) < 1:
            raise ModelError("q0", q0s.shape, f"an (N, {sc.q0.shape[0]}) array of starts")
    cls = select_backend(backend, sc, strategy)
    aut = Automaton(sc, strategy)
    if runs_start_by_start(sc, strategy, aut):  # a delay: run by run
        from ebvs_hybrid.engines.sampled.batch_runs import metrics_by_run

        metrics, valid, crossings = metrics_by_run(sc, strategy, q0s, getattr(cls, "name", backend))
        return BatchResult(sc.name, strategy.value, q0s, metrics, valid, crossings)
    K = int(np.ceil(sc.t_max / sc.frame_period)) + 1
    record = MetricsRecord(len(q0s), K, sc.s_star.shape[1])
    FrameLoop(aut, cls, q0s, record, admit=lambda q, uv, Pc: valid_starts(sc, q, uv, Pc)).run()
    valid = record.frames > 0
    return BatchResult(sc.name, strategy.value, q0s, batch_metrics(record, valid, sc), valid, record.crossings)


def runs_start_by_start(sc: Scenario, strategy, aut: Automaton | None = None) -> bool:
    """Whether :func:`simulate_batch` runs ``strategy`` on ``sc`` start by start (a delay or
    processing time: the array driver does not queue commands) rather than all starts in one
    frame loop (a trigger rule's image clock included: :mod:`~ebvs_hybrid.engines.sampled.image_clocks`). A caller splitting a batch into tasks makes one
    task per start then (the same metrics, start by start), else one task for all starts.

    >>> from ebvs_hybrid.scenario.definition import load_scenario
    >>> sc = load_scenario("paper-5.1")
    >>> runs_start_by_start(sc, "hold"), runs_start_by_start(sc, "periodic"), runs_start_by_start(sc.replace(delay_s=0.1), "hold")
    (False, False, True)
    """
    return Latency.of(sc).active


def batch_metrics(record: MetricsRecord, valid, sc) -> dict:
    """The metrics of every valid run from the record, as ``compute_metrics`` gives them: the
    columns of :data:`~ebvs_hybrid.hybrid.metrics.METRIC_NAMES` (from ``empty_metrics``),
    computed over all runs at once (``tests/test_metrics.py`` holds them equal to the single
    runs' ``metric_row``)."""
    T = sc.frame_period
    metrics = empty_metrics(len(valid))
    runs = np.flatnonzero(valid)
    code = record.code[runs]
    metrics["outcome"][runs] = _OUTCOME_NAMES[code]
    metrics["converged"][runs] = code == OUTCOME_CODES[Outcome.CONVERGED]
    fr = record.frames[runs]
    metrics["frames"][runs] = fr
    metrics["t_final"][runs] = (fr - 1) * T
    metrics["images_processed"][runs] = record.images[runs]
    s = np.asarray(sc.s_star, dtype=float)
    with np.errstate(invalid="ignore"):
        metrics["final_error_px"][runs] = np.max(
            np.abs(record.final_uv[:, runs] - np.concatenate([s[0], s[1]])[:, None]), axis=0
        )
    b = record.border[runs]
    metrics["min_border_margin_px"][runs] = np.where(np.isinf(b), np.nan, b)
    n_cross, n_ev, min_iet = record.crossings.counts()
    metrics["n_crossings"][runs] = n_cross[runs]
    metrics["n_events"][runs] = n_ev[runs]
    metrics["min_inter_event_time"][runs] = min_iet[runs]
    _mode_metrics(metrics, record, runs, T)
    metrics["max_joint_rate_ratio"][runs] = record.ratio_max[runs]
    if sc.robot.qd_max is None:
        metrics["saturated_time_s"][runs] = np.nan
    return metrics


def _mode_metrics(metrics, record, runs, T):
    """Mode switches, OFF intervals, the time in each mode and the time the command was beyond
    a speed limit from the records of each run's samples (as ``compute_metrics`` computes them)."""
    frames = record.frames
    Kmax = int(frames[runs].max()) if runs.size else 1  # the samples any run reached
    dt_all = np.diff(np.arange(Kmax) * T)
    step = max(1, (1 << 22) // max(Kmax, 1))
    kk = np.arange(Kmax)
    for a in range(0, runs.size, step):
        rr = runs[a : a + step]
        codes, beyond = record.modes(rr, Kmax)
        n = frames[rr]
        inside = kk[None, :] < n[:, None]
        pair = kk[None, :-1] < (n - 1)[:, None]  # samples k and k+1 both inside
        metrics["mode_switches"][rr] = np.sum((codes[:, 1:] != codes[:, :-1]) & pair, axis=1)
        off_ = (codes != 0) & inside
        metrics["off_intervals"][rr] = off_[:, 0].astype(np.int64) + np.sum(off_[:, 1:] & ~off_[:, :-1], axis=1)
        head = codes[:, :-1]
        for m in Mode:  # every mode (hybrid.metrics), each by its code in the records
            sel = (head == MODES.index(m)) & pair
            metrics[mode_time_key(m)][rr] = masked_row_sums(dt_all, sel) if sel.any() else 0.0
        sat = beyond[:, :-1] & pair
        metrics["saturated_time_s"][rr] = masked_row_sums(dt_all, sat) if sat.any() else 0.0


def masked_row_sums(x, mask):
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
