"""The scan's bisection helpers and the restart mask (engines/continuous/brackets.py); the
bisection itself is exercised through the scan in tests/test_guard_scan.py."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from ebvs_hybrid.engines.continuous.brackets import excluded, restart_event, restart_mask

finite = st.floats(-1e6, 1e6, allow_nan=False)


@given(finite, finite, st.booleans())
def test_the_restart_mask_puts_a_value_on_its_side_at_t0_only(g, t, at_start):
    t0 = t if at_start else t + 1.0
    m = restart_mask(g, t, t0)
    assert m == (abs(g) if at_start else g)
    for direction in (-1.0, 1.0):  # + -> - watches a margin g, - -> + a margin -g
        e = restart_event(g, direction, t, t0)
        assert e == (-direction * abs(g) if at_start else g)
        assert np.sign(-direction * e) >= 0 or not at_start  # on the side it is watched from


def test_a_piece_is_excluded_only_when_the_way_there_and_back_is_longer_than_it():
    # from m = 1 at rate 1 down to -eps and back from -eps up to 1 at rate 1 takes about 2
    assert excluded(1.0, 1.0, -1.0, 1.0, 1e-6, 1.5)
    assert not excluded(1.0, 1.0, -1.0, 1.0, 1e-6, 2.5)
