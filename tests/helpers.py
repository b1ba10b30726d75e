"""Checks shared by several test files."""

import math

import numpy as np


def rows_equal(a, b) -> bool:
    """Sweep rows equal: same keys in the same order, same types, NaN equal to NaN."""
    if len(a) != len(b):
        return False
    for ra, rb in zip(a, b):
        if list(ra) != list(rb):
            return False
        for k in ra:
            x, y = ra[k], rb[k]
            if isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y):
                continue
            if type(x) is not type(y) or x != y:
                return False
    return True


def assert_columns_match_scalar(kern, ins, outs, M):
    """Column c of ``outs`` (a many-column evaluation of ``kern``) equals ``kern`` evaluated
    on column c of ``ins`` alone, bit for bit."""
    kern.bind([np.zeros((a.shape[0], 1)) for a in ins], [np.zeros((o.shape[0], 1)) for o in outs])
    for c in range(M):
        for b, a in zip(kern.ins, ins):
            b[:, 0] = a[:, c]
        kern.ev()
        for o, b in zip(outs, kern.outs):
            assert np.array_equal(o[:, c], b[:, 0], equal_nan=True)


# paper-5.1's first start (before the certified engine and the base-frame hold): the run in
# which camera-frame hold screws the flange (its base-frame velocity changes ~100 % inside
# one OFF span) and a 1.4 ms visit hides inside one step. Tests of those effects pin it.
FIRST_51_Q0_DEG = (13.3791, 29.2001, -12.9575, 69.7261, -13.3051, 79.1201, 59.7273)

# zeno-edge's start before the PA-10's speed limits: with the ideal arm and no dwell it chatters
# in the ways the Zeno tests count (the shipped start was searched again under the limits).
ZENO_EDGE_IDEAL_Q0_DEG = (12.1716, -9.5703, 4.0022, 117.9837, -3.8994, 76.1439, 59.1343)


def random_starts(name: str, n: int, scale: float = 1.0):
    """The first ``n`` valid starts of scenario ``name`` among the sweep's draws (seed 11, the
    scenario's spread times ``scale``; the draws are prefix-stable, so more of them change nothing)."""
    import ebvs_hybrid
    from ebvs_hybrid import ModelError
    from ebvs_hybrid.analysis.sweep import draw_perturbations

    sc = ebvs_hybrid.load_scenario(name)
    out = []
    for dq in draw_perturbations(sc, 8 * n, 11, scale):
        try:
            out.append(sc.replace(q0=sc.q0 + np.radians(dq)))
        except ModelError:
            continue
        if len(out) == n:
            return out
    raise AssertionError("too few valid starts")


# ------------------------------------------------- a small function for the jit tests
def every_op_function():
    """A small function using every instruction the lane loop translates."""
    import casadi as ca

    x, y = ca.SX.sym("x", 3), ca.SX.sym("y", 2)
    a, b, c = x[0], x[1], x[2]
    out1 = ca.vertcat(
        a + b, a - c, a * b, a / c, ca.sqrt(ca.fabs(a)), ca.sin(b), ca.cos(c), -a, a * a, 2 * a, 1 / b,
        ca.fmin(a, b), ca.fmax(b, c), a < b, a <= c, a == b, a != c,
        ca.logic_and(a, b), ca.logic_or(b, y[0]), ca.logic_not(c), ca.if_else(a < b, c, 0.0),
        a + ca.inf, b * -ca.inf, c + np.nan, a + 0.1,
    )  # fmt: skip
    out2 = ca.vertcat(y[0] * y[1] - a, ca.if_else(y[1] > 0, ca.sqrt(y[1]), y[0]))
    return ca.Function("every_op", [x, y], [out1, out2])


def special_inputs(rng, nnz, m):
    ins = []
    for z in nnz:
        a = rng.normal(0.0, 2.0, (z, m))
        u = rng.random((z, m))
        a[u < 0.05] = np.nan
        a[(u >= 0.05) & (u < 0.1)] = -0.0
        a[(u >= 0.1) & (u < 0.13)] = 0.0
        a[(u >= 0.13) & (u < 0.16)] = np.inf
        a[(u >= 0.16) & (u < 0.19)] = -np.inf
        a[:, :3] = a[:, 3:6]  # some ties (fmin/fmax on equal operands, ==)
        ins.append(a)
    return ins


def same_bits(a, b):
    """Equal as IEEE doubles, the sign of zero included (NaN payloads aside)."""
    return np.array_equal(a, b, equal_nan=True) and np.array_equal(
        np.signbit(a) & ~np.isnan(a), np.signbit(b) & ~np.isnan(b)
    )


def as_from_a_terminal():
    """A subprocess's ``preexec_fn``: SIGINT at its default, as in a terminal's foreground
    process. A shell's background job (``cmd &``, how some CI harnesses start ``make test``)
    starts with SIGINT ignored, which its children inherit, and the CLI rightly leaves an
    ignored SIGINT ignored; a Ctrl-C test must not depend on how it was started."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)
