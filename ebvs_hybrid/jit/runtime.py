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

import contextlib
import operator

import numpy as np

from ebvs_hybrid.jit.c_source import COLUMN_BLOCK, columns_source, lanes_source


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
        self._bound = None  # (ins, outs, width, the C arguments) of the last call (_bind)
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
        m = 4 * COLUMN_BLOCK + 3
        ins = []
        for z in self.nnz_in:
            a = rng.normal(0.0, 1.5, (z, m))
            special = rng.random((z, m))
            a[special < 0.03] = np.nan
            a[(special >= 0.03) & (special < 0.05)] = -0.0
            a[(special >= 0.05) & (special < 0.06)] = np.inf
            a[(special >= 0.06) & (special < 0.07)] = 0.0
            a[:, :COLUMN_BLOCK] = np.abs(a[:, :COLUMN_BLOCK])  # some columns without the specials' signs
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
        bound = self._bound
        if not (  # the same arrays as the last call: their pointers and strides (a frame loop's steady state)
            bound is not None
            and len(ins) == len(bound[0])
            and len(outs) == len(bound[1])
            and all(map(operator.is_, ins, bound[0]))
            and all(map(operator.is_, outs, bound[1]))
        ):
            bound = self._bind(list(ins), list(outs))
        width = bound[2]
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
        rc = self._fn(m, None if cols is None else cols.ctypes.data, *bound[3])
        if rc:
            raise RuntimeError("ColumnLoop: the kernel failed")

    def _bind(self, ins, outs):
        """The arrays' checked strides and pointers, kept with the arrays themselves: holding
        them, no array of the last call can be freed (its id reused) or resized in place
        (numpy refuses while it is referenced), so ``is`` on the next call says whether the
        pointers still hold."""
        in_ld = [self._ld(a, z) for a, z in zip(ins, self.nnz_in)]
        out_ld = [0 if o is None else self._ld(o, z) for o, z in zip(outs, self.nnz_out)]
        width = min([a.shape[1] for a in ins] + [o.shape[1] for o in outs if o is not None])
        args = (
            self._Pin(*[a.ctypes.data for a in ins]),
            self._Iin(*in_ld),
            self._Pout(*[None if o is None else o.ctypes.data for o in outs]),
            self._Iout(*out_ld),
        )
        self._bound = (ins, outs, width, args)
        return self._bound


@contextlib.contextmanager
def cache_lock(so_path):
    """Holds an exclusive lock on ``so_path + ".lock"`` while the body runs, so that the
    processes sharing a kernel cache (``pytest -n 2``, a sweep's worker processes) build each
    kernel once: the others wait, then find the library and load it. The library itself is
    written by ``os.replace`` (atomic), so where there is no ``fcntl`` (Windows) the lock is
    skipped and a concurrent build only costs the duplicated work.

    >>> import os, tempfile
    >>> so = os.path.join(tempfile.mkdtemp(), "ebvs_kernel_x.so")
    >>> with cache_lock(so):
    ...     os.path.exists(so + ".lock")
    True
    """
    try:
        import fcntl
    except ImportError:  # no advisory locks here: the atomic rename is the safety
        yield
        return
    with open(so_path + ".lock", "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)  # released when the file closes, or when the process dies
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def jit_enabled() -> bool:
    """Whether kernels are compiled to C (when there is a compiler): not when ``$EBVS_JIT``
    is ``0``, then CasADi's virtual machine runs the traced function (the same bits). The
    kernel caches of a process key on it, so switching it takes effect at the next kernel.

    >>> import os
    >>> jit_enabled() == (os.environ.get("EBVS_JIT", "1") != "0")
    True
    """
    import os

    return os.environ.get("EBVS_JIT", "1") != "0"


def cc_flags() -> list[str]:
    """The C compiler's flags for every kernel (the frame kernel here, the flow library in
    :mod:`~ebvs_hybrid.engines.codegen.flow_library`): IEEE operations one by one
    (``-fno-fast-math -ffp-contract=off``), so any optimisation level gives the same bits;
    the level is ``-O2`` unless ``$EBVS_CC_OPT`` names another (``-O0`` .. ``-O3``: the test
    suite takes ``-O0``, which compiles ~4× faster and runs its short runs about as fast).

    >>> cc_flags()[1:]
    ['-fPIC', '-shared', '-fno-fast-math', '-ffp-contract=off']
    """
    import os

    opt = os.environ.get("EBVS_CC_OPT", "-O2")
    return [
        opt if opt in ("-O0", "-O1", "-O2", "-O3") else "-O2",
        "-fPIC",
        "-shared",
        "-fno-fast-math",
        "-ffp-contract=off",
    ]


def compile_function(function):
    """``(external, columns)``: the function as C compiled by the system's C compiler
    (:func:`cc_flags`: IEEE operations one by one, so bit for bit the SX virtual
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

    if not jit_enabled():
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
                base = fh.read() + columns_source(function).encode()
            try:
                variants = [base + lanes_source(function).encode(), base]
            except Exception:
                variants = [base]
            flags = cc_flags()
            for n_try, src in enumerate(variants):  # with the lane loop; without it if that fails
                key = hashlib.sha256(src + " ".join(flags).encode() + ca.__version__.encode()).hexdigest()[:24]
                so = os.path.join(cache, f"ebvs_kernel_{key}.so")
                if os.path.exists(so):
                    break
                with cache_lock(so):
                    if os.path.exists(so):  # built by another process while this one waited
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
        "OP_EXP": np.exp,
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
