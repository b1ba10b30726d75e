"""A resumed sweep's journal read without holding its rows: the done flags in one pass, each
chunk's rows again when the sorted file reaches it.

``sweep(..., resume=True)`` (:func:`~ebvs_hybrid.analysis.sweep.sweep_to_file`) reads the
journal (:func:`~ebvs_hybrid.analysis.journal.journal_path`) once, line by line (:func:`scan`):
it drops a last line cut short by the kill, checks the fingerprint and every row (a (run,
strategy) of this sweep, once, with this sweep's perturbation of its run, the starts drawn
chunk by chunk as the runs draw them) and keeps of the rows only

- a flag per (run, strategy) pair, ``done`` of shape ``(n, S)``: the ``n·S`` bytes that
  :data:`~ebvs_hybrid.analysis.sweep.SWEEP_BYTES_PER_RUN` counts up front;
- per chunk (:func:`~ebvs_hybrid.analysis.sweep_stream.chunk_size`), the byte ranges of its
  lines in the journal (a chunk is appended in one write: one range per sweep that wrote
  some of it) and the draws its starts took beyond the first.

When the sorted file reaches a chunk, its journalled rows are read again from those ranges
(:meth:`Resumed.rows`), so a resume holds a chunk's rows, not the journal's, however many
were journalled. A finished output (with its fingerprint, ``<name>.sweep.json``) is first
copied row by row into a new journal, which is removed again if its rows are refused.

>>> r = Resumed.nothing(Path("r.csv.partial.csv"), n=10, size=4)
>>> r.n_rows, r.whole(0), r.rows(0)
(0, False, [])
>>> r.start(2); r.add_span(1, 100, 180); r.add_span(1, 180, 260); r.add_span(1, 900, 980); r.spans(1)
[[100, 260, 2], [900, 980, 1]]
"""

from __future__ import annotations

import io
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ebvs_hybrid.analysis.journal import MAGIC, Journal, check_same_sweep, journal_path, meta_path, open_nofollow
from ebvs_hybrid.analysis.sweep_files import MAX_LINE, Lines, csv_records, iter_results, parse_csv_rows
from ebvs_hybrid.analysis.sweep_rows import COLUMNS, DQ_COLUMNS
from ebvs_hybrid.analysis.sweep_stream import chunk_starts, csv_text
from ebvs_hybrid.errors import ModelError

__all__ = ["Resumed", "scan"]

COPY_BATCH = 4096  # rows of a finished file copied into the journal per write
KEEP_STARTS = 4  # chunks whose starts the scan keeps drawn (the journal is in nearly chunk order)
ALLOWED = "rows of this sweep (same scenario, seed, n, scale and strategies), each once"


@dataclass
class Resumed:
    """What a resumed sweep knows of its journal (None: nothing journalled): ``done[run, j]``;
    ``first[c]``: chunk ``c``'s first byte range ``(start, end, rows)`` in the journal (rows 0:
    none), ``more[c]``: its further ranges (a chunk begun by one sweep, continued by a
    resume); ``redraws[c]``: the draws its starts took beyond the first. A few words a chunk,
    a byte a pair."""

    journal: Path
    n: int
    size: int
    done: np.ndarray | None = None
    first: np.ndarray | None = None
    more: dict = field(default_factory=dict)
    redraws: np.ndarray | None = None
    n_rows: int = 0

    @classmethod
    def nothing(cls, journal: Path, n: int, size: int) -> Resumed:
        """A sweep with nothing journalled (a fresh one)."""
        return cls(journal, n, size)

    def start(self, n_strategies: int) -> None:
        """The flags and the ranges, made at the first journalled row."""
        n_chunks = -(-self.n // self.size)
        self.done = np.zeros((self.n, n_strategies), dtype=bool)
        self.first = np.zeros((n_chunks, 3), dtype=np.int64)
        self.redraws = np.zeros(n_chunks, dtype=np.int64)

    def runs(self, c: int) -> tuple[int, int]:
        """Chunk ``c``'s runs ``a … b-1``."""
        return c * self.size, min(self.n, (c + 1) * self.size)

    def journalled(self, c: int) -> bool:
        """Whether chunk ``c`` has rows in the journal."""
        return self.first is not None and bool(self.first[c, 2])

    def whole(self, c: int) -> bool:
        """Whether every (run, strategy) pair of chunk ``c`` is journalled."""
        if self.done is None:
            return False
        a, b = self.runs(c)
        return bool(self.done[a:b].all())

    def spans(self, c: int) -> list:
        """Chunk ``c``'s byte ranges ``(start, end, rows)`` in the journal, in its order."""
        if not self.journalled(c):
            return []
        assert self.first is not None
        return [self.first[c].tolist(), *self.more.get(c, [])]

    def add_span(self, c: int, start: int, end: int) -> None:
        """One more row of chunk ``c``, at bytes ``[start, end)``: the range it continues, or a new one."""
        assert self.first is not None
        f = self.first[c]
        if not f[2]:
            f[:] = (start, end, 1)
            return
        last = self.more[c][-1] if c in self.more else f
        if last[1] == start:  # the next line of the same write
            last[1], last[2] = end, last[2] + 1
        else:
            self.more.setdefault(c, []).append([start, end, 1])

    def rows(self, c: int) -> list[dict]:
        """Chunk ``c``'s journalled rows, read again from the journal (in its order)."""
        spans = self.spans(c)
        if not spans:
            return []
        fd = open_nofollow(self.journal, os.O_RDONLY, "resume")
        try:
            data = b"".join(os.pread(fd, end - start, start) for start, end, _ in spans)
        finally:
            os.close(fd)
        head = (",".join(COLUMNS) + "\n").encode("utf-8")
        rows = parse_csv_rows(Lines(io.BytesIO(head + data), str(self.journal)))
        a, b = self.runs(c)
        if len(rows) != sum(k for _, _, k in spans) or any(not a <= r["run"] < b for r in rows):
            raise ModelError("resume", str(self.journal), "a journal left alone while its sweep resumes")
        return rows


class _Check:
    """Each journalled row checked against the sweep and marked done, the rows' byte ranges
    gathered per chunk; the starts drawn a chunk at a time (the last :data:`KEEP_STARTS` kept)."""

    def __init__(self, resumed: Resumed, sc, strategies: list[str], seed: int, scale: float, shown: str):
        self.r, self.sc, self.seed, self.scale, self.shown = resumed, sc, seed, scale, shown
        self.order = {s: j for j, s in enumerate(strategies)}
        self.dq: dict = {}

    def starts_dq(self, c: int) -> np.ndarray:
        """``dq`` [deg] of chunk ``c``'s runs, as the runs draw them."""
        if c not in self.dq:
            if len(self.dq) >= KEEP_STARTS:
                self.dq.pop(next(iter(self.dq)))
            a, b = self.r.runs(c)
            q0s, redraws = chunk_starts(self.sc, a, b, self.seed, self.scale)
            assert self.r.redraws is not None
            self.r.redraws[c] = redraws
            self.dq[c] = np.degrees(q0s - self.sc.q0[None, :])
        return self.dq[c]

    def add(self, row: dict, start: int, end: int) -> None:
        r = self.r
        run, j = row["run"], self.order.get(row["strategy"])
        if r.done is None:
            r.start(len(self.order))
        assert r.done is not None
        if j is None or not isinstance(run, int) or not 0 <= run < r.n or r.done[run, j]:
            raise ModelError("resume", f"{self.shown} (run {run}, {row['strategy']})", ALLOWED)
        c = run // r.size
        want = self.starts_dq(c)[run - c * r.size].tolist()
        if not all(abs(row[col] - w) <= 1e-9 for col, w in zip(DQ_COLUMNS, want)):
            raise ModelError("resume", f"{self.shown} (run {run}: another perturbation)", ALLOWED)
        r.done[run, j] = True
        r.n_rows += 1
        r.add_span(c, start, end)


def _drop_cut_line(fd: int) -> None:
    """Truncate the file after its last newline (a row cut short by the kill), reading back
    from the end a block at a time."""
    end = os.fstat(fd).st_size
    if end == 0 or os.pread(fd, 1, end - 1) == b"\n":
        return
    pos = end
    while pos > 0:
        k = max(0, pos - (1 << 16))
        i = os.pread(fd, pos - k, k).rfind(b"\n")
        if i >= 0:
            os.ftruncate(fd, k + i + 1)
            return
        pos = k
    os.ftruncate(fd, 0)


def _scan_journal(check: _Check, fp: dict) -> None:
    """Every row of the journal through ``check``, after its fingerprint is found to be ``fp``."""
    journal = check.r.journal
    fd = open_nofollow(journal, os.O_RDWR, "resume")
    with os.fdopen(fd, "r+b") as fh:
        _drop_cut_line(fh.fileno())
        first = fh.readline(MAX_LINE)
        try:
            theirs = json.loads(first.decode("utf-8")[len(MAGIC) :]) if first.startswith(MAGIC.encode()) else None
        except (UnicodeDecodeError, ValueError):
            theirs = None
        if not isinstance(theirs, dict):
            raise ModelError(
                "resume", str(journal), "a sweep journal starting with its fingerprint line '# ebvs sweep {...}'"
            )
        check_same_sweep(str(journal), theirs, fp)
        for row, start, end in csv_records(Lines(fh, str(journal), start=1, pos=len(first))):
            check.add(row, start, end)


def _check_finished(out: Path, fp: dict) -> None:
    """A finished output's recorded fingerprint must be ``fp``."""
    meta = meta_path(out)
    try:
        fd = open_nofollow(meta, os.O_RDONLY, "resume")
    except FileNotFoundError:
        raise ModelError(
            "resume", str(out), f"a sweep file with its fingerprint {meta.name} (run without --resume to replace it)"
        ) from None
    with os.fdopen(fd, "rb") as fh:
        try:
            theirs = json.loads(fh.read(1 << 16).decode("utf-8"))
        except (UnicodeDecodeError, ValueError):
            theirs = None
    if not isinstance(theirs, dict):
        raise ModelError("resume", str(meta), "a sweep fingerprint (JSON object)")
    check_same_sweep(str(out), theirs, fp)


def _copy_to_journal(out: Path, journal: Path, fp: dict) -> None:
    """A finished output's rows into a new journal, :data:`COPY_BATCH` rows a write."""
    with Journal(journal, fp, append=False) as j:
        batch: list = []
        for row in iter_results(out):
            batch.append(row)
            if len(batch) == COPY_BATCH:
                j.append_text(csv_text(batch))
                batch = []
        j.append_text(csv_text(batch))


def scan(out: Path, fp: dict, sc, n: int, strategies: list[str], size: int, seed: int, scale: float) -> Resumed:
    """What a killed (or finished) sweep on ``out`` already wrote, checked against this one.

    Reads the journal, else a finished output (then copied into a new journal the rest
    appends to); its fingerprint must be ``fp`` and every row a (run, strategy) of this
    sweep, once, with this sweep's perturbation of its run; otherwise resuming is refused
    (one :class:`ModelError`)."""
    journal = journal_path(out)
    resumed = Resumed.nothing(journal, n, size)
    if journal.exists() or journal.is_symlink():
        _scan_journal(_Check(resumed, sc, strategies, seed, scale, str(journal)), fp)
        return resumed
    if not out.exists():
        return resumed
    _check_finished(out, fp)
    try:
        _copy_to_journal(out, journal, fp)
        _scan_journal(_Check(resumed, sc, strategies, seed, scale, str(out)), fp)
    except BaseException:  # refused: the output stays finished, with no journal beside it
        journal.unlink(missing_ok=True)
        raise
    return resumed
