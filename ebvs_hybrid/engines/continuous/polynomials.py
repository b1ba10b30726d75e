"""The integrator's dense output as polynomials in the step's local time, and bounds on their range by Bernstein coefficients (what :mod:`~ebvs_hybrid.engines.continuous.guard_scan` certifies with).

A polynomial ``p(u) = sum_k c_k u^k`` on ``u in [0, 1]`` has Bernstein coefficients ``b_i = sum_{k<=i} C(i,k)/C(D,k) c_k``; ``min b <= p(u) <= max b`` (the convex hull property).

>>> import numpy as np
>>> bernstein_matrix(2) @ np.array([0.0, 0.0, 1.0])  # u^2: Bernstein coefficients 0, 0, 1
array([0., 0., 1.])"""

from __future__ import annotations

from math import comb

import numpy as np


# ----------------------------------------------------------------------- polynomials
def dense_coefficients(interp) -> np.ndarray:
    """Power coefficients ``C`` (n, D+1) of a step's dense output in ``x = (t - t_old)/h``:
    ``y(x) = Σ_j C[:, j] x^j`` on ``x ∈ [0, 1]``.

    Explicit Runge-Kutta interpolants (RK45, RK23: ``y = y_old + h Q [x, x², ...]``) are read
    off exactly; any other (DOP853, Radau, BDF, LSODA: all polynomials of a known degree)
    is interpolated at ``D + 1`` Chebyshev nodes, which reproduces a degree-D polynomial."""
    t_old, t_new = float(interp.t_old), float(interp.t)
    h = t_new - t_old
    Q = getattr(interp, "Q", None)
    if type(interp).__name__ == "RkDenseOutput" and Q is not None:
        return np.column_stack([interp.y_old, h * Q])
    deg = dense_degree(interp)
    x = 0.5 - 0.5 * np.cos(np.pi * (np.arange(deg + 1) + 0.5) / (deg + 1))
    Y = np.atleast_2d(interp(t_old + h * x))  # (n, D+1)
    V = np.vander(x, deg + 1, increasing=True)
    return np.linalg.solve(V, Y.T).T


def dense_degree(interp) -> int:
    """The polynomial degree of a scipy dense output (DOP853: its F rows; Radau: Q's
    columns; BDF: its order; LSODA: its powers; 12, LSODA's largest order, otherwise)."""
    if getattr(interp, "F", None) is not None:
        return len(interp.F)
    if getattr(interp, "Q", None) is not None:
        return interp.Q.shape[1]
    if getattr(interp, "p", None) is not None:
        return len(interp.p) - 1
    return int(getattr(interp, "order", 12))


def derivative_coefficients(C: np.ndarray, h: float) -> np.ndarray:
    """``dy/dt = (1/h) dy/dx`` as power coefficients in ``x`` (n, D)."""
    j = np.arange(1, C.shape[1])
    return C[:, 1:] * (j / h)


def reparametrize(C: np.ndarray, x0: float, x1: float) -> np.ndarray:
    """Coefficients of ``p(x0 + (x1 - x0) u)`` in ``u``: ``c'_k = Σ_{j≥k} C(j,k) x0^{j-k} w^k c_j``."""
    if x0 == 0.0 and x1 == 1.0:
        return C
    D = C.shape[1] - 1
    w = x1 - x0
    S = np.zeros((D + 1, D + 1))
    for j in range(D + 1):
        for k in range(j + 1):
            S[j, k] = comb(j, k) * x0 ** (j - k) * w**k
    return C @ S


def bernstein_abs_bound(P: np.ndarray) -> np.ndarray:
    """A bound on ``max_{u∈[0,1]} |p_r(u)|`` for each row of power coefficients ``P``: the
    largest |Bernstein coefficient| ``b_j = Σ_{k≤j} C(j,k)/C(D,k) a_k`` (a polynomial lies in
    the convex hull of its Bernstein coefficients)."""
    return np.max(np.abs(P @ bernstein_matrix(P.shape[1] - 1).T), axis=1)


def linear_times(A0: np.ndarray, dA: np.ndarray, Dq: np.ndarray) -> np.ndarray:
    """Power coefficients of ``(A0 + u dA) q̇(u)`` with ``q̇`` given by coefficients ``Dq``."""
    P = np.zeros((A0.shape[0], Dq.shape[1] + 1))
    P[:, :-1] = A0 @ Dq
    P[:, 1:] += dA @ Dq
    return P


_BERNSTEIN: dict[int, np.ndarray] = {}


def bernstein_matrix(D: int) -> np.ndarray:
    B = _BERNSTEIN.get(D)
    if B is None:
        B = np.array([[comb(j, k) / comb(D, k) if k <= j else 0.0 for k in range(D + 1)] for j in range(D + 1)])
        _BERNSTEIN[D] = B
    return B
