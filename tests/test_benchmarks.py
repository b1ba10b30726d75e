"""`make bench` in smoke mode, and the before/after probe: the scripts run end to end and
write their figures (no timing assertions: the figures of a smoke run mean nothing)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.compiled_c  # the benchmarks time the compiled kernels (EBVS_JIT=1 in the child's environment)
def test_benchmark_smoke(tmp_path):
    out = tmp_path / "bench.json"
    proc = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "run.py"), "--smoke", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    res = json.loads(out.read_text())
    assert res["smoke"] is True and res["mvtb_ibvs_step_s"]["mean"] > 0
    assert set(res["single_run_per_frame"]) >= {"paper-5.1/ibvs", "paper-5.2/predict", "steady/hold"}
    assert all(v["speedup_vs_mvtb_step"] > 0 for v in res["batch_per_run_frame"].values())
    assert res["sweep"]["rows"] == 8 * 3
    assert all(v["same_outcome_and_images"] for v in res["trigger_runs"].values())
    assert res["event_camera_runs"]["moving-target/predict"]["outcome"] == "converged"
    assert all(v["events"] > 0 and v["bytes"] > 0 for v in res["event_camera_runs"].values())
    assert "MVTB IBVS.step" in proc.stdout


def test_before_after_probe_runs_both_installs_alternating():
    """benchmarks/ab.py with this interpreter as both installs (a tiny run): every figure of
    the batch and the continuous runs printed for before and for after with the limits on."""
    proc = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "ab.py"), sys.executable, sys.executable]
        + ["--rounds", "1", "--n", "20", "--builds", "1", "--after-limits", "on"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = proc.stdout.splitlines()
    assert "after, limits on" in lines[0]
    rows = {ln.split(" (")[0]: ln.split()[-3:] for ln in lines[1:]}
    assert {f"batch {sc}/{st}" for sc in ("paper-5.1", "paper-5.2") for st in ("ibvs", "hold", "predict")} <= set(rows)
    assert all(float(x) > 0 for cells in rows.values() for x in cells)


def test_counting_without_valgrind_is_a_one_line_error(tmp_path):
    """benchmarks/ab.py --count where valgrind is not on the path: exit 2 and one line."""
    proc = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "ab.py"), sys.executable, sys.executable, "--count"],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "PATH": str(tmp_path)},
    )
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.strip().splitlines() == ["ab.py: --count needs valgrind and callgrind_control on the path"]
