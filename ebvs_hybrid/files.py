"""Writing files whole or not at all.

Every output of the toolkit (metrics, trajectories, sweep results, reports, figures) goes
through :func:`atomic_path`: the content is written under a fresh temporary name in the
target's directory and renamed onto the target only once complete, so a killed process or a
failed write never leaves a half-written file behind. Files get the usual umask permissions.
The content is flushed to disk (``fsync``) before the rename, so a full disk or an I/O
error fails the write and leaves the old file. A symbolic link at the target is replaced,
never followed (``rename`` acts on the link itself).

:func:`atomic_files` does the same for a set of files that belong together (a run's
metrics, trajectory and crossings; a report's page and figures): all are written into a
staging directory first and moved in only when every one is complete.

Example
-------
>>> import tempfile, pathlib
>>> p = pathlib.Path(tempfile.mkdtemp()) / "a.txt"
>>> write_atomic(p, "hello\\n")
>>> p.read_text()
'hello\\n'
"""

from __future__ import annotations

import os
import secrets
import shutil
import signal
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["atomic_files", "atomic_path", "write_atomic"]


def _fsync(path) -> None:
    fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextmanager
def atomic_path(path):
    """Yield a temporary file name beside ``path``; on a clean exit rename it onto ``path``,
    on an exception remove it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.parent / f".{path.name}.{os.getpid()}.{secrets.token_hex(6)}.tmp"
    try:
        yield str(tmp)
        _fsync(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_atomic(path, data: str | bytes):
    """Write ``data`` (text as UTF-8, or bytes) to ``path`` atomically."""
    raw = data.encode("utf-8") if isinstance(data, str) else data
    with atomic_path(path) as tmp, open(tmp, "xb") as fh:
        fh.write(raw)


@contextmanager
def atomic_files(directory) -> Iterator[Path]:
    """Yield a fresh staging directory inside ``directory``; on a clean exit move every
    file written there into ``directory`` (each an atomic rename, with SIGINT and SIGTERM
    held back until the last one is done), then remove the staging directory; on an
    exception remove it and leave ``directory``'s files as they were.

    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> with atomic_files(d) as stage:
    ...     _ = (stage / "a.txt").write_text("a")
    >>> sorted(p.name for p in d.iterdir())
    ['a.txt']
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    stage = directory / f".ebvs-staging-{os.getpid()}-{secrets.token_hex(6)}"
    stage.mkdir()
    try:
        yield stage
        names = sorted(p.name for p in stage.iterdir() if p.is_file() and not p.is_symlink())
        for name in names:
            _fsync(stage / name)
        held = {signal.SIGINT, signal.SIGTERM}
        old = signal.pthread_sigmask(signal.SIG_BLOCK, held)
        try:
            for name in names:
                os.replace(stage / name, directory / name)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
