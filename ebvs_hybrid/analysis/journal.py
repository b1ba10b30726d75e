"""The resume journal of a sweep: every finished row appended and flushed at once, read back by ``--resume``.

See :mod:`ebvs_hybrid.analysis.sweep` for what a killed sweep keeps and how it resumes.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from ebvs_hybrid.analysis.sweep_files import csv_line_cells, read_results, write_results
from ebvs_hybrid.analysis.sweep_rows import COLUMNS, DQ_COLUMNS
from ebvs_hybrid.errors import ModelError

__all__ = ["Journal", "journal_path", "resume_rows"]


def journal_path(out_path) -> Path:
    """Where a sweep appends its rows as they finish: the ``.csv`` output itself, or the
    sidecar ``<name>.parquet.partial.csv`` for a Parquet output (a Parquet file is only
    readable once its footer is written, so it is written whole at the end)."""
    out = Path(out_path)
    return out if out.suffix.lower() == ".csv" else out.with_name(out.name + ".partial.csv")


class Journal:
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
        self._write(csv_line_cells(row))

    def __exit__(self, *exc):
        self.fh.close()


def resume_rows(out: Path, sc, q0s: np.ndarray, strategies: list[str]) -> list[dict]:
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
