"""Sweeps that lose nothing (issue 5): rows appended as they finish, ``--resume`` after a
SIGKILL, a Dask worker killed mid-sweep. The reference is always an uninterrupted sweep."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import tracemalloc

import pytest
from helpers import rows_equal as same

import ebvs_hybrid.analysis.sweep as sweep_mod
from ebvs_hybrid.analysis import sweep_stream
from ebvs_hybrid.analysis.journal import meta_path
from ebvs_hybrid.analysis.sweep import COLUMNS, LocalExecutor, journal_path, read_results, sweep, sweep_to_file
from ebvs_hybrid.analysis.sweep_resume import Resumed, scan
from ebvs_hybrid.cli import main as cli
from ebvs_hybrid.errors import ModelError

# The sweeps' worker processes load the C compiler's kernels from the shared cache (on the
# VM each process would trace them again), and the memory test measures the production
# path, the C column loop (tests/conftest.py).
pytestmark = pytest.mark.compiled_c

SCENARIO = "paper-5.1"
STRATEGIES = ["hold", "ibvs"]


def keys(rows):
    return [(r["run"], r["strategy"]) for r in rows]


class Watch:
    """An in-process executor that calls ``after(k)`` when the sweep asks for the chunk after
    the k-th one, i.e. once the sweep has appended chunks 1..k to its journal (a chunk is one
    run of every strategy in these small sweeps)."""

    def __init__(self, after):
        self.inner, self.after = LocalExecutor(1), after

    def imap_unordered(self, fn, tasks, **kw):
        for k, row in enumerate(self.inner.imap_unordered(fn, tasks, **kw), start=1):
            yield row
            self.after(k)

    def close(self):
        pass


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted sweep: 6 runs x 2 strategies, sampled engine."""
    out = tmp_path_factory.mktemp("ref") / "ref.csv"
    return sweep(SCENARIO, 6, 5, STRATEGIES, out, LocalExecutor(1), progress=False)


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_each_chunk_is_in_the_journal_as_soon_as_it_is_finished(tmp_path, reference, suffix):
    out = tmp_path / f"inc{suffix}"
    seen = []

    def after(k):
        rows = read_results(journal_path(out))  # readable at every moment
        seen.append(len(rows))
        assert len(rows) == 2 * k
        assert not out.exists()  # renamed onto the output at the end

    rows = sweep(SCENARIO, 6, 5, STRATEGIES, out, Watch(after), progress=False)
    assert seen == list(range(2, 13, 2))
    assert same(rows, reference) and same(read_results(out), reference)
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name, meta_path(out).name]  # the journal is gone


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_interrupted_then_resumed_equals_uninterrupted(tmp_path, reference, suffix, monkeypatch):
    out = tmp_path / f"int{suffix}"

    def stop(k):
        if k == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sweep(SCENARIO, 6, 5, STRATEGIES, out, Watch(stop), progress=False)
    # A kill in the middle of a chunk's write leaves some of its lines and half a row:
    # resume drops the half row and runs the chunk's missing pair only.
    text = journal_path(out).read_text()
    journal_path(out).write_text(text[: text.rstrip("\n").rfind("\n") + 1])
    partial = read_results(journal_path(out))
    assert len(partial) == 5
    with open(journal_path(out), "a") as fh:
        fh.write("2,ibvs,tr")
    ran = []
    real = sweep_mod.run_chunk

    def run(task):
        _, _, a, b, entries = task[:5]
        ran.extend((int(r), s) for s, runs in entries for r in (range(a, b) if runs is None else runs))
        return real(task)

    monkeypatch.setattr(sweep_mod, "run_chunk", run)
    rows = sweep(SCENARIO, 6, 5, STRATEGIES, out, LocalExecutor(1), progress=False, resume=True)
    assert same(rows, reference) and same(read_results(out), reference)
    assert len(ran) == 12 - 5 and not set(ran) & set(keys(partial))  # only the missing pairs ran
    # Resuming a finished sweep runs nothing and changes nothing.
    ran.clear()
    rows = sweep(SCENARIO, 6, 5, STRATEGIES, out, LocalExecutor(1), progress=False, resume=True)
    assert ran == [] and same(rows, reference) and same(read_results(out), reference)
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name, meta_path(out).name]


def test_resume_refuses_the_rows_of_another_sweep(tmp_path):
    out = tmp_path / "other.csv"
    sweep(SCENARIO, 3, 1, STRATEGIES, out, LocalExecutor(1), progress=False)
    before = out.read_bytes()
    for args in [dict(seed=2), dict(strategies=["predict"]), dict(n=2)]:
        kw = dict(n=3, seed=1, strategies=STRATEGIES) | args
        with pytest.raises(ModelError, match="resume"):
            sweep(SCENARIO, kw["n"], kw["seed"], kw["strategies"], out, LocalExecutor(1), progress=False, resume=True)
    assert out.read_bytes() == before  # refused before anything was written


@pytest.mark.parametrize("workers, suffix", [(1, ".csv"), (2, ".parquet")])
def test_cli_sweep_killed_with_sigkill_then_resumed(tmp_path, capsys, workers, suffix):
    """The real thing: `ebvs sweep` in a subprocess, SIGKILL after some rows, `--resume`: the
    bytes of an uninterrupted sweep, on one worker and on a pool of two."""
    out = tmp_path / f"k{suffix}"
    argv = [
        "sweep",
        SCENARIO,
        "--n",
        "6",
        "--seed",
        "5",
        "--strategies",
        ",".join(STRATEGIES),
        "--workers",
        str(workers),
        "--engine",
        "continuous",
        "--out",
        str(out),
    ]
    proc = subprocess.Popen(
        [sys.executable, "-m", "ebvs_hybrid.cli.main", *argv], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if (
                journal_path(out).exists() and journal_path(out).read_bytes().count(b"\n") >= 2 + 3
            ):  # fingerprint, header, 3 rows
                break
            time.sleep(0.02)
        assert proc.poll() is None, "the sweep finished before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    partial = read_results(journal_path(out))  # whatever the kill left is readable
    assert 3 <= len(partial) < 12 and len(set(keys(partial))) == len(partial)
    assert cli.main(argv + ["--resume"]) == 0
    resumed = read_results(out)
    fresh = tmp_path / f"fresh{suffix}"
    assert cli.main([a if a != str(out) else str(fresh) for a in argv]) == 0
    capsys.readouterr()
    assert out.read_bytes() == fresh.read_bytes()
    assert keys(resumed) == [(i, s) for i in range(6) for s in STRATEGIES]  # sorted, none lost or doubled


def test_cli_resume_flag_bad_file_is_one_line(tmp_path, capsys):
    out = tmp_path / "bad.csv"
    out.write_text("not,a,sweep\n1,2,3\n")
    rc = cli.main(["sweep", SCENARIO, "--n", "2", "--out", str(out), "--workers", "1", "--resume"])
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith("ebvs: error: ") and len(err.splitlines()) == 1


class KillOneWorker:
    """Wraps a DaskExecutor: after the first row arrives, SIGKILLs a worker process that is
    running a task (the nanny starts a new one; the scheduler reschedules the lost task)."""

    def __init__(self, inner):
        self.inner, self.killed = inner, None

    def imap_unordered(self, fn, tasks, **kw):
        for row in self.inner.imap_unordered(fn, tasks, **kw):
            yield row
            if self.killed is None:
                client = self.inner.client
                pids = client.run(os.getpid)
                busy = [w for w, ks in client.processing().items() if ks and w in pids]
                victim = busy[0] if busy else sorted(pids)[0]
                os.kill(pids[victim], signal.SIGKILL)
                self.killed = (victim, pids[victim], bool(busy))

    def close(self):
        self.inner.close()


def test_dask_worker_killed_mid_sweep_loses_nothing(tmp_path):
    import distributed

    from ebvs_hybrid.analysis.sweep import DaskExecutor

    n, seed = 4, 5
    local = sweep(
        SCENARIO, n, seed, STRATEGIES, tmp_path / "local.csv", LocalExecutor(1), progress=False, engine="continuous"
    )
    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    )
    try:
        ex = KillOneWorker(DaskExecutor(cluster.scheduler_address, retries=3))
        try:
            rows = sweep(
                SCENARIO, n, seed, STRATEGIES, tmp_path / "dask.parquet", ex, progress=False, engine="continuous"
            )
        finally:
            ex.close()
    finally:
        cluster.close()
    assert ex.killed is not None and ex.killed[2], "no worker was busy when one was killed"
    assert same(rows, local) and same(read_results(tmp_path / "dask.parquet"), local)
    assert list(rows[0]) == COLUMNS


def _scenario_file(tmp_path):
    from ebvs_hybrid.scenario.definition import load_scenario, scenario_to_toml

    path = tmp_path / "edited.toml"
    path.write_text(scenario_to_toml(load_scenario(SCENARIO)))
    return path


def _edit(path):
    text = path.read_text()
    assert "tolerance_px = 0.5\n" in text
    path.write_text(text.replace("tolerance_px = 0.5\n", "tolerance_px = 0.75\n", 1))


class WatchPool(Watch):
    """Watch on a real pool of spawned workers (each loads the scenario itself)."""

    def __init__(self, after, workers: int = 2):
        self.inner, self.after = LocalExecutor(workers), after


def test_a_worker_refuses_a_scenario_edited_during_the_sweep(tmp_path):
    """Each task carries the scenario's fingerprint: a worker process that (re)loads the file
    after it was edited refuses it with one ModelError, the sweep stops, the journal keeps
    the rows made from the planned scenario and no output is written."""
    path = _scenario_file(tmp_path)
    out = tmp_path / "s.csv"

    def after(k):
        if k == 1:
            _edit(path)

    # 8 runs: when the edit lands (after the second chunk) at most the two workers' chunks
    # are under way, so some chunk is loaded after it (with 3 runs both workers could already
    # hold the last ones, and the sweep would finish unrefused).
    with pytest.raises(ModelError, match="changed during the sweep") as err:
        sweep(path, 8, 1, STRATEGIES, out, WatchPool(after), progress=False)
    # one line naming the field and the file (a value over 80 characters is shortened, so only its start)
    assert "\n" not in str(err.value) and str(err.value).startswith(f"scenario: got '{str(path)[:40]}")
    kept = read_results(journal_path(out))
    assert 1 <= len(kept) < 16 and not out.exists()
    reference = sweep(SCENARIO, 8, 1, STRATEGIES, tmp_path / "ref.csv", LocalExecutor(1), progress=False)
    by_key = {(r["run"], r["strategy"]): r for r in reference}
    assert same(kept, [by_key[k] for k in keys(kept)])  # the kept rows are the planned scenario's


def test_cli_sweep_stops_with_one_line_when_the_scenario_is_edited(tmp_path, monkeypatch, capsys):
    path = _scenario_file(tmp_path)
    out = tmp_path / "cli.csv"
    real, ran = sweep_mod.run_chunk, []

    def run_then_edit(task):
        row = real(task)
        ran.append(task)
        if len(ran) == 1:
            _edit(path)
        return row

    monkeypatch.setattr(sweep_mod, "run_chunk", run_then_edit)
    rc = cli.main(["sweep", str(path), "--n", "3", "--strategies", "hold,ibvs", "--workers", "1", "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("ebvs: error: scenario")
    assert "changed during the sweep" in err[0] and "--resume" in err[0]
    assert len(read_results(journal_path(out))) == 2 and not out.exists()  # the first chunk: run 0, both strategies


class StopAfter:
    """An in-process executor interrupted (as by Ctrl-C) once ``k`` chunks reached the journal."""

    def __init__(self, k):
        self.k = k

    def imap_unordered(self, fn, tasks, **kw):
        for i, chunk in enumerate(LocalExecutor(1).imap_unordered(fn, tasks, **kw)):
            if i == self.k:
                raise KeyboardInterrupt
            yield chunk

    def close(self):
        pass


def _short_scenario(tmp_path):
    """paper-5.1 cut to 0.2 s (a few frames a run: cheap)."""
    from ebvs_hybrid.scenario.definition import load_scenario, scenario_to_toml

    text = scenario_to_toml(load_scenario(SCENARIO))
    assert "t_max_s = " in text
    path = tmp_path / "short.toml"
    path.write_text("\n".join("t_max_s = 0.2" if x.startswith("t_max_s = ") else x for x in text.splitlines()) + "\n")
    return path


def _resume_peak(path, journalled: int, tmp_path) -> int:
    """The Python-level peak (tracemalloc) of resuming a sweep of ``journalled + 100`` starts
    killed after ``journalled`` of them (chunks of 100): the resume runs one chunk and writes
    every row."""
    n, out = journalled + 100, tmp_path / f"r{journalled}.parquet"
    with pytest.raises(KeyboardInterrupt):
        sweep_to_file(str(path), n, 1, "hold", out, StopAfter(journalled // 100), progress=False)
    assert sum(1 for line in journal_path(out).open()) == 2 + journalled
    tracemalloc.start()
    try:
        tally = sweep_to_file(str(path), n, 1, "hold", out, LocalExecutor(1), progress=False, resume=True)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
        assert sum(tally.valid.values()) + tally.invalid == n


def test_resume_memory_does_not_grow_with_the_journalled_rows(tmp_path, monkeypatch):
    """A resume from a journal of 10⁴ rows peaks within 1.25 × one from 10³ (the journalled
    rows are read back a chunk at a time, never all held: held, they alone would add ~15 MB),
    and writes the file of an uninterrupted sweep."""
    monkeypatch.setitem(sweep_stream.CHUNK, "sampled", 100)
    path = _short_scenario(tmp_path)
    _resume_peak(path, 800, tmp_path)  # warm: the kernel compiled, the caches filled
    small, big = _resume_peak(path, 1000, tmp_path), _resume_peak(path, 10000, tmp_path)
    assert big <= 1.25 * small, (small, big)
    fresh = tmp_path / "fresh.parquet"
    sweep_to_file(str(path), 1100, 1, "hold", fresh, LocalExecutor(1), progress=False)
    assert (tmp_path / "r1000.parquet").read_bytes() == fresh.read_bytes()


def test_scan_keeps_flags_and_byte_ranges_not_rows(tmp_path, reference):
    """The scan of a journal: a flag per journalled pair, each chunk's lines as byte ranges
    (one per write), the rows read back from them equal to the journalled ones."""
    out = tmp_path / "s.csv"
    with pytest.raises(KeyboardInterrupt):
        sweep(SCENARIO, 6, 5, STRATEGIES, out, StopAfter(4), progress=False)
    fp = __import__("json").loads(journal_path(out).read_text().splitlines()[0][len("# ebvs sweep ") :])
    from ebvs_hybrid.analysis.sweep_rows import cached_scenario

    r = scan(out, fp, cached_scenario(SCENARIO), 6, STRATEGIES, 1, 5, 1.0)
    assert r.n_rows == 8 and r.done.tolist() == [[True, True]] * 4 + [[False, False]] * 2
    assert [r.whole(c) for c in range(6)] == [True] * 4 + [False] * 2
    assert all(len(r.spans(c)) == 1 and r.spans(c)[0][2] == 2 for c in range(4)) and r.spans(4) == []
    by_key = {(x["run"], x["strategy"]): x for x in reference}
    assert same([x for c in range(4) for x in r.rows(c)], [by_key[k] for k in keys(read_results(journal_path(out)))])
    assert Resumed.nothing(journal_path(out), 6, 1).done is None


def test_a_chunk_journalled_in_two_places_is_read_from_both(tmp_path, reference):
    """Chunk 2 half written, then chunk 3 (as when a resume on two workers finishes chunk 3
    before chunk 2's missing pair): the next resume appends chunk 2's other row after chunk
    3, killed again; the last resume reads chunk 2 from both places."""
    out = tmp_path / "two.csv"
    with pytest.raises(KeyboardInterrupt):
        sweep(SCENARIO, 6, 5, STRATEGIES, out, StopAfter(4), progress=False)
    lines = journal_path(out).read_text().splitlines(keepends=True)
    assert len(lines) == 2 + 8
    journal_path(out).write_text("".join(lines[:7] + lines[8:]))  # chunk 2's second row dropped
    with pytest.raises(KeyboardInterrupt):
        sweep(SCENARIO, 6, 5, STRATEGIES, out, StopAfter(1), progress=False, resume=True)
    fp = __import__("json").loads(lines[0][len("# ebvs sweep ") :])
    from ebvs_hybrid.analysis.sweep_rows import cached_scenario

    r = scan(out, fp, cached_scenario(SCENARIO), 6, STRATEGIES, 1, 5, 1.0)
    assert [len(r.spans(c)) for c in range(6)] == [1, 1, 2, 1, 0, 0] and r.whole(2)
    assert same(sorted(r.rows(2), key=lambda x: STRATEGIES.index(x["strategy"])), reference[4:6])
    rows = sweep(SCENARIO, 6, 5, STRATEGIES, out, LocalExecutor(1), progress=False, resume=True)
    assert same(rows, reference)
