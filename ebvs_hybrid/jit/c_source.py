"""The C source the compiler builds from a CasADi function: a loop over input columns, and a two-lane vector loop (SSE2 / NEON width), both with IEEE operations one by one so that every path gives the same bits."""

from __future__ import annotations

import math

import numpy as np

COLUMN_BLOCK = 16  # columns per block of the compiled column loop (its buffers stay in L1)


def columns_source(function) -> str:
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
/* ebvs_hybrid: the function on many columns (ebvs_hybrid.jit.c_source.columns_source) */
#include <stdlib.h>
#define EBVS_B {COLUMN_BLOCK}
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


# One line of C per CasADi instruction on vectors of lanes (``w`` the work vector; ``{o}``,
# ``{a}``, ``{b}``: the output and the two inputs' work indices).
_V_UNARY = {
    "OP_NOT": "ebvs_b2d(w[{a}] == 0.0)",
    "OP_NEG": "-w[{a}]",
    "OP_SQ": "w[{a}] * w[{a}]",
    "OP_TWICE": "w[{a}] + w[{a}]",
    "OP_INV": "ebvs_splat(1.0) / w[{a}]",
    "OP_ASSIGN": "w[{a}]",
    "OP_SQRT": "ebvs_vsqrt(w[{a}])",
    "OP_SIN": "ebvs_vsin(w[{a}])",
    "OP_COS": "ebvs_vcos(w[{a}])",
    "OP_EXP": "ebvs_vexp(w[{a}])",
    "OP_FABS": "ebvs_vfabs(w[{a}])",
}
_V_PAIR = {
    "OP_AND": "ebvs_b2d((w[{a}] != 0.0) & (w[{b}] != 0.0))",
    "OP_OR": "ebvs_b2d((w[{a}] != 0.0) | (w[{b}] != 0.0))",
    "OP_IF_ELSE_ZERO": "(ebvs_vd)((ebvs_vl)w[{b}] & (w[{a}] != 0.0))",
    "OP_FMIN": "ebvs_vfmin(w[{a}], w[{b}])",
    "OP_FMAX": "ebvs_vfmax(w[{a}], w[{b}])",
}


def _lane_line(function, k: int, op: str, off_in: list, off_out: list) -> str:
    """The C line of instruction ``k`` (``op``, CasADi's name of its code) on lane vectors."""
    i, o = function.instruction_input(k), function.instruction_output(k)
    if op == "OP_INPUT":
        return f"  memcpy(&w[{o[0]}], x + {off_in[i[0]] + i[1]} * EBVS_LB, sizeof(ebvs_vd));"
    if op == "OP_OUTPUT":
        return f"  memcpy(y + {off_out[o[0]] + o[1]} * EBVS_LB, &w[{i[0]}], sizeof(ebvs_vd));"
    if op == "OP_CONST":
        c = float(function.instruction_constant(k))
        lit = "INFINITY" if c == math.inf else "-INFINITY" if c == -math.inf else "NAN" if c != c else repr(c)
        return f"  w[{o[0]}] = ebvs_splat({lit});"
    if op in _V_BINARY:
        return f"  w[{o[0]}] = w[{i[0]}] {_V_BINARY[op]} w[{i[1]}];"
    if op in _V_COMPARE:
        return f"  w[{o[0]}] = ebvs_b2d(w[{i[0]}] {_V_COMPARE[op]} w[{i[1]}]);"
    if op in _V_UNARY:
        return f"  w[{o[0]}] = " + _V_UNARY[op].format(a=i[0]) + ";"
    if op in _V_PAIR:
        return f"  w[{o[0]}] = " + _V_PAIR[op].format(a=i[0], b=i[1]) + ";"
    raise NotImplementedError(f"lane loop: CasADi instruction {op}")


def _vector_prelude(name: str, V: int) -> str:
    """The vector types, the lane-by-lane library calls, glibc's fmin/fmax on vectors and
    ``<name>_vcheck()`` (module docstring of :func:`lanes_source`)."""
    lane_loop = "".join(f"r[{l}] = F(x[{l}]); " for l in range(V))
    return f"""
/* ebvs_hybrid: the function on vectors of {V} columns (ebvs_hybrid.jit.c_source.lanes_source) */
#include <string.h>
#include <math.h>
#define EBVS_LB {COLUMN_BLOCK}
typedef double ebvs_vd __attribute__((vector_size({8 * V})));
typedef long long ebvs_vl __attribute__((vector_size({8 * V})));
static inline ebvs_vd ebvs_splat(double c) {{ ebvs_vd r; {"".join(f"r[{l}] = c; " for l in range(V))}return r; }}
static inline ebvs_vd ebvs_b2d(ebvs_vl m) {{ return __builtin_convertvector(-m, ebvs_vd); }}
#define EBVS_LANES(NAME, F) static inline ebvs_vd NAME(ebvs_vd x) {{ ebvs_vd r; {lane_loop}return r; }}
EBVS_LANES(ebvs_vsqrt, sqrt)
EBVS_LANES(ebvs_vsin, sin)
EBVS_LANES(ebvs_vcos, cos)
EBVS_LANES(ebvs_vexp, exp)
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
}}"""


def lanes_source(function) -> str:
    """C source of ``<name>_vcolumns`` (the signature of ``<name>_columns``): the function's
    instruction list, one line of C per instruction on GCC vectors of :data:`_VLANES`
    doubles, so the compiler evaluates that many columns with each instruction. Every
    instruction is the same IEEE operation as in CasADi's scalar code (``+ - * /``, sqrt,
    comparisons and logic as 1.0/0.0, ``c ? x : 0`` as a bit mask), ``sin``/``cos``/``exp`` are the C
    library's, lane by lane; ``fmin``/``fmax`` follow glibc's (``minsd``/``maxsd``: the second
    operand on a tie, the other one for a NaN), which ``<name>_vcheck()`` compares with the
    C library's at load
    (:class:`~ebvs_hybrid.jit.runtime.ColumnLoop` uses the lanes only when it returns 0 and a test batch agrees with
    the scalar loop bit for bit)."""
    import casadi as ca

    code = {getattr(ca, k): k for k in dir(ca) if k.startswith("OP_")}
    name, V = function.name(), _VLANES
    nin, nout = function.n_in(), function.n_out()
    nnz_in = [function.nnz_in(i) for i in range(nin)]
    nnz_out = [function.nnz_out(i) for i in range(nout)]
    off_in = np.concatenate([[0], np.cumsum(nnz_in)]).astype(int).tolist()
    off_out = np.concatenate([[0], np.cumsum(nnz_out)]).astype(int).tolist()
    body = [
        _lane_line(function, k, code[function.instruction_id(k)], off_in, off_out)
        for k in range(function.n_instructions())
    ]
    arr = lambda xs: "{" + ", ".join(str(int(x)) for x in xs) + "}"
    body_s = "\n".join(body)
    return (
        _vector_prelude(name, V)
        + f"""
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
    )
