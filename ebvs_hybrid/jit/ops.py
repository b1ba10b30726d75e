"""The operations interface the scheme's maths is written against, and its two backends.

The one definition of each piece of the model (docs/design.md, *One model*: the camera chain,
projection, interaction matrix, law, rates, path, held twist, guards, membership) is written
once over *scalars* and this interface; it is evaluated two ways:

- :data:`NUMPY` (:class:`NumpyOps`): each scalar a float or a numpy array (element by element,
  NaN-propagating ``min``/``max``); its linear algebra the reference's (``np.linalg.pinv``, the
  damped least squares of :func:`~ebvs_hybrid.model.robot.dls_inverse`). This is the reference
  backend of both engines.
- :class:`CasadiOps`: each scalar a CasADi ``SX`` expression, traced once per scenario and
  compiled (the kernels of ``engines/codegen``); its linear algebra certified normal equations
  (a Cholesky solve with one step of iterative refinement, and the pivots that say when it is
  exactly the reference's; an uncertified evaluation is redone with :data:`NUMPY`).

A matrix is a list of rows for :class:`CasadiOps` and a 2-D array for :class:`NumpyOps`; the
helpers below (products and sums that fold Python-float constants, a Cholesky solve, a Gram
matrix) are the scalar algebra the CasADi side uses.

>>> mul(2.0, 3.0), add(0.0, 1.5)
(6.0, 1.5)
>>> NUMPY.matvec([[1.0, 2.0]], [3.0, 4.0]).tolist()
[11.0]"""

from __future__ import annotations

import math

import numpy as np


# ------------------------------------------------------------------------ scalar backends
class NumpyOps:
    """Scalars are floats or numpy arrays (element by element); matrices are 2-D arrays.
    The reference backend of both engines."""

    fabs, expm1 = np.fabs, np.expm1

    # A Python float stays one (the C library's function, which numpy's agrees with on this
    # platform: tests/test_c_source.py), so the scalar helpers keep their fast path.
    @staticmethod
    def sqrt(x):
        return math.sqrt(x) if type(x) is float and x >= 0.0 else np.sqrt(x)

    @staticmethod
    def sin(x):
        return math.sin(x) if type(x) is float else np.sin(x)

    @staticmethod
    def cos(x):
        return math.cos(x) if type(x) is float else np.cos(x)

    @staticmethod
    def exp(x):
        return math.exp(x) if isinstance(x, float) else np.exp(x)  # np.float64 too: the C library's exp

    fmin, fmax = np.minimum, np.maximum  # NaN-propagating: a non-finite pixel stays visible
    where = staticmethod(np.where)
    and_, or_ = np.logical_and, np.logical_or
    finite = np.isfinite

    @staticmethod
    def ne(a, b):
        return a != b

    @staticmethod
    def matvec(A, x):
        return np.asarray(A, dtype=float) @ np.asarray(x, dtype=float)

    @staticmethod
    def mean(A, B):
        """``½ (A + B)`` entry by entry."""
        return 0.5 * (np.asarray(A, dtype=float) + np.asarray(B, dtype=float))

    @staticmethod
    def scale(k, x):
        return k * np.asarray(x, dtype=float)

    @staticmethod
    def lstsq(A, b):
        """``(A⁺ b, True)``: the least-squares solution by the Moore-Penrose pseudo-inverse."""
        return np.linalg.pinv(np.asarray(A, dtype=float)) @ np.asarray(b, dtype=float), True

    @staticmethod
    def right_inverse(cols, v, damped, refine: bool = True):
        """``(damped(J) v, True)`` for the Jacobian ``J`` whose columns are ``cols``: ``damped``
        is the model's right inverse (the robot's damped least squares,
        :func:`~ebvs_hybrid.model.robot.dls_inverse`)."""
        J = np.asarray(cols, dtype=float).T
        return damped(J) @ np.asarray(v, dtype=float), True


class CasadiOps:
    """Scalars are CasADi SX expressions (booleans as 0/1); matrices are lists of rows."""

    def __init__(self):
        import casadi as ca

        self.ca = ca
        self.sqrt, self.sin, self.cos, self.fabs = ca.sqrt, ca.sin, ca.cos, ca.fabs
        # fmin/fmax ignore NaN; frames with a non-finite pixel are redone exactly (fin_uv).
        self.fmin, self.fmax = ca.fmin, ca.fmax
        self.where = ca.if_else
        self.and_, self.or_ = ca.logic_and, ca.logic_or
        self.expm1, self.exp = ca.expm1, ca.exp

    def ne(self, a, b):
        return a != b

    def finite(self, x):
        return self.ca.fabs(x) < self.ca.inf

    @staticmethod
    def matvec(A, x):
        return [dot(row, x) for row in A]

    @staticmethod
    def mean(A, B):
        return [[mul(0.5, add(a, b)) for a, b in zip(ra, rb)] for ra, rb in zip(A, B)]

    @staticmethod
    def scale(k, x):
        return [mul(k, xi) for xi in x]

    def lstsq(self, A, b):
        """``(x, certified)``: the normal equations ``AᵀA x = Aᵀ b`` by Cholesky with one step
        of iterative refinement (the least-squares error down to that of the pseudo-inverse);
        certified iff ``AᵀA`` is positive definite (every pivot > 0)."""
        n = len(A[0])
        G = gram(A, A)
        x, piv = chol_solve(self, G, [dot([r[a] for r in A], b) for a in range(n)])
        res = [sub(b[i], dot(A[i], x)) for i in range(len(b))]
        dx, _ = chol_solve(self, G, [dot([r[a] for r in A], res) for a in range(n)])
        return [add(x[a], dx[a]) for a in range(n)], all_of(self, [p > 0 for p in piv])

    def right_inverse(self, cols, v, damped, refine: bool = True, sigma: float = 0.02):
        """``(Jᵀ (J Jᵀ)⁻¹ v, certified)`` for the Jacobian with columns ``cols``: ``damped`` (the
        model's damped least squares) exactly when ``σ_min(J) ≥ sigma`` (no damping), which the
        positive pivots of ``J Jᵀ - sigma² I`` certify; an uncertified value is redone with
        ``damped`` by the caller. ``refine``: one step of iterative refinement."""
        n = len(cols)
        JJ = gram(cols, cols)
        s2 = sigma * sigma
        m = len(v)
        shifted = [[JJ[a][b] - s2 if a == b else JJ[a][b] for b in range(m)] for a in range(m)]
        _, jpiv = chol_solve(self, shifted, [0.0] * m)
        y, _ = chol_solve(self, JJ, v)
        qd = [dot(cols[i], y) for i in range(n)]
        if refine:
            res = [sub(v[a], dot([cols[i][a] for i in range(n)], qd)) for a in range(m)]
            dy, _ = chol_solve(self, JJ, res)
            qd = [add(qd[i], dot(cols[i], dy)) for i in range(n)]
        return qd, all_of(self, [p > 0 for p in jpiv])


# ------------------------------------------------------- constant folding of Python floats
def is_const(x) -> bool:
    """A model constant folded at trace time: a Python (or numpy) float or int, not a bool."""
    return isinstance(x, (float, int)) and not isinstance(x, bool)


# Each helper first takes two Python floats (the reference's scalars) without the general
# tests: the same result, a fifth of the time (the camera chain makes ~200 such calls).
def mul(a, b):
    if type(a) is float and type(b) is float:
        return a * b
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
    if type(a) is float and type(b) is float:
        return b if a == 0.0 else (a if b == 0.0 else a + b)
    if is_const(a) and a == 0.0:
        return b
    if is_const(b) and b == 0.0:
        return a
    return a + b


def sub(a, b):
    if type(a) is float and type(b) is float:
        return a if b == 0.0 else (-b if a == 0.0 else a - b)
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


def fmin_all(ops, xs):
    """The least of ``xs`` by ``ops.fmin``, left to right."""
    acc = xs[0]
    for x in xs[1:]:
        acc = ops.fmin(acc, x)
    return acc


def fmax_all(ops, xs):
    """The greatest of ``xs`` by ``ops.fmax``, left to right."""
    acc = xs[0]
    for x in xs[1:]:
        acc = ops.fmax(acc, x)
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


NUMPY = NumpyOps()
