"""``ebvs compare``: the event-based strategies against periodic IBVS at the same image budget.

A triggering rule must be judged against periodic control at the same average rate, not
against full-rate control alone (Antunes and Hespanha, arXiv 2310.17033). For ``n`` perturbed
starts of one scenario (:func:`~ebvs_hybrid.scenario.perturbation.draw_perturbations`, on the
batch path :func:`~ebvs_hybrid.engines.sampled.batch.simulate_batch`, sampled engine) this runs

- the paper's region rules ``hold``, ``predict`` and ``odometry`` (seed §3-4),
- the literature's rules: ``threshold`` at a few ``σ`` and ``self-triggered`` at a few ``σ``
  (:mod:`ebvs_hybrid.hybrid.triggers`),
- ``ibvs`` (every frame) and ``periodic`` at ``m = 2, 3, 4, 5, 6, 8, ...`` (:data:`PERIODS`) until
  its mean image count is below every event-based strategy's, so that the periodic ladder
  brackets them all,

that is every built-in strategy but ``predict-fov`` (``paper=`` chooses the region rules), and
reports per configuration (:data:`COLUMNS`): the mean number of images processed, the
success rate (converged) with its 95 % Wilson interval, the mean time to converge of the
runs that converged, the median final error, the smallest border margin over all runs, the
data load of a frame camera (the model of :mod:`ebvs_hybrid.analysis.dataload`; the threshold
rule reads every frame's features, so it needs every frame), and ``max_delay_s``
(:func:`max_delays`): the largest delay of a list (``timing.delay_s``,
:mod:`ebvs_hybrid.servo.latency`) such that at it and at every listed delay below it at least
:data:`QUORUM` (95 %) of the valid starts still converge.

Every run goes through one of the sweep's executors (:mod:`ebvs_hybrid.analysis.executors`,
local processes or Dask), the per-start tasks of :mod:`ebvs_hybrid.analysis.compare_tasks`
as the unit of work; the rows do not depend on the executor or its number of workers.

:func:`verdicts` says, for each event-based configuration, whether it beats periodic IBVS at
the same budget: against the periodic configuration that processes the most images without
processing more (``mean images ≤``), it *beats* it when its success rate is at least as high
and its time to converge no longer, *loses* when the periodic one is at least as good on both,
is *mixed* otherwise, and *ties* when both are equal.

Example
-------
>>> rows = compare("paper-5.1", n=1, seed=0, sigmas=(0.5,), self_sigmas=(), paper=("hold",), delays=(0.0,))
>>> [r["label"] for r in rows][:3]
['hold', 'threshold σ=0.5', 'ibvs']
>>> verdicts(rows)[0]["verdict"] in ("beats", "loses", "mixed", "ties")
True
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass

import numpy as np

from ebvs_hybrid.analysis.dataload import frame_camera_bytes
from ebvs_hybrid.analysis.intervals import wilson_interval
from ebvs_hybrid.errors import ModelError

__all__ = [
    "Config",
    "COLUMNS",
    "DELAYS",
    "PERIODS",
    "QUORUM",
    "compare",
    "csv_text",
    "max_delays",
    "starts",
    "verdicts",
    "write_csv",
]

COLUMNS = (
    "strategy",
    "image_every",
    "sigma",
    "label",
    "family",
    "runs",
    "images_processed",
    "frames",
    "success_rate",
    "success_lo",
    "success_hi",
    "t_converge_s",
    "final_error_px",
    "min_border_margin_px",
    "frame_camera_mb",
    "max_delay_s",
)
PERIODS = (2, 3, 4, 5, 6, 8, 10, 12, 16, 20, 24, 32, 48, 64)  # the periodic ladder after m = 1 (ibvs)
PAPER = ("hold", "predict", "odometry")
DELAYS = (0.0, 0.04, 0.08, 0.12, 0.2, 0.3, 0.4, 0.6, 0.8, 1.0)  # s: the delay sweep of max_delay_s
QUORUM = 0.95  # the share of the starts that must converge at a delay for max_delay_s


@dataclass(frozen=True)
class Config:
    """One row: a strategy with its trigger parameter (``image_every`` for periodic, ``sigma``
    for threshold and self-triggered, else None)."""

    strategy: str
    image_every: int | None = None
    sigma: float | None = None

    @property
    def family(self) -> str:
        if self.strategy in ("ibvs", "periodic"):
            return "periodic"
        return "event-triggered" if self.strategy in ("threshold", "self-triggered") else "paper"

    @property
    def label(self) -> str:
        if self.image_every is not None:
            return f"periodic m={self.image_every}"
        return self.strategy if self.sigma is None else f"{self.strategy} σ={self.sigma:g}"

    def scenario(self, sc):
        changes = {}
        if self.image_every is not None:
            changes["image_every"] = self.image_every
        if self.sigma is not None:
            changes["sigma"] = self.sigma
        return sc.replace(**changes) if changes else sc


def summarise(cfg: Config, metrics: dict, valid: np.ndarray, sc) -> dict:
    """One row of :data:`COLUMNS` (but ``max_delay_s``) from a batch's columns (``metrics``,
    ``valid``: those of a :class:`~ebvs_hybrid.engines.sampled.batch.BatchResult`)."""
    m, ok = metrics, valid
    conv = m["converged"][ok]
    n, k = int(ok.sum()), int(conv.sum())
    lo, hi = wilson_interval(k, n)
    frames, images, cross = (m[key][ok].astype(float) for key in ("frames", "images_processed", "n_crossings"))
    W, H = sc.camera.width, sc.camera.height
    load = frame_camera_bytes(cfg.strategy, frames, images, cross, float(W * H))
    with np.errstate(invalid="ignore"):
        return {
            "strategy": cfg.strategy,
            "image_every": "" if cfg.image_every is None else cfg.image_every,
            "sigma": "" if cfg.sigma is None else cfg.sigma,
            "label": cfg.label,
            "family": cfg.family,
            "runs": n,
            "images_processed": float(np.mean(images)) if n else math.nan,
            "frames": float(np.mean(frames)) if n else math.nan,
            "success_rate": k / n if n else math.nan,
            "success_lo": lo,
            "success_hi": hi,
            "t_converge_s": float(np.mean(m["t_final"][ok][conv])) if k else math.nan,
            "final_error_px": float(np.median(m["final_error_px"][ok])) if n else math.nan,
            "min_border_margin_px": float(np.nanmin(m["min_border_margin_px"][ok])) if n else math.nan,
            "frame_camera_mb": float(np.mean(load)) / 1e6 if n else math.nan,
        }


def starts(sc, n: int, seed: int) -> np.ndarray:
    """The ``(n, 7)`` starts of a comparison: ``q0 + radians(dq_i)``, ``dq_i`` the sweep's draws
    (:func:`~ebvs_hybrid.scenario.perturbation.draw_perturbations`, not redrawn: a start the
    scenario rejects is left out of every row)."""
    from ebvs_hybrid.scenario.perturbation import draw_perturbations

    return sc.q0[None, :] + np.radians(draw_perturbations(sc, n, seed))


def _passes(metrics: dict, valid: np.ndarray, quorum: float) -> bool:
    n = int(valid.sum())
    return n > 0 and int(metrics["converged"][valid].sum()) >= quorum * n


def max_delays(cfgs, sc, q0s, base, delays, executor, quorum: float = QUORUM, progress=None) -> list[float]:
    """Per configuration, the largest of ``delays`` such that at it and at every listed delay
    below it at least ``quorum`` of the configuration's valid starts converge
    (``timing.delay_s``, sampled engine; NaN: not even at the first). ``base``: each
    configuration's ``(metrics, valid)`` at the scenario's own delay, reused there. The levels
    run in ascending order, each level's runs of every configuration still passing at once on
    ``executor``; a configuration stops at its first failing level. ``progress(label)`` is
    called before each level that runs."""
    from ebvs_hybrid.analysis.compare_tasks import run_jobs

    best = [math.nan] * len(cfgs)
    alive = [i for i in range(len(cfgs)) if base[i][1].any()]
    for d in sorted(float(x) for x in delays):
        if d == sc.delay_s:
            results = [base[i] for i in alive]
        else:
            if progress is not None:
                progress(f"delay {d:g} s: {len(alive)} configuration(s) x {len(q0s)} start(s)")
            jobs = [(cfgs[i].scenario(sc).replace(delay_s=d), cfgs[i].strategy, q0s[base[i][1]]) for i in alive]
            results = run_jobs(executor, jobs)
        alive = [i for i, (m, v) in zip(alive, results) if _passes(m, v, quorum)]
        for i in alive:
            best[i] = d
        if not alive:
            break
    return best


def compare(
    scenario,
    n: int,
    seed: int = 0,
    sigmas=(0.2, 0.5, 0.8),
    self_sigmas=(0.5, 0.9),
    paper=PAPER,
    progress=None,
    delays=DELAYS,
    executor=None,
    quorum: float = QUORUM,
) -> list[dict]:
    """The rows of the comparison (module docstring), event-based first, then ``ibvs`` and the
    periodic ladder. ``progress(label)``, when given, is called before each configuration
    and each delay level; ``delays``: the delay sweep of the ``max_delay_s`` column (empty:
    NaN), ``quorum`` its share of converged starts. Every run goes through ``executor``
    (default ``LocalExecutor(1)``, in-process; :mod:`~ebvs_hybrid.analysis.compare_tasks`):
    the rows are the same for any executor."""
    from ebvs_hybrid.analysis.compare_tasks import run_jobs
    from ebvs_hybrid.analysis.executors import LocalExecutor
    from ebvs_hybrid.scenario.definition import load_scenario

    sc = load_scenario(scenario)
    for s in tuple(sigmas) + tuple(self_sigmas):
        if not (isinstance(s, (int, float)) and 0 <= s < 1):
            raise ModelError("--sigmas", s, "numbers in [0, 1)")
    if isinstance(quorum, bool) or not isinstance(quorum, (int, float)) or not 0 < quorum <= 1:
        raise ModelError("quorum", quorum, "a share in (0, 1]")
    ex = LocalExecutor(1) if executor is None else executor
    q0s = starts(sc, n, seed)
    cfgs = [Config(p) for p in paper]
    cfgs += [Config("threshold", sigma=float(s)) for s in sigmas]
    cfgs += [Config("self-triggered", sigma=float(s)) for s in self_sigmas]
    cfgs.append(Config("ibvs"))
    say = progress if progress is not None else (lambda label: None)

    def run(group):
        for c in group:
            say(c.label)
        return run_jobs(ex, [(c.scenario(sc), c.strategy, q0s) for c in group])

    base = run(cfgs)
    rows = [summarise(c, m, v, sc) for c, (m, v) in zip(cfgs, base)]
    floor = min((r["images_processed"] for r in rows[:-1] if math.isfinite(r["images_processed"])), default=0.0)
    for m in PERIODS:
        cfgs.append(Config("periodic", image_every=m))
        base += run(cfgs[-1:])
        metrics, valid = base[-1]
        rows.append(summarise(cfgs[-1], metrics, valid, sc))
        if not rows[-1]["images_processed"] > floor:  # the ladder is below every event-based strategy
            break
    limits = max_delays(cfgs, sc, q0s, base, delays, ex, quorum, say)
    return [{**r, "max_delay_s": lim} for r, lim in zip(rows, limits)]


def verdicts(rows: list[dict]) -> list[dict]:
    """For each event-based row: the periodic row at the same budget and the verdict (module docstring)."""
    periodic = [r for r in rows if r["family"] == "periodic" and math.isfinite(r["images_processed"])]
    out = []
    for r in rows:
        if r["family"] == "periodic":
            continue
        under = [p for p in periodic if p["images_processed"] <= r["images_processed"]]
        if not under:
            out.append({"label": r["label"], "periodic": None, "verdict": "unbracketed"})
            continue
        p = max(under, key=lambda p: p["images_processed"])
        t_r = r["t_converge_s"] if math.isfinite(r["t_converge_s"]) else math.inf
        t_p = p["t_converge_s"] if math.isfinite(p["t_converge_s"]) else math.inf
        better = (r["success_rate"] >= p["success_rate"], t_r <= t_p)
        worse = (p["success_rate"] >= r["success_rate"], t_p <= t_r)
        verdict = (
            "ties" if all(better) and all(worse) else "beats" if all(better) else "loses" if all(worse) else "mixed"
        )
        out.append({"label": r["label"], "periodic": p["label"], "verdict": verdict, "row": r, "against": p})
    return out


def csv_text(rows: list[dict]) -> str:
    """The rows as CSV with the header :data:`COLUMNS`."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: r[k] for k in COLUMNS})
    return buf.getvalue()


def write_csv(rows: list[dict], path) -> None:
    """``csv_text(rows)`` written atomically (:func:`ebvs_hybrid.files.write_atomic`)."""
    from ebvs_hybrid.files import write_atomic

    write_atomic(path, csv_text(rows))
