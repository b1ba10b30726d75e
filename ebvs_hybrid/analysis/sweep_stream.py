"""A sweep's rows streamed to its file: chunks of runs, written in run order as they finish.

The runs ``0 … n-1`` are cut into chunks of :func:`chunk_size` consecutive runs (a function of
``n`` and the engine alone, never of the executor). A chunk is one task
(:func:`run_chunk`): every strategy's batch over its runs
(:func:`~ebvs_hybrid.analysis.sweep_rows.run_batch_rows`), its rows sorted by (run, position
of the strategy). Chunk ``c``'s rows are therefore rows ``c·size·S … `` of the sorted file, and
:class:`ChunkWriter` writes each chunk as soon as the chunks before it are written (CSV lines;
a Parquet row group per chunk, :class:`pyarrow.parquet.ParquetWriter`) into a temporary file
beside the output, renamed onto it when the last chunk is in. The file is the same, byte for
byte, whatever ran the tasks and in whatever order they finished; the memory a sweep holds is
a few chunks (the executor submits no chunk ``ahead`` or more places past the earliest one
not yet finished), whatever ``n``.

>>> chunk_size(200_000, "sampled"), chunk_size(40, "continuous"), chunk_size(3, "sampled")
(2048, 5, 1)
"""

from __future__ import annotations

import csv
import io
import os
import secrets
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ebvs_hybrid.analysis.sweep_files import Lines, arrow_schema, arrow_table, csv_line_cells, parse_csv_rows
from ebvs_hybrid.analysis.sweep_rows import COLUMNS, INVALID_START, run_batch_rows

__all__ = [
    "CHUNK",
    "Chunk",
    "ChunkWriter",
    "chunk_rows",
    "Tally",
    "chunk_size",
    "chunk_starts",
    "chunk_tasks",
    "csv_text",
    "run_chunk",
]

#: The most runs in a chunk: a sampled batch of 2048 runs fills the compiled kernel's columns;
#: a continuous chunk of 32 runs is ~0.3 s of work, so the workers stay busy to the end.
CHUNK = {"sampled": 2048, "continuous": 32}
CHUNKS_AT_LEAST = 8  # a small sweep is still cut into this many tasks (workers share it)


def chunk_size(n: int, engine: str) -> int:
    """Runs per chunk: ``max(1, min(CHUNK[engine], ⌈n / 8⌉))``."""
    return max(1, min(CHUNK[engine], -(-int(n) // CHUNKS_AT_LEAST)))


def chunk_starts(sc, a: int, b: int, seed: int, scale: float) -> tuple[np.ndarray, int]:
    """The starts [rad] of runs ``a … b-1`` (:func:`~ebvs_hybrid.scenario.perturbation.draw_valid_range`:
    run ``i`` from ``(seed, i)`` alone, whatever the chunks) and the draws redrawn for them."""
    from ebvs_hybrid.scenario.perturbation import draw_valid_range

    d = draw_valid_range(sc, a, b, seed, scale)
    return sc.q0[None, :] + np.radians(d.dq), d.redraws


def chunk_tasks(
    key, n: int, strategies, engine, backend, specs, expect, seed, scale, done=None, parquet: bool = False
) -> Iterator[tuple]:
    """The tasks ``(key, c, a, b, entries, seed, scale, engine, backend, specs, expect, parquet)`` of the
    chunks (runs ``a … b-1``) with a (run, strategy) pair to run, ``entries`` a list of
    ``(strategy, runs)`` in strategy order (``runs`` None: all the chunk's); ``done`` ``(n, S)``
    marks the pairs already in the journal (a resumed sweep). A task carries no start: its
    worker draws them; the tasks are made as the executor takes them (none is held)."""
    size = chunk_size(n, engine)
    for c, a in enumerate(range(0, n, size)):
        b = min(n, a + size)
        entries: list = []
        for j, s in enumerate(strategies):
            if done is None or not done[a:b, j].any():
                entries.append((s, None))
            elif not done[a:b, j].all():
                entries.append((s, a + np.flatnonzero(~done[a:b, j])))
        if entries:
            yield (key, c, a, b, entries, seed, scale, engine, backend, specs, expect, parquet)


@dataclass(frozen=True)
class Chunk:
    """A finished chunk as its worker hands it back, encoded (the sweep's process only writes
    it): its CSV lines (the journal's, and a CSV output's), its Arrow table for a Parquet
    output (else None), the :class:`Tally` of its rows, its rows' count."""

    c: int
    text: str
    table: object
    tally: Tally
    n_rows: int

    def rows(self) -> list[dict]:
        """The rows back from the CSV lines (bit-identical floats: ``repr``)."""
        lines = (",".join(COLUMNS) + "\n" + self.text).encode("utf-8")
        return parse_csv_rows(Lines(io.BytesIO(lines), f"chunk {self.c}"))


def chunk_rows(task: tuple) -> tuple[list[dict], int]:
    """The rows of a task's entries, sorted by (run, strategy order), and the draws its
    starts took beyond the first."""
    from ebvs_hybrid.analysis.sweep_rows import cached_scenario

    key, c, a, b, entries, seed, scale, engine, backend, specs, expect = task[:11]
    q0s, redraws = chunk_starts(cached_scenario(key, expect), a, b, seed, scale)
    rows = []
    for j, (strategy, runs) in enumerate(entries):
        runs = np.arange(a, b) if runs is None else np.asarray(runs)
        got = run_batch_rows(key, [int(r) for r in runs], q0s[runs - a], strategy, engine, backend, specs, expect)
        rows += [(r["run"], j, r) for r in got]
    rows.sort(key=lambda x: x[:2])
    return [r for _, _, r in rows], redraws


def run_chunk(task: tuple) -> Chunk:
    """Run a task (:func:`chunk_tasks`; its last item: whether the output is Parquet) and
    encode its rows where it ran."""
    rows, redraws = chunk_rows(task)
    tally = Tally(list(dict.fromkeys(s for s, _ in task[4])), redraws=redraws)
    tally.add(rows)
    return Chunk(task[1], csv_text(rows), arrow_table(rows) if task[11] else None, tally, len(rows))


def csv_text(rows) -> str:
    """The CSV lines of ``rows`` (:data:`COLUMNS` order), as the journal and a CSV output hold them."""
    buf = io.StringIO()
    w = csv.writer(buf)
    for r in rows:
        w.writerow(csv_line_cells(r))
    return buf.getvalue()


@dataclass
class Tally:
    """What ``ebvs sweep`` says of the rows it wrote: per strategy the valid and the converged
    runs, the runs whose start the scenario rejected, and the draws redrawn."""

    strategies: list
    invalid: int = 0
    redraws: int = 0
    valid: dict = field(default_factory=dict)
    converged: dict = field(default_factory=dict)

    def add(self, rows) -> None:
        for r in rows:
            s = r["strategy"]
            if r["outcome"] == INVALID_START:
                self.invalid += s == self.strategies[0]  # a run's start is rejected for every strategy
                continue
            self.valid[s] = self.valid.get(s, 0) + 1
            self.converged[s] = self.converged.get(s, 0) + bool(r["converged"])

    def merge(self, other: Tally) -> None:
        """Add another tally's counts (a chunk's, counted where it ran)."""
        first = other.strategies[:1] == self.strategies[:1]  # its invalid runs counted on our first strategy
        self.invalid += other.invalid if first else 0
        self.redraws += other.redraws
        for s, k in other.valid.items():
            self.valid[s] = self.valid.get(s, 0) + k
        for s, k in other.converged.items():
            self.converged[s] = self.converged.get(s, 0) + k


class ChunkWriter:
    """Chunks ``0, 1, …, n_chunks-1`` written in order into a temporary file beside ``out``
    (a chunk that arrives early is held, encoded, until its turn); :meth:`commit` renames the
    complete file onto ``out`` (after ``fsync``), leaving the file untouched otherwise."""

    def __init__(self, out: Path, n_chunks: int, n_runs: int | None = None):
        self.out, self.n_chunks, self.n_runs, self.next = Path(out), n_chunks, n_runs, 0
        self.held: dict = {}
        self.parquet = self.out.suffix.lower() == ".parquet"
        self.tmp = self.out.parent / f".{self.out.name}.{os.getpid()}.{secrets.token_hex(6)}.tmp"

    def __enter__(self):
        self.out.parent.mkdir(parents=True, exist_ok=True)
        if self.parquet:
            import pyarrow.parquet as pq

            self.fh = pq.ParquetWriter(str(self.tmp), arrow_schema())
        else:
            self.fh = open(self.tmp, "x", newline="", encoding="utf-8")
            csv.writer(self.fh).writerow(COLUMNS)
        return self

    def add(self, c: int, rows: list[dict]) -> None:
        """Chunk ``c``'s sorted rows."""
        self.add_encoded(c, arrow_table(rows) if self.parquet else csv_text(rows))

    def add_encoded(self, c: int, data) -> None:
        """Chunk ``c`` already encoded: its CSV lines, or its Arrow table for Parquet."""
        self.held[c] = data
        while self.next in self.held:
            data = self.held.pop(self.next)
            if self.parquet:
                self.fh.write_table(data, row_group_size=max(1, data.num_rows))
            else:
                self.fh.write(data)
            self.next += 1

    def commit(self) -> None:
        if self.next != self.n_chunks or self.held:  # pragma: no cover - the sweep ran every chunk
            raise RuntimeError(f"chunks {self.next} of {self.n_chunks} written")
        self.fh.close()
        fd = os.open(self.tmp, os.O_RDONLY | os.O_NOFOLLOW)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(self.tmp, self.out)

    def __exit__(self, exc_type, *exc):
        if exc_type is not None:
            self.fh.close()
            self.tmp.unlink(missing_ok=True)
