"""CasADi functions compiled to C and run on many columns (jit/runtime.py): compile_function,
ColumnLoop and NumpyVM give CasADi's own evaluation bit for bit; bad arrays are refused."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from helpers import assert_columns_match_scalar, every_op_function, same_bits, special_inputs

from ebvs_hybrid import load_scenario
from ebvs_hybrid.engines.codegen import frame_kernel as kernels
from ebvs_hybrid.jit.runtime import ColumnLoop, NumpyVM, compile_function
from ebvs_hybrid.servo.path_params import N_PATH

# The C path itself: the kernels compiled by the C compiler (tests/conftest.py).
pytestmark = pytest.mark.compiled_c


def test_without_jit_there_is_no_compiled_function(monkeypatch):
    monkeypatch.setenv("EBVS_JIT", "0")
    assert compile_function(every_op_function()) == (None, None)


def test_the_numpy_vm_is_casadis_evaluation_bit_for_bit():
    f = every_op_function()
    vm = NumpyVM(f)
    rng = np.random.default_rng(5)
    m = 40
    ins = special_inputs(rng, [f.nnz_in(i) for i in range(f.n_in())], m)
    outs = [o.copy() for o in vm(ins, m)]
    for c in range(m):
        for o, r in zip(outs, f(*(a[:, c] for a in ins))):
            assert same_bits(o[:, c], np.array(r).ravel()), c
    x = ca.SX.sym("x")
    with pytest.raises(NotImplementedError, match="OP_TAN"):
        NumpyVM(ca.Function("t", [x], [ca.tan(x)]))


def test_a_column_subset_writes_only_those_columns_and_bad_arrays_are_refused(every_op_compiled):
    _, _, loop = every_op_compiled
    rng = np.random.default_rng(2)
    m = 37
    ins = special_inputs(rng, loop.nnz_in, m)
    full = [np.empty((z, m)) for z in loop.nnz_out]
    loop(ins, full)
    part = [np.full((z, m), -7.0) for z in loop.nnz_out]
    cols = np.array([36, 0, 17, 5])
    loop(ins, [part[0], None], cols)  # None: that output is not written
    rest = np.setdiff1d(np.arange(m), cols)
    assert np.all(part[0][:, rest] == -7.0) and np.all(part[1] == -7.0)
    assert same_bits(part[0][:, cols], full[0][:, cols])
    loop(ins, full, np.array([], dtype=np.int64))  # nothing to do
    with pytest.raises(IndexError):
        loop(ins, full, [m])
    with pytest.raises(ValueError, match="unit column stride"):
        loop([ins[0][:, ::2], ins[1][:, ::2]], full)
    with pytest.raises(ValueError, match="unit column stride"):
        loop([ins[0].astype(np.float32), ins[1]], full)
    with pytest.raises(ValueError, match="different widths"):
        loop(ins, [o[:, :-1] for o in full])


def test_a_second_call_reads_the_arrays_it_is_given(every_op_compiled):
    """The loop keeps the last call's pointers: a call on other arrays (the frame loop's
    arrays after runs leave, into the same or other outputs), on the same arrays changed in
    place, or on views of another width computes from what it is given."""
    f, _, loop = every_op_compiled
    rng = np.random.default_rng(4)
    m = 23
    ins = special_inputs(rng, loop.nnz_in, m)

    def fresh(arrays):
        out = [np.empty((z, arrays[0].shape[1])) for z in loop.nnz_out]
        ColumnLoop(loop._lib._name, f)(arrays, out)  # a loop that never saw them
        return out

    first = [np.empty((z, m)) for z in loop.nnz_out]
    loop(ins, first)
    ins[0][:] = rng.normal(0.0, 2.0, ins[0].shape)  # in place: the same arrays, new values
    again = [np.empty((z, m)) for z in loop.nnz_out]
    loop(ins, again)
    assert all(same_bits(a, b) for a, b in zip(again, fresh(ins)))
    assert not all(same_bits(a, b) for a, b in zip(again, first))
    keep = np.array([3, 0, 22, 9])
    taken = [np.take(a, keep, axis=1) for a in ins]  # new arrays, as RunStates.take makes
    out = [np.empty((z, keep.size)) for z in loop.nnz_out]
    loop(taken, out)
    assert all(same_bits(a, b[:, keep]) for a, b in zip(out, again))
    loop([np.take(a, keep[::-1], axis=1) for a in ins], out)  # other inputs, the same outputs
    assert all(same_bits(a, b[:, keep[::-1]]) for a, b in zip(out, again))
    narrow = [a[:, :5] for a in ins]  # views of other widths and strides
    out = [np.empty((z, 5)) for z in loop.nnz_out]
    loop(narrow, out)
    assert all(same_bits(a, b[:, :5]) for a, b in zip(out, again))


def test_column_loop_is_the_single_call():
    sc = load_scenario("paper-5.2")
    kern = kernels.casadi_kernel(kernels.KernelSpec.from_scenario(sc))
    if kern.columns is None:
        pytest.skip("no C compiler")
    rng = np.random.default_rng(3)
    M = 150
    Q = sc.q0[:, None] + rng.normal(0, 0.1, (7, M))
    Q[:, 4] = np.nan
    sel = (rng.random((len(kernels.SELECTORS), M)) < 0.4).astype(float)
    pp = np.zeros((N_PATH, M))
    pp[:9] = np.eye(3).ravel()[:, None]
    pp[9] = 1.0
    pp[12] = rng.uniform(0, 1, M)
    pp[15] = 0.5
    ins = [
        Q,
        (rng.random((8, M)) < 0.3).astype(float),
        sel,
        rng.normal(0, 0.1, (6, M)),
        pp,
        rng.uniform(0, 1, (1, M)),
        np.full((1, M), 2.0),
    ]
    outs = [np.full((z, M), -7.0) for z in kern.columns.nnz_out]
    cols = np.array([5, 0, 149, 77])
    kern.columns(ins, outs, cols)
    untouched = np.setdiff1d(np.arange(M), cols)
    assert all(np.all(o[:, untouched] == -7.0) for o in outs)
    kern.columns(ins, outs)
    assert_columns_match_scalar(kern, ins, outs, M)


def test_the_cache_lock_lets_one_holder_in_at_a_time(tmp_path):
    """Two holders of one library's lock (two processes of ``pytest -n 2`` sharing the cache,
    here two threads with their own open file) never overlap: the second waits for the first."""
    import threading
    import time

    from ebvs_hybrid.jit.runtime import cache_lock

    so = str(tmp_path / "ebvs_kernel_x.so")
    spans = []

    def hold():
        with cache_lock(so):
            t0 = time.monotonic()
            time.sleep(0.2)
            spans.append((t0, time.monotonic()))

    threads = [threading.Thread(target=hold) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    (a0, a1), (b0, b1) = sorted(spans)
    assert a1 <= b0


def test_two_processes_compiling_one_kernel_run_the_compiler_once(tmp_path):
    """Concurrent writers of the kernel cache: both get a working kernel, and the C compiler
    runs as often as for one process alone (the second waits on the lock, then loads)."""
    import os
    import shutil
    import subprocess
    import sys

    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    log = tmp_path / "cc.log"
    wrapper = tmp_path / "cc.sh"
    wrapper.write_text(f'#!/bin/sh\necho run >> "{log}"\nexec "{cc}" "$@"\n')
    wrapper.chmod(0o755)
    code = (
        "import sys; sys.path.insert(0, sys.argv[1]); from helpers import every_op_function;"
        "from ebvs_hybrid.jit.runtime import compile_function;"
        "print(compile_function(every_op_function())[1] is not None)"
    )
    tests = os.path.dirname(__file__)

    def run(n, cache):
        env = {**os.environ, "EBVS_KERNEL_CACHE": str(cache), "CC": str(wrapper)}
        ps = [
            subprocess.Popen([sys.executable, "-c", code, tests], env=env, stdout=subprocess.PIPE, text=True)
            for _ in range(n)
        ]
        return [p.communicate(timeout=300)[0].strip() for p in ps]

    assert run(1, tmp_path / "alone") == ["True"]
    alone = len(log.read_text().splitlines())
    log.unlink()
    assert run(2, tmp_path / "shared") == ["True", "True"]
    assert len(log.read_text().splitlines()) == alone
    assert len(list((tmp_path / "shared").glob("ebvs_kernel_*.so"))) == len(
        list((tmp_path / "alone").glob("ebvs_kernel_*.so"))
    )


def test_every_optimisation_level_gives_the_same_bits(monkeypatch, tmp_path):
    """cc_flags' promise, which lets the test suite compile at -O0 (conftest): IEEE operations
    one by one, so -O0 and -O2 kernels give the same bits (every operation, special values)."""
    from ebvs_hybrid.jit.runtime import cc_flags

    f = every_op_function()
    rng = np.random.default_rng(11)
    ins = special_inputs(rng, [f.nnz_in(i) for i in range(f.n_in())], 64)
    got = {}
    for opt in ("-O0", "-O2"):
        monkeypatch.setenv("EBVS_CC_OPT", opt)
        monkeypatch.setenv("EBVS_KERNEL_CACHE", str(tmp_path / opt))
        assert cc_flags()[0] == opt
        ext, loop = compile_function(f)
        assert loop is not None, opt
        outs = [np.empty((z, 64)) for z in loop.nnz_out]
        loop(ins, outs)
        got[opt] = outs
    assert all(same_bits(a, b) for a, b in zip(got["-O0"], got["-O2"]))
    monkeypatch.setenv("EBVS_CC_OPT", "-Ofast")  # not a level it takes: the default
    assert cc_flags()[0] == "-O2"
