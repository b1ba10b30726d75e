"""The C the compiler builds from a CasADi function (jit/c_source.py): the column loop and
the two-lane vector loop give CasADi's own evaluation bit for bit, NaN, ±0 and ±inf included."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from helpers import assert_columns_match_scalar, every_op_function, same_bits, special_inputs

from ebvs_hybrid import load_scenario
from ebvs_hybrid.engines.codegen import frame_kernel as kernels
from ebvs_hybrid.jit.c_source import COLUMN_BLOCK, columns_source, lanes_source

# The C path itself: the kernels compiled by the C compiler (tests/conftest.py).
pytestmark = pytest.mark.compiled_c


def test_the_sources_name_the_functions_and_their_sizes():
    f = every_op_function()
    cols, lanes = columns_source(f), lanes_source(f)
    assert "every_op_columns(" in cols and f"#define EBVS_B {COLUMN_BLOCK}" in cols
    assert "every_op_vcolumns(" in lanes and "every_op_vcheck(" in lanes
    assert "ebvs_nnz_in[2] = {3, 2}" in cols and "ebvs_nnz_out[2] = {25, 2}" in cols
    assert "INFINITY" in lanes and "NAN" in lanes  # the constants as C literals
    code = {getattr(ca, k): k for k in dir(ca) if k.startswith("OP_")}
    used = {code[f.instruction_id(k)] for k in range(f.n_instructions())}
    assert {"OP_SQ", "OP_TWICE", "OP_INV", "OP_NOT", "OP_IF_ELSE_ZERO", "OP_FMIN", "OP_FMAX", "OP_AND", "OP_OR"} <= used
    x = ca.SX.sym("x")
    with pytest.raises(NotImplementedError, match="OP_TAN"):
        lanes_source(ca.Function("t", [x], [ca.tan(x)]))


@pytest.mark.parametrize("path", ["scalar", "lanes"])
def test_the_compiled_loops_are_casadis_evaluation_bit_for_bit(every_op_compiled, path):
    f, ext, loop = every_op_compiled
    if path == "lanes" and not loop.lanes:
        pytest.skip("no lane loop on this platform")
    rng = np.random.default_rng(11)
    m = 3 * COLUMN_BLOCK + 5  # whole blocks and a partial one, an odd column for the lanes
    ins = special_inputs(rng, loop.nnz_in, m)
    outs = [np.empty((z, m)) for z in loop.nnz_out]
    saved = loop._fn
    loop._fn = loop.scalar_fn if path == "scalar" else saved
    try:
        loop(ins, outs)
    finally:
        loop._fn = saved
    for c in range(m):
        ref = f(*(a[:, c] for a in ins))
        one = ext(*(a[:, c] for a in ins))
        for o, r, e in zip(outs, ref, one):
            r, e = np.array(r).ravel(), np.array(e).ravel()
            assert same_bits(o[:, c], r), (path, c, o[:, c], r)
            assert same_bits(e, r)


def test_lane_loop_is_the_scalar_loop_bit_for_bit():
    """The lane loop (the instruction list on vectors of columns) against the scalar column
    loop on the frame kernel, on random inputs with NaN, ±0 and ±inf and on a paper run's columns."""
    sc = load_scenario("paper-5.1")
    kern = kernels.casadi_kernel(kernels.KernelSpec.from_scenario(sc))
    loop = kern.columns
    if loop is None or not loop.lanes:
        pytest.skip("no lane loop on this platform")
    rng = np.random.default_rng(9)
    M = 301
    ins = []
    for z in loop.nnz_in:
        a = rng.normal(0.0, 2.0, (z, M))
        u = rng.random((z, M))
        a[u < 0.02], a[(u > 0.02) & (u < 0.04)], a[(u > 0.04) & (u < 0.05)] = np.nan, -0.0, -np.inf
        ins.append(a)
    ins[0][:, 150:] = sc.q0[:, None] + rng.normal(0, 0.2, (7, M - 150))  # realistic joints too
    ins[4][:9, 200:] = np.eye(3).ravel()[:, None]
    outs = {}
    for which, fn in (("lanes", loop._fn), ("scalar", loop.scalar_fn)):
        saved, loop._fn = loop._fn, fn
        try:
            outs[which] = [np.empty((z, M)) for z in loop.nnz_out]
            loop(ins, outs[which])
        finally:
            loop._fn = saved
    for a, b in zip(outs["lanes"], outs["scalar"]):
        assert same_bits(a, b)
    assert_columns_match_scalar(kern, ins, outs["scalar"], 20)
