"""Where a sweep's tasks run: :class:`LocalExecutor` (a process pool, or in-process) and :class:`DaskExecutor`.

Both yield ``fn(task)`` for every task *as they complete*, with a bounded number of tasks in
flight (memory does not grow with the number of tasks beyond the task list itself) and, with
``ahead=k``, no task submitted ``k`` or more places after the earliest one not yet yielded
(:func:`windowed`): a caller that writes results in task order holds fewer than ``k`` of them.

No orphans: a local worker process asks the kernel to kill it when the sweep's process dies
(``prctl(PR_SET_PDEATHSIG, SIGKILL)`` on Linux) and runs a watchdog thread that exits when
its parent changes (every platform), so a SIGTERM or SIGKILL of the sweep never leaves its
workers running. No hang: every scheduler interaction has a deadline (:data:`SCHEDULER_TIMEOUT`).

>>> list(LocalExecutor(1).imap_unordered(abs, [-1, -2]))
[1, 2]
"""

from __future__ import annotations

import contextlib
import itertools
import os
import re
import sys
import threading
from collections.abc import Callable, Iterable, Iterator

from ebvs_hybrid.engines.work import available_bytes
from ebvs_hybrid.errors import ModelError

__all__ = ["DaskExecutor", "LocalExecutor", "die_with_parent", "max_workers", "probe_scheduler", "windowed"]

WORKER_BYTES = 300 * 2**20  # what a worker process holds once it has simulated (measured ~200 MB)
SCHEDULER_TIMEOUT = 10.0  # seconds: connecting, the handshake, a liveness probe
POLL = 10.0  # seconds without a finished task before the scheduler is probed (the default of probe_after)


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def max_workers() -> int:
    """The most local worker processes worth starting: one per core this process may run
    on, and no more than the available memory holds at :data:`WORKER_BYTES` each."""
    avail = available_bytes()
    by_memory = _cores() if avail is None else max(1, avail // WORKER_BYTES)
    return max(1, min(_cores(), by_memory))


def die_with_parent(parent: int) -> None:
    """A worker's initializer: die with the process that started it (``parent``), however
    that process dies. On Linux the kernel sends SIGKILL (``PR_SET_PDEATHSIG``); everywhere a
    daemon thread polls ``os.getppid()`` once a second and exits when it changed. A Ctrl-C
    is the parent's: the terminal sends SIGINT to the whole process group, and a worker that
    took it would print its own traceback; the worker ignores it, and the parent, interrupted,
    stops its workers at once."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        import ctypes

        with contextlib.suppress(OSError, AttributeError):  # no libc prctl: the watchdog alone
            ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL), 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
    if os.getppid() != parent:  # the parent died before the request took effect
        os._exit(1)

    def watch():
        import time

        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, name="ebvs-watchdog", daemon=True).start()


class LocalExecutor:
    """Runs tasks on this machine: a :class:`concurrent.futures.ProcessPoolExecutor` with
    ``workers`` processes (default and at most :func:`max_workers`), or in this process when
    ``workers == 1``. Worker processes are started with ``spawn`` (safe when the caller has
    threads running, e.g. a dask client) and die with this process (:func:`die_with_parent`).
    An interrupted run (Ctrl-C, an error) stops its workers at once."""

    def __init__(self, workers: int | None = None):
        cap = max_workers()
        if workers is None:
            workers = cap
        if not (isinstance(workers, int) and not isinstance(workers, bool) and 1 <= workers <= cap):
            raise ModelError("workers", workers, f"an integer in [1, {cap}] ({worker_limits()})")
        self.workers = workers

    def __repr__(self):
        return f"LocalExecutor(workers={self.workers})"

    @property
    def slots(self) -> int:
        """How many tasks run at once."""
        return self.workers

    def imap_unordered(self, fn: Callable, tasks: Iterable, ahead: int | None = None) -> Iterator:
        """``fn(task)`` for every task, yielded in completion order; at most twice as many
        tasks in flight as there are workers, none ``ahead`` or more places after the earliest
        unfinished one."""
        it = iter(tasks)
        first = list(itertools.islice(it, self.workers))  # the tasks are taken as they run (never listed)
        if self.workers == 1 or len(first) <= 1:
            for t in itertools.chain(first, it):
                yield fn(t)
            return
        tasks = itertools.chain(first, it)
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        ctx = multiprocessing.get_context("spawn")
        workers = len(first)  # no more processes than tasks
        pool = ProcessPoolExecutor(workers, mp_context=ctx, initializer=die_with_parent, initargs=(os.getpid(),))
        clean = False
        try:
            for f in windowed(tasks, lambda t: pool.submit(fn, t), _first_done, 2 * workers, ahead):
                yield f.result()
            clean = True
        finally:
            _stop(pool, clean)

    def close(self):
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def worker_limits() -> str:
    avail = available_bytes()
    mem = "" if avail is None else f", {avail / 2**30:.1f} GiB available at {WORKER_BYTES / 2**30:.1f} GiB a worker"
    return f"{_cores()} core(s){mem}"


def windowed(tasks, submit: Callable, wait_some: Callable, in_flight: int, ahead: int | None = None) -> Iterator:
    """The futures ``submit(task)`` of every task, yielded as ``wait_some(pending)`` (a set of
    done futures, possibly empty) reports them done. At most ``in_flight`` are pending, and
    task ``k`` is submitted only when ``k < low + ahead``, ``low`` the earliest task not yet
    yielded: a caller that puts the results back in task order holds fewer than ``ahead``.

    >>> from concurrent.futures import Future
    >>> def now(t):
    ...     f = Future(); f.set_result(t * 10); return f
    >>> [f.result() for f in windowed([1, 2, 3], now, set, 2, ahead=1)]
    [10, 20, 30]
    """
    it, finished = iter(tasks), set()
    pending: dict = {}
    nxt = low = 0
    more = True
    while True:
        while more and len(pending) < in_flight and (ahead is None or nxt < low + ahead):
            t = next(it, _END)
            if t is _END:
                more = False
                break
            pending[submit(t)] = nxt
            nxt += 1
        if not pending:
            return
        for f in wait_some(set(pending)):
            finished.add(pending.pop(f))
            while low in finished:  # the window slides past every finished task
                finished.remove(low)
                low += 1
            yield f


_END = object()


def _first_done(pending: set) -> set:
    from concurrent.futures import FIRST_COMPLETED, wait

    return wait(pending, return_when=FIRST_COMPLETED)[0]


def _stop(pool, clean: bool) -> None:
    """Shut the pool down; after an interruption or an error, kill its workers rather than
    wait for their tasks."""
    if clean:
        pool.shutdown(wait=True)
        return
    procs = list(getattr(pool, "_processes", {}).values())  # the stdlib has no public handle on them
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        p.kill()
    for p in procs:
        p.join(5)


_ADDRESS = re.compile(r"^(?:tcp://)?[A-Za-z0-9_.\-\[\]:]+:\d{1,5}$")
_ALLOWED = "the address of a running dask scheduler, e.g. tcp://127.0.0.1:8786"


def probe_scheduler(address: str, timeout: float = SCHEDULER_TIMEOUT) -> None:
    """Ask the scheduler at ``address`` who it is, within ``timeout`` seconds (connect,
    handshake, answer): a :class:`ModelError` for nothing listening, a listener that never
    answers, or a peer answering something else."""
    import asyncio

    async def identity():
        from distributed.comm import connect

        comm = await connect(address, timeout=timeout)
        try:
            await comm.write({"op": "identity"})
            return await comm.read()
        finally:
            comm.abort()

    try:
        answer = asyncio.run(asyncio.wait_for(identity(), timeout))
    except Exception as exc:
        raise ModelError("scheduler", address, f"{_ALLOWED} (no scheduler answered: {type(exc).__name__})") from None
    if not (isinstance(answer, dict) and answer.get("type") == "Scheduler"):
        raise ModelError("scheduler", address, f"{_ALLOWED} (it answered, but is not a dask scheduler)")


class DaskExecutor:
    """Runs tasks on a ``dask.distributed`` scheduler.

    ``address`` is a scheduler address (``tcp://host:port``), a ``LocalCluster`` (or any
    object with a ``scheduler_address``), or an existing ``Client`` (used as is, not
    closed). An address that is malformed, where nothing answers as a scheduler within
    ``timeout`` seconds, or a scheduler lost mid-sweep raises :class:`ModelError` (the rows
    already finished are in the sweep's journal). Tasks are submitted with ``pure=False``
    (each is run, never deduplicated) and ``retries`` (a task that fails, e.g. on a worker
    that died, runs again up to that many times) and gathered as they complete. When no task
    has finished for ``probe_after`` seconds (default :data:`POLL`, 10 s) the scheduler is
    asked who it is: one that stays connected but does not answer within ``timeout`` is
    reported lost, at most ``probe_after + timeout`` seconds (20 s by default) after it fell
    silent.
    """

    def __init__(self, address, timeout: float = SCHEDULER_TIMEOUT, retries: int = 3, probe_after: float = POLL):
        from distributed import Client

        if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
            raise ModelError("retries", retries, "an integer >= 0")
        for name, value in (("timeout", timeout), ("probe_after", probe_after)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value <= 3600:
                raise ModelError(name, value, "a number of seconds in (0, 3600]")
        self.retries, self.timeout, self.probe_after, self._own = retries, float(timeout), float(probe_after), True
        if isinstance(address, Client):
            self.client, self._own = address, False
            return
        if not isinstance(address, str):  # a cluster object of this process (no remote peer to probe)
            if not isinstance(getattr(address, "scheduler_address", None), str):
                raise ModelError("scheduler", repr(address), f"{_ALLOWED}, a LocalCluster or a Client")
            self.address = address.scheduler_address
            self.client = Client(address, timeout=self.timeout)
            return
        if not _ADDRESS.match(address.strip()):
            raise ModelError("scheduler", address, _ALLOWED)
        self.address = address.strip()
        probe_scheduler(self.address, self.timeout)
        try:
            self.client = Client(self.address, timeout=self.timeout)
        except Exception as exc:
            raise ModelError("scheduler", self.address, f"{_ALLOWED} ({type(exc).__name__})") from None

    def __repr__(self):
        return f"DaskExecutor({self.client.scheduler.address!r})"

    @property
    def slots(self) -> int:
        """How many tasks the cluster runs at once (its workers' threads; at least 1)."""
        try:
            return max(1, sum(self.client.nthreads().values()))
        except Exception:  # a scheduler that does not answer: the sweep's next call says so
            return 1

    def imap_unordered(self, fn: Callable, tasks: Iterable, ahead: int | None = None) -> Iterator:
        """``fn(task)`` for every task, yielded as they complete, at most twice the cluster's
        :attr:`slots` in flight (none ``ahead`` or more places after the earliest unfinished);
        a scheduler silent for ``probe_after`` seconds is probed, and one that is gone raises
        :class:`ModelError`."""
        live = set()  # submitted, not yet yielded

        def submit(t):
            f = self.client.submit(fn, t, pure=False, retries=self.retries)
            live.add(f)
            return f

        try:
            for f in windowed(tasks, submit, lambda pending: self._wait(pending)[0], 2 * self.slots, ahead):
                live.discard(f)
                yield self._result(f)
                f.release()
        finally:
            left = [f for f in live if not f.done()]
            if left and self.client.status == "running":
                with contextlib.suppress(Exception):
                    self.client.cancel(left)

    def _lost(self, why: str = "lost mid-sweep") -> ModelError:
        where = str(self.client.scheduler.address)
        return ModelError("scheduler", where, f"a scheduler that stays reachable ({why}; --resume continues)")

    def _wait(self, pending):
        from concurrent.futures import CancelledError

        from distributed import wait

        try:
            done, rest = wait(list(pending), timeout=self.probe_after, return_when="FIRST_COMPLETED")
        except TimeoutError:  # nothing finished for probe_after seconds: is the scheduler still there?
            if self.client.status != "running":
                raise self._lost() from None
            try:
                probe_scheduler(str(self.client.scheduler.address), self.timeout)
            except ModelError:  # connected, but it does not answer (stopped, hung, overloaded)
                raise self._lost(f"lost mid-sweep: no answer to a probe within {self.timeout:g} s") from None
            return set(), set(pending)
        except (OSError, CancelledError):  # the client cancels every future when it loses the scheduler
            raise self._lost() from None
        return set(done), set(rest)

    def _result(self, f):
        from concurrent.futures import CancelledError

        try:
            return f.result(timeout=self.timeout * 6)
        except (CancelledError, OSError, TimeoutError):
            raise self._lost() from None

    def close(self):
        if self._own:
            with contextlib.suppress(Exception):
                self.client.close(timeout=self.timeout)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
