"""CasADi expressions compiled to C, and run on many columns at once.

The generic machinery behind the engines' frame kernel (:mod:`ebvs_hybrid.engines.codegen.frame_kernel`)
and the compiled VVS step (:mod:`ebvs_hybrid.servo.vvs`): scalar backends that build CasADi SX
expressions with constant folding of Python floats, a Cholesky solve written on scalars,
:func:`compile_function` (the function's C source built by the system's C compiler with IEEE
operations one by one, cached on disk), :class:`ColumnLoop` (the same code over many input
columns) and :class:`NumpyVM` (the instruction list run by numpy when there is no
compiler). Every path gives the same bits.
"""

from __future__ import annotations

import math

import numpy as np

_COLUMN_BLOCK = 16  # columns per block of the compiled column loop (its buffers stay in L1)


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


def _columns_source(function) -> str:
    """C source of ``<name>_columns``: the function evaluated on ``m`` columns of row-major
    ``(nnz, ld)`` arrays, one call of the generated function per column (the same machine
    code as a single call, so the same bits), column ``cols[c]`` (or ``c`` when ``cols`` is
    NULL) read from every input and written to every output."""
    name = function.name()
    nin, nout = function.n_in(), function.n_out()
    nnz_in = [function.nnz_in(i) for i in range(nin)]
    nnz_out = [function.nnz_out(i) for i in range(nout)]
    off_in = np.concatenate([[0], np.cumsum(nnz_in)]).astype(int).tolist()
    off_out = np.concatenate([[0], np.cumsum(nnz_out)]).astype(int).tolist()
    arr = lambda xs: "{" + ", ".join(str(int(x)) for x in xs) + "}"
    nin_tot, nout_tot = max(1, off_in[-1]), max(1, off_out[-1])
    n_arg, n_res = max(nin, function.sz_arg()), max(nout, function.sz_res())
    # Blocks of B columns are gathered into (and scattered from) contiguous buffers: reading
    # one column of a hundred rows at a time would touch a hundred pages per column.
    return f"""
/* ebvs_hybrid: the function on many columns (kernels._columns_source) */
#include <stdlib.h>
#define EBVS_B {_COLUMN_BLOCK}
static const casadi_int ebvs_nnz_in[{nin}] = {arr(nnz_in)}, ebvs_off_in[{nin}] = {arr(off_in[:-1])};
static const casadi_int ebvs_nnz_out[{nout}] = {arr(nnz_out)}, ebvs_off_out[{nout}] = {arr(off_out[:-1])};
CASADI_SYMBOL_EXPORT int {name}_columns(casadi_int m, const casadi_int* cols, const casadi_real* const* in,
                                        const casadi_int* in_ld, casadi_real* const* out, const casadi_int* out_ld) {{
  casadi_real *xin, *xout;
  casadi_real w[{max(1, function.sz_w())}];
  casadi_int iw[{max(1, function.sz_iw())}];
  const casadi_real* arg[{n_arg}];
  casadi_real* res[{n_res}];
  casadi_int b, nb, c, i, k;
  xin = (casadi_real*) malloc(sizeof(casadi_real) * EBVS_B * ({nin_tot} + {nout_tot}));
  if (!xin) return 1;
  xout = xin + EBVS_B * {nin_tot};
  for (i = 0; i < {n_arg}; ++i) arg[i] = 0;
  for (i = 0; i < {n_res}; ++i) res[i] = 0;
  for (b = 0; b < m; b += EBVS_B) {{
    nb = m - b < EBVS_B ? m - b : EBVS_B;
    for (i = 0; i < {nin}; ++i)
      for (k = 0; k < ebvs_nnz_in[i]; ++k) {{
        const casadi_real* row = in[i] + k * in_ld[i];
        casadi_real* dst = xin + ebvs_off_in[i] + k;
        if (cols) for (c = 0; c < nb; ++c) dst[c * {nin_tot}] = row[cols[b + c]];
        else for (c = 0; c < nb; ++c) dst[c * {nin_tot}] = row[b + c];
      }}
    for (c = 0; c < nb; ++c) {{
      for (i = 0; i < {nin}; ++i) arg[i] = xin + c * {nin_tot} + ebvs_off_in[i];
      for (i = 0; i < {nout}; ++i) res[i] = xout + c * {nout_tot} + ebvs_off_out[i];
      if ({name}(arg, res, iw, w, 0)) {{ free(xin); return 1; }}
    }}
    for (i = 0; i < {nout}; ++i)
      if (out[i])
        for (k = 0; k < ebvs_nnz_out[i]; ++k) {{
          casadi_real* row = out[i] + k * out_ld[i];
          const casadi_real* src = xout + ebvs_off_out[i] + k;
          if (cols) for (c = 0; c < nb; ++c) row[cols[b + c]] = src[c * {nout_tot}];
          else for (c = 0; c < nb; ++c) row[b + c] = src[c * {nout_tot}];
        }}
  }}
  free(xin);
  return 0;
}}
"""


_VLANES = 2  # doubles per vector of the lane loop (SSE2 / NEON width: no -m flags needed)
_V_BINARY = {"OP_ADD": "+", "OP_SUB": "-", "OP_MUL": "*", "OP_DIV": "/"}
_V_COMPARE = {"OP_LT": "<", "OP_LE": "<=", "OP_EQ": "==", "OP_NE": "!="}


def _lanes_source(function) -> str:
    """C source of ``<name>_vcolumns`` (the signature of ``<name>_columns``): the function's
    instruction list, one line of C per instruction on GCC vectors of :data:`_VLANES`
    doubles, so the compiler evaluates that many columns with each instruction. Every
    instruction is the same IEEE operation as in CasADi's scalar code (``+ - * /``, sqrt,
    comparisons and logic as 1.0/0.0, ``c ? x : 0`` as a bit mask), ``sin``/``cos`` are the C
    library's, lane by lane; ``fmin``/``fmax`` follow glibc's (``minsd``/``maxsd``: the second
    operand on a tie, the other one for a NaN), which ``<name>_vcheck()`` compares with the
    C library's at load
    (:class:`ColumnLoop` uses the lanes only when it returns 0 and a test batch agrees with
    the scalar loop bit for bit)."""
    import casadi as ca

    code = {getattr(ca, k): k for k in dir(ca) if k.startswith("OP_")}
    name, V = function.name(), _VLANES
    nin, nout = function.n_in(), function.n_out()
    nnz_in = [function.nnz_in(i) for i in range(nin)]
    nnz_out = [function.nnz_out(i) for i in range(nout)]
    off_in = np.concatenate([[0], np.cumsum(nnz_in)]).astype(int).tolist()
    off_out = np.concatenate([[0], np.cumsum(nnz_out)]).astype(int).tolist()
    body = []
    for k in range(function.n_instructions()):
        op = code[function.instruction_id(k)]
        i, o = function.instruction_input(k), function.instruction_output(k)
        if op == "OP_INPUT":
            body.append(f"  memcpy(&w[{o[0]}], x + {off_in[i[0]] + i[1]} * EBVS_LB, sizeof(ebvs_vd));")
        elif op == "OP_OUTPUT":
            body.append(f"  memcpy(y + {off_out[o[0]] + o[1]} * EBVS_LB, &w[{i[0]}], sizeof(ebvs_vd));")
        elif op == "OP_CONST":
            c = float(function.instruction_constant(k))
            lit = "INFINITY" if c == math.inf else "-INFINITY" if c == -math.inf else "NAN" if c != c else repr(c)
            body.append(f"  w[{o[0]}] = ebvs_splat({lit});")
        elif op in _V_BINARY:
            body.append(f"  w[{o[0]}] = w[{i[0]}] {_V_BINARY[op]} w[{i[1]}];")
        elif op in _V_COMPARE:
            body.append(f"  w[{o[0]}] = ebvs_b2d(w[{i[0]}] {_V_COMPARE[op]} w[{i[1]}]);")
        elif op == "OP_AND":
            body.append(f"  w[{o[0]}] = ebvs_b2d((w[{i[0]}] != 0.0) & (w[{i[1]}] != 0.0));")
        elif op == "OP_OR":
            body.append(f"  w[{o[0]}] = ebvs_b2d((w[{i[0]}] != 0.0) | (w[{i[1]}] != 0.0));")
        elif op == "OP_NOT":
            body.append(f"  w[{o[0]}] = ebvs_b2d(w[{i[0]}] == 0.0);")
        elif op == "OP_IF_ELSE_ZERO":
            body.append(f"  w[{o[0]}] = (ebvs_vd)((ebvs_vl)w[{i[1]}] & (w[{i[0]}] != 0.0));")
        elif op == "OP_NEG":
            body.append(f"  w[{o[0]}] = -w[{i[0]}];")
        elif op == "OP_SQ":
            body.append(f"  w[{o[0]}] = w[{i[0]}] * w[{i[0]}];")
        elif op == "OP_TWICE":
            body.append(f"  w[{o[0]}] = w[{i[0]}] + w[{i[0]}];")
        elif op == "OP_INV":
            body.append(f"  w[{o[0]}] = ebvs_splat(1.0) / w[{i[0]}];")
        elif op == "OP_ASSIGN":
            body.append(f"  w[{o[0]}] = w[{i[0]}];")
        elif op in ("OP_SQRT", "OP_SIN", "OP_COS", "OP_FABS"):
            body.append(f"  w[{o[0]}] = ebvs_v{op[3:].lower()}(w[{i[0]}]);")
        elif op in ("OP_FMIN", "OP_FMAX"):
            body.append(f"  w[{o[0]}] = ebvs_v{op[3:].lower()}(w[{i[0]}], w[{i[1]}]);")
        else:
            raise NotImplementedError(f"lane loop: CasADi instruction {op}")
    arr = lambda xs: "{" + ", ".join(str(int(x)) for x in xs) + "}"
    lane_loop = "".join(f"r[{l}] = F(x[{l}]); " for l in range(V))
    body_s = "\n".join(body)
    return f"""
/* ebvs_hybrid: the function on vectors of {V} columns (kernels._lanes_source) */
#include <string.h>
#include <math.h>
#define EBVS_LB {_COLUMN_BLOCK}
typedef double ebvs_vd __attribute__((vector_size({8 * V})));
typedef long long ebvs_vl __attribute__((vector_size({8 * V})));
static inline ebvs_vd ebvs_splat(double c) {{ ebvs_vd r; {"".join(f"r[{l}] = c; " for l in range(V))}return r; }}
static inline ebvs_vd ebvs_b2d(ebvs_vl m) {{ return __builtin_convertvector(-m, ebvs_vd); }}
#define EBVS_LANES(NAME, F) static inline ebvs_vd NAME(ebvs_vd x) {{ ebvs_vd r; {lane_loop}return r; }}
EBVS_LANES(ebvs_vsqrt, sqrt)
EBVS_LANES(ebvs_vsin, sin)
EBVS_LANES(ebvs_vcos, cos)
EBVS_LANES(ebvs_vfabs, fabs)
static inline ebvs_vd ebvs_vfmin(ebvs_vd x, ebvs_vd y) {{ ebvs_vl m = (x < y) | (y != y); return (ebvs_vd)(((ebvs_vl)x & m) | ((ebvs_vl)y & ~m)); }}
static inline ebvs_vd ebvs_vfmax(ebvs_vd x, ebvs_vd y) {{ ebvs_vl m = (x > y) | (y != y); return (ebvs_vd)(((ebvs_vl)x & m) | ((ebvs_vl)y & ~m)); }}
CASADI_SYMBOL_EXPORT int {name}_vcheck(void) {{
  /* volatile: the C library's fmin/fmax at run time, not the compiler's folding of them */
  static volatile double v[] = {{0.0, -0.0, 1.0, -1.0, 2.5, INFINITY, -INFINITY, NAN, -NAN, 4.9e-324, -4.9e-324, 1e308}};
  int bad = 0; size_t a, b, n = sizeof(v) / sizeof(v[0]);
  for (a = 0; a < n; ++a)
    for (b = 0; b < n; ++b) {{
      double va = v[a], vb = v[b];
      ebvs_vd x = ebvs_splat(va), y = ebvs_splat(vb), lo = ebvs_vfmin(x, y), hi = ebvs_vfmax(x, y);
      double l0 = fmin(va, vb), h0 = fmax(va, vb), l1 = lo[0], h1 = hi[0];
      if (memcmp(&l0, &l1, sizeof(double)) || memcmp(&h0, &h1, sizeof(double))) {{
        if (!(l0 != l0 && l1 != l1 && h0 != h0 && h1 != h1)) ++bad;  /* NaN payloads may differ */
      }}
    }}
  return bad;
}}
static void {name}_lanes(const casadi_real* x, casadi_real* y) {{
  ebvs_vd w[{max(1, function.sz_w())}];
{body_s}
}}
static const casadi_int ebvs_vnnz_in[{nin}] = {arr(nnz_in)}, ebvs_voff_in[{nin}] = {arr(off_in[:-1])};
static const casadi_int ebvs_vnnz_out[{nout}] = {arr(nnz_out)}, ebvs_voff_out[{nout}] = {arr(off_out[:-1])};
CASADI_SYMBOL_EXPORT int {name}_vcolumns(casadi_int m, const casadi_int* cols, const casadi_real* const* in,
                                         const casadi_int* in_ld, casadi_real* const* out, const casadi_int* out_ld) {{
  casadi_real *xin, *xout;
  casadi_int b, nb, c, i, k, src;
  xin = (casadi_real*) malloc(sizeof(casadi_real) * EBVS_LB * ({max(1, off_in[-1])} + {max(1, off_out[-1])}));
  if (!xin) return 1;
  xout = xin + EBVS_LB * {max(1, off_in[-1])};
  for (b = 0; b < m; b += EBVS_LB) {{
    nb = m - b < EBVS_LB ? m - b : EBVS_LB;
    for (i = 0; i < {nin}; ++i)
      for (k = 0; k < ebvs_vnnz_in[i]; ++k) {{
        const casadi_real* row = in[i] + k * in_ld[i];
        casadi_real* dst = xin + (ebvs_voff_in[i] + k) * EBVS_LB;
        for (c = 0; c < EBVS_LB; ++c) {{
          src = b + (c < nb ? c : nb - 1);  /* lanes past the end repeat the last column */
          dst[c] = row[cols ? cols[src] : src];
        }}
      }}
    for (c = 0; c < nb; c += {V}) {name}_lanes(xin + c, xout + c);
    for (i = 0; i < {nout}; ++i)
      if (out[i])
        for (k = 0; k < ebvs_vnnz_out[i]; ++k) {{
          casadi_real* row = out[i] + k * out_ld[i];
          const casadi_real* s = xout + (ebvs_voff_out[i] + k) * EBVS_LB;
          if (cols) for (c = 0; c < nb; ++c) row[cols[b + c]] = s[c];
          else for (c = 0; c < nb; ++c) row[b + c] = s[c];
        }}
  }}
  free(xin);
  return 0;
}}
"""


class ColumnLoop:
    """``<name>_columns`` of a compiled kernel through ctypes: ``loop(ins, outs, cols=None)``
    evaluates the function on every column (or the columns ``cols``) of the ``(nnz_i, m)``
    float64 arrays ``ins``, writing the same columns of ``outs`` (None: not written). Every
    array must have unit stride along its columns."""

    def __init__(self, so_path, function):
        import ctypes

        self._lib = ctypes.CDLL(so_path)
        fn = getattr(self._lib, function.name() + "_columns")
        P, I = ctypes.c_void_p, ctypes.c_longlong
        fn.argtypes = [I, P, ctypes.POINTER(P), ctypes.POINTER(I), ctypes.POINTER(P), ctypes.POINTER(I)]
        fn.restype = ctypes.c_int
        self._fn = fn
        self.n_in, self.n_out = function.n_in(), function.n_out()
        self.nnz_in = [function.nnz_in(i) for i in range(self.n_in)]
        self.nnz_out = [function.nnz_out(i) for i in range(self.n_out)]
        self._Pin, self._Iin = P * self.n_in, I * self.n_in
        self._Pout, self._Iout = P * self.n_out, I * self.n_out
        self.scalar_fn, self.lanes = fn, False
        try:
            vfn = getattr(self._lib, function.name() + "_vcolumns")
            check = getattr(self._lib, function.name() + "_vcheck")
        except AttributeError:
            return
        vfn.argtypes, vfn.restype = fn.argtypes, fn.restype
        check.restype = ctypes.c_int
        if check() == 0 and self._lanes_agree(vfn):
            self._fn, self.lanes = vfn, True

    def _lanes_agree(self, vfn) -> bool:
        """The lane loop gives the scalar loop's bits on a test batch (normal values, NaN,
        ±0, ±inf in every input): else it is not used."""
        rng = np.random.default_rng(12345)
        m = 4 * _COLUMN_BLOCK + 3
        ins = []
        for z in self.nnz_in:
            a = rng.normal(0.0, 1.5, (z, m))
            special = rng.random((z, m))
            a[special < 0.03] = np.nan
            a[(special >= 0.03) & (special < 0.05)] = -0.0
            a[(special >= 0.05) & (special < 0.06)] = np.inf
            a[(special >= 0.06) & (special < 0.07)] = 0.0
            a[:, :_COLUMN_BLOCK] = np.abs(a[:, :_COLUMN_BLOCK])  # some columns without the specials' signs
            ins.append(a)
        ref = [np.empty((z, m)) for z in self.nnz_out]
        got = [np.empty((z, m)) for z in self.nnz_out]
        cols = np.arange(m)[::-1].copy()
        for fn_, outs, cc in ((self.scalar_fn, ref, None), (vfn, got, None)):
            self._fn = fn_
            self(ins, outs, cc)
        sub = [np.full((z, m), 7.0) for z in self.nnz_out]
        self._fn = vfn
        self(ins, sub, cols[: m // 2])
        self._fn = self.scalar_fn
        with np.errstate(invalid="ignore"):
            same = all(
                np.array_equal(a, b, equal_nan=True)
                and np.array_equal(np.signbit(a) | np.isnan(a), np.signbit(b) | np.isnan(b))
                for a, b in zip(ref, got)
            )
            part = all(
                np.array_equal(a[:, cols[: m // 2]], b[:, cols[: m // 2]], equal_nan=True) for a, b in zip(ref, sub)
            )
        return bool(same and part)

    @staticmethod
    def _ld(a, nnz):
        """The row stride (in elements) of ``a``, checked."""
        if not (
            isinstance(a, np.ndarray)
            and a.dtype == np.float64
            and a.ndim == 2
            and a.shape[0] == nnz
            and (a.shape[1] <= 1 or a.strides[1] == 8)
            and a.strides[0] % 8 == 0
        ):
            raise ValueError("ColumnLoop: (nnz, m) float64 arrays with unit column stride")
        return a.strides[0] // 8

    def __call__(self, ins, outs, cols=None):
        in_ld = [self._ld(a, z) for a, z in zip(ins, self.nnz_in)]
        out_ld = [0 if o is None else self._ld(o, z) for o, z in zip(outs, self.nnz_out)]
        width = min([a.shape[1] for a in ins] + [o.shape[1] for o in outs if o is not None])
        if cols is None:
            m = ins[0].shape[1]
            if width < m:
                raise ValueError("ColumnLoop: arrays of different widths")
        else:
            cols = np.ascontiguousarray(cols, dtype=np.int64)
            m = cols.size
            if m and (cols.min() < 0 or cols.max() >= width):
                raise IndexError("ColumnLoop: column out of range")
        if m == 0:
            return
        rc = self._fn(
            m,
            None if cols is None else cols.ctypes.data,
            self._Pin(*[a.ctypes.data for a in ins]),
            self._Iin(*in_ld),
            self._Pout(*[None if o is None else o.ctypes.data for o in outs]),
            self._Iout(*out_ld),
        )
        if rc:
            raise RuntimeError("ColumnLoop: the kernel failed")


def compile_function(function):
    """``(external, columns)``: the function as C compiled by the system's C compiler
    (``cc -O2 -ffp-contract=off``: IEEE operations one by one, so bit for bit the SX virtual
    machine's results) loaded by CasADi, and its :class:`ColumnLoop` (the same code on many
    columns); cached on disk by the hash of the source (``$EBVS_KERNEL_CACHE``, default
    ``~/.cache/ebvs_hybrid``). ``(None, None)`` when there is no compiler, when it fails, or
    when ``EBVS_JIT=0``: the caller then uses the virtual machine (about 5× slower a call,
    same numbers)."""
    import hashlib
    import os
    import shutil
    import subprocess
    import tempfile

    import casadi as ca

    if os.environ.get("EBVS_JIT", "1") == "0":
        return None, None
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if cc is None:
        return None, None
    try:
        cache = os.environ.get("EBVS_KERNEL_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "ebvs_hybrid")
        os.makedirs(cache, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=cache) as tmp:
            cg = ca.CodeGenerator("kernel.c", {"with_header": False})
            cg.add(function)
            cg.generate(tmp + os.sep)
            with open(os.path.join(tmp, "kernel.c"), "rb") as fh:
                base = fh.read() + _columns_source(function).encode()
            try:
                variants = [base + _lanes_source(function).encode(), base]
            except Exception:
                variants = [base]
            flags = ["-O2", "-fPIC", "-shared", "-fno-fast-math", "-ffp-contract=off"]
            for n_try, src in enumerate(variants):  # with the lane loop; without it if that fails
                key = hashlib.sha256(src + " ".join(flags).encode() + ca.__version__.encode()).hexdigest()[:24]
                so = os.path.join(cache, f"ebvs_kernel_{key}.so")
                if os.path.exists(so):
                    break
                with open(os.path.join(tmp, "kernel.c"), "wb") as fh:
                    fh.write(src)
                out = os.path.join(tmp, "kernel.so")
                try:
                    subprocess.run(
                        [cc, *flags, os.path.join(tmp, "kernel.c"), "-o", out, "-lm"],
                        check=True,
                        capture_output=True,
                        timeout=120,
                    )
                except subprocess.CalledProcessError:
                    if n_try + 1 < len(variants):
                        continue
                    raise
                os.replace(out, so)  # atomic: a concurrent process sees the whole file or none
                break
        ext = ca.external(function.name(), so)
    except Exception:  # no usable compiler or cache: the virtual machine is exact too
        return None, None
    try:
        loop = ColumnLoop(so, function)
    except Exception:
        loop = None
    return ext, loop


class NumpyVM:
    """Runs the instruction list of a scalar SX :class:`casadi.Function` on numpy arrays,
    one element per run: every instruction is one numpy ufunc writing into a preallocated
    work row, so ``N`` runs cost the same number of Python-level calls as one.

    ``__call__(inputs, n)`` takes one ``(nnz_i, n)`` array per function input and returns one
    ``(nnz_o, n)`` array per output (views of buffers reused by the next call).
    """

    _BINARY = {
        "OP_ADD": np.add,
        "OP_SUB": np.subtract,
        "OP_MUL": np.multiply,
        "OP_DIV": np.divide,
        "OP_FMIN": np.fmin,
        "OP_FMAX": np.fmax,
        "OP_LT": np.less,
        "OP_LE": np.less_equal,
        "OP_EQ": np.equal,
        "OP_NE": np.not_equal,
        "OP_AND": np.logical_and,
        "OP_OR": np.logical_or,
    }
    _UNARY = {
        "OP_NEG": np.negative,
        "OP_SQRT": np.sqrt,
        "OP_SIN": np.sin,
        "OP_COS": np.cos,
        "OP_FABS": np.abs,
        "OP_ASSIGN": np.positive,
    }

    def __init__(self, function):
        import casadi as ca

        self.function = function
        code = {getattr(ca, k): k for k in dir(ca) if k.startswith("OP_")}
        prog = []
        for k in range(function.n_instructions()):
            op = code[function.instruction_id(k)]
            ins, outs = function.instruction_input(k), function.instruction_output(k)
            if op == "OP_INPUT":
                prog.append(("in", outs[0], ins[0], ins[1]))
            elif op == "OP_OUTPUT":
                prog.append(("out", ins[0], outs[0], outs[1]))
            elif op == "OP_CONST":
                prog.append(("const", outs[0], float(function.instruction_constant(k))))
            elif op in self._BINARY:
                prog.append(("bin", self._BINARY[op], outs[0], ins[0], ins[1]))
            elif op in self._UNARY:
                prog.append(("un", self._UNARY[op], outs[0], ins[0]))
            elif op == "OP_SQ":
                prog.append(("bin", np.multiply, outs[0], ins[0], ins[0]))
            elif op == "OP_TWICE":
                prog.append(("bin", np.add, outs[0], ins[0], ins[0]))
            elif op == "OP_INV":
                prog.append(("inv", outs[0], ins[0]))
            elif op == "OP_NOT":
                prog.append(("not", outs[0], ins[0]))
            elif op == "OP_IF_ELSE_ZERO":
                prog.append(("ifz", outs[0], ins[0], ins[1]))
            else:
                raise NotImplementedError(f"NumpyVM: CasADi instruction {op}")
        self.prog = prog
        self.sz_w = function.sz_w()
        self.out_sizes = [function.nnz_out(i) for i in range(function.n_out())]
        self._bufs = {}

    def __call__(self, inputs, n):
        if n not in self._bufs:
            if len(self._bufs) >= 4:
                self._bufs.clear()
            W = np.zeros((self.sz_w, n))
            self._bufs[n] = (list(W), [np.zeros((m, n)) for m in self.out_sizes])
        w, outs = self._bufs[n]
        with np.errstate(all="ignore"):
            for ins in self.prog:
                kind = ins[0]
                if kind == "bin":
                    ins[1](w[ins[3]], w[ins[4]], out=w[ins[2]])
                elif kind == "un":
                    ins[1](w[ins[3]], out=w[ins[2]])
                elif kind == "const":
                    w[ins[1]].fill(ins[2])
                elif kind == "in":
                    np.copyto(w[ins[1]], inputs[ins[2]][ins[3]])
                elif kind == "out":
                    np.copyto(outs[ins[2]][ins[3]], w[ins[1]])
                elif kind == "inv":
                    np.divide(1.0, w[ins[2]], out=w[ins[1]])
                elif kind == "not":
                    np.equal(w[ins[2]], 0.0, out=w[ins[1]])
                else:  # ifz
                    zero = w[ins[2]] == 0.0  # before o is written: o may be c's row
                    if ins[1] != ins[3]:
                        np.copyto(w[ins[1]], w[ins[3]])
                    np.copyto(w[ins[1]], 0.0, where=zero)  # c ? y : 0, also for y = NaN
        return outs
