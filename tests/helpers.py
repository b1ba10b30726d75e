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
