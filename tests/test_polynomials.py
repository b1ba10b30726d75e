"""The dense-output polynomials and their Bernstein bounds (engines/continuous/polynomials.py),
against numpy.polynomial, scipy's Bernstein basis (``BPoly``) and scipy's own dense outputs."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from numpy.polynomial import Polynomial
from numpy.polynomial import polynomial as P
from scipy.integrate import DOP853, RK23, RK45, Radau
from scipy.interpolate import BPoly, PPoly

from ebvs_hybrid.engines.continuous.polynomials import (
    bernstein_abs_bound,
    bernstein_matrix,
    dense_coefficients,
    derivative_coefficients,
    linear_times,
    reparametrize,
)

U = np.linspace(0.0, 1.0, 2001)
coef = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)


def rows(max_rows=3, max_deg=8):
    return st.tuples(st.integers(1, max_rows), st.integers(0, max_deg)).flatmap(
        lambda s: arrays(np.float64, (s[0], s[1] + 1), elements=coef)
    )


@settings(max_examples=40)
@given(rows())
def test_the_bernstein_coefficients_are_scipys_and_enclose_the_polynomial(C):
    D = C.shape[1] - 1
    B = C @ bernstein_matrix(D).T
    for r in range(C.shape[0]):
        ref = BPoly.from_power_basis(PPoly(C[r, ::-1, None], [0.0, 1.0])).c[:, 0]
        np.testing.assert_allclose(B[r], ref, rtol=1e-9, atol=1e-9 * (1 + np.abs(C[r]).sum()))
        vals = P.polyval(U, C[r])
        slack = 1e-9 * (1 + np.abs(C[r]).sum())
        assert B[r].min() - slack <= vals.min() and vals.max() <= B[r].max() + slack
    bound = bernstein_abs_bound(C)
    dense = np.abs(P.polyval(U, C.T)).max(axis=1)
    assert np.all(dense <= bound * (1 + 1e-12) + 1e-9)


def test_the_bernstein_bound_is_tight_at_the_ends_and_for_monomials():
    assert bernstein_abs_bound(np.array([[0.0, 0.0, 0.0, -2.0]]))[0] == 2.0  # -2u^3: max |.| at u=1
    np.testing.assert_array_equal(bernstein_matrix(3)[0], [1.0, 0.0, 0.0, 0.0])  # b_0 = p(0)
    np.testing.assert_allclose(bernstein_matrix(5) @ np.eye(6)[0], np.ones(6))  # the constant 1: all ones
    np.testing.assert_allclose(bernstein_matrix(4) @ np.eye(5)[1], np.arange(5) / 4)  # u: i/D


@settings(max_examples=40)
@given(rows(), st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.floats(0.01, 10.0))
def test_reparametrize_and_derivative_agree_with_numpy(C, a, b, h):
    x0, x1 = min(a, b), max(a, b)
    R = reparametrize(C, x0, x1)
    dC = derivative_coefficients(C, h)
    for r in range(C.shape[0]):
        comp = Polynomial(C[r])(Polynomial([x0, x1 - x0])).coef
        ref = np.zeros(C.shape[1])
        ref[: comp.size] = comp
        np.testing.assert_allclose(R[r], ref, rtol=1e-9, atol=1e-9 * (1 + np.abs(C[r]).sum()))
        der = P.polyder(C[r]) / h
        got = dC[r]
        if C.shape[1] == 1:
            assert got.size == 0
        else:
            np.testing.assert_allclose(got, der, rtol=1e-12, atol=1e-12)


@settings(max_examples=20)
@given(
    arrays(np.float64, (2, 2), elements=st.floats(-5, 5)),
    arrays(np.float64, (2, 2), elements=st.floats(-5, 5)),
    arrays(np.float64, (2, 4), elements=st.floats(-5, 5)),
)
def test_linear_times_is_the_product_of_polynomials(A0, dA, Dq):
    got = linear_times(A0, dA, Dq)
    u = np.linspace(0, 1, 7)
    for uk in u:
        ref = (A0 + uk * dA) @ P.polyval(uk, Dq.T)
        np.testing.assert_allclose(P.polyval(uk, got.T), ref, rtol=1e-9, atol=1e-7)


def _lotka(t, y):
    return np.array([y[0] * (1.5 - y[1]), y[1] * (y[0] - 3.0) + 0.1 * np.sin(t)])


@pytest.mark.parametrize("method", [RK45, RK23, DOP853, Radau])
def test_dense_coefficients_reproduce_scipys_dense_output(method):
    """The power coefficients give the solver's own interpolant (RK: read off exactly; the
    others interpolated at Chebyshev nodes) at random points of several steps."""
    solver = method(_lotka, 0.0, np.array([1.0, 1.0]), 5.0, rtol=1e-6, atol=1e-9)
    rng = np.random.default_rng(7)
    for _ in range(6):
        solver.step()
        interp = solver.dense_output()
        C = dense_coefficients(interp)
        h = interp.t - interp.t_old
        x = rng.uniform(0.0, 1.0, 25)
        ref = interp(interp.t_old + h * x)
        scale = 1 + np.abs(ref).max()
        np.testing.assert_allclose(P.polyval(x, C.T), ref, rtol=0, atol=1e-10 * scale)
        np.testing.assert_allclose(C[:, 0], interp(interp.t_old), rtol=0, atol=1e-12 * scale)
        # the derivative's coefficients give the interpolant's slope (central differences)
        dC = derivative_coefficients(C, h)
        xm = rng.uniform(0.1, 0.9, 5)
        e = 1e-6
        fd = (interp(interp.t_old + h * (xm + e)) - interp(interp.t_old + h * (xm - e))) / (2 * e * h)
        np.testing.assert_allclose(P.polyval(xm, dC.T), fd, rtol=1e-5, atol=1e-6 * scale)
