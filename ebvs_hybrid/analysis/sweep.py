"""Monte Carlo sweeps: many perturbed starts × strategies, run locally or on a dask cluster.

The perturbation
----------------
Run ``i`` of a sweep with seed ``S`` starts from ::

    q0_i = q0 + radians(dq_i),    dq_i ~ N(0, (scale · joint_sigma_deg)² · I_7)   [deg]

drawn from ``np.random.default_rng(np.random.SeedSequence(S).spawn(n)[i])``. A child of
``SeedSequence.spawn`` is identified by ``(S, i)`` alone, so run ``i``'s draw does not depend
on ``n``, on the executor nor on the process that runs it: the first 20 runs of a 1000-run
sweep are the 20 runs of a 20-run sweep with the same seed. A draw the scenario would reject
is redrawn (:func:`~ebvs_hybrid.analysis.perturbation.draw_valid_perturbations`: at most 20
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

Nothing is lost when a sweep is killed. Each finished row is appended to a CSV *journal*
and flushed at once: for a ``.csv`` output the journal is the output file itself (always
readable: the header, then whole rows in completion order), for a ``.parquet`` output the
sidecar ``<name>.parquet.partial.csv`` (a Parquet file is unreadable until its footer is
written, so it is written whole at the end). When the sweep finishes, the sorted rows
replace the file atomically (temporary file, then :func:`os.replace`) and the sidecar is
removed. ``sweep(..., resume=True)`` (``ebvs sweep ... --resume``) reads the journal (or a
finished file), drops a last line cut short by the kill, checks every row against this
sweep (a (run, strategy) of it, once, with its run's perturbation; otherwise it refuses)
and runs only the missing pairs: the final file equals an uninterrupted sweep's. A row
delivered twice (a retried Dask task) is kept once. The rows do not record the engine:
resume with the same ``--engine``.
"""

from __future__ import annotations

import csv
import functools
import io
import math
import os
import re
import sys
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path

import numpy as np

from ebvs_hybrid.analysis.perturbation import draw_perturbations, draw_valid_perturbations, invalid_reason
from ebvs_hybrid.analysis.specs import ROBUSTNESS_COLUMNS
from ebvs_hybrid.engines import Engine
from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.files import atomic_path
from ebvs_hybrid.hybrid.automaton import Strategy

__all__ = [
    "COLUMNS",
    "INVALID_START",
    "SUFFIXES",
    "draw_perturbations",
    "run_one",
    "run_batch_rows",
    "LocalExecutor",
    "DaskExecutor",
    "sweep",
    "read_results",
    "write_results",
    "parse_strategies",
    "journal_path",
]

INVALID_START = "invalid_start"
N_JOINTS = 7
DQ_COLUMNS = [f"dq{i + 1}_deg" for i in range(N_JOINTS)]
INT_COLUMNS = ["run", "n_events", "off_intervals", "images_processed"]
BOOL_COLUMNS = ["converged"]
STR_COLUMNS = ["strategy", "outcome", "invalid_reason"]
FLOAT_COLUMNS = [
    "t_converge",
    "final_error_px",
    "min_border_margin_px",
    "min_inter_event_time",
    *DQ_COLUMNS,
    "dq_norm_deg",
    *ROBUSTNESS_COLUMNS,
]
COLUMNS = [
    "run",
    "strategy",
    "converged",
    "outcome",
    "n_events",
    "off_intervals",
    "images_processed",
    "t_converge",
    "final_error_px",
    "min_border_margin_px",
    "min_inter_event_time",
    *DQ_COLUMNS,
    "dq_norm_deg",
    *ROBUSTNESS_COLUMNS,
    "invalid_reason",  # why the scenario rejected the start (invalid_start rows), else empty
]
OPTIONAL_COLUMNS = {*ROBUSTNESS_COLUMNS, "invalid_reason"}  # NaN when a file has not got them
SUFFIXES = (".csv", ".parquet")


# ------------------------------------------------------------------------- one run
@functools.lru_cache(maxsize=16)
def _cached_scenario(key: str):
    from ebvs_hybrid.scenario.definition import load_scenario

    return load_scenario(key)


def _scenario_key(scenario) -> str:
    """A picklable name for a scenario: a built-in name as is, a file as an absolute path
    (so a worker in another directory finds it)."""
    from ebvs_hybrid.scenario.definition import Scenario, scenario_names

    if isinstance(scenario, Scenario):
        raise ModelError("scenario", scenario.name, "a built-in scenario name or a .toml path (workers reload it)")
    text = str(scenario)
    if text in scenario_names():
        return text
    return str(Path(text).resolve())


def _nan(x) -> float:
    return float("nan") if x is None else float(x)


def run_one(
    scenario, run: int, q0, strategy: str, engine: str = "sampled", backend: str = "auto", specs: bool = False
) -> dict:
    """Simulate one perturbed start and return its row (:data:`COLUMNS`).

    ``scenario`` is a built-in name or a TOML path (loaded once per process and cached);
    ``q0`` the start in radians. A start the scenario rejects gives an ``invalid_start`` row.
    """
    from ebvs_hybrid.analysis.specs import robustness_columns
    from ebvs_hybrid.engines.api import simulate

    sc = _cached_scenario(str(scenario))
    q0 = np.asarray(q0, dtype=float)
    dq = np.degrees(q0 - sc.q0)
    row = {"run": int(run), "strategy": str(Strategy(strategy).value)}
    try:
        sc_run = sc.replace(q0=q0)
    except ModelError as exc:
        row.update(
            invalid_reason=invalid_reason(sc, q0) or str(exc),
            converged=False,
            outcome=INVALID_START,
            n_events=None,
            off_intervals=None,
            images_processed=None,
            t_converge=math.nan,
            final_error_px=math.nan,
            min_border_margin_px=math.nan,
            min_inter_event_time=math.nan,
        )
        row.update(dict.fromkeys(ROBUSTNESS_COLUMNS, math.nan))
    else:
        res = simulate(sc_run, strategy=strategy, engine=engine, backend=backend)
        # specs: monitor the built-in specifications (the robustness_<name> columns; NaN otherwise)
        row.update(robustness_columns(res, sc_run) if specs else dict.fromkeys(ROBUSTNESS_COLUMNS, math.nan))
        m = res.metrics
        converged = bool(m["converged"])
        row.update(
            invalid_reason="",
            converged=converged,
            outcome=str(getattr(m["outcome"], "value", m["outcome"])),
            n_events=int(m["n_events"]),
            off_intervals=int(m["off_intervals"]),
            images_processed=int(m["images_processed"]),
            t_converge=float(m["t_final"]) if converged else math.nan,
            final_error_px=_nan(m["final_error_px"]),
            min_border_margin_px=_nan(m["min_border_margin_px"]),
            min_inter_event_time=_nan(m["min_inter_event_time"]),
        )
    for name, v in zip(DQ_COLUMNS, dq):
        row[name] = float(v)
    row["dq_norm_deg"] = float(np.linalg.norm(dq))
    return {k: row[k] for k in COLUMNS}


def _run_task(task: tuple) -> dict:
    return run_one(*task)


# A sweep of at least BATCH_MIN (run, strategy) pairs runs them in batch tasks of at most
# BATCH_CHUNK runs (sampled engine) or CONTINUOUS_CHUNK runs (continuous engine), each
# giving the same rows, bit for bit, as run_one; each batch's rows reach the journal when
# the batch ends. Smaller sweeps run pair by pair.
BATCH_MIN = 64
BATCH_CHUNK = 2048
CONTINUOUS_CHUNK = 32  # ~0.3 s of work a task: the pool's workers stay busy to the end


def run_batch_rows(
    scenario, runs, q0s, strategy: str, engine: str = "sampled", backend: str = "auto", specs: bool = False
) -> list[dict]:
    """The rows :func:`run_one` gives for ``runs`` (their starts ``q0s``, radians): on the
    sampled engine computed together by :func:`ebvs_hybrid.simulate_batch` (the same
    numbers, bit for bit, as the single runs); on the continuous engine one after the other
    in this process (the scenario, the compiled kernel and the goal pose are built once per
    process: a run's set-up is its own model and automaton)."""
    if engine == Engine.CONTINUOUS.value:
        return [run_one(scenario, run, q0, strategy, engine, backend, specs) for run, q0 in zip(runs, q0s)]
    from ebvs_hybrid.analysis.specs import robustness_columns
    from ebvs_hybrid.engines.api import simulate
    from ebvs_hybrid.engines.sampled.batch import simulate_batch

    sc = _cached_scenario(str(scenario))
    q0s = np.asarray(q0s, dtype=float).reshape(len(runs), -1)
    b = simulate_batch(sc, q0=q0s, strategy=strategy, backend=backend)
    m = b.metrics
    strategy = str(Strategy(strategy).value)
    rows = []
    for i, run in enumerate(runs):
        dq = np.degrees(q0s[i] - sc.q0)
        row = {"run": int(run), "strategy": strategy}
        if not b.valid[i]:
            row.update(
                invalid_reason=invalid_reason(sc, q0s[i]) or "rejected by the scenario",
                converged=False,
                outcome=INVALID_START,
                n_events=None,
                off_intervals=None,
                images_processed=None,
                t_converge=math.nan,
                final_error_px=math.nan,
                min_border_margin_px=math.nan,
                min_inter_event_time=math.nan,
            )
            row.update(dict.fromkeys(ROBUSTNESS_COLUMNS, math.nan))
        else:
            if specs:  # the batch keeps no arc: replay the run for the specs (tens of times a batch run's cost)
                sc_run = sc.replace(q0=q0s[i])
                row.update(
                    robustness_columns(simulate(sc_run, strategy=strategy, engine="sampled", backend=backend), sc_run)
                )
            else:
                row.update(dict.fromkeys(ROBUSTNESS_COLUMNS, math.nan))
            converged = bool(m["converged"][i])
            row.update(
                invalid_reason="",
                converged=converged,
                outcome=str(m["outcome"][i]),
                n_events=int(m["n_events"][i]),
                off_intervals=int(m["off_intervals"][i]),
                images_processed=int(m["images_processed"][i]),
                t_converge=float(m["t_final"][i]) if converged else math.nan,
                final_error_px=float(m["final_error_px"][i]),
                min_border_margin_px=float(m["min_border_margin_px"][i]),
                min_inter_event_time=float(m["min_inter_event_time"][i]),
            )
        for name, v in zip(DQ_COLUMNS, dq):
            row[name] = float(v)
        row["dq_norm_deg"] = float(np.linalg.norm(dq))
        rows.append({k: row[k] for k in COLUMNS})
    return rows


def _run_batch_task(task: tuple) -> list[dict]:
    return run_batch_rows(*task)


def _batch_tasks(todo: list) -> list[tuple]:
    """Group ``run_one`` tasks ``(key, run, q0, strategy, engine, backend, specs)`` into batch
    tasks ``(key, runs, q0s, strategy, engine, backend, specs)`` of at most :data:`BATCH_CHUNK` (sampled) or
    :data:`CONTINUOUS_CHUNK` (continuous) runs per strategy."""
    by_strategy: dict = {}
    for key, run, q0, strategy, engine, backend, specs in todo:
        by_strategy.setdefault((key, strategy, engine, backend, specs), []).append((run, q0))
    out = []
    for (key, strategy, engine, backend, specs), items in by_strategy.items():
        size = CONTINUOUS_CHUNK if engine == Engine.CONTINUOUS.value else BATCH_CHUNK
        for a in range(0, len(items), size):
            chunk = items[a : a + size]
            out.append((key, [r for r, _ in chunk], [q for _, q in chunk], strategy, engine, backend, specs))
    return out


# ------------------------------------------------------------------------ executors
class LocalExecutor:
    """Runs tasks on this machine: a :class:`concurrent.futures.ProcessPoolExecutor` with
    ``workers`` processes (default ``os.cpu_count()``), or in this process when
    ``workers == 1``. Worker processes are started with ``spawn`` (safe when the caller has
    threads running, e.g. a dask client)."""

    def __init__(self, workers: int | None = None):
        if workers is None:
            workers = os.cpu_count() or 1
        if not (isinstance(workers, int) and not isinstance(workers, bool) and workers >= 1):
            raise ModelError("workers", workers, "an integer >= 1")
        self.workers = workers

    def __repr__(self):
        return f"LocalExecutor(workers={self.workers})"

    def imap_unordered(self, fn: Callable, tasks: Sequence) -> Iterator:
        """``fn(task)`` for every task, yielded in completion order."""
        tasks = list(tasks)
        if self.workers == 1 or len(tasks) <= 1:
            for t in tasks:
                yield fn(t)
            return
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=min(self.workers, len(tasks)), mp_context=ctx) as pool:
            futures = [pool.submit(fn, t) for t in tasks]
            try:
                for f in as_completed(futures):
                    yield f.result()
            finally:
                for f in futures:
                    f.cancel()

    def close(self):
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


_ADDRESS = re.compile(r"^(?:(tcp|tls|inproc|ucx|ws|wss)://)?[A-Za-z0-9_.\-\[\]:]+:\d{1,5}$")


class DaskExecutor:
    """Runs tasks on a ``dask.distributed`` scheduler.

    ``address`` is a scheduler address (``tcp://host:port``), a ``LocalCluster`` (or any
    object ``Client`` accepts), or an existing ``Client`` (used as is, not closed). An
    address that is malformed or where no scheduler answers within ``timeout`` seconds
    raises :class:`ModelError`. Tasks are submitted with ``pure=False`` (each is run, never
    deduplicated) and ``retries`` (a task that fails, e.g. on a worker that died, runs again
    up to that many times; the scheduler also moves the tasks of a dead worker to the
    others) and gathered as they complete.
    """

    def __init__(self, address, timeout: float = 10.0, retries: int = 3):
        from distributed import Client

        self.retries = retries
        self._own = True
        if isinstance(address, Client):
            self.client, self._own = address, False
            return
        allowed = "the address of a running dask scheduler, e.g. tcp://127.0.0.1:8786"
        if isinstance(address, str):
            if not _ADDRESS.match(address.strip()):
                raise ModelError("scheduler", address, allowed)
            address = address.strip()
        try:
            self.client = Client(address, timeout=timeout)
        except (OSError, TimeoutError, ValueError) as exc:
            raise ModelError(
                "scheduler", address if isinstance(address, str) else repr(address), f"{allowed} ({type(exc).__name__})"
            ) from None

    def __repr__(self):
        return f"DaskExecutor({self.client.scheduler.address!r})"

    def imap_unordered(self, fn: Callable, tasks: Sequence) -> Iterator:
        from distributed import as_completed

        futures = [self.client.submit(fn, t, pure=False, retries=self.retries) for t in tasks]
        try:
            for f in as_completed(futures):
                yield f.result()
                f.release()
        finally:
            self.client.cancel([f for f in futures if not f.done()])

    def close(self):
        if self._own:
            self.client.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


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


def _check_out(out_path) -> Path:
    p = Path(out_path)
    if p.suffix.lower() not in SUFFIXES:
        raise ModelError("out", str(out_path), "a file name ending in .csv or .parquet")
    if p.exists() and p.is_dir():
        raise ModelError("out", str(out_path), "a file (it is a directory)")
    if p.suffix.lower() == ".parquet":
        _need_parquet("out", out_path)
    return p


def _need_parquet(field: str, path) -> None:
    """Parquet is an extra: say so before any work is done, in one line."""
    import importlib.util

    if importlib.util.find_spec("pyarrow") is None:
        raise ModelError(
            field, str(path), "a .csv file, or install the Parquet extra: pip install 'ebvs-hybrid[parquet]'"
        )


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

    Each finished row is appended to the journal at once and flushed (the ``.csv`` itself, or
    the sidecar ``<out>.partial.csv`` of a ``.parquet``; see :func:`journal_path`), so a
    killed sweep loses no finished run; at the end the sorted file replaces it atomically.
    ``resume=True`` continues a killed sweep: the rows already in the journal (or in a
    finished file) are checked against this sweep's draws and kept, only the missing
    (run, strategy) pairs run. Without ``resume`` an existing file is replaced.

    ``progress``: ``None`` shows a tqdm bar only when stderr is a terminal; ``True`` /
    ``False`` force it on / off. ``backend``: the engine's (:func:`ebvs_hybrid.simulate`);
    the backends give the same rows (to the last bits of the floats). ``specs``: fill the
    ``robustness_<name>`` columns by monitoring every valid run's arc with rtamt (on the
    sampled engine each run is replayed alone, tens of times a batch run's cost); otherwise
    they are empty (NaN).
    """
    key = _scenario_key(scenario)
    sc = _cached_scenario(key)
    strategies = parse_strategies(strategies)
    try:
        engine = Engine(engine).value
    except ValueError:
        raise ModelError("engine", engine, "one of " + ", ".join(e.value for e in Engine)) from None
    out = _check_out(out_path)
    if sc.q0.shape[0] != N_JOINTS:
        raise ModelError("scenario", sc.name, f"a robot with {N_JOINTS} joints (the sweep's dq columns)")
    draws = draw_valid_perturbations(key, n, seed, scale)  # invalid starts redrawn, run i from (seed, i) alone
    q0s = sc.q0[None, :] + np.radians(draws.dq)
    _check_backend(sc, strategies, engine, backend)
    tasks = [(key, i, q0s[i].tolist(), s, engine, backend, bool(specs)) for i in range(len(q0s)) for s in strategies]
    done = _resume_rows(out, sc, q0s, strategies) if resume else []
    have = {(r["run"], r["strategy"]) for r in done}
    todo = [t for t in tasks if (t[1], t[3]) not in have]
    if executor is None:
        executor = LocalExecutor()
    if progress is None:
        progress = bool(getattr(sys.stderr, "isatty", lambda: False)())
    from tqdm import tqdm

    rows = list(done)
    with (
        _Journal(journal_path(out), append=resume) as journal,
        tqdm(
            total=len(tasks),
            initial=len(done),
            desc=f"sweep {sc.name}",
            unit="run",
            disable=not progress,
            file=sys.stderr,
        ) as bar,
    ):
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
    order = {s: k for k, s in enumerate(strategies)}
    rows.sort(key=lambda r: (r["run"], order[r["strategy"]]))
    write_results(rows, out)
    if journal_path(out) != out:
        journal_path(out).unlink(missing_ok=True)
    return rows


def _check_backend(sc, strategies, engine: str, backend: str):
    """A :class:`ModelError` before any work when ``backend`` is not the engine's or does
    not cover a strategy on this scenario (the starts do not change what it covers)."""
    from ebvs_hybrid.hybrid.automaton import Automaton

    if backend == "auto":
        return
    if engine == Engine.CONTINUOUS.value:
        from ebvs_hybrid.engines.continuous.models import select_model

        for s in strategies:
            select_model(backend, Automaton(sc, s))
    else:
        from ebvs_hybrid.engines.sampled.backends import select_backend

        for s in strategies:
            select_backend(backend, sc, Strategy(s))


def journal_path(out_path) -> Path:
    """Where a sweep appends its rows as they finish: the ``.csv`` output itself, or the
    sidecar ``<name>.parquet.partial.csv`` for a Parquet output (a Parquet file is only
    readable once its footer is written, so it is written whole at the end)."""
    out = Path(out_path)
    return out if out.suffix.lower() == ".csv" else out.with_name(out.name + ".partial.csv")


class _Journal:
    """The incremental CSV: header once, then one complete line per row, flushed."""

    def __init__(self, path: Path, append: bool):
        self.path, self.append_mode = path, append

    def __enter__(self):
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fresh = not (self.append_mode and self.path.exists() and self.path.stat().st_size > 0)
        self.fh = open(self.path, "w" if fresh else "a", newline="")
        if fresh:
            self._write(COLUMNS)
        return self

    def _write(self, cells):
        buf = io.StringIO()
        csv.writer(buf).writerow(cells)
        self.fh.write(buf.getvalue())  # one write per line: a kill leaves whole lines
        self.fh.flush()

    def append(self, row: dict):
        self._write([_csv_cell(c, _cell(row, c)) for c in COLUMNS])

    def __exit__(self, *exc):
        self.fh.close()


def _resume_rows(out: Path, sc, q0s: np.ndarray, strategies: list[str]) -> list[dict]:
    """The rows a killed (or finished) sweep already wrote, checked against this sweep.

    Reads the journal (:func:`journal_path`), else a finished output file; a last line cut
    short by the kill is dropped (and cut from the file). Every row must be a (run, strategy)
    of this sweep, once, with this sweep's perturbation of its run; otherwise the file
    belongs to another sweep and resuming is refused."""
    journal = journal_path(out)
    source = journal if journal.exists() else out
    if not source.exists():
        return []
    if source.suffix.lower() == ".csv":
        data = source.read_bytes()
        if data and not data.endswith(b"\n"):
            with open(source, "r+b") as fh:  # a row cut short by the kill
                fh.truncate(data.rfind(b"\n") + 1)
        if source.stat().st_size == 0:
            return []
    rows = read_results(source)
    allowed = "rows of this sweep (same scenario, seed, n, scale and strategies), each once"
    seen = set()
    dq_cols = np.degrees(q0s - sc.q0[None, :])
    for r in rows:
        k = (r["run"], r["strategy"])
        if r["strategy"] not in strategies or not 0 <= r["run"] < len(q0s) or k in seen:
            raise ModelError("resume", f"{source} (run {r['run']}, {r['strategy']})", allowed)
        if not np.allclose([r[c] for c in DQ_COLUMNS], dq_cols[r["run"]], rtol=0, atol=1e-9):
            raise ModelError("resume", f"{source} (run {r['run']}: another perturbation)", allowed)
        seen.add(k)
    if source != journal:  # a finished Parquet: its rows start the journal the rest appends to
        write_results(rows, journal)
    return rows


# ------------------------------------------------------------------------------ I/O
def _csv_cell(col, v) -> str:
    if v is None:
        return ""
    if col in BOOL_COLUMNS:
        return "true" if v else "false"
    if col in FLOAT_COLUMNS:
        return repr(float(v))
    return str(v)


def _cell(row: dict, col: str):
    """``row[col]``; NaN for an optional column the row has not got (rows made elsewhere)."""
    return row.get(col, math.nan) if col in OPTIONAL_COLUMNS else row[col]


def _parse_cell(col, text: str):
    if col in STR_COLUMNS:
        return text
    if text == "":
        return math.nan if col in FLOAT_COLUMNS else None
    if col in BOOL_COLUMNS:
        if text.lower() not in ("true", "false"):
            raise ModelError(col, text, "true or false")
        return text.lower() == "true"
    if col in INT_COLUMNS:
        return int(text)
    return float(text)


def _atomic(path: Path, write: Callable[[str], None]):
    """Call ``write(tmp)`` on a fresh name beside ``path``, then rename it onto ``path``."""
    with atomic_path(path) as tmp:
        write(tmp)


def _arrow_table(rows):
    import pyarrow as pa

    types = {c: pa.int64() for c in INT_COLUMNS} | {c: pa.bool_() for c in BOOL_COLUMNS}
    types |= {c: pa.string() for c in STR_COLUMNS} | {c: pa.float64() for c in FLOAT_COLUMNS}
    schema = pa.schema([(c, types[c]) for c in COLUMNS])
    return pa.table({c: pa.array([_cell(r, c) for r in rows], type=types[c]) for c in COLUMNS}, schema=schema)


def write_results(rows: Sequence[dict], out_path):
    """Write rows (:data:`COLUMNS`) as CSV or Parquet (by suffix), atomically."""
    out = _check_out(out_path)
    if out.suffix.lower() == ".parquet":
        import pyarrow.parquet as pq

        table = _arrow_table(rows)
        _atomic(out, lambda tmp: pq.write_table(table, tmp))
        return

    def write_csv(tmp):
        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(COLUMNS)
            for r in rows:
                w.writerow([_csv_cell(c, _cell(r, c)) for c in COLUMNS])

    _atomic(out, write_csv)


def read_results(path) -> list[dict]:
    """Read a sweep file (CSV or Parquet) back into typed rows (ints, bools, floats with
    NaN, None for empty counts)."""
    p = Path(path)
    if p.suffix.lower() not in SUFFIXES:
        raise ModelError("results", str(path), "a sweep file ending in .csv or .parquet")
    if not p.is_file():
        raise ModelError("results", str(path), "an existing sweep file")
    if p.suffix.lower() == ".parquet":
        _need_parquet("results", path)
        import pyarrow.parquet as pq

        try:
            table = pq.read_table(p)
        except Exception as exc:  # pyarrow raises several types for a bad file
            raise ModelError("results", str(path), f"a readable Parquet file ({type(exc).__name__})") from None
        missing = [c for c in COLUMNS if c not in table.column_names and c not in OPTIONAL_COLUMNS]
        if missing:
            raise ModelError("results", str(path), "a sweep file with columns " + ", ".join(missing))
        cols = {c: table.column(c).to_pylist() if c in table.column_names else [None] * table.num_rows for c in COLUMNS}
        rows = []
        for k in range(table.num_rows):
            r = {c: cols[c][k] for c in COLUMNS}
            for c in FLOAT_COLUMNS:
                r[c] = math.nan if r[c] is None else float(r[c])
            rows.append(r)
        return rows
    with open(p, newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header is None or any(c not in header for c in COLUMNS if c not in OPTIONAL_COLUMNS):
            raise ModelError("results", str(path), "a sweep CSV with the header " + ",".join(COLUMNS))
        idx = {c: header.index(c) for c in COLUMNS if c in header}
        rows = []
        for line_no, rec in enumerate(reader, start=2):
            if not rec:
                continue
            try:
                rows.append({c: _parse_cell(c, rec[idx[c]]) if c in idx else math.nan for c in COLUMNS})
            except (IndexError, ValueError):
                raise ModelError("results", f"{path}:{line_no}", "a well-formed sweep row") from None
        return rows
