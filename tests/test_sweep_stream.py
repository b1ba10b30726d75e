"""ebvs_hybrid.analysis.sweep_stream: chunks of runs streamed to the file in run order, the
same bytes whatever order they finish in, and memory that does not grow with n."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest
from helpers import rows_equal as same

from ebvs_hybrid.analysis import sweep_stream
from ebvs_hybrid.analysis.sweep import LocalExecutor, read_results, sweep, sweep_to_file
from ebvs_hybrid.analysis.sweep_files import write_results
from ebvs_hybrid.analysis.sweep_stream import (
    ChunkWriter,
    Tally,
    chunk_rows,
    chunk_size,
    chunk_starts,
    chunk_tasks,
    run_chunk,
)
from ebvs_hybrid.scenario.definition import load_scenario, scenario_to_toml
from ebvs_hybrid.scenario.perturbation import draw_valid_perturbations


def test_chunk_size_depends_on_n_and_the_engine_only():
    assert chunk_size(1, "sampled") == 1 and chunk_size(16, "sampled") == 2
    assert chunk_size(10**6, "sampled") == 2048 and chunk_size(10**6, "continuous") == 32


def test_chunk_tasks_cover_every_pair_once_and_skip_the_done_ones():
    tasks = list(chunk_tasks("paper-5.1", 20, ["ibvs", "hold"], "sampled", "auto", False, None, 1, 1.0))
    assert [(t[1], t[2], t[3]) for t in tasks] == [(c, 3 * c, min(20, 3 * c + 3)) for c in range(7)]
    done = np.zeros((20, 2), dtype=bool)
    done[:6] = True  # chunks 0 and 1 wholly done
    done[6, 1] = True  # chunk 2: hold of run 6 done
    tasks = list(chunk_tasks("paper-5.1", 20, ["ibvs", "hold"], "sampled", "auto", False, None, 1, 1.0, done))
    assert tasks[0][1] == 2 and tasks[0][4][0] == ("ibvs", None)
    assert tasks[0][4][1][0] == "hold" and tasks[0][4][1][1].tolist() == [7, 8]
    assert [t[1] for t in tasks] == [2, 3, 4, 5, 6]


def test_a_chunk_draws_the_sweeps_starts():
    sc = load_scenario("paper-5.1")
    q0s, redraws = chunk_starts(sc, 4, 9, 3, 1.0)
    d = draw_valid_perturbations(sc, 12, 3)
    np.testing.assert_array_equal(q0s, sc.q0[None, :] + np.radians(d.dq[4:9]))
    assert redraws == int(d.attempts[4:9].sum() - 5)
    task = ("paper-5.1", 1, 4, 9, [("hold", None), ("ibvs", np.array([5]))], 3, 1.0, "sampled", "auto", False, None)
    chunk = run_chunk((*task, True))  # encoded where it ran: CSV lines, an Arrow table, its tally
    rows = chunk.rows()
    assert same(rows, chunk_rows(task)[0]) and chunk.table.num_rows == chunk.n_rows == 6
    assert chunk.tally.redraws == redraws
    assert sum(chunk.tally.valid.values()) + 6 * chunk.tally.invalid == 6
    assert chunk.c == 1 and [(r["run"], r["strategy"]) for r in rows] == [(4, "hold"), (5, "hold"), (5, "ibvs")] + [
        (i, "hold") for i in (6, 7, 8)
    ]


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_chunks_arriving_in_any_order_give_the_same_file(tmp_path, suffix):
    rows = read_results_of_a_small_sweep(tmp_path)
    chunks = [rows[k : k + 4] for k in range(0, len(rows), 4)]
    files = []
    for order in (range(len(chunks)), reversed(range(len(chunks))), [1, 0, 2]):
        out = tmp_path / f"o{len(files)}{suffix}"
        with ChunkWriter(out, len(chunks)) as w:
            for c in order:
                w.add(c, chunks[c])
            w.commit()
        files.append(out.read_bytes())
    assert files[0] == files[1] == files[2]
    if suffix == ".csv":  # the sweep's own file, written the same way
        assert files[0] == (tmp_path / "small.csv").read_bytes()
    write_results(rows, tmp_path / f"whole{suffix}")  # the same rows as the non-streaming writer
    assert same(read_results(tmp_path / f"whole{suffix}"), read_results(out))


def read_results_of_a_small_sweep(tmp_path):
    sweep("paper-5.1", 6, 2, "hold,ibvs", tmp_path / "small.csv", LocalExecutor(1), progress=False)
    return read_results(tmp_path / "small.csv")


def test_an_interrupted_writer_leaves_no_file(tmp_path):
    out = tmp_path / "x.parquet"
    with pytest.raises(KeyboardInterrupt), ChunkWriter(out, 2) as w:
        w.add(1, read_results_of_a_small_sweep(tmp_path)[:2])
        raise KeyboardInterrupt
    assert not out.exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".x")]


def test_tally_counts_valid_converged_and_invalid_runs():
    t = Tally(["a", "b"])
    t.add(
        [
            dict(strategy="a", outcome="converged", converged=True),
            dict(strategy="b", outcome="timeout", converged=False),
            dict(strategy="a", outcome="invalid_start", converged=False),
            dict(strategy="b", outcome="invalid_start", converged=False),
        ]
    )
    assert (t.invalid, t.valid, t.converged) == (1, {"a": 1, "b": 1}, {"a": 1, "b": 0})
    t.merge(Tally(["a"], invalid=2, redraws=3, valid={"a": 4}, converged={"a": 4}))
    t.merge(Tally(["b"], invalid=5, valid={"b": 1}, converged={"b": 1}))  # its invalid runs: counted on "a"
    assert (t.invalid, t.redraws, t.valid, t.converged) == (3, 3, {"a": 5, "b": 2}, {"a": 5, "b": 1})


def _peak(path, n, tmp_path) -> int:
    """The Python-level peak (tracemalloc) of an in-process sweep of ``n`` starts."""
    tracemalloc.start()
    try:
        tally = sweep_to_file(str(path), n, 1, "hold", tmp_path / f"m{n}.parquet", LocalExecutor(1), progress=False)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
        assert sum(tally.valid.values()) + tally.invalid == n


@pytest.mark.compiled_c  # the production path, the C column loop (on the VM under tracemalloc: 2x the time)
def test_memory_does_not_grow_with_n(tmp_path, monkeypatch):
    """Chunks of 100 runs; a scenario of 6 frames (cheap): the peak of 10000 starts is within
    1.25 × that of 1000 (the rows, the starts and the tasks are not held; held, the rows
    alone would add ~15 MB)."""
    monkeypatch.setitem(sweep_stream.CHUNK, "sampled", 100)
    text = scenario_to_toml(load_scenario("paper-5.1"))
    assert "t_max_s = " in text
    path = tmp_path / "short.toml"
    lines = [("t_max_s = 0.2" if line.startswith("t_max_s = ") else line) for line in text.splitlines()]
    path.write_text("\n".join(lines) + "\n")
    _peak(path, 100, tmp_path)  # warm: the kernel compiled, the caches filled
    small, big = _peak(path, 1000, tmp_path), _peak(path, 10000, tmp_path)
    assert big <= 1.25 * small, (small, big)
    assert len(read_results(tmp_path / "m10000.parquet")) == 10000
