"""The batch engine (issue 4): every run of simulate_batch is, bit for bit, the single run on
the same backend; the sweep's two paths write the same file."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest
from helpers import ZENO_EDGE_IDEAL_Q0_DEG, assert_columns_match_scalar

import ebvs_hybrid
from ebvs_hybrid import load_scenario
from ebvs_hybrid.analysis.sweep import COLUMNS, draw_perturbations, run_batch_rows, run_one
from ebvs_hybrid.engines.codegen import frame_kernel as kernels
from ebvs_hybrid.engines.sampled.batch import METRIC_NAMES, simulate_batch
from ebvs_hybrid.engines.sampled.driver import run_sampled
from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.jit.runtime import NumpyVM
from ebvs_hybrid.scenario.perturbation import draw_valid_perturbations
from ebvs_hybrid.servo.path_params import N_PATH

SCENARIOS = ("paper-5.1", "paper-5.2", "zeno-edge")
STRATEGIES = ("ibvs", "hold", "predict")
# The compiled backend on the C compiler's kernel (its column loop), the VM's on the VM.
BACKENDS = [pytest.param("compiled", marks=pytest.mark.compiled_c), "vm"]


def crossing_list(crossings):
    return [(c.t, c.j, c.feature, c.region, c.direction, c.event) for c in crossings]


def starts(name, n=14, seed=3, scale=3.0):
    """The scenario's own start and perturbed ones; about half are invalid starts, and hold
    drives some into feature_left_image / joint_limit."""
    sc = load_scenario(name)
    return np.vstack([sc.q0, sc.q0[None] + np.radians(draw_perturbations(sc, n, seed, scale))])


def single_metric(m, key):
    if key.startswith("time_in_mode_"):
        return m["time_in_mode"][key[len("time_in_mode_") :]]
    v = m[key]
    return math.nan if v is None else v


def val(b, k, i):
    x = b.metrics[k][i]
    return x.item() if hasattr(x, "item") else x


def same_value(a, b):
    if isinstance(b, float) and math.isnan(b):
        return isinstance(a, float) and math.isnan(a)
    return a == b


def assert_batch_is_the_single_runs(sc, q0s, strategy, backend):
    """Each valid run's metrics (all of them), crossings and events equal, bit for bit, those
    of ``run_sampled(sc.replace(q0=...), backend=backend)``; invalid starts as the sweep sees
    them. Returns the outcomes."""
    b = simulate_batch(sc, q0=q0s, strategy=strategy, backend=backend)
    assert set(b.metrics) == set(METRIC_NAMES) and all(len(v) == len(q0s) for v in b.metrics.values())
    outcomes = Counter()
    for i, q in enumerate(q0s):
        try:
            s = sc.replace(q0=q)
        except ModelError:
            assert b.metrics["outcome"][i] == "invalid_start" and not b.valid[i]
            continue
        r = run_sampled(s, strategy, backend=backend)
        outcomes[r.outcome] += 1
        for k in METRIC_NAMES:
            assert same_value(val(b, k, i), single_metric(r.metrics, k)), (strategy, i, k)
        assert crossing_list(b.crossings[i]) == crossing_list(r.crossings)
        assert b.run_metrics(i)["events"] == r.metrics["events"]
    return outcomes


# ------------------------------------------------------------------- batch vs single
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", SCENARIOS)
def test_batch_is_the_single_runs(name, backend):
    sc = load_scenario(name)
    q0s = starts(name)
    outcomes = Counter()
    for strategy in STRATEGIES:
        outcomes += assert_batch_is_the_single_runs(sc, q0s, strategy, backend)
    assert outcomes["converged"] and sum(outcomes.values()) > 10


def test_batch_on_the_reference_backend_is_its_single_runs():
    """The reference backend in a batch (its resets run by run through Automaton.enter) is
    the single reference run; predict-fov and odometry, which only it covers, included."""
    sc = load_scenario("paper-5.2")
    q0s = starts("paper-5.2", n=4, seed=5, scale=1.0)
    seen = Counter()
    for strategy in ("hold", "predict", "odometry", "predict-fov"):
        seen += assert_batch_is_the_single_runs(sc, q0s, strategy, "reference")
    assert seen["converged"] >= 8


def test_batch_with_failing_runs_and_options():
    """Faults mid-batch (hold: singularity, joint limit, feature left the image), no dwell
    with hysteresis, the other interaction matrices and the camera-frame hold; the ideal arm
    (under the speed limits no feature of these starts leaves the image) and the limited one."""
    sc = load_scenario("paper-5.1").replace(limits=False)
    q0s = sc.q0[None] + np.radians(draw_perturbations(sc, 60, 0, 5))  # about 24 valid starts
    variants = [
        (sc, "hold"),
        (sc.replace(limits=True), "hold"),
        (sc.replace(min_dwell=0.0, hysteresis_px=2.0), "hold"),
        (sc.replace(hold_frame="camera"), "hold"),
        (sc.replace(interaction="mean"), "predict"),
        (sc.replace(interaction="desired"), "ibvs"),
    ]
    seen = Counter()
    for s0, strategy in variants:
        seen += assert_batch_is_the_single_runs(s0, q0s, strategy, "compiled")
    assert (
        seen["singularity"] >= 1
        and seen["converged"] >= 1
        and seen["joint_limit"] >= 1
        and seen["feature_left_image"] >= 1
    )


@pytest.mark.parametrize("jumps, window", [(2, 0.05), (3, 0.1), (8, 2.0), (8, 5.0)])
def test_batch_zeno_windows_are_the_single_runs(jumps, window):
    """The Zeno test over windows of one frame, several frames (the ring of jump counts) and
    more frames than the ring holds (per-run lists)."""
    sc = load_scenario("zeno-edge").replace(min_dwell=0.0, zeno_jumps=jumps, zeno_window=window, t_max=3.0)
    # zeno-edge's start before the speed limits, on the ideal arm (where these windows were set)
    sc = sc.replace(q0=np.radians(ZENO_EDGE_IDEAL_Q0_DEG), limits=False)
    q0s = sc.q0[None] + np.radians(draw_perturbations(sc, 8, 1, 0.5))
    seen = assert_batch_is_the_single_runs(sc, q0s, "hold", "compiled")
    assert "zeno" in seen


def test_batch_draws_as_the_sweep_and_checks_its_arguments():
    b = simulate_batch("paper-5.2", n=5, seed=2, strategy="hold")
    sc = load_scenario("paper-5.2")
    np.testing.assert_array_equal(b.q0, sc.q0[None] + np.radians(draw_valid_perturbations(sc, 5, 2).dq))
    assert b.metrics["converged"].dtype == bool and b.metrics["frames"].dtype.kind == "i"
    with pytest.raises(ModelError):
        simulate_batch("paper-5.2")
    with pytest.raises(ModelError):
        simulate_batch("paper-5.2", q0=np.zeros((3, 5)))
    with pytest.raises(ModelError, match="backend"):
        simulate_batch("paper-5.2", n=2, strategy="predict-fov", backend="gpu")
    assert ebvs_hybrid.simulate_batch is simulate_batch


def test_a_batch_leaves_its_inputs_alone():
    sc = load_scenario("paper-5.1")
    q0s = starts("paper-5.1", n=3)
    keep, q0 = q0s.copy(), sc.q0.copy()
    simulate_batch(sc, q0=q0s, strategy="hold")
    run_sampled(sc, "hold", q0=sc.q0)
    assert np.array_equal(q0s, keep) and np.array_equal(sc.q0, q0)


# ------------------------------------------------------------------------- the sweep
def test_batch_rows_are_the_run_one_rows():
    """The sweep's batch path gives exactly run_one's rows: same columns, types and values
    (NaN for NaN), invalid starts included."""
    sc = load_scenario("paper-5.1")
    q0s = sc.q0[None] + np.radians(draw_perturbations(sc, 12, 4, 1.5))
    for strategy in STRATEGIES:
        rows = run_batch_rows("paper-5.1", list(range(12)), q0s.tolist(), strategy)
        ref = [run_one("paper-5.1", i, q0s[i].tolist(), strategy) for i in range(12)]
        assert [list(r) for r in rows] == [COLUMNS] * 12
        for a, b in zip(rows, ref):
            for k in COLUMNS:
                assert type(a[k]) is type(b[k]) and same_value(a[k], b[k]), (strategy, k)
        assert any(r["outcome"] == "invalid_start" for r in rows)


def test_sweep_uses_the_batch_path_with_the_same_file(tmp_path, monkeypatch):
    from ebvs_hybrid.analysis import sweep as sweep_mod
    from ebvs_hybrid.analysis.sweep_files import write_results

    calls = []
    real = sweep_mod.run_chunk

    def run(task):
        calls.extend(task[3] - task[2] if runs is None else len(runs) for _, runs in task[4])
        return real(task)

    monkeypatch.setattr(sweep_mod, "run_chunk", run)
    out = tmp_path / "b.csv"
    rows = sweep_mod.sweep("paper-5.2", 40, 1, "ibvs,hold", out, sweep_mod.LocalExecutor(1), progress=False)
    assert calls == [5] * 16  # 8 chunks of 5 runs, each strategy a batch
    sc = load_scenario("paper-5.2")
    q0s = sc.q0 + np.radians(draw_valid_perturbations("paper-5.2", 40, 1).dq)  # the sweep's starts
    single = [run_one("paper-5.2", i, q0s[i], s) for i in range(40) for s in ("ibvs", "hold")]
    write_results(single, tmp_path / "r.csv")
    assert out.read_bytes() == (tmp_path / "r.csv").read_bytes() and len(rows) == 80


# --------------------------------------------------------------------- the kernel itself
@pytest.mark.compiled_c
def test_the_numpy_vm_is_the_compiled_kernel_bit_for_bit():
    """The kernel's instruction interpreter and the compiled kernel give the same bits on
    random inputs, NaN joints included. (paper-5.1: its three kernels are those of the batch
    tests above, compiled once.)"""
    rng = np.random.default_rng(0)
    for inter in ("current", "mean", "desired"):
        sc = load_scenario("paper-5.1").replace(interaction=inter)
        kern = kernels.CasadiKernel(kernels.KernelSpec.from_scenario(sc))
        assert kern.compiled is not None
        vm = NumpyVM(kern.function)
        M = 60
        ins = random_inputs(rng, kern, sc, M)
        outs = vm(ins, M)
        assert_columns_match_scalar(kern, ins, outs, M)


def random_inputs(rng, kern, sc, M):
    """Random kernel inputs of ``M`` columns (mode selectors exclusive, unit path axes)."""
    Q = sc.q0[:, None] + rng.normal(0, 0.1, (7, M))
    Q[:, 5] = np.nan
    sel = (rng.random((len(kernels.SELECTORS), M)) < 0.5).astype(float)
    sel[0] *= 1 - sel[1]
    pp = np.zeros((N_PATH, M))
    pp[:9] = np.eye(3).ravel()[:, None]
    pp[9:12] = rng.normal(0, 1, (3, M))
    pp[9:12] /= np.linalg.norm(pp[9:12], axis=0)
    pp[12] = rng.uniform(0, 1, M)
    pp[15] = 0.5
    pp[16:19] = rng.normal(0, 0.01, (3, M))
    return [
        Q,
        (rng.random((8, M)) < 0.3).astype(float),
        sel,
        rng.normal(0, 0.1, (6, M)),
        pp,
        rng.uniform(0, 1, (1, M)),
        np.full((1, M), 2.0),
    ]


@pytest.mark.compiled_c
def test_without_a_compiler_the_virtual_machine_gives_the_same_bits(monkeypatch):
    sc = load_scenario("paper-5.1")
    spec = kernels.KernelSpec.from_scenario(sc)
    fast = kernels.casadi_kernel(spec)
    assert fast.compiled is not None
    monkeypatch.setenv("EBVS_JIT", "0")
    slow = kernels.CasadiKernel(spec)
    assert slow.compiled is None
    ins = random_inputs(np.random.default_rng(1), fast, sc, 20)
    for c in range(20):
        for k in (fast, slow):
            for buf, a in zip(k.ins, ins):
                buf[:, 0] = a[:, c]
            k.ev()
        assert all(np.array_equal(a, b, equal_nan=True) for a, b in zip(fast.outs, slow.outs))


@pytest.mark.parametrize("backend", BACKENDS)
def test_batches_in_two_threads_at_once_equal_the_batches_one_after_the_other(backend):
    # A kernel's bound buffers are its thread's (a dask worker runs tasks in several threads).
    import threading

    sc = load_scenario("paper-5.1")
    q0s = sc.q0[None, :] + np.radians(draw_perturbations(sc, 2, 1))
    pair = ("hold", "ibvs")
    alone = {s: simulate_batch(sc, q0=q0s, strategy=s, backend=backend).metrics["t_final"] for s in pair}
    got: dict = {}
    start = threading.Barrier(2)

    def run(s):
        start.wait()
        for _ in range(3):
            got.setdefault(s, []).append(simulate_batch(sc, q0=q0s, strategy=s, backend=backend).metrics["t_final"])

    threads = [threading.Thread(target=run, args=(s,)) for s in pair]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for s in pair:
        for t_final in got[s]:
            np.testing.assert_array_equal(t_final, alone[s])
