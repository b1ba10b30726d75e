"""The scalar algebra shared by the kernels (jit/ops.py): constant folding, the Cholesky solve
and the Gram matrix, on plain floats and on CasADi SX, against numpy.linalg."""

from __future__ import annotations

import types

import casadi as ca
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from ebvs_hybrid.jit.ops import CasadiOps, add, all_of, any_of, chol_solve, div, dot, gram, mul, sub

FLOATS = types.SimpleNamespace(sqrt=np.sqrt)  # plain Python/numpy floats as the backend


def spd(M, n):
    return M[:n, :n] @ M[:n, :n].T + n * np.eye(n)


@settings(max_examples=30)
@given(
    st.integers(1, 6),
    arrays(np.float64, (6, 6), elements=st.floats(-3, 3)),
    arrays(np.float64, 6, elements=st.floats(-5, 5)),
)
def test_chol_solve_on_floats_is_numpys_solve(n, M, b):
    A = spd(M, n)
    x, piv = chol_solve(FLOATS, A.tolist(), b[:n].tolist())
    np.testing.assert_allclose(x, np.linalg.solve(A, b[:n]), rtol=1e-10, atol=1e-12)
    assert all(p > 0 for p in piv)
    # the pivots are the squared diagonal of numpy's Cholesky factor
    np.testing.assert_allclose(piv, np.diag(np.linalg.cholesky(A)) ** 2, rtol=1e-10)


def test_chol_solve_on_casadi_sx_evaluated_is_numpys_solve():
    ops = CasadiOps()
    n = 4
    A_sx = ca.SX.sym("A", n, n)
    b_sx = ca.SX.sym("b", n)
    x, piv = chol_solve(ops, [[A_sx[i, j] for j in range(n)] for i in range(n)], [b_sx[i] for i in range(n)])
    f = ca.Function("solve", [A_sx, b_sx], [ca.vertcat(*x), ca.vertcat(*piv)])
    rng = np.random.default_rng(4)
    for _ in range(10):
        A = spd(rng.normal(size=(n, n)), n)
        b = rng.normal(size=n)
        xs, ps = (np.array(o).ravel() for o in f(A, b))
        np.testing.assert_allclose(xs, np.linalg.solve(A, b), rtol=1e-10, atol=1e-12)
        assert np.all(ps > 0)
    # not positive definite: a pivot <= 0 and x is NaN
    xs, ps = (np.array(o).ravel() for o in f(np.diag([1.0, -1.0, 1.0, 1.0]), np.ones(n)))
    assert ps[1] <= 0 and np.isnan(xs).any()


@given(arrays(np.float64, (5, 3), elements=st.floats(-10, 10)), arrays(np.float64, (5, 3), elements=st.floats(-10, 10)))
def test_gram_is_numpys_sum_of_outer_products(Ra, Rb):
    G = np.array(gram(Ra.tolist(), Ra.tolist()))
    np.testing.assert_allclose(G, Ra.T @ Ra, rtol=1e-12, atol=1e-10)
    # with two sets of rows the lower triangle is the product's, mirrored
    H = np.array(gram(Ra.tolist(), Rb.tolist()))
    low = np.tril(Ra.T @ Rb)
    np.testing.assert_allclose(H, low + np.tril(low, -1).T, rtol=1e-12, atol=1e-10)


def test_constant_folding_leaves_no_trivial_operation():
    x = ca.SX.sym("x")
    assert mul(2.0, 3.0) == 6.0 and isinstance(mul(2, 3), float)
    assert mul(0.0, x) == 0.0 and mul(x, 0.0) == 0.0
    assert mul(1.0, x) is x and mul(x, 1.0) is x
    assert str(mul(-1.0, x)) == str(-x) and str(mul(x, 2.0)) == str(2 * x)
    assert add(0.0, x) is x and add(x, 0.0) is x and add(1.5, 2.0) == 3.5
    assert sub(x, 0.0) is x and str(sub(0.0, x)) == str(-x)
    assert div(0.0, x) == 0.0 and str(div(x, 2.0)) == str(x / 2.0)
    assert dot([1.0, 0.0, 2.0], [x, x, 3.0]).n_dep() == 2  # x + 6: the zero term folded away
    f = ca.Function("f", [x], [dot([x, 2.0], [x, 0.0])])
    assert f.n_instructions() == 3  # input, x*x, output


def test_logic_reductions_on_casadi():
    ops = CasadiOps()
    a, b, c = ca.SX.sym("a"), ca.SX.sym("b"), ca.SX.sym("c")
    f = ca.Function("f", [a, b, c], [all_of(ops, [a, b, c]), any_of(ops, [a, b, c]), ops.finite(a)])
    for vals in ((1, 1, 1), (1, 0, 1), (0, 0, 0)):
        al, an, fin = (float(o) for o in f(*vals))
        assert al == float(all(vals)) and an == float(any(vals)) and fin == 1.0
    assert float(f(np.inf, 1, 1)[2]) == 0.0 and float(f(np.nan, 1, 1)[2]) == 0.0
