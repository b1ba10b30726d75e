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
:class:`DaskExecutor` (a ``dask.distributed`` scheduler) both yield results *as they
complete*. A task is a chunk of consecutive runs with every strategy
(:mod:`ebvs_hybrid.analysis.sweep_stream`); the file holds the rows sorted by (run, position of
the strategy in ``strategies``), each chunk written as soon as the chunks before it are, so
one seed gives the same file, byte for byte, whatever executed it, and the sweep holds a few
chunks in memory, whatever ``n`` (:func:`sweep_to_file`; :func:`sweep` then reads the file
back for its return value).

Output: CSV (floats written with ``repr``, so they read back bit-identical; NaN as ``nan``,
empty counts as an empty field) or Parquet when the file name ends in ``.parquet``.
:func:`read_results` reads either back into the same typed rows.

Nothing is lost or mixed when a sweep is killed. The rows of each finished chunk are appended
to a CSV *journal* ``<name>.partial.csv`` beside the output at once; its first line is
the sweep's fingerprint (:func:`ebvs_hybrid.analysis.journal.fingerprint`: the scenario as
simulated, engine, backend, seed, n, scale, strategies, specs, version). The sorted rows are
written to a temporary file beside the output as they come; when the sweep finishes it
replaces the output atomically (fsync, then :func:`os.replace`: a finished file is replaced
only by a complete one), ``<name>.sweep.json``
records their fingerprint and the journal is removed. A sweep holds ``<name>.lock``
(:class:`~ebvs_hybrid.analysis.journal.OutputLock`) from start to end: one writer per output.
``sweep(..., resume=True)`` (``ebvs sweep ... --resume``) reads the journal (or a finished
file), refuses another fingerprint naming what differs, drops a last line cut short by the
kill, checks every row against this sweep (a (run, strategy) of it, once, with its run's
perturbation) and runs only the missing pairs: the final file equals an uninterrupted
sweep's. The journal is read in one streaming pass that keeps a flag per pair and each
chunk's byte ranges; a chunk's journalled rows are read again when the file reaches it
(:mod:`ebvs_hybrid.analysis.sweep_resume`), so a resume holds no more rows than a fresh
sweep, however many were journalled. A row delivered twice (a retried Dask task) is kept once. Without ``resume`` a
sweep refuses to start over an unfinished sweep's journal.

Work is bounded up front: a sweep whose per-run bookkeeping (a resumed sweep's done flags,
:data:`SWEEP_BYTES_PER_RUN`; the starts are drawn and the rows written chunk by chunk) would
not fit in half the available memory (:func:`check_sweep_size`) or whose runs could not finish
(:func:`ebvs_hybrid.engines.work.check_work`) is refused before any run.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from ebvs_hybrid.analysis.executors import DaskExecutor, LocalExecutor
from ebvs_hybrid.analysis.journal import Journal, OutputLock, fingerprint, finish, journal_path
from ebvs_hybrid.analysis.sweep_files import (
    SUFFIXES,
    check_out,
    need_parquet,
    read_results,
    write_results,
)
from ebvs_hybrid.analysis.sweep_resume import Resumed, scan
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
from ebvs_hybrid.analysis.sweep_stream import ChunkWriter, Tally, chunk_size, chunk_tasks, run_chunk
from ebvs_hybrid.engines import Engine
from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.hybrid.automaton import Strategy
from ebvs_hybrid.scenario.perturbation import check_scale, draw_perturbations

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
    "sweep_to_file",
    "write_results",
]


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


SWEEP_BYTES_PER_RUN = 16  # a resumed sweep's done flags (a byte per pair, rounded up); nothing else grows with n


def check_sweep_size(n, n_strategies: int = 1, field: str = "n") -> None:
    """Refuse up front a sweep whose per-run bookkeeping (:data:`SWEEP_BYTES_PER_RUN`; the
    starts are drawn and the rows streamed chunk by chunk, never all held) would not fit in
    half the available memory: ~3·10⁷ runs a GiB available."""
    from ebvs_hybrid.engines.work import available_bytes

    avail = available_bytes()
    if avail is None or isinstance(n, bool) or not isinstance(n, (int, np.integer)):
        return
    most = max(1, avail // 2 // SWEEP_BYTES_PER_RUN)
    if n > most:
        raise ModelError(
            field, int(n), f"at most {most} runs ({avail / 2**30:.1f} GiB available; split the sweep by seed)"
        )


def _plan(scenario, n, seed, strategies, engine, out_path, scale, backend, specs):
    """Everything a sweep checks before any work: the scenario, the strategies, the output
    path and the fingerprint (the starts are drawn chunk by chunk where they run)."""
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
    check_sweep_size(n)
    from ebvs_hybrid.engines.work import check_work

    check_work(sc, engine, batch=True)
    check_scale(scale)
    _check_backend(sc, strategies, engine, backend)
    fp = fingerprint(
        sc, engine=engine, backend=backend, seed=seed, n=n, scale=scale, strategies=strategies, specs=bool(specs)
    )
    return sc, strategies, out, fp


def _stream(executor, tasks, resumed: Resumed, names, journal, writer, bar, tally) -> None:
    """Run ``tasks`` (one a chunk), journal each chunk's rows as it finishes and hand the
    chunks to ``writer`` (which writes them in order). Of a resumed sweep, a chunk wholly in
    the journal is read back from it when the file reaches it, one begun before the kill
    when its task finishes (:class:`~ebvs_hybrid.analysis.sweep_resume.Resumed`): no more
    rows are held than a fresh sweep holds."""
    order = {s: k for k, s in enumerate(names)}

    def sort(rows):
        return sorted(rows, key=lambda r: (r["run"], order[r["strategy"]]))

    def journalled():  # the chunks wholly in the journal whose turn it is
        while writer.next < writer.n_chunks and resumed.whole(writer.next):
            c = writer.next
            rows = sort(resumed.rows(c))
            tally.add(rows)
            tally.redraws += int(resumed.redraws[c])
            writer.add(c, rows)

    journalled()
    received = bytearray(writer.n_chunks)  # one byte a chunk: the memory does not grow with the rows
    ahead = 4 * getattr(executor, "slots", 2)
    for chunk in executor.imap_unordered(run_chunk, tasks, ahead=ahead):
        c = chunk.c
        if received[c]:  # delivered twice (a retried task): keep the first
            continue
        received[c] = 1
        journal.append_text(chunk.text)
        tally.merge(chunk.tally)
        bar.update(chunk.n_rows)
        if resumed.journalled(c):  # a chunk begun before the kill: merged with its journalled rows
            old = resumed.rows(c)
            tally.add(old)
            writer.add(c, sort(old + chunk.rows()))
        else:
            writer.add_encoded(c, chunk.table if writer.parquet else chunk.text)
        journalled()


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
    sweep_to_file(scenario, n, seed, strategies, out_path, executor, scale, progress, engine, resume, backend, specs)
    return read_results(out_path)


def sweep_to_file(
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
) -> Tally:
    """:func:`sweep` without reading the rows back: they are streamed to ``out_path`` and a
    :class:`~ebvs_hybrid.analysis.sweep_stream.Tally` of them is returned (what ``ebvs
    sweep`` prints). The memory it holds does not grow with the rows."""
    from ebvs_hybrid.progress import bar as progress_bar

    sc, names, out, fp = _plan(scenario, n, seed, strategies, engine, out_path, scale, backend, specs)
    key, eng = scenario_key(scenario), Engine(engine).value
    size = chunk_size(n, eng)
    if executor is None:
        executor = LocalExecutor()
    progress = progress is not False
    tally = Tally(names)
    with OutputLock(out):
        journal = journal_path(out)
        if not resume and (journal.exists() or journal.is_symlink()):
            raise ModelError(
                "out",
                str(out),
                f"an output without an unfinished sweep ({journal.name} holds one: resume it or delete it)",
            )
        resumed = scan(out, fp, sc, n, names, size, seed, scale) if resume else Resumed.nothing(journal, n, size)
        # Each task carries the scenario's fingerprint: a worker refuses the file if it was edited since.
        parquet = out.suffix.lower() == ".parquet"
        tasks = chunk_tasks(
            key, n, names, eng, backend, bool(specs), fp["scenario"], seed, scale, resumed.done, parquet
        )
        n_chunks = -(-n // size)
        bar_args = dict(total=n * len(names), initial=resumed.n_rows, desc=f"sweep {sc.name}", unit="run")
        with (
            Journal(journal, fp, append=resume) as j,
            ChunkWriter(out, n_chunks, n) as writer,
            progress_bar(show=progress, **bar_args) as bar,
        ):
            _stream(executor, tasks, resumed, names, j, writer, bar, tally)
            writer.commit()
        finish(out, fp)
    return tally
