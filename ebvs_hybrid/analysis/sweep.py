"""Monte Carlo sweeps: many perturbed starts × strategies, run locally or on a dask cluster.

The perturbation
----------------
Run ``i`` of a sweep with seed ``S`` starts from ::

    q0_i = q0 + radians(dq_i),    dq_i ~ N(0, (scale · joint_sigma_deg)² · I_7)   [deg]

drawn from ``np.random.default_rng(np.random.SeedSequence(S).spawn(n)[i])``. A child of
``SeedSequence.spawn`` is identified by ``(S, i)`` alone, so run ``i``'s draw does not depend
on ``n``, on the executor nor on the process that runs it: the first 20 runs of a 1000-run
sweep are the 20 runs of a 20-run sweep with the same seed. A draw the scenario would reject
is redrawn (:func:`~ebvs_hybrid.scenario.perturbation.draw_valid_perturbations`: at most 20
draws, attempt ``a`` from ``SeedSequence(S, spawn_key=(i, a))``, so still from ``(S, i)`` alone).

The rows
--------
One row per (run, strategy), with exactly the columns of :data:`COLUMNS`:

``run, strategy, converged, outcome, n_events, off_intervals, images_processed, t_converge,
final_error_px, min_border_margin_px, min_inter_event_time, dq1_deg … dq7_deg, dq_norm_deg,
robustness_visible, robustness_converges, robustness_off_bounded, robustness_in_front,
invalid_reason``

The ``robustness_<name>`` columns are the STL robustness of the built-in specs
(:mod:`ebvs_hybrid.analysis.specs`) on the run's arc; the batch path replays each valid run on the
single-run sampled engine for them (the batch keeps no arcs), one extra run per row. A file
written before these columns existed reads back with them NaN.

``t_converge`` is the run's final time when it converged, NaN otherwise;
``min_inter_event_time`` is NaN when the run had fewer than two events.

A drawn start that the scenario rejects (a joint outside its limits, the target behind the
camera or not wholly in the image: :meth:`Scenario.replace` raises
:class:`~ebvs_hybrid.errors.ModelError`) is still a row, for every strategy, with outcome
``"invalid_start"`` (:data:`INVALID_START`), ``invalid_reason`` saying why (e.g. ``joint 2 at
97.3° beyond [-91, 91]°``; empty in valid rows), ``converged = False``, the counts
(``n_events``, ``off_intervals``, ``images_processed``) empty (None / null) and the float
metrics NaN; its perturbation columns are filled in. Nothing was simulated for it, so the
report leaves such rows out of the success rates and counts them separately. Any other error
raised by a simulation is a bug and propagates (it stops the sweep).

Executors
---------
:class:`LocalExecutor` (a process pool, or in-process with ``workers=1``) and
:class:`DaskExecutor` (a ``dask.distributed`` scheduler) both yield rows *as they complete*;
:func:`sweep` sorts them by (run, position of the strategy in ``strategies``) before writing,
so one seed gives the same file whatever executed it.

Output: CSV (floats written with ``repr``, so they read back bit-identical; NaN as ``nan``,
empty counts as an empty field) or Parquet when the file name ends in ``.parquet``.
:func:`read_results` reads either back into the same typed rows.

Nothing is lost or mixed when a sweep is killed. Each finished row is appended to a CSV
*journal* ``<name>.partial.csv`` beside the output and flushed at once; its first line is
the sweep's fingerprint (:func:`ebvs_hybrid.analysis.journal.fingerprint`: the scenario as
simulated, engine, backend, seed, n, scale, strategies, specs, version). When the sweep
finishes, the sorted rows replace the output atomically (temporary file, fsync, then
:func:`os.replace`: a finished file is replaced only by a complete one), ``<name>.sweep.json``
records their fingerprint and the journal is removed. A sweep holds ``<name>.lock``
(:class:`~ebvs_hybrid.analysis.journal.OutputLock`) from start to end: one writer per output.
``sweep(..., resume=True)`` (``ebvs sweep ... --resume``) reads the journal (or a finished
file), refuses another fingerprint naming what differs, drops a last line cut short by the
kill, checks every row against this sweep (a (run, strategy) of it, once, with its run's
perturbation) and runs only the missing pairs: the final file equals an uninterrupted
sweep's. A row delivered twice (a retried Dask task) is kept once. Without ``resume`` a
sweep refuses to start over an unfinished sweep's journal.

Work is bounded up front: a sweep whose rows would not fit in half the available memory
(:func:`check_sweep_size`) or whose runs could not finish
(:func:`ebvs_hybrid.engines.work.check_work`) is refused before any run.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from ebvs_hybrid.analysis.executors import DaskExecutor, LocalExecutor
from ebvs_hybrid.analysis.journal import Journal, OutputLock, fingerprint, finish, journal_path, resume_rows
from ebvs_hybrid.analysis.sweep_files import (
    SUFFIXES,
    check_out,
    need_parquet,
    read_results,
    write_results,
)
from ebvs_hybrid.analysis.sweep_rows import (
    COLUMNS,
    DQ_COLUMNS,
    INVALID_START,
    N_JOINTS,
    run_batch_rows,
    run_one,
    scenario_key,
)
from ebvs_hybrid.analysis.sweep_rows import cached_scenario as _cached_scenario
from ebvs_hybrid.engines import Engine
from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.hybrid.automaton import Strategy
from ebvs_hybrid.scenario.perturbation import draw_perturbations, draw_valid_perturbations

__all__ = [
    "COLUMNS",
    "DQ_COLUMNS",
    "INVALID_START",
    "SUFFIXES",
    "DaskExecutor",
    "LocalExecutor",
    "check_out",
    "check_sweep_size",
    "draw_perturbations",
    "journal_path",
    "need_parquet",
    "parse_strategies",
    "read_results",
    "run_batch_rows",
    "run_one",
    "scenario_key",
    "sweep",
    "write_results",
]


# --------------------------------------------------------------------------- tasks
def _run_task(task: tuple) -> dict:
    return run_one(*task)


# A sweep of at least BATCH_MIN (run, strategy) pairs runs them in batch tasks of at most
# BATCH_CHUNK runs (sampled engine) or CONTINUOUS_CHUNK runs (continuous engine), each
# giving the same rows, bit for bit, as run_one; each batch's rows reach the journal when
# the batch ends. Smaller sweeps run pair by pair.
BATCH_MIN = 64
BATCH_CHUNK = 2048
CONTINUOUS_CHUNK = 32  # ~0.3 s of work a task: the pool's workers stay busy to the end


def _run_batch_task(task: tuple) -> list[dict]:
    return run_batch_rows(*task)


def _batch_tasks(todo: list) -> list[tuple]:
    """Group ``run_one`` tasks ``(key, run, q0, strategy, engine, backend, specs, expect)`` into batch
    tasks ``(key, runs, q0s, strategy, engine, backend, specs, expect)`` of at most :data:`BATCH_CHUNK`
    (sampled) or :data:`CONTINUOUS_CHUNK` (continuous) runs per strategy."""
    by_strategy: dict = {}
    for key, run, q0, strategy, *rest in todo:
        by_strategy.setdefault((key, strategy, *rest), []).append((run, q0))
    out = []
    for (key, strategy, engine, *rest), items in by_strategy.items():
        size = CONTINUOUS_CHUNK if engine == Engine.CONTINUOUS.value else BATCH_CHUNK
        for a in range(0, len(items), size):
            chunk = items[a : a + size]
            out.append((key, [r for r, _ in chunk], [q for _, q in chunk], strategy, engine, *rest))
    return out


# ----------------------------------------------------------------------------- sweep
def parse_strategies(strategies) -> list[str]:
    """``"ibvs,hold"`` or a sequence of names → a list of distinct strategy values."""
    if isinstance(strategies, str):
        strategies = [s.strip() for s in strategies.split(",")]
    allowed = "a comma-separated list of " + ", ".join(s.value for s in Strategy)
    out = []
    for s in strategies:
        try:
            v = Strategy(getattr(s, "value", s)).value
        except ValueError:
            raise ModelError("strategies", s, allowed) from None
        if v in out:
            raise ModelError("strategies", s, allowed + " (each once)")
        out.append(v)
    if not out:
        raise ModelError("strategies", strategies, allowed)
    return out


def _check_backend(sc, strategies, engine: str, backend: str):
    """A :class:`ModelError` before any work when ``backend`` is not the engine's or does
    not cover a strategy on this scenario (the starts do not change what it covers)."""
    from ebvs_hybrid.hybrid.automaton import Automaton

    if backend == "auto":
        return
    if engine == Engine.CONTINUOUS.value:
        from ebvs_hybrid.engines.continuous.backends import select_model

        for s in strategies:
            select_model(backend, Automaton(sc, s))
    else:
        from ebvs_hybrid.engines.sampled.backends import select_backend

        for s in strategies:
            select_backend(backend, sc, Strategy(s))


SWEEP_BYTES_PER_ROW = 3072  # a row, its task and its journal key in memory (measured ~1.6 kB, rounded up)


def check_sweep_size(n, n_strategies: int, field: str = "n") -> None:
    """Refuse up front a sweep whose rows (all held, sorted at the end) would not fit in half
    the available memory."""
    from ebvs_hybrid.engines.work import available_bytes

    avail = available_bytes()
    if avail is None or isinstance(n, bool) or not isinstance(n, (int, np.integer)):
        return
    most = max(1, avail // 2 // (SWEEP_BYTES_PER_ROW * max(1, n_strategies)))
    if n > most:
        raise ModelError(
            field,
            int(n),
            f"at most {most} runs with {n_strategies} strategies ({avail / 2**30:.1f} GiB available; "
            "split the sweep by seed)",
        )


def _plan(scenario, n, seed, strategies, engine, out_path, scale, backend, specs):
    """Everything a sweep checks before any work: the scenario's key, the scenario, the
    strategies, the engine, the output path, the starts (radians) and the tasks."""
    key = scenario_key(scenario)
    sc = _cached_scenario(key)
    strategies = parse_strategies(strategies)
    try:
        engine = Engine(engine).value
    except ValueError:
        raise ModelError("engine", engine, "one of " + ", ".join(e.value for e in Engine)) from None
    out = check_out(out_path)
    if sc.q0.shape[0] != N_JOINTS:
        raise ModelError("scenario", sc.name, f"a robot with {N_JOINTS} joints (the sweep's dq columns)")
    check_sweep_size(n, len(strategies))
    from ebvs_hybrid.engines.work import check_work

    check_work(sc, engine, batch=True)
    draws = draw_valid_perturbations(key, n, seed, scale)  # invalid starts redrawn, run i from (seed, i) alone
    q0s = sc.q0[None, :] + np.radians(draws.dq)
    _check_backend(sc, strategies, engine, backend)
    fp = fingerprint(
        sc, engine=engine, backend=backend, seed=seed, n=n, scale=scale, strategies=strategies, specs=bool(specs)
    )
    # Each task carries the scenario's fingerprint: a worker refuses the file if it was edited since.
    expect = fp["scenario"]
    tasks = [
        (key, i, q0s[i].tolist(), s, engine, backend, bool(specs), expect) for i in range(len(q0s)) for s in strategies
    ]
    return sc, strategies, out, q0s, tasks, fp


def _collect(executor, todo, journal, have, rows, bar):
    """Run ``todo`` on ``executor``, appending each new row to the journal and ``rows``."""
    # Chunks of runs per task (run_batch_rows: the same rows).
    batched = len(todo) >= BATCH_MIN
    work, fn = (_batch_tasks(todo), _run_batch_task) if batched else (todo, _run_task)
    for result in executor.imap_unordered(fn, work):
        for row in result if batched else (result,):
            k = (row["run"], row["strategy"])
            if k in have:  # delivered twice (a retried task): keep the first
                continue
            journal.append(row)
            have.add(k)
            rows.append(row)
            bar.update(1)


def _run_rest(executor, tasks, done, fp, journal, resume, progress, name) -> list[dict]:
    """Run the tasks whose rows are not in ``done``, journalling each row; all the rows."""
    from ebvs_hybrid.progress import bar as progress_bar

    have = {(r["run"], r["strategy"]) for r in done}
    todo = [t for t in tasks if (t[1], t[3]) not in have]
    rows = list(done)
    bar_args = dict(total=len(tasks), initial=len(done), desc=f"sweep {name}", unit="run", show=progress)
    with Journal(journal, fp, append=resume) as j, progress_bar(**bar_args) as bar:
        _collect(executor, todo, j, have, rows, bar)
    return rows


def sweep(
    scenario,
    n: int,
    seed: int,
    strategies: Iterable[str] | str,
    out_path,
    executor=None,
    scale: float = 1.0,
    progress: bool | None = None,
    engine: str = "sampled",
    resume: bool = False,
    backend: str = "auto",
    specs: bool = False,
) -> list[dict]:
    """Run ``n`` perturbed starts of ``scenario`` (a built-in name or a TOML path) with each
    strategy on ``executor`` (default ``LocalExecutor()``), write the rows to ``out_path``
    (``.csv`` or ``.parquet``) and return them, sorted by (run, strategy order).

    Each finished row is appended to the journal at once and flushed (see
    :func:`journal_path`), so a killed sweep loses no finished run; at the end the sorted
    file replaces it atomically. ``resume=True`` continues a killed sweep: the rows already
    in the journal (or in a finished file) are checked against this sweep and kept, only the
    missing (run, strategy) pairs run. Without ``resume`` an existing file is replaced.

    ``progress``: on stderr (:func:`ebvs_hybrid.progress.bar`: a bar on a terminal, else a
    line every few seconds) unless ``False``. ``backend``: the engine's (:func:`ebvs_hybrid.simulate`);
    the backends give the same rows (to the last bits of the floats). ``specs``: fill the
    ``robustness_<name>`` columns by monitoring every valid run's arc with rtamt (on the
    sampled engine each run is replayed alone, tens of times a batch run's cost); otherwise
    they are empty (NaN).

    >>> rows = sweep("paper-5.2", 2, 0, "hold", "out/s.csv", LocalExecutor(1))  # doctest: +SKIP
    """
    sc, names, out, q0s, tasks, fp = _plan(scenario, n, seed, strategies, engine, out_path, scale, backend, specs)
    if executor is None:
        executor = LocalExecutor()
    progress = progress is not False
    with OutputLock(out):
        journal = journal_path(out)
        if not resume and (journal.exists() or journal.is_symlink()):
            raise ModelError(
                "out",
                str(out),
                f"an output without an unfinished sweep ({journal.name} holds one: resume it or delete it)",
            )
        done = resume_rows(out, fp, sc, q0s, names) if resume else []
        rows = _run_rest(executor, tasks, done, fp, journal, resume, progress, sc.name)
        order = {s: k for k, s in enumerate(names)}
        rows.sort(key=lambda r: (r["run"], order[r["strategy"]]))
        finish(out, rows, fp)
    return rows
