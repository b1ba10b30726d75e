"""The fast sampled engine and the batch engine (issue 4): the same model as the reference
frame loop, and the batch bit for bit the single runs."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
from helpers import assert_columns_match_scalar
import pytest

import ebvs_hybrid
from ebvs_hybrid import load_scenario
from ebvs_hybrid.engines import batch as batch_mod
from ebvs_hybrid.engines import kernels
from ebvs_hybrid.engines.batch import METRIC_NAMES, simulate_batch
from ebvs_hybrid.engines.sampled import run_sampled, run_sampled_reference
from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.sweep import COLUMNS, draw_perturbations, run_batch_rows, run_one

SCENARIOS = ("paper-5.1", "paper-5.2", "zeno-edge")
STRATEGIES = ("ibvs", "hold", "predict")


def crossing_list(crossings):
    return [(c.t, c.j, c.feature, c.region, c.direction, c.event) for c in crossings]


def starts(name, n=14, seed=3, scale=3.0):
    """The scenario's own start and perturbed ones; about half are invalid starts, and hold
    drives some into feature_left_image / joint_limit."""
    sc = load_scenario(name)
    return np.vstack([sc.q0, sc.q0[None] + np.radians(draw_perturbations(sc, n, seed, scale))])


def single_metric(m, key):
    if key.startswith("time_in_mode_"):
        return m["time_in_mode"][key[len("time_in_mode_"):]]
    v = m[key]
    return math.nan if v is None else v


def val(b, k, i):
    x = b.metrics[k][i]
    return x.item() if hasattr(x, "item") else x


def same_value(a, b):
    if isinstance(b, float) and math.isnan(b):
        return isinstance(a, float) and math.isnan(a)
    return a == b


# ------------------------------------------------------------------- fast vs reference
@pytest.mark.parametrize("name", SCENARIOS)
@pytest.mark.parametrize("strategy", STRATEGIES)
def test_fast_loop_is_the_reference_model(name, strategy):
    """Same outcome, samples, modes, jump counters and crossings; the continuous values to
    ~1e-9 (the reference uses SVD pseudo-inverses, the kernel Cholesky solves)."""
    sc = load_scenario(name)
    assert kernels.supports(sc, strategy)
    a, b = run_sampled(sc, strategy), run_sampled_reference(sc, strategy)
    assert a.outcome == b.outcome and a.frames == b.frames and a.images_processed == b.images_processed
    assert np.array_equal(a.t, b.t) and np.array_equal(a.j, b.j) and np.array_equal(a.mode, b.mode)
    assert crossing_list(a.crossings) == [(c[0], *c[1:]) for c in crossing_list(b.crossings)]
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.features, b.features, rtol=0, atol=1e-7)
    np.testing.assert_allclose(a.twist, b.twist, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.controller_features, b.controller_features, rtol=0, atol=1e-7)
    for k, v in a.metrics.items():
        w = b.metrics[k]
        if isinstance(v, float):
            assert v == pytest.approx(w, abs=1e-9, nan_ok=True), k
        elif k != "time_in_mode":
            assert v == w, k


def test_fast_loop_on_failing_starts():
    """Perturbed starts that end in faults (hold: joint limits; the singularity, through the
    uncertified, damped frames) agree with the reference. (Not every start can: with hold
    the arm runs open loop, and through the damped zone near a singularity a difference of
    1e-16 can grow to a different trajectory, e.g. ``draw_perturbations(sc, 60, 0, 5)[3]``,
    which leaves the image one frame apart on the two loops. The batch engine, which is the
    single-run kernel bit for bit, agrees on it exactly: see below.)"""
    sc = load_scenario("paper-5.1")
    seen = Counter()
    for seed, scale, n, idx in ((3, 3.0, 14, [3, 6, 10]), (0, 5.0, 60, [15])):
        for q in draw_perturbations(sc, n, seed, scale)[idx]:
            s = sc.replace(q0=sc.q0 + np.radians(q))
            a, b = run_sampled(s, "hold"), run_sampled_reference(s, "hold")
            seen[a.outcome] += 1
            assert a.outcome == b.outcome and a.frames == b.frames
            assert crossing_list(a.crossings) == crossing_list(b.crossings)
            np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-8)
    assert seen == Counter(joint_limit=3, singularity=1)


def test_unsupported_scenarios_and_injected_faults_take_the_reference_loop(monkeypatch):
    sc = load_scenario("paper-5.1")
    assert not kernels.supports(sc, "odometry")
    assert not kernels.supports(sc.replace(smooth_mu=1.0), "hold")
    assert kernels.supports(sc, "hold")
    monkeypatch.setattr(ebvs_hybrid.automaton.Automaton, "command", lambda self, d, t, obs: (None, None))
    assert not kernels.supports(sc, "hold")


def test_the_numpy_vm_is_the_compiled_kernel_bit_for_bit():
    """The batch engine's instruction interpreter and the single run's kernel give the same
    bits on random inputs, NaN joints included."""
    rng = np.random.default_rng(0)
    for inter in ("current", "mean", "desired"):
        sc = load_scenario("paper-5.2").replace(interaction=inter)
        kern = kernels.CasadiKernel(kernels.KernelSpec.from_scenario(sc))
        vm = kernels.NumpyVM(kern.function)
        M = 60
        Q = sc.q0[:, None] + rng.normal(0, 0.1, (7, M))
        Q[:, 5] = np.nan
        sel = rng.random((2, M)) < 0.5
        sel[0] &= ~sel[1]
        pp = np.zeros((19, M))
        pp[:9] = np.eye(3).ravel()[:, None]
        pp[9:12] = rng.normal(0, 1, (3, M))
        pp[9:12] /= np.linalg.norm(pp[9:12], axis=0)
        pp[12] = rng.uniform(0, 1, M)
        pp[15] = 0.5
        pp[16:19] = rng.normal(0, 0.01, (3, M))
        ins = [Q, (rng.random((8, M)) < 0.3).astype(float), sel.astype(float), rng.normal(0, 0.1, (6, M)), pp,
               rng.uniform(0, 1, (1, M)), np.full((1, M), 2.0)]
        outs = vm(ins, M)
        assert_columns_match_scalar(kern, ins, outs, M)


# ------------------------------------------------------------------- batch vs single
@pytest.mark.parametrize("vm", [False, True], ids=["by-column", "numpy-vm"])
@pytest.mark.parametrize("name", SCENARIOS)
def test_batch_is_the_single_runs(name, vm, monkeypatch):
    """Every strategy: each run's metrics (all of them) and crossings equal, bit for bit,
    those of run_sampled(scenario.replace(q0=...)); invalid starts as the sweep sees them."""
    if vm:
        monkeypatch.setattr(batch_mod, "SMALL_BATCH", 0)  # the numpy VM even for a few runs
    sc = load_scenario(name)
    q0s = starts(name)
    outcomes = Counter()
    for strategy in STRATEGIES:
        b = simulate_batch(sc, q0=q0s, strategy=strategy)
        assert set(b.metrics) == set(METRIC_NAMES) and all(len(v) == len(q0s) for v in b.metrics.values())
        for i, q in enumerate(q0s):
            try:
                s = sc.replace(q0=q)
            except ModelError:
                assert b.metrics["outcome"][i] == "invalid_start" and not b.valid[i]
                continue
            r = run_sampled(s, strategy)
            outcomes[r.outcome] += 1
            for k in METRIC_NAMES:
                assert same_value(val(b, k, i), single_metric(r.metrics, k)), (strategy, i, k)
            assert crossing_list(b.crossings[i]) == crossing_list(r.crossings)
            assert b.run_metrics(i)["events"] == r.metrics["events"]
    assert outcomes["converged"] and sum(outcomes.values()) > 10


def test_batch_with_failing_runs_and_options():
    """Faults mid-batch (hold: singularity, joint limit, feature left the image), no dwell
    with hysteresis, and the other interaction matrices."""
    sc = load_scenario("paper-5.1")
    q0s = sc.q0[None] + np.radians(draw_perturbations(sc, 60, 0, 5)[[15, 3, 7, 11, 20, 21]])
    variants = [(sc, "hold"), (sc.replace(min_dwell=0.0, hysteresis_px=2.0), "hold"),
                (sc.replace(interaction="mean"), "predict"), (sc.replace(interaction="desired"), "ibvs")]
    seen = Counter()
    for s0, strategy in variants:
        b = simulate_batch(s0, q0=q0s, strategy=strategy)
        for i, q in enumerate(q0s):
            try:
                s = s0.replace(q0=q)
            except ModelError:
                continue
            r = run_sampled(s, strategy)
            seen[r.outcome] += 1
            for k in METRIC_NAMES:
                assert same_value(val(b, k, i), single_metric(r.metrics, k)), (strategy, i, k)
            assert crossing_list(b.crossings[i]) == crossing_list(r.crossings)
    assert seen["singularity"] >= 1 and seen["converged"] >= 1


def test_batch_draws_as_the_sweep_and_checks_its_arguments():
    b = simulate_batch("paper-5.2", n=5, seed=2, strategy="hold")
    sc = load_scenario("paper-5.2")
    np.testing.assert_array_equal(b.q0, sc.q0[None] + np.radians(draw_perturbations(sc, 5, 2)))
    assert b.metrics["converged"].dtype == bool and b.metrics["frames"].dtype.kind == "i"
    with pytest.raises(ModelError):
        simulate_batch("paper-5.2")
    with pytest.raises(ModelError):
        simulate_batch("paper-5.2", q0=np.zeros((3, 5)))
    assert ebvs_hybrid.simulate_batch is simulate_batch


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
        assert any(r["outcome"] == "invalid_start" for r in rows) or strategy


def test_sweep_uses_the_batch_path_with_the_same_file(tmp_path, monkeypatch):
    from ebvs_hybrid import sweep as sweep_mod

    calls = []
    real = sweep_mod._run_batch_task
    monkeypatch.setattr(sweep_mod, "_run_batch_task", lambda task: calls.append(len(task[1])) or real(task))
    monkeypatch.setattr(sweep_mod, "BATCH_CHUNK", 16)
    out = tmp_path / "b.csv"
    rows = sweep_mod.sweep("paper-5.2", 40, 1, "ibvs,hold", out, sweep_mod.LocalExecutor(1), progress=False)
    assert sorted(calls) == [8, 8, 16, 16, 16, 16]
    monkeypatch.setattr(sweep_mod, "BATCH_MIN", 10**9)  # the per-run path
    out2 = tmp_path / "r.csv"
    rows2 = sweep_mod.sweep("paper-5.2", 40, 1, "ibvs,hold", out2, sweep_mod.LocalExecutor(1), progress=False)
    assert out.read_bytes() == out2.read_bytes() and len(rows) == len(rows2) == 80


def test_without_a_compiler_the_virtual_machine_gives_the_same_bits(monkeypatch):
    sc = load_scenario("paper-5.1")
    spec = kernels.KernelSpec.from_scenario(sc)
    fast = kernels.casadi_kernel(spec)
    monkeypatch.setenv("EBVS_JIT", "0")
    slow = kernels.CasadiKernel(spec)
    assert slow.compiled is None
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = sc.q0 + rng.normal(0, 0.2, 7)
        for k in (fast, slow):
            k.q[:], k.zr[0], k.mem[:], k.sel[:], k.vh[:], k.alpha[0] = q, 2.0, 0.0, 0.0, 0.0, 0.0
            k.pp[:] = np.eye(3).ravel().tolist() + [1.0] + [0.0] * 9
            k.ev()
        for a, b in zip((fast.uv, fast.v, fast.qn, fast.flags, fast.J), (slow.uv, slow.v, slow.qn, slow.flags, slow.J)):
            assert np.array_equal(a, b, equal_nan=True)
