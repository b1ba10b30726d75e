"""Sweep files: the rows of :data:`~ebvs_hybrid.analysis.sweep_rows.COLUMNS` as CSV or Parquet.

CSV floats are written with ``repr`` (they read back bit-identical; NaN as ``nan``, empty
counts as an empty field); a name ending in ``.parquet`` gives Parquet (the optional extra).
Every write is atomic (:func:`ebvs_hybrid.files.atomic_path`); every read of a user's file
ends in typed rows or one :class:`~ebvs_hybrid.errors.ModelError` naming the file (and the line).

>>> import tempfile, pathlib
>>> p = pathlib.Path(tempfile.mkdtemp()) / "empty.csv"
>>> write_results([], p); read_results(p)
[]
"""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

from ebvs_hybrid.analysis.sweep_rows import (
    BOOL_COLUMNS,
    COLUMNS,
    FLOAT_COLUMNS,
    INT_COLUMNS,
    INVALID_START,
    OPTIONAL_COLUMNS,
    STR_COLUMNS,
)
from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.files import atomic_path

__all__ = [
    "SUFFIXES",
    "arrow_schema",
    "arrow_table",
    "atomic_write",
    "cell",
    "check_out",
    "csv_line_cells",
    "csv_records",
    "iter_results",
    "Lines",
    "need_parquet",
    "parse_csv_rows",
    "read_results",
    "write_results",
]

SUFFIXES = (".csv", ".parquet")
MAX_FIELD = 1 << 12  # no cell of a sweep file is longer: a longer one is not a sweep's
MAX_LINE = 1 << 17  # nor any line
_OUTCOME = re.compile(r"^[a-z_]{1,40}$")


def check_out(out_path) -> Path:
    """``out_path`` as a sweep output: a ``.csv`` or ``.parquet`` name that is not a directory."""
    p = Path(out_path)
    if p.suffix.lower() not in SUFFIXES:
        raise ModelError("out", str(out_path), "a file name ending in .csv or .parquet")
    if p.is_symlink():
        raise ModelError("out", str(out_path), "a path that is not a symbolic link (it is never followed)")
    if p.exists() and p.is_dir():
        raise ModelError("out", str(out_path), "a file (it is a directory)")
    if p.suffix.lower() == ".parquet":
        need_parquet("out", out_path)
    return p


def need_parquet(field: str, path) -> None:
    """Parquet is an extra: say so before any work is done, in one line."""
    import importlib.util

    if importlib.util.find_spec("pyarrow") is None:
        raise ModelError(
            field, str(path), "a .csv file, or install the Parquet extra: pip install 'ebvs-hybrid[parquet]'"
        )


def _csv_cell(col, v) -> str:
    if v is None:
        return ""
    if col in BOOL_COLUMNS:
        return "true" if v else "false"
    if col in FLOAT_COLUMNS:
        return repr(float(v))
    return str(v)


def cell(row: dict, col: str):
    """``row[col]``; NaN for an optional column the row has not got (rows made elsewhere)."""
    if col in OPTIONAL_COLUMNS:
        return row.get(col, "" if col == "invalid_reason" else math.nan)
    return row[col]


def csv_line_cells(row: dict) -> list[str]:
    """The CSV cells of one row, in :data:`COLUMNS` order."""
    return [_csv_cell(c, cell(row, c)) for c in COLUMNS]


def _known_strategy(text: str) -> str:
    from ebvs_hybrid.hybrid.automaton import Strategy

    try:
        return Strategy(text).value
    except ValueError:
        raise ModelError("strategy", text, "a registered strategy: " + ", ".join(s.value for s in Strategy)) from None


def _known_outcome(text: str) -> str:
    """An outcome is a short lower-case name (the engines' outcomes, ``invalid_start``)."""
    if not _OUTCOME.match(text):
        raise ModelError("outcome", text, f"a name of lower-case letters and _ (e.g. converged, {INVALID_START})")
    return text


def _parse_cell(col, text: str):
    if col == "invalid_reason":  # free text (why a start was rejected), empty in valid rows
        return text
    if col == "strategy":
        return _known_strategy(text)
    if col == "outcome":
        return _known_outcome(text)
    if text == "":
        return math.nan if col in FLOAT_COLUMNS else None
    if col in BOOL_COLUMNS:
        if text.lower() not in ("true", "false"):
            raise ModelError(col, text, "true or false")
        return text.lower() == "true"
    if col in INT_COLUMNS:
        return int(text)
    value = float(text)
    if isinstance(value, complex):  # pragma: no cover - float() never gives one; kept for clarity
        raise ModelError(col, text, "a real number")
    return value


def atomic_write(path: Path, write: Callable[[str], None]):
    """Call ``write(tmp)`` on a fresh name beside ``path``, then rename it onto ``path``."""
    with atomic_path(path) as tmp:
        write(tmp)


def arrow_schema():
    """The Parquet schema of a sweep file: :data:`COLUMNS` with their types."""
    import pyarrow as pa

    types = {c: pa.int64() for c in INT_COLUMNS} | {c: pa.bool_() for c in BOOL_COLUMNS}
    types |= {c: pa.string() for c in STR_COLUMNS} | {c: pa.float64() for c in FLOAT_COLUMNS}
    return pa.schema([(c, types[c]) for c in COLUMNS])


def arrow_table(rows):
    """``rows`` as a :class:`pyarrow.Table` of :func:`arrow_schema`."""
    import pyarrow as pa

    schema = arrow_schema()
    return pa.table(
        {c: pa.array([cell(r, c) for r in rows], type=schema.field(c).type) for c in COLUMNS}, schema=schema
    )


def write_results(rows: Sequence[dict], out_path):
    """Write rows (:data:`COLUMNS`) as CSV or Parquet (by suffix), atomically."""
    out = check_out(out_path)
    if out.suffix.lower() == ".parquet":
        import pyarrow.parquet as pq

        table = arrow_table(rows)
        atomic_write(out, lambda tmp: pq.write_table(table, tmp))
        return

    def write_csv(tmp):
        with open(tmp, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(COLUMNS)
            for r in rows:
                w.writerow(csv_line_cells(r))

    atomic_write(out, write_csv)


def _parquet_rows(p: Path, shown: str, batch: int = 4096) -> Iterator[dict]:
    """The typed rows of a Parquet sweep file, ``batch`` rows read at a time (never all held)."""
    import pyarrow.parquet as pq

    try:
        pf = pq.ParquetFile(p)
    except Exception as exc:  # pyarrow raises several types for a bad file
        raise ModelError("results", shown, f"a readable Parquet file ({type(exc).__name__})") from None
    names = pf.schema_arrow.names
    missing = [c for c in COLUMNS if c not in names and c not in OPTIONAL_COLUMNS]
    if missing:
        raise ModelError("results", shown, "a sweep file with columns " + ", ".join(missing))
    k = 0
    batches = pf.iter_batches(batch_size=batch, columns=[c for c in COLUMNS if c in names])
    while True:
        try:
            b = next(batches, None)
        except Exception as exc:  # a file cut short or corrupt past its footer
            raise ModelError("results", shown, f"a readable Parquet file ({type(exc).__name__})") from None
        if b is None:
            return
        cols = {c: b.column(c).to_pylist() if c in names else [None] * b.num_rows for c in COLUMNS}
        for i in range(b.num_rows):
            try:
                yield {c: _typed(c, cols[c][i]) for c in COLUMNS}
            except (TypeError, ValueError, OverflowError):
                raise ModelError("results", shown, f"a sweep row of ints, bools, floats, names (row {k})") from None
            k += 1


def _typed(col: str, v):
    """One Parquet cell as the type its column holds (a string where a number belongs is refused)."""
    if col == "invalid_reason":  # free text; a file written before the column has none
        return "" if v is None else str(v)
    if col in FLOAT_COLUMNS:
        if v is None:
            return math.nan
        if isinstance(v, (str, bytes, bool)):
            raise TypeError(col)
        return float(v)
    if v is None:
        if col in STR_COLUMNS or col in BOOL_COLUMNS or col == "run":
            raise TypeError(col)
        return None
    if col in STR_COLUMNS:
        return _parse_cell(col, v) if isinstance(v, str) else _parse_cell(col, "\x00")
    if col in BOOL_COLUMNS:
        if not isinstance(v, bool):
            raise TypeError(col)
        return v
    if isinstance(v, bool) or not isinstance(v, int):
        raise TypeError(col)
    return v


class Lines:
    """The text lines of a binary file, decoded one by one (a byte that is not UTF-8 is an
    error naming its line), leading ``#`` lines (a journal's fingerprint) skipped; ``n`` is
    the number of the line last read, ``pos`` the bytes read (from ``pos`` given)."""

    def __init__(self, fh, shown: str, start: int = 0, pos: int = 0):
        self.fh, self.shown, self.n, self.started, self.pos = fh, shown, start, False, pos

    def __iter__(self):
        return self

    def __next__(self) -> str:
        while True:
            raw = self.fh.readline(MAX_LINE + 1)
            if not raw:
                raise StopIteration
            self.n += 1
            self.pos += len(raw)
            if len(raw) > MAX_LINE:
                raise ModelError("results", self.shown, f"a sweep row of at most {MAX_LINE} bytes (line {self.n})")
            try:
                line = raw.decode("utf-8")
            except UnicodeDecodeError:
                raise ModelError("results", self.shown, f"a sweep row of UTF-8 text (line {self.n})") from None
            if not self.started and line.startswith("#"):
                continue
            self.started = True
            return line


def parse_csv_rows(lines: Lines) -> list[dict]:
    """Typed rows from the lines of a sweep CSV (its header first); one
    :class:`ModelError` naming the file and the line for anything else."""
    return [row for row, _, _ in csv_records(lines)]


def csv_records(lines: Lines) -> Iterator[tuple[dict, int, int]]:
    """:func:`parse_csv_rows` one row at a time, each with the byte range ``[start, end)`` of
    its line(s) in the file (``lines.pos`` counts; blank lines before a row are in its range)."""
    csv.field_size_limit(MAX_LINE)
    reader = csv.reader(lines)
    try:
        header = next(reader, None)
        if header is None or any(c not in header for c in COLUMNS if c not in OPTIONAL_COLUMNS):
            raise ModelError("results", lines.shown, "a sweep CSV with the header " + ",".join(COLUMNS))
        idx = {c: header.index(c) for c in COLUMNS if c in header}
        start = lines.pos
        for rec in reader:  # the csv reader reads no line past its record: lines.pos is the record's end
            if not rec:
                continue
            if any(len(x) > MAX_FIELD for x in rec):
                raise ValueError("field too long")
            row = {c: _parse_cell(c, rec[idx[c]]) if c in idx else cell({}, c) for c in COLUMNS}
            end = lines.pos
            yield row, start, end
            start = end
    except ModelError as exc:
        if exc.field == "results":
            raise
        raise ModelError("results", lines.shown, f"a well-formed sweep row (line {lines.n}: {exc})") from None
    except (IndexError, ValueError, csv.Error):
        raise ModelError(
            "results", lines.shown, f"a well-formed sweep row, cells of at most {MAX_FIELD} characters (line {lines.n})"
        ) from None


def read_results(path) -> list[dict]:
    """Read a sweep file (CSV or Parquet) back into typed rows (ints, bools, floats with
    NaN, None for empty counts). Lines starting with ``#`` before the header (a journal's
    fingerprint) are skipped."""
    return list(iter_results(path))


def iter_results(path, batch: int = 4096) -> Iterator[dict]:
    """:func:`read_results` one row at a time (a CSV line by line, a Parquet file ``batch``
    rows at a time): the rows of a file of any size, in the memory of a few."""
    p = Path(path)
    shown = str(path)
    if p.suffix.lower() not in SUFFIXES:
        raise ModelError("results", shown, "a sweep file ending in .csv or .parquet")
    if not p.is_file():
        raise ModelError("results", shown, "an existing sweep file")
    if p.suffix.lower() == ".parquet":
        need_parquet("results", path)
        yield from _parquet_rows(p, shown, batch)
        return
    with open(p, "rb") as fh:
        yield from (row for row, _, _ in csv_records(Lines(fh, shown)))
