"""Where a sweep's tasks run: :class:`LocalExecutor` (a process pool, or in-process) and :class:`DaskExecutor`.

Both yield ``fn(task)`` for every task *as they complete*; the sweep sorts the rows, so one
seed gives the same file whatever executed it.

>>> list(LocalExecutor(1).imap_unordered(abs, [-1, -2]))
[1, 2]
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable, Iterator, Sequence

from ebvs_hybrid.errors import ModelError

__all__ = ["DaskExecutor", "LocalExecutor"]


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
