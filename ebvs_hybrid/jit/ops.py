"""Scalar backends for code written once and evaluated two ways: CasADi SX expressions with constant folding of Python floats, and the small algebra on scalars the kernels share (products, sums, a Cholesky solve, a Gram matrix).

>>> mul(2.0, 3.0), add(0.0, 1.5)
(6.0, 1.5)"""

from __future__ import annotations


# ------------------------------------------------------------------------ scalar backends
class CasadiOps:
    """Scalars are CasADi SX expressions (booleans as 0/1)."""

    def __init__(self):
        import casadi as ca

        self.ca = ca
        self.sqrt, self.sin, self.cos, self.fabs = ca.sqrt, ca.sin, ca.cos, ca.fabs
        # fmin/fmax ignore NaN; frames with a non-finite pixel are redone exactly (fin_uv).
        self.fmin, self.fmax = ca.fmin, ca.fmax
        self.where = ca.if_else
        self.and_, self.or_ = ca.logic_and, ca.logic_or

    def ne(self, a, b):
        return a != b

    def finite(self, x):
        return self.ca.fabs(x) < self.ca.inf


# ------------------------------------------------------- constant folding of Python floats
def is_const(x) -> bool:
    return isinstance(x, (float, int)) and not isinstance(x, bool)


def mul(a, b):
    if is_const(a) and is_const(b):
        return float(a) * float(b)
    if is_const(b):
        a, b = b, a
    if is_const(a):
        if a == 0.0:
            return 0.0
        if a == 1.0:
            return b
        if a == -1.0:
            return -b
    return a * b


def add(a, b):
    if is_const(a) and a == 0.0:
        return b
    if is_const(b) and b == 0.0:
        return a
    return a + b


def sub(a, b):
    if is_const(b) and b == 0.0:
        return a
    if is_const(a) and a == 0.0:
        return -b
    return a - b


def div(a, b):
    if is_const(a) and a == 0.0:
        return 0.0
    return a / b


def dot(xs, ys):
    acc = 0.0
    for x, y in zip(xs, ys):
        acc = add(acc, mul(x, y))
    return acc


def all_of(ops, xs):
    acc = xs[0]
    for x in xs[1:]:
        acc = ops.and_(acc, x)
    return acc


def any_of(ops, xs):
    acc = xs[0]
    for x in xs[1:]:
        acc = ops.or_(acc, x)
    return acc


def chol_solve(ops, A, b):
    """Solve ``A x = b`` (A symmetric, lower triangle used) by Cholesky; returns ``(x,
    pivots)``: ``A`` is positive definite iff every pivot is > 0 (else x is NaN)."""
    n = len(A)
    L = [[0.0] * n for _ in range(n)]
    piv = []
    for j in range(n):
        dj = A[j][j]
        for k in range(j):
            dj = sub(dj, mul(L[j][k], L[j][k]))
        piv.append(dj)
        L[j][j] = ops.sqrt(dj)
        for i in range(j + 1, n):
            s = A[i][j]
            for k in range(j):
                s = sub(s, mul(L[i][k], L[j][k]))
            L[i][j] = div(s, L[j][j])
    y = [0.0] * n
    for i in range(n):
        s = b[i]
        for k in range(i):
            s = sub(s, mul(L[i][k], y[k]))
        y[i] = div(s, L[i][i])
    x = [0.0] * n
    for i in reversed(range(n)):
        s = y[i]
        for k in range(i + 1, n):
            s = sub(s, mul(L[k][i], x[k]))
        x[i] = div(s, L[i][i])
    return x, piv


def gram(rows_a, rows_b):
    """``Σ_r a_r b_rᵀ`` entries for lists of row vectors (the lower triangle is enough)."""
    n = len(rows_a[0])
    G = [[0.0] * n for _ in range(n)]
    for i in range(n):
        for j in range(i + 1):
            G[i][j] = dot([r[i] for r in rows_a], [r[j] for r in rows_b])
            G[j][i] = G[i][j]
    return G
