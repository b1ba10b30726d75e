"""ebvs_hybrid.analysis.sweep: reproducible perturbations, executors that agree, file round-trips and
the `ebvs sweep` command. Kept small (a few runs, sampled engine)."""

import math
import re

import numpy as np
import pytest
from helpers import rows_equal as same

from ebvs_hybrid import load_scenario
from ebvs_hybrid.analysis.sweep import (
    COLUMNS,
    INVALID_START,
    DaskExecutor,
    LocalExecutor,
    draw_perturbations,
    read_results,
    run_one,
    sweep,
    write_results,
)
from ebvs_hybrid.cli import main as cli
from ebvs_hybrid.scenario.perturbation import draw_valid_perturbations

SCENARIO = "paper-5.1"
STRATEGIES = ["ibvs", "hold", "predict"]
N, SEED = 6, 11


@pytest.fixture(scope="module")
def local_rows(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "local.csv"
    return sweep(SCENARIO, N, SEED, STRATEGIES, out, LocalExecutor(workers=1), progress=False)


@pytest.fixture(scope="module")
def dask_cluster():
    import distributed

    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    )
    try:
        yield cluster
    finally:
        cluster.close()


def test_rows_have_the_documented_columns(local_rows):
    assert len(local_rows) == N * len(STRATEGIES)
    assert [(r["run"], r["strategy"]) for r in local_rows] == [(i, s) for i in range(N) for s in STRATEGIES]
    for r in local_rows:
        assert list(r) == COLUMNS
        dq = np.array([r[f"dq{j}_deg"] for j in range(1, 8)])
        assert r["dq_norm_deg"] == pytest.approx(np.linalg.norm(dq))
        if r["converged"]:
            assert r["outcome"] == "converged" and np.isfinite(r["t_converge"])
        else:
            assert math.isnan(r["t_converge"])
    # at least one real simulation in the sample (not only invalid starts)
    assert any(r["outcome"] != INVALID_START for r in local_rows)


def test_perturbation_columns_match_the_draws(local_rows):
    dq = draw_valid_perturbations(SCENARIO, N, SEED).dq  # the first draws, the invalid ones redrawn
    got = np.array([[r[f"dq{j}_deg"] for j in range(1, 8)] for r in local_rows if r["strategy"] == "ibvs"])
    np.testing.assert_allclose(got, dq, atol=1e-9)


def test_draw_for_run_i_does_not_depend_on_n():
    sc = load_scenario(SCENARIO)
    small = draw_perturbations(sc, 5, 123)
    big = draw_perturbations(sc, 40, 123)
    assert small.shape == (5, 7) and big.shape == (40, 7)
    np.testing.assert_array_equal(small, big[:5])
    np.testing.assert_allclose(draw_perturbations(sc, 5, 123, scale=3.0), 3.0 * small, rtol=1e-15)
    assert not np.array_equal(draw_perturbations(sc, 5, 124), small)
    # the spread is the scenario's joint_sigma_deg
    assert np.std(draw_perturbations(sc, 400, 5)) == pytest.approx(sc.joint_sigma_deg, rel=0.1)


def test_two_local_workers_give_the_same_rows(local_rows, tmp_path):
    rows = sweep(SCENARIO, N, SEED, STRATEGIES, tmp_path / "two.csv", LocalExecutor(workers=2), progress=False)
    assert same(rows, local_rows)
    assert same(read_results(tmp_path / "two.csv"), local_rows)


def test_csv_and_parquet_round_trip(local_rows, tmp_path):
    write_results(local_rows, tmp_path / "r.csv")
    write_results(local_rows, tmp_path / "r.parquet")
    assert same(read_results(tmp_path / "r.csv"), local_rows)
    assert same(read_results(tmp_path / "r.parquet"), local_rows)
    # nothing but the result is left in the directory (atomic write, no temp files)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.csv", "r.parquet"]


def test_invalid_starts_are_rows_not_crashes(tmp_path):
    rows = sweep(
        SCENARIO,
        4,
        3,
        ["ibvs", "predict"],
        tmp_path / "bad.parquet",
        LocalExecutor(workers=1),
        scale=400.0,  # σ = 800°: no draw of 20 is inside the joint limits
        progress=False,
    )
    assert len(rows) == 8
    assert all(r["outcome"] == INVALID_START and r["converged"] is False for r in rows)
    assert all(re.fullmatch(r"joint \d at -?[\d.]+° beyond \[-\d+, \d+\]°", r["invalid_reason"]) for r in rows)
    assert all(r["images_processed"] is None and math.isnan(r["final_error_px"]) for r in rows)
    assert all(r["dq_norm_deg"] > 0 for r in rows)
    assert same(read_results(tmp_path / "bad.parquet"), rows)
    # run_one on its own, too
    sc = load_scenario(SCENARIO)
    far = sc.q0 + np.radians(400.0)
    assert run_one(SCENARIO, 0, far, "hold")["outcome"] == INVALID_START


def test_dask_cluster_gives_the_local_rows(dask_cluster, local_rows, tmp_path):
    with DaskExecutor(dask_cluster.scheduler_address) as ex:
        rows = sweep(SCENARIO, N, SEED, STRATEGIES, tmp_path / "dask.parquet", ex, progress=False)
    assert same(rows, local_rows)
    assert same(read_results(tmp_path / "dask.parquet"), local_rows)


def test_the_file_is_the_same_bytes_whatever_ran_it(dask_cluster, tmp_path):
    """Streamed chunk by chunk in run order: one worker, two, a Dask cluster of two give the
    same Parquet file (a row group per chunk) and the same CSV file, byte for byte."""
    n = 40  # 8 chunks of 5 runs
    for suffix in (".parquet", ".csv"):
        files = []
        for name, ex in (("one", LocalExecutor(1)), ("two", LocalExecutor(2)), ("dask", None)):
            out = tmp_path / f"{name}{suffix}"
            if ex is None:
                with DaskExecutor(dask_cluster.scheduler_address) as dx:
                    sweep(SCENARIO, n, SEED, "ibvs,hold", out, dx, progress=False)
            else:
                sweep(SCENARIO, n, SEED, "ibvs,hold", out, ex, progress=False)
            files.append(out.read_bytes())
        assert files[0] == files[1] == files[2], suffix
    import pyarrow.parquet as pq

    assert pq.ParquetFile(tmp_path / "one.parquet").metadata.num_row_groups == 8


def test_cli_sweep_writes_and_summarises(tmp_path, capsys):
    out = tmp_path / "cli.csv"
    rc = cli.main(
        [
            "sweep",
            SCENARIO,
            "--n",
            "3",
            "--seed",
            "2",
            "--strategies",
            "ibvs,predict",
            "--out",
            str(out),
            "--workers",
            "1",
        ]
    )
    assert rc == 0
    text = capsys.readouterr().out.strip().splitlines()
    assert len(text) == 1 and "ibvs" in text[0] and "predict" in text[0]
    assert re.search(r"\b0 invalid start\(s\) \(\d+ invalid draw\(s\) redrawn\)", text[0]), text[0]
    rows = read_results(out)
    assert [(r["run"], r["strategy"]) for r in rows] == [(i, s) for i in range(3) for s in ("ibvs", "predict")]


@pytest.mark.parametrize(
    "args, field",
    [
        (["--n", "0"], "--n"),
        (["--n", "three"], "--n"),
        (["--n", str(10**15)], "--n"),  # the done flags alone would not fit
        (["--strategies", "ibvs,teleport"], "strategies"),
        (["--out", "{tmp}/r.xlsx"], "--out"),
        (["--scale", "-1"], "--scale"),
        (["--scheduler", "not an address"], "--scheduler"),
        (["--workers", "0"], "--workers"),
    ],
)
def test_cli_bad_input_is_one_line_and_exit_2(args, field, tmp_path, capsys):
    base = {"--n": "2", "--out": "{tmp}/r.csv"}
    argv = ["sweep", SCENARIO]
    for k, v in base.items():
        if k not in args:
            argv += [k, v]
    argv += args
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    rc = cli.main(argv)
    err = capsys.readouterr().err
    assert rc == 2
    assert len(err.strip().splitlines()) == 1 and err.startswith("ebvs: error:") and field in err
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_parquet_without_its_extra_is_one_line_before_any_work(tmp_path):
    """Without pyarrow (hidden from the import system in a fresh interpreter) a .parquet
    output is refused up front: exit 2, one line naming the extra, nothing written."""
    import subprocess
    import sys

    out = tmp_path / "s.parquet"
    code = (
        "import sys; sys.modules['pyarrow'] = None; from ebvs_hybrid.cli.main import main; "
        f"sys.exit(main(['sweep', 'paper-5.1', '--n', '2', '--workers', '1', '--out', {str(out)!r}]))"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "pip install 'ebvs-hybrid[parquet]'" in lines[0]
    assert not list(tmp_path.iterdir())
