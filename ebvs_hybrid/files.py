"""Writing files whole or not at all.

Every output of the toolkit (metrics, trajectories, sweep results, reports, figures) goes
through :func:`atomic_path`: the content is written under a fresh temporary name in the
target's directory and renamed onto the target only once complete, so a killed process or a
failed write never leaves a half-written file behind. Files get the usual umask permissions.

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
from contextlib import contextmanager
from pathlib import Path

__all__ = ["atomic_path", "write_atomic"]


@contextmanager
def atomic_path(path):
    """Yield a temporary file name beside ``path``; on a clean exit rename it onto ``path``,
    on an exception remove it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.parent / f".{path.name}.{os.getpid()}.{secrets.token_hex(6)}.tmp"
    try:
        yield str(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_atomic(path, data: str | bytes):
    """Write ``data`` (text as UTF-8, or bytes) to ``path`` atomically."""
    raw = data.encode("utf-8") if isinstance(data, str) else data
    with atomic_path(path) as tmp, open(tmp, "xb") as fh:
        fh.write(raw)
