"""ebvs_hybrid.analysis.executors: no orphans, no hang (issue 12).

A real ``ebvs sweep`` with two worker processes is killed (SIGKILL, SIGTERM): its workers
die with it and a caller reading its pipes is not left hanging. A scheduler address where a
listener accepts and never answers, or answers garbage, is one error within the deadline."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from ebvs_hybrid.analysis.executors import DaskExecutor, LocalExecutor, max_workers
from ebvs_hybrid.analysis.journal import journal_path, lock_path
from ebvs_hybrid.analysis.sweep import read_results
from ebvs_hybrid.cli import main as cli
from ebvs_hybrid.errors import ModelError

# The sweeps' worker processes load the C compiler's kernels from the shared cache (on the
# VM each process would trace them again: tests/conftest.py).
pytestmark = pytest.mark.compiled_c


def children(pid: int) -> list[int]:
    """The live processes whose parent is ``pid`` (Linux /proc)."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            fields = stat[stat.rfind(")") + 2 :].split()
            if int(fields[1]) == pid and fields[0] != "Z":
                out.append(int(d.name))
    return out


def alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat[stat.rfind(")") + 2] != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux") or os.cpu_count() < 2, reason="Linux /proc, 2 cores")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_workers_die_with_the_sweep(tmp_path, sig):
    out = tmp_path / "o.csv"
    argv = ["sweep", "paper-5.1", "--n", "2000", "--strategies", "hold,ibvs", "--engine", "continuous", "--quiet"]
    argv += ["--workers", "2", "--out", str(out)]
    proc = subprocess.Popen(
        [sys.executable, "-m", "ebvs_hybrid.cli.main", *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    try:
        deadline = time.monotonic() + 90
        workers = []
        while time.monotonic() < deadline and proc.poll() is None:
            workers = [p for p in children(proc.pid) if b"spawn_main" in Path(f"/proc/{p}/cmdline").read_bytes()]
            if len(workers) == 2 and journal_path(out).exists() and len(read_results(journal_path(out))) >= 1:
                break
            time.sleep(0.1)
        assert proc.poll() is None and len(workers) == 2, "the sweep ended before it was killed"
        everyone = children(proc.pid)
        os.kill(proc.pid, sig)
        _, err = proc.communicate(timeout=30)  # the workers do not hold the pipes open
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(alive(p) for p in everyone):
        time.sleep(0.1)
    assert not [p for p in everyone if alive(p)], "orphans left"
    assert len(read_results(journal_path(out))) >= 1 and not out.exists()  # the rows so far are kept
    if sig == signal.SIGTERM:  # a clean exit: one line, the lock gone
        assert proc.returncode == 128 + signal.SIGTERM and err.decode().splitlines() == ["ebvs: terminated"]
        assert not lock_path(out).exists()
    else:
        assert proc.returncode == -signal.SIGKILL


class Listener:
    """A TCP listener on 127.0.0.1 that accepts and then says nothing (or garbage)."""

    def __init__(self, reply: bytes = b""):
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.reply, self.conns = reply, []
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self):
        while True:
            try:
                c, _ = self.sock.accept()
            except OSError:
                return
            if self.reply:
                c.sendall(self.reply)
            self.conns.append(c)

    @property
    def address(self):
        return f"tcp://127.0.0.1:{self.sock.getsockname()[1]}"

    def close(self):
        for c in self.conns:
            c.close()
        self.sock.close()


@pytest.mark.parametrize("reply", [b"", b"\xff" * 64 + b"garbage"])
def test_a_listener_that_is_no_scheduler_is_one_error_within_the_deadline(reply):
    listener = Listener(reply)
    try:
        t0 = time.monotonic()
        with pytest.raises(ModelError, match="no scheduler answered"):
            DaskExecutor(listener.address, timeout=1.0)
        assert time.monotonic() - t0 < 10
    finally:
        listener.close()


def test_cli_scheduler_garbage_peer_and_other_schemes_are_one_line(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    listener = Listener(b"\x00\x01" * 40)
    try:
        for address in [listener.address, "tls://127.0.0.1:1", "ucx://127.0.0.1:1", "inproc://x:1"]:
            rc = cli.main(["sweep", "paper-5.2", "--n", "1", "--out", "x.csv", "--scheduler", address])
            err = capsys.readouterr().err
            assert rc == 2 and err.startswith("ebvs: error: --scheduler") and len(err.splitlines()) == 1, err
    finally:
        listener.close()
    assert not Path("x.csv").exists()


def test_library_misuse_of_the_executors_is_an_ebvs_error():
    for bad in [42, None, 1.5]:
        with pytest.raises(ModelError, match="scheduler"):
            DaskExecutor(bad)
    with pytest.raises(ModelError, match="retries"):
        DaskExecutor("tcp://127.0.0.1:1", retries=-1)
    for bad in [0, -1.0, "10", True, 1e9]:
        with pytest.raises(ModelError, match="probe_after"):
            DaskExecutor("tcp://127.0.0.1:1", probe_after=bad)
    with pytest.raises(ModelError, match="workers"):
        LocalExecutor(max_workers() + 1)


def test_workers_are_capped_by_cores_and_memory(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert 1 <= max_workers() <= len(os.sched_getaffinity(0))
    rc = cli.main(["sweep", "paper-5.2", "--n", "1", "--out", "x.csv", "--workers", "256"])
    err = capsys.readouterr().err
    assert rc == 2 and f"1..{max_workers()}" in err and "core" in err and len(err.splitlines()) == 1


@pytest.mark.parametrize("ahead", [None, 1, 6])
def test_windowed_bounds_the_tasks_in_flight_and_how_far_ahead(ahead):
    """At most 4 tasks in flight; with ``ahead``, task k is submitted only when every task
    before k - ahead + 1 has been yielded (a caller putting results back in order holds fewer
    than ``ahead``)."""
    from concurrent.futures import FIRST_COMPLETED, wait

    from ebvs_hybrid.analysis.executors import windowed

    lock, state, yielded = threading.Lock(), {"now": 0, "most": 0}, set()

    def task(x):
        with lock:
            state["now"] += 1
            state["most"] = max(state["most"], state["now"])
        time.sleep(0.001 * (x % 3))  # out of order
        return x

    def submit(x):
        low = min(set(range(50)) - yielded)
        assert ahead is None or x < low + ahead
        return pool.submit(task, x)

    with ThreadPoolExecutor(2) as pool:
        got = []
        for f in windowed(range(50), submit, lambda p: wait(p, return_when=FIRST_COMPLETED)[0], 4, ahead):
            got.append(f.result())
            yielded.add(got[-1])
            with lock:
                state["now"] -= 1
    assert sorted(got) == list(range(50)) and state["most"] <= 4


@contextlib.contextmanager
def _dask_cluster(**executor_kw):
    """A real ``dask scheduler`` and one ``dask worker`` in subprocesses, and a DaskExecutor on them."""
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    address = f"tcp://127.0.0.1:{port}"
    dask = [os.path.join(os.path.dirname(sys.executable), "dask")]
    quiet = dict(stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    scheduler = subprocess.Popen(
        [*dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"], **quiet
    )
    worker = subprocess.Popen([*dask, "worker", address, "--nthreads", "1", "--no-dashboard"], **quiet)
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                ex = DaskExecutor(address, timeout=2.0, **executor_kw)
                break
            except ModelError:
                assert time.monotonic() < deadline, "the scheduler did not start"
                time.sleep(0.3)
        yield ex, scheduler
    finally:
        for p in (scheduler, worker):
            with contextlib.suppress(ProcessLookupError):
                os.kill(p.pid, signal.SIGCONT)
            p.kill()
            p.wait()


def _sweep_then(ex, action):
    """An executor that runs ``action()`` once the first row has arrived."""

    class Then:
        def imap_unordered(self, fn, tasks, **kw):
            for k, row in enumerate(ex.imap_unordered(fn, tasks, **kw)):
                yield row
                if k == 0:
                    action()

    return Then()


def test_a_scheduler_lost_mid_sweep_is_one_error_and_the_rows_so_far_are_kept(tmp_path):
    from ebvs_hybrid.analysis.sweep import sweep

    with _dask_cluster() as (ex, scheduler):
        out = tmp_path / "lost.csv"
        t0 = time.monotonic()
        with pytest.raises(ModelError, match="lost mid-sweep"):
            sweep(
                "paper-5.1",
                40,
                1,
                "hold,ibvs",
                out,
                _sweep_then(ex, scheduler.kill),
                progress=False,
                engine="continuous",
            )
        assert time.monotonic() - t0 < 60
        ex.close()
        assert len(read_results(journal_path(out))) >= 1 and not out.exists() and not lock_path(out).exists()


def test_a_scheduler_that_stays_connected_but_falls_silent_is_caught_by_the_probe(tmp_path):
    """SIGSTOP: the scheduler's sockets stay open, nothing answers; the probe after
    ``probe_after`` seconds without a finished task reports it within its timeout."""
    from ebvs_hybrid.analysis.sweep import sweep

    with _dask_cluster(probe_after=1.0) as (ex, scheduler):
        out = tmp_path / "silent.csv"
        stop = _sweep_then(ex, lambda: os.kill(scheduler.pid, signal.SIGSTOP))
        t0 = time.monotonic()
        with pytest.raises(ModelError, match="lost mid-sweep") as err:
            sweep("paper-5.1", 40, 1, "hold,ibvs", out, stop, progress=False, engine="continuous")
        # Without the probe this would wait forever; the bound is generous for a loaded machine
        # (it once took over 30 s when six agents shared the two cores).
        assert time.monotonic() - t0 < 120 and "\n" not in str(err.value)
        assert len(read_results(journal_path(out))) >= 1 and not out.exists()
