"""The resume journal of a sweep, its fingerprint, and the lock that makes one sweep the only writer of an output.

Beside an output ``<name>`` (``.csv`` or ``.parquet``) a running sweep keeps

- ``<name>.lock``: an exclusive ``flock`` held for the whole sweep (the kernel drops it when
  the process dies, however it dies); a second sweep on the same output is refused;
- ``<name>.partial.csv``, the journal: a first line ``# ebvs sweep {json}`` holding the
  sweep's :func:`fingerprint`, the CSV header, then one whole row per line, appended
  as each chunk of runs finishes, in the order they finish (one ``write`` per chunk: a kill
  leaves whole lines and at most one line cut short);
- when it has finished, ``<name>.sweep.json``: the fingerprint of the rows in ``<name>``.

The fingerprint is what defines the rows: the scenario as simulated (its name and the
SHA-256 of its exact TOML export, so an edited file differs), the engine, the backend, the
seed, ``n``, the scale, the strategies (in order), whether the spec columns are filled, and
the project version. ``--resume`` refuses a journal (or a finished file) whose fingerprint
differs, naming the first entry that does. Every file is opened with ``O_NOFOLLOW``: a
symbolic link in place of one of them is refused, never followed.

>>> fp = {"scenario": "paper-5.2 sha256:ab", "seed": 1}
>>> first_difference(fp, dict(fp, seed=2))
('seed', 1, 2)
"""

from __future__ import annotations

import csv
import errno
import fcntl
import io
import json
import os
from pathlib import Path

from ebvs_hybrid.analysis.sweep_files import csv_line_cells
from ebvs_hybrid.analysis.sweep_rows import COLUMNS, scenario_fingerprint
from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.files import write_atomic

__all__ = [
    "MAGIC",
    "Journal",
    "OutputLock",
    "check_same_sweep",
    "fingerprint",
    "finish",
    "first_difference",
    "journal_path",
    "lock_path",
    "meta_path",
    "open_nofollow",
]

MAGIC = "# ebvs sweep "


def journal_path(out_path) -> Path:
    """Where a sweep appends its rows as they finish: the sidecar ``<name>.partial.csv``
    (the output itself is written whole at the end, so a finished file is replaced only
    by a complete one)."""
    out = Path(out_path)
    return out.with_name(out.name + ".partial.csv")


def lock_path(out_path) -> Path:
    """The lock file of an output: ``<name>.lock``."""
    out = Path(out_path)
    return out.with_name(out.name + ".lock")


def meta_path(out_path) -> Path:
    """The fingerprint of a finished output: ``<name>.sweep.json``."""
    out = Path(out_path)
    return out.with_name(out.name + ".sweep.json")


def fingerprint(sc, *, engine: str, backend: str, seed: int, n: int, scale: float, strategies, specs: bool) -> dict:
    """What defines a sweep's rows (see the module docstring), as a JSON-able dict."""
    from ebvs_hybrid.version import __version__

    return {
        "scenario": scenario_fingerprint(sc),
        "engine": str(engine),
        "backend": str(backend),
        "seed": int(seed),
        "n": int(n),
        "scale": repr(float(scale)),
        "strategies": list(strategies),
        "specs": bool(specs),
        "version": __version__,
    }


def first_difference(theirs: dict, ours: dict):
    """``(entry, their value, our value)`` of the first entry that differs, or None."""
    for k in ours:
        if theirs.get(k) != ours[k]:
            return k, theirs.get(k), ours[k]
    for k in theirs:
        if k not in ours:
            return k, theirs[k], None
    return None


def open_nofollow(path: Path, flags: int, field: str = "out") -> int:
    """``os.open`` that refuses a symbolic link (``O_NOFOLLOW``) in one line."""
    try:
        return os.open(path, flags | os.O_NOFOLLOW | os.O_CLOEXEC, 0o666)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise ModelError(field, str(path), "a path that is not a symbolic link") from None
        raise


class OutputLock:
    """An exclusive, non-blocking ``flock`` on ``<out>.lock`` for the life of a sweep."""

    def __init__(self, out: Path):
        self.out, self.path, self.fd = out, lock_path(out), -1

    def __enter__(self):
        self.path.parent.mkdir(parents=True, exist_ok=True)
        while True:
            fd = open_nofollow(self.path, os.O_RDWR | os.O_CREAT)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.read(fd, 32).decode("ascii", "replace").strip() or "another process"
                os.close(fd)
                raise ModelError(
                    "out", str(self.out), f"an output no other sweep is writing (pid {holder} holds {self.path.name})"
                ) from None
            try:  # the file we locked may have been unlinked by a sweep that just finished
                same = os.path.samestat(os.fstat(fd), os.stat(self.path, follow_symlinks=False))
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self.fd = fd
        return self

    def __exit__(self, *exc):
        self.path.unlink(missing_ok=True)  # while still holding it: the next sweep makes a new one
        os.close(self.fd)


class Journal:
    """The incremental CSV: the fingerprint line and the header once, then one complete
    line per row, flushed. ``append=True`` continues an existing journal."""

    def __init__(self, path: Path, fp: dict, append: bool):
        self.path, self.fp, self.append_mode = path, fp, append

    def __enter__(self):
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if self.append_mode and self.path.exists():
            self.fd = open_nofollow(self.path, os.O_WRONLY | os.O_APPEND)
        else:
            self.fd = open_nofollow(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL)
            self._write_text(MAGIC + json.dumps(self.fp, sort_keys=True) + "\n")
            self._write(COLUMNS)
        return self

    def _write_text(self, text: str):
        data = text.encode("utf-8")
        while data:  # one write per line in practice: a kill leaves whole lines
            data = data[os.write(self.fd, data) :]

    def _write(self, cells):
        buf = io.StringIO()
        csv.writer(buf).writerow(cells)
        self._write_text(buf.getvalue())

    def append(self, row: dict):
        self._write(csv_line_cells(row))

    def append_text(self, text: str):
        """Whole CSV lines (a finished chunk's rows) in one write."""
        self._write_text(text)

    def __exit__(self, *exc):
        os.close(self.fd)


def check_same_sweep(shown: str, theirs: dict, fp: dict) -> None:
    """Refuse (one :class:`ModelError` naming the first entry that differs) rows whose
    fingerprint ``theirs`` is not this sweep's ``fp``."""
    diff = first_difference(theirs, fp)
    if diff is not None:
        k, a, b = diff
        raise ModelError("resume", shown, f"the journal of this same sweep (its {k} is {a!r}, this sweep's {b!r})")


def finish(out: Path, fp: dict) -> None:
    """Once the complete sorted rows have replaced ``out`` (atomically: the sweep's
    :class:`~ebvs_hybrid.analysis.sweep_stream.ChunkWriter`), record their fingerprint, then
    drop the journal: a kill at any point leaves either the journal or a finished file."""
    write_atomic(meta_path(out), json.dumps(fp, sort_keys=True, indent=1) + "\n")
    journal_path(out).unlink(missing_ok=True)
