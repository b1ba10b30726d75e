"""The continuous engine's compiled kernel: the functions of
:mod:`~ebvs_hybrid.engines.codegen.flow_kernel` traced, compiled, cached and bound.

:func:`library` gives ``(point, step, dense)`` as CasADi functions: loaded from a shared
library in the cache (``$EBVS_KERNEL_CACHE``, default ``~/.cache/ebvs_hybrid``) under a key of
the spec and of every source the traced code depends on, or traced and compiled by the
system C compiler (``-O2 -ffp-contract=off``: IEEE operations one by one) into that library;
without a compiler (or with ``EBVS_JIT=0``) the traced functions themselves (CasADi's
virtual machine: the same numbers, slower). :class:`ContinuousKernel` binds numpy buffers to
each function's zero-copy evaluator; :func:`continuous_kernel` keeps one per spec, process and thread.
"""

from __future__ import annotations

import functools
import sys
import threading

import numpy as np

from ebvs_hybrid.engines.codegen.flow_kernel import (
    N_EXTRAS,
    POINT_OUTPUTS,
    STEP_INPUTS,
    STEP_OUTPUTS,
    ContinuousSpec,
    dense_math,
    dense_size,
    mode_size,
    point_math,
    row_layout,
    step_math,
)
from ebvs_hybrid.jit.ops import CasadiOps, is_const
from ebvs_hybrid.jit.runtime import jit_enabled

__all__ = ["ContinuousKernel", "continuous_kernel", "library", "trace", "traced"]


class ContinuousKernel:
    """The compiled ``point`` and ``step`` functions of one spec, with numpy buffers.

    ``point``: write ``t, q, m``, call :meth:`point`, read ``p[name]`` (:data:`POINT_OUTPUTS`).
    ``step``: write ``s_in[name]`` (:data:`STEP_INPUTS`; ``m`` is shared with ``point``),
    call :meth:`step`, read ``s_out[name]``. ``dense``: write ``din``, call, read ``dout``
    (:func:`dense_math`). The functions live in one shared library,
    cached on disk under a key of the spec and of the code that traces them
    (:func:`library`): a process that finds it loads it without tracing anything."""

    def __init__(self, spec: ContinuousSpec):
        n, N = spec.n, spec.npts
        self.spec, self.layout = spec, row_layout(n, N, spec.ny)
        self.point_fn, self.step_fn, self.dense_fn = library(spec)
        sizes = {
            "t": 1,
            "h": 1,
            "prev": self.layout["size"],
            "m": mode_size(spec),
            "par": 5,
            "shift": 2 * N,
            "dir": 2 * N + N_EXTRAS,
        }
        self.m = np.zeros(mode_size(spec))
        self.t, self.q = np.zeros(1), np.zeros(spec.ny)  # the state: q, or [q; w] with the servo
        self.p = {k: np.zeros(self.point_fn.nnz_out(i)) for i, k in enumerate(POINT_OUTPUTS)}
        self.s_in = {k: (self.m if k == "m" else np.zeros(z)) for k, z in sizes.items()}
        self.s_out = {k: np.zeros(self.step_fn.nnz_out(i)) for i, k in enumerate(STEP_OUTPUTS)}
        self._keep: list = []
        self.owner = None  # the model whose evaluation the point outputs hold
        self.dense_owner = None  # whose step the dense inputs hold
        self.point = self._bind(self.point_fn, [self.t, self.q, self.m], [self.p[k] for k in POINT_OUTPUTS])
        self.step = self._bind(self.step_fn, [self.s_in[k] for k in STEP_INPUTS], [self.s_out[k] for k in STEP_OUTPUTS])
        self.din, self.dout = np.zeros(self.dense_fn.nnz_in(0)), np.zeros(self.dense_fn.nnz_out(0))
        self.dense = self._bind(self.dense_fn, [self.din], [self.dout])

    def _bind(self, function, ins, outs):
        """The function's zero-copy evaluator on the arrays ``ins``/``outs``."""
        buf, ev = function.buffer()
        for i, a in enumerate(ins):
            buf.set_arg(i, memoryview(a))
        for i, a in enumerate(outs):
            buf.set_res(i, memoryview(a))
        self._keep.append((buf, ins, outs))  # alive as long as the kernel
        return ev


def trace(spec: ContinuousSpec):
    """``(point, step, dense)`` as :class:`casadi.Function` s of SX (the module docstring,
    :func:`dense_math`)."""
    import casadi as ca
    from scipy.integrate._ivp.rk import RK45

    ops = CasadiOps()
    n, N = spec.n, spec.npts
    el = lambda x: [x[i] for i in range(x.numel())]
    vec = lambda xs: ca.vertcat(*[ca.SX(x) if is_const(x) else x for x in xs])
    t, q, m = ca.SX.sym("t"), ca.SX.sym("q", spec.ny), ca.SX.sym("m", mode_size(spec))
    pt = point_math(ops, spec, t, el(q), el(m))
    point = ca.Function(
        "ebvs_cpoint",
        [t, q, m],
        [vec(pt[k]) for k in POINT_OUTPUTS],
        ["t", "q", "m"],
        list(POINT_OUTPUTS),
        {"cse": True},
    )
    sizes = {
        "t": 1,
        "h": 1,
        "prev": row_layout(n, N, spec.ny)["size"],
        "m": mode_size(spec),
        "par": 5,
        "shift": 2 * N,
        "dir": 2 * N + N_EXTRAS,
    }
    syms = {k: ca.SX.sym(k, z) for k, z in sizes.items()}
    tableau = (RK45.A.tolist(), RK45.B.tolist(), RK45.C.tolist(), RK45.E.tolist(), RK45.P.tolist())
    st = step_math(
        ops, spec, tableau, syms["t"], syms["h"], *(el(syms[k]) for k in ("prev", "m", "par", "shift", "dir"))
    )
    step = ca.Function(
        "ebvs_cstep",
        [syms[k] for k in STEP_INPUTS],
        [vec(st[k]) for k in STEP_OUTPUTS],
        list(STEP_INPUTS),
        list(STEP_OUTPUTS),
        {"cse": True},
    )
    din = ca.SX.sym("din", dense_size(spec))
    dense = ca.Function("ebvs_cdense", [din], [vec(dense_math(ops, spec, el(din)))], ["din"], ["dout"], {"cse": True})
    return point, step, dense


def _library_key(spec: ContinuousSpec) -> str:
    """A hash of the spec and of everything the traced code depends on: this module, the
    scalar helpers, the scan's constants, the CasADi and scipy versions, the flags."""
    import hashlib
    import inspect

    import casadi as ca
    import scipy

    from ebvs_hybrid.engines.codegen import flow_layout, kernel_parts, scan_kernel
    from ebvs_hybrid.engines.continuous import guard_scan
    from ebvs_hybrid.hybrid.pieces import piece_modules
    from ebvs_hybrid.jit import c_source, ops, runtime

    h = hashlib.sha256(repr(spec).encode())
    for mod in (
        sys.modules[ContinuousSpec.__module__],
        sys.modules[ContinuousKernel.__module__],
        ops,
        c_source,
        runtime,
        guard_scan,
        scan_kernel,
        kernel_parts,
        flow_layout,
        *piece_modules(),
    ):
        h.update(inspect.getsource(mod).encode())
    h.update(f"{getattr(ca, '__version__', '')} {scipy.__version__} {' '.join(runtime.cc_flags())}".encode())
    return h.hexdigest()[:24]


def _build(spec: ContinuousSpec, cc: str, cache: str, so: str) -> None:
    """The traced functions of ``spec`` compiled into the shared library ``so``."""
    import os
    import subprocess
    import tempfile

    import casadi as ca

    from ebvs_hybrid.jit.runtime import cc_flags

    functions = trace(spec)
    with tempfile.TemporaryDirectory(dir=cache) as tmp:
        cg = ca.CodeGenerator("kernel.c", {"with_header": False})
        for f in functions:
            cg.add(f)
        cg.generate(tmp + os.sep)
        out = os.path.join(tmp, "kernel.so")
        subprocess.run(
            [cc, *cc_flags(), os.path.join(tmp, "kernel.c"), "-o", out, "-lm"],
            check=True,
            capture_output=True,
            timeout=600,
        )
        os.replace(out, so)  # atomic: a concurrent process sees the whole file or none


def traced(spec: ContinuousSpec, cache: str):
    """:func:`trace` of ``spec``, kept in ``cache`` in CasADi's own serialization (zlib-packed)
    under the library's key (:func:`_library_key`: the spec and every source the trace reads):
    a process that finds it deserializes the functions (~0.07 s) instead of tracing them
    (~2 s), the same SX instructions, so the same numbers. The virtual machine's path (no
    compiler, or ``EBVS_JIT=0``: the test suite's workers); one process traces, the others
    wait for it (:func:`~ebvs_hybrid.jit.runtime.cache_lock`). The key reads the sources, so a
    function replaced at run time (a monkeypatch) needs a cache of its own, as the compiled
    library does."""
    import json
    import os
    import tempfile
    import zlib

    import casadi as ca

    from ebvs_hybrid.jit import runtime

    path = os.path.join(cache, f"ebvs_continuous_{_library_key(spec)}.sx.z")

    def load():  # None: no file, or a damaged one (traced again and rewritten)
        try:
            with open(path, "rb") as fh:
                return tuple(ca.Function.deserialize(s) for s in json.loads(zlib.decompress(fh.read())))
        except Exception:
            return None

    try:
        functions = load()
        if functions is not None:
            return functions
        os.makedirs(cache, exist_ok=True)
        with runtime.cache_lock(path):
            functions = load()  # traced by another process while this one waited
            if functions is not None:
                return functions
            functions = trace(spec)
            packed = zlib.compress(json.dumps([f.serialize() for f in functions]).encode(), 1)
            fd, tmp = tempfile.mkstemp(dir=cache, suffix=".tmp")
            try:
                with os.fdopen(fd, "wb") as fh:
                    fh.write(packed)
                os.replace(tmp, path)  # atomic: a concurrent reader sees the whole file or none
            finally:
                if os.path.exists(tmp):
                    os.unlink(tmp)
            return functions
    except Exception:  # an unwritable or damaged cache: the trace itself
        return trace(spec)


def library(spec: ContinuousSpec):
    """``(point, step, dense)``: loaded from the cached shared library, or traced, compiled by the
    system C compiler into one library and cached (``$EBVS_KERNEL_CACHE``, default
    ``~/.cache/ebvs_hybrid``); without a compiler (or with ``EBVS_JIT=0``) the traced
    functions themselves (CasADi's virtual machine: the same numbers, slower)."""
    import os
    import shutil

    import casadi as ca

    from ebvs_hybrid.jit import runtime

    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    cache = os.environ.get("EBVS_KERNEL_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "ebvs_hybrid")
    if not jit_enabled() or cc is None:
        return traced(spec, cache)
    so = os.path.join(cache, f"ebvs_continuous_{_library_key(spec)}.so")
    try:
        if not os.path.exists(so):
            os.makedirs(cache, exist_ok=True)
            with runtime.cache_lock(so):  # one process builds it, the others wait and load it
                if not os.path.exists(so):
                    _build(spec, cc, cache, so)
        return tuple(ca.external(name, so) for name in ("ebvs_cpoint", "ebvs_cstep", "ebvs_cdense"))
    except Exception:
        return trace(spec)


# A kernel holds its bound buffers, so it is one thread's: two threads integrating at once (a
# dask worker with several threads) each get their own, keyed by the thread's id; and by
# jit_enabled(), so that a process which switches $EBVS_JIT gets the kernel it asks for.
@functools.lru_cache(maxsize=16)
def _kernel_for(spec: ContinuousSpec, thread: int, jit: bool) -> ContinuousKernel:
    return ContinuousKernel(spec)


def continuous_kernel(spec: ContinuousSpec) -> ContinuousKernel:
    """The kernel of ``spec`` (one per process, thread and spec)."""
    return _kernel_for(spec, threading.get_ident(), jit_enabled())
